"""The cost items of one knot: the paper's six criteria and the physical extras, as Crocoddyl terms.

Each item is named `<term>` or `<term>:<point>`; the term is one of the six COST_NAMES, a library
criterion (forward.criteria) or a physical extra, so a knot's cost can be read and re-weighted per
criterion.
"""

from __future__ import annotations

import crocoddyl
import numpy as np
import pinocchio as pin

from forward.cost_spec import CostItem
from forward.residuals import ResidualJointPower, ResidualLandingImpulse

_INF = 1e10  # "unbounded" for Crocoddyl's activation bounds


def state_bounds(nv: int, q_bounds: np.ndarray | None = None,
                 v_bound: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the state residual diff(x0, x) on the joints' positions and/or velocities."""
    free = np.full(nv - 6, _INF)
    lower_q, upper_q = (-free, free) if q_bounds is None else (q_bounds[0], q_bounds[1])
    speed = free if v_bound is None else np.asarray(v_bound)
    lower = np.concatenate([np.full(6, -_INF), lower_q, np.full(6, -_INF), -speed])
    upper = np.concatenate([np.full(6, _INF), upper_q, np.full(6, _INF), speed])
    return lower, upper


def _weighted(item: CostItem) -> crocoddyl.ActivationModelAbstract | None:
    """The item's per-component weights as a weighted quadratic activation (None: the plain one)."""
    return None if item.weights is None else crocoddyl.ActivationModelWeightedQuad(np.asarray(item.weights, dtype=float))


class KnotCosts:
    """Builds the cost items of a knot, recording each item's weight multiplier."""

    def __init__(self, state: crocoddyl.StateMultibody, nu: int) -> None:
        self.state = state
        self.nu = nu
        self.model = state.pinocchio
        self.sum = crocoddyl.CostModelSum(state, nu)
        self.multipliers: dict[str, float] = {}  # item -> factor on its term's weight
        self.items: list[CostItem] = []  # the specification items, in the order added

    def _add(self, item: str, residual, activation=None, multiplier: float = 1.0) -> None:
        cost = (crocoddyl.CostModelResidual(self.state, residual) if activation is None
                else crocoddyl.CostModelResidual(self.state, activation, residual))
        self.sum.addCost(item, cost, 0.0)
        self.multipliers[item] = multiplier

    def frame(self, point: str) -> int:
        """Frame id of a contact point."""
        return self.model.getFrameId(point)

    def add(self, item: CostItem, contact: tuple | None = None) -> None:
        """Add a specification item as its Crocoddyl residual and activation.

        `contact` is (frame id, FrictionCone or WrenchCone) of a contact_cone or contact_force item's contact.
        """
        residual, activation = self._residual(item, contact)
        self._add(item.name, residual, activation, item.multiplier)
        self.items.append(item)

    def _residual(self, item: CostItem, contact):
        state, nu, nv = self.state, self.nu, self.state.nv
        kind = item.kind
        if kind == "com_position":
            return crocoddyl.ResidualModelCoMPosition(state, np.asarray(item.target), nu), None
        if kind == "point_position":
            return crocoddyl.ResidualModelFrameTranslation(state, self.frame(item.point), np.asarray(item.target), nu), None
        if kind == "point_rotation":
            return crocoddyl.ResidualModelFrameRotation(state, self.frame(item.point), np.asarray(item.target), nu), None
        if kind == "point_above":
            residual = crocoddyl.ResidualModelFrameTranslation(
                state, self.frame(item.point), np.array([0.0, 0.0, item.target]), nu)
            bounds = crocoddyl.ActivationBounds(np.array([-_INF, -_INF, 0.0]), np.full(3, _INF))
            return residual, crocoddyl.ActivationModelQuadraticBarrier(bounds)
        if kind == "point_velocity":
            # ||v|| is the same in LOCAL and LOCAL_WORLD_ALIGNED; the LOCAL_WORLD_ALIGNED derivatives
            # of this pin/crocoddyl pair depend on the base position, which finite differences
            # refute (tests/test_forward_costs.py).
            return crocoddyl.ResidualModelFrameVelocity(state, self.frame(item.point), pin.Motion.Zero(),
                                                        pin.LOCAL, nu), _weighted(item)
        if kind == "control":
            return crocoddyl.ResidualModelControl(state, nu), _weighted(item)
        if kind == "joint_acceleration":
            return crocoddyl.ResidualModelJointAcceleration(state, nu), _weighted(item)
        if kind == "joint_power":
            return ResidualJointPower(state, nu), crocoddyl.ActivationModelSmooth1Norm(nu, float(item.target) ** 2)
        if kind == "angular_momentum":
            return (crocoddyl.ResidualModelCentroidalMomentum(state, np.zeros(6), nu),
                    crocoddyl.ActivationModelWeightedQuad(np.r_[np.zeros(3), np.ones(3)]))
        if kind == "landing_impulse":
            return ResidualLandingImpulse(state, item.points), None
        if kind == "torque_limits":
            bound = np.asarray(item.target, dtype=float)
            return (crocoddyl.ResidualModelControl(state, nu),
                    crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(-bound, bound)))
        if kind == "posture":
            xref = np.concatenate([item.target, np.zeros(nv)])
            return (crocoddyl.ResidualModelState(state, xref, nu),
                    crocoddyl.ActivationModelWeightedQuad(np.asarray(item.weights, dtype=float)))
        if kind in ("joint_limits", "velocity_limits"):
            lower, upper = (state_bounds(nv, q_bounds=item.target) if kind == "joint_limits"
                            else state_bounds(nv, v_bound=item.target))
            bounds = crocoddyl.ActivationBounds(lower, upper)
            return crocoddyl.ResidualModelState(state, nu), crocoddyl.ActivationModelQuadraticBarrier(bounds)
        if kind == "contact_force":
            frame, _ = contact
            reference = np.zeros(6)
            reference[: len(item.target)] = item.target
            return (crocoddyl.ResidualModelContactForce(state, frame, pin.Force(reference), len(item.target), nu),
                    crocoddyl.ActivationModelWeightedQuad(np.asarray(item.weights, dtype=float)))
        frame, cone = contact  # contact_cone
        if isinstance(cone, crocoddyl.WrenchCone):
            residual = crocoddyl.ResidualModelContactWrenchCone(state, frame, cone, nu)
        else:
            residual = crocoddyl.ResidualModelContactFrictionCone(state, frame, cone, nu)
        bounds = crocoddyl.ActivationBounds(cone.lb, cone.ub)
        return residual, crocoddyl.ActivationModelQuadraticBarrier(bounds)

    def tracking(self, x_ref: np.ndarray, velocity_weight: float) -> None:
        """Outside the OCP: the state towards a given one (reconstructing a reference on the model)."""
        nv = self.state.nv
        weights = np.concatenate([np.ones(nv), np.full(nv, velocity_weight)])
        self._add("tracking", crocoddyl.ResidualModelState(self.state, np.asarray(x_ref), self.nu),
                  crocoddyl.ActivationModelWeightedQuad(weights))
