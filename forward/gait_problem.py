"""The paper's gait OCP as a Crocoddyl ShootingProblem: one action model per knot.

Each phase of the plan becomes a run of knots that share its contact set (heel/toe points, 3D or
6D, Baumgarte-stabilised) and integrate the contact dynamics by Euler; a heel strike inserts an
impulse knot. The pelvis is unactuated (ActuationModelFloatingBase). Weights live apart from the
built models, so `set_weights` re-weights in place and the problem is never rebuilt.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import NamedTuple

import crocoddyl
import numpy as np
import pinocchio as pin

from forward.cost_spec import (
    TARGET_PATHS,
    PhaseStart,
    control_items,
    impulse_items,
    state_items,
    term_of,
)
from forward.costs import KnotCosts
from forward.phase_plan import FOOT_POINTS, PhasePlan, PhaseSpec
from forward.weights import CostWeights, PhysicalWeights

# Contact velocity damping only: a position gain would pull a foot to where the reference put
# it, which the simulated foot need not be (Crocoddyl's biped uses the same [0, 50]).
BAUMGARTE_GAINS = np.array([0.0, 50.0])
# Support areas of a 6D contact, as fractions of the heel-toe distance (length, width): the sole
# between heel and metatarsal heads for a flat foot, the forefoot around the toe point.
SOLE_BOX = (1.0, 0.4)
FOREFOOT_BOX = (0.3, 0.4)
# Tracking weighs velocities (rad/s) well below positions (rad): MoCap velocities are the noisier.
TRACKING_VELOCITY_WEIGHT = 0.01


def with_sole_frames(model: pin.Model) -> pin.Model:
    """A copy of the model with a `<side>_sole` frame midway between each foot's heel and toe.

    A 6D contact fixes the whole foot wherever its frame is; placing it at the sole's centre lets
    the wrench cone bound the centre of pressure to the sole, which a box centred on the heel
    point could not.
    """
    model = pin.Model(model)
    for side in ("right", "left"):
        if model.existFrame(f"{side}_sole"):
            continue
        heel, toe = model.frames[model.getFrameId(f"{side}_heel")], model.frames[model.getFrameId(f"{side}_toe")]
        placement = pin.SE3(heel.placement.rotation, 0.5 * (heel.placement.translation + toe.placement.translation))
        model.addFrame(pin.Frame(f"{side}_sole", heel.parentJoint, heel.parentFrame, placement,
                                 pin.FrameType.OP_FRAME))
    return model


@dataclass
class Knot:
    """Where a knot sits in the cycle and what its action model contains."""

    phase: int  # index in plan.phases, whose contact set the knot has
    kind: str  # "running" | "impulse" | "terminal"
    costs: KnotCosts


class ItemGradients(NamedTuple):
    """One cost item's unweighted gradients at a knot (times dt on running knots)."""

    name: str
    multiplier: float
    Lx: np.ndarray
    Lu: np.ndarray  # empty where the knot has no control


@dataclass
class KnotDerivatives:
    """A knot's first-order data: its items' gradients, Fx and Fu of the next state (None where
    the knot has none)."""

    kind: str
    items: list[ItemGradients]
    Fx: np.ndarray | None
    Fu: np.ndarray | None


class GaitProblem:
    """The shooting problem of a phase plan on a model, with re-weightable cost terms."""

    def __init__(self, model: pin.Model, plan: PhasePlan, weights: CostWeights,
                 physical: PhysicalWeights | None = None, posture_final_factor: float = 100.0,
                 tracking_xs: list[np.ndarray] | None = None, tracking_weight: float = 0.0,
                 targets: str = "interpolated") -> None:
        if targets not in TARGET_PATHS:
            raise ValueError(f"targets {targets!r}: expected one of {', '.join(TARGET_PATHS)}")
        self.model = with_sole_frames(model)
        self.targets = targets
        self.plan = plan
        self.physical = physical or PhysicalWeights()
        # The paper's posture weight at the last knot of a half cycle (10) over a6 (0.1).
        self.posture_final_factor = posture_final_factor
        self.state = crocoddyl.StateMultibody(self.model)
        self.actuation = crocoddyl.ActuationModelFloatingBase(self.state)
        self.nu = self.actuation.nu
        self.knots: list[Knot] = []
        self.ground_m = contact_levels(plan)
        # Not part of the paper's OCP: a pull towards given states per knot, which projects a
        # trajectory the model cannot follow exactly (a MoCap reference) onto its dynamics.
        self.tracking_xs = tracking_xs
        self.tracking_weight = float(tracking_weight)
        running = []
        strikes = set(plan.heel_strikes())
        starts, phase_ends = self.phase_spans()
        for i, phase in enumerate(plan.phases):
            if i in strikes:
                running.append(self._impulse_knot(i, phase))
            # The state at the end of the last phase is the terminal knot's: it takes that
            # phase's end-of-half-cycle costs.
            ends = phase.ends_half_cycle and i < len(plan.phases) - 1
            for k in range(phase.knots):
                # The last running knot of a phase carries its end targets (fraction 1).
                costs = self._phase_costs(phase, ends and k == phase.knots - 1, self.nu, phase_ends[i],
                                          starts[i], (k + 1) / phase.knots)
                running.append(self._running_knot(i, phase, costs))
        last = len(plan.phases) - 1
        terminal = self._terminal_knot(last, plan.phases[last], phase_ends[last], starts[last])
        self.problem = crocoddyl.ShootingProblem(np.asarray(plan.x0, dtype=float), running, terminal)
        self.set_weights(weights)

    @property
    def weights(self) -> CostWeights:
        """The weights currently in the models."""
        return self._weights

    def set_weights(self, weights: CostWeights) -> None:
        """Re-weight every cost item in place (a1..a6 times each item's knot multiplier)."""
        values = {**asdict(self.physical), **weights.as_dict(), "tracking": self.tracking_weight}
        for knot in self.knots:
            for item, factor in knot.costs.multipliers.items():
                knot.costs.sum.costs[item].weight = factor * values[term_of(item)]
        self._weights = weights

    def set_physical(self, physical: PhysicalWeights) -> None:
        """Re-weight the physical terms in place (the six weights stay as they are)."""
        self.physical = physical
        self.set_weights(self._weights)

    def contact_frame(self, point: str, kind: str) -> int:
        """The frame a contact acts on: a flat foot's sole centre, else the point itself."""
        side, part = point.split("_")
        return self.model.getFrameId(f"{side}_sole" if kind == "6D" and part == "heel" else point)

    def support_box_m(self, point: str) -> np.ndarray:
        """(length, width) of a 6D contact's support area."""
        side, part = point.split("_")
        heel = self.model.frames[self.model.getFrameId(f"{side}_heel")].placement.translation
        toe = self.model.frames[self.model.getFrameId(f"{side}_toe")].placement.translation
        return np.linalg.norm(toe - heel) * np.array(SOLE_BOX if part == "heel" else FOREFOOT_BOX)

    def _contacts(self, contacts: dict[str, str]) -> crocoddyl.ContactModelMultiple:
        group = crocoddyl.ContactModelMultiple(self.state, self.nu)
        for point, kind in contacts.items():
            fid = self.contact_frame(point, kind)
            if kind == "6D":
                contact = crocoddyl.ContactModel6D(self.state, fid, pin.SE3.Identity(), pin.LOCAL_WORLD_ALIGNED,
                                                   self.nu, BAUMGARTE_GAINS)
            else:
                contact = crocoddyl.ContactModel3D(self.state, fid, np.zeros(3), pin.LOCAL_WORLD_ALIGNED,
                                                   self.nu, BAUMGARTE_GAINS)
            group.addContact(point, contact)
        return group

    def phase_spans(self) -> tuple[list[PhaseStart | None], list[PhaseStart]]:
        """Where each phase's CoM and swing-foot targets start (None for phase-end targets) and end."""
        phases = self.plan.phases
        if self.targets == "phase-end":
            return [None] * len(phases), [PhaseStart.after(p) for p in phases]
        data = self.model.createData()
        q0 = np.asarray(self.plan.x0[: self.model.nq], dtype=float)
        com0 = pin.centerOfMass(self.model, data, q0).copy()
        pin.framesForwardKinematics(self.model, data, q0)
        points = {p: data.oMf[self.model.getFrameId(p)].translation.copy() for p in FOOT_POINTS}
        starts = [PhaseStart(com0, points)]
        for phase in phases:
            starts.append(PhaseStart.after(phase, starts[-1] if self.targets == "pivoting" else None))
        return starts[:-1], starts[1:]

    def _phase_costs(self, phase: PhaseSpec, half_cycle_end: bool, nu: int, end: PhaseStart,
                     start: PhaseStart | None, fraction: float) -> KnotCosts:
        costs = KnotCosts(self.state, nu)
        for item in state_items(phase, half_cycle_end, self.ground_m, self.posture_final_factor, end, start,
                                fraction):
            costs.add(item)
        return costs

    def _running_knot(self, i: int, phase: PhaseSpec, costs: KnotCosts) -> crocoddyl.ActionModelAbstract:
        for item in control_items(phase):
            costs.add(item, self.contact_cone(item.point, phase.contacts[item.point]) if item.point else None)
        return self._integrated(i, "running", phase, costs, self.plan.dt_s)

    def contact_cone(self, point: str, kind: str) -> tuple[int, crocoddyl.FrictionCone | crocoddyl.WrenchCone]:
        """(frame, cone) of a contact: the friction pyramid of a point, the wrench cone of a foot."""
        frame = self.contact_frame(point, kind)
        # The inscribed pyramid: inside it, the force is inside the true circular cone.
        if kind == "6D":
            return frame, crocoddyl.WrenchCone(np.eye(3), self.physical.friction_mu, self.support_box_m(point), 4, True)
        return frame, crocoddyl.FrictionCone(np.eye(3), self.physical.friction_mu, 4, True)

    def _terminal_knot(self, i: int, phase: PhaseSpec, end: PhaseStart,
                       start: PhaseStart | None) -> crocoddyl.ActionModelAbstract:
        costs = self._phase_costs(phase, phase.ends_half_cycle, self.nu, end, start, 1.0)
        return self._integrated(i, "terminal", phase, costs, 0.0)

    def _integrated(self, i: int, kind: str, phase: PhaseSpec, costs: KnotCosts,
                    dt_s: float) -> crocoddyl.ActionModelAbstract:
        """The phase's contact dynamics with these costs, Euler-integrated over dt_s."""
        self._add_tracking(costs)
        dam = crocoddyl.DifferentialActionModelContactFwdDynamics(
            self.state, self.actuation, self._contacts(phase.contacts), costs.sum, 0.0, True)
        self.knots.append(Knot(i, kind, costs))
        return crocoddyl.IntegratedActionModelEuler(dam, dt_s)

    def _add_tracking(self, costs: KnotCosts) -> None:
        if self.tracking_xs is not None:
            costs.tracking(self.tracking_xs[len(self.knots)], TRACKING_VELOCITY_WEIGHT)

    def _impulse_knot(self, i: int, phase: PhaseSpec) -> crocoddyl.ActionModelAbstract:
        """The heel strike: velocities jump so that the new phase's contact points stop."""
        impulses = crocoddyl.ImpulseModelMultiple(self.state)
        for point, kind in phase.contacts.items():
            fid = self.contact_frame(point, kind)
            model = (crocoddyl.ImpulseModel6D if kind == "6D" else crocoddyl.ImpulseModel3D)(
                self.state, fid, pin.LOCAL_WORLD_ALIGNED)
            impulses.addImpulse(point, model)
        costs = KnotCosts(self.state, 0)
        for item in impulse_items(self.plan.phases[i - 1]):
            costs.add(item)
        self._add_tracking(costs)
        self.knots.append(Knot(i, "impulse", costs))
        return crocoddyl.ActionModelImpulseFwdDynamics(self.state, impulses, costs.sum, 0.0, 1e-12, True)


def contact_levels(plan: PhasePlan) -> dict[str, float]:
    """Each point's height when it stands on the ground: the median over the phases ending in contact."""
    levels = {}
    for point in FOOT_POINTS:
        z = [p.placements[point][2, 3] for p in plan.phases if point in p.contacts]
        levels[point] = float(np.median(z)) if z else 0.0
    return levels


def interpolated_guess(model: pin.Model, plan: PhasePlan, problem: crocoddyl.ShootingProblem) -> list[np.ndarray]:
    """States moving from x0 through each phase-end posture in turn (the problem's own targets).

    A standing guess leaves the CoM half a metre behind its targets and costs FDDP a hundred
    iterations to catch up; this one starts walking. Velocities are the interpolation's.
    """
    strikes = set(plan.heel_strikes())
    qs = []
    q_start = np.asarray(plan.x0[: model.nq])
    for i, phase in enumerate(plan.phases):
        if i in strikes:
            qs.append(q_start)  # the impulse knot: same configuration, before the jump
        for k in range(phase.knots):
            qs.append(pin.interpolate(model, q_start, phase.q_end, k / phase.knots))
        q_start = phase.q_end
    qs.append(q_start)
    assert len(qs) == problem.T + 1
    xs = [np.asarray(plan.x0, dtype=float)]
    for a, b in zip(qs[1:], qs[2:] + [qs[-1]]):
        v = pin.difference(model, a, b) / plan.dt_s
        xs.append(np.concatenate([a, v]))
    return xs
