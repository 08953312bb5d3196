"""The cost items of one knot: the paper's six criteria and the physical extras, as Crocoddyl terms.

Each item is named `<term>` or `<term>:<point>`; the term is one of the six COST_NAMES or a
physical extra, so a knot's cost can be read and re-weighted per criterion.
"""

from __future__ import annotations

import crocoddyl
import numpy as np
import pinocchio as pin

_INF = 1e10  # "unbounded" for Crocoddyl's activation bounds


def term_of(item: str) -> str:
    """The criterion an item belongs to ('a3_clearance:left_toe' -> 'a3_clearance')."""
    return item.split(":", 1)[0]


class KnotCosts:
    """Builds the cost items of a knot, recording each item's weight multiplier."""

    def __init__(self, state: crocoddyl.StateMultibody, nu: int) -> None:
        self.state = state
        self.nu = nu
        self.model = state.pinocchio
        self.sum = crocoddyl.CostModelSum(state, nu)
        self.multipliers: dict[str, float] = {}  # item -> factor on its term's weight

    def _add(self, item: str, residual, activation=None, multiplier: float = 1.0) -> None:
        cost = (crocoddyl.CostModelResidual(self.state, residual) if activation is None
                else crocoddyl.CostModelResidual(self.state, activation, residual))
        self.sum.addCost(item, cost, 0.0)
        self.multipliers[item] = multiplier

    def frame(self, point: str) -> int:
        """Frame id of a contact point."""
        return self.model.getFrameId(point)

    def com(self, target_m: np.ndarray) -> None:
        """a1: the CoM tracks the phase's final CoM."""
        self._add("a1_com", crocoddyl.ResidualModelCoMPosition(self.state, np.asarray(target_m), self.nu))

    def swing_foot(self, point: str, placement: np.ndarray) -> None:
        """a2: the swinging heel or toes track their phase-end position (the paper's F2)."""
        residual = crocoddyl.ResidualModelFrameTranslation(
            self.state, self.frame(point), np.asarray(placement)[:3, 3], self.nu)
        self._add("a2_swing_foot", residual)

    def clearance(self, point: str, height_m: float) -> None:
        """a3: ||min(z - height, 0)||^2, the swinging point stays above a height (the paper's F3)."""
        self._above(f"a3_clearance:{point}", point, height_m)

    def _above(self, item: str, point: str, height_m: float) -> None:
        """A quadratic barrier on a point's height: z >= height_m."""
        residual = crocoddyl.ResidualModelFrameTranslation(
            self.state, self.frame(point), np.array([0.0, 0.0, height_m]), self.nu)
        bounds = crocoddyl.ActivationBounds(np.array([-_INF, -_INF, 0.0]), np.full(3, _INF))
        self._add(item, residual, crocoddyl.ActivationModelQuadraticBarrier(bounds))

    def toe_velocity(self, point: str) -> None:
        """a4: the landing toes come to rest (last knot of a half cycle)."""
        # ||v|| is the same in LOCAL and LOCAL_WORLD_ALIGNED; the LOCAL_WORLD_ALIGNED derivatives
        # of this pin/crocoddyl pair depend on the base position, which finite differences refute
        # (tests/test_forward_costs.py).
        residual = crocoddyl.ResidualModelFrameVelocity(
            self.state, self.frame(point), pin.Motion.Zero(), pin.LOCAL, self.nu)
        self._add("a4_toe_velocity", residual)

    def torque(self) -> None:
        """a5: the joint torques (the controls of the floating-base actuation)."""
        self._add("a5_torque", crocoddyl.ResidualModelControl(self.state, self.nu))

    def posture(self, q_end: np.ndarray, multiplier: float = 1.0) -> None:
        """a6: the configuration (not the pelvis position) towards the phase's final posture."""
        nv = self.state.nv
        xref = np.concatenate([q_end, np.zeros(nv)])
        weights = np.concatenate([np.zeros(3), np.ones(nv - 3), np.zeros(nv)])
        self._add("a6_posture", crocoddyl.ResidualModelState(self.state, xref, self.nu),
                  crocoddyl.ActivationModelWeightedQuad(weights), multiplier)

    def joint_limits(self) -> None:
        """Extra: a barrier keeping every joint within the model's range."""
        nv = self.state.nv
        lower = np.concatenate([np.full(6, -_INF), self.model.lowerPositionLimit[7:], np.full(nv, -_INF)])
        upper = np.concatenate([np.full(6, _INF), self.model.upperPositionLimit[7:], np.full(nv, _INF)])
        bounds = crocoddyl.ActivationBounds(lower, upper)
        self._add("joint_limits", crocoddyl.ResidualModelState(self.state, self.nu),
                  crocoddyl.ActivationModelQuadraticBarrier(bounds))

    def friction_cone(self, point: str, frame: int, mu: float) -> None:
        """Extra: a point contact's force within the linearised friction cone (normal force >= 0)."""
        # The inscribed pyramid: inside it, the force is inside the true circular cone.
        cone = crocoddyl.FrictionCone(np.eye(3), mu, 4, True)
        residual = crocoddyl.ResidualModelContactFrictionCone(self.state, frame, cone, self.nu)
        bounds = crocoddyl.ActivationBounds(cone.lb, cone.ub)
        self._add(f"friction_cone:{point}", residual, crocoddyl.ActivationModelQuadraticBarrier(bounds))

    def wrench_cone(self, point: str, frame: int, mu: float, box_m: np.ndarray) -> None:
        """Extra: a foot contact's wrench in the cone: friction, and the centre of pressure in the box."""
        cone = crocoddyl.WrenchCone(np.eye(3), mu, np.asarray(box_m, dtype=float), 4, True)
        residual = crocoddyl.ResidualModelContactWrenchCone(self.state, frame, cone, self.nu)
        bounds = crocoddyl.ActivationBounds(cone.lb, cone.ub)
        self._add(f"friction_cone:{point}", residual, crocoddyl.ActivationModelQuadraticBarrier(bounds))

    def floor(self, point: str) -> None:
        """Extra: a point not in contact stays above the ground (z >= 0)."""
        self._above(f"floor:{point}", point, 0.0)

    def tracking(self, x_ref: np.ndarray, velocity_weight: float) -> None:
        """Outside the OCP: the state towards a given one (reconstructing a reference on the model)."""
        nv = self.state.nv
        weights = np.concatenate([np.ones(nv), np.full(nv, velocity_weight)])
        self._add("tracking", crocoddyl.ResidualModelState(self.state, np.asarray(x_ref), self.nu),
                  crocoddyl.ActivationModelWeightedQuad(weights))

    def state_reg(self) -> None:
        """Extra: velocities towards zero, a light damping of what no criterion sees."""
        nv = self.state.nv
        weights = np.concatenate([np.zeros(nv), np.ones(nv)])
        self._add("state_reg", crocoddyl.ResidualModelState(self.state, self.nu),
                  crocoddyl.ActivationModelWeightedQuad(weights))
