"""The paper's gait OCP as a Crocoddyl ShootingProblem: one action model per knot.

Each phase of the plan becomes a run of knots that share its contact set (heel/toe points, 3D or
6D, Baumgarte-stabilised) and integrate the contact dynamics by Euler; a heel strike inserts an
impulse knot. The pelvis is unactuated (ActuationModelFloatingBase), and so are the toes of a model
that has them (forward.toes). Weights live apart from the built models, so `set_weights`
re-weights in place and the problem is never rebuilt.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import crocoddyl
import numpy as np
import pinocchio as pin

from forward.cost_spec import (
    Admissible,
    KnotTargets,
    control_items,
    impulse_items,
    item_weight,
    release_items,
    rolling_heel,
    state_items,
    term_of,
    term_weights,
)
from forward.contacts import contact_frame_name, with_sole_frames
from forward.criteria import landing_items, running_items
from forward.forefoot import has_toe_tip
from forward.costs import KnotCosts
from forward.limits import JointLimits
from forward.phase_plan import FOOT_POINTS, PhasePlan, PhaseSpec
from forward.posture import PostureProfile
from forward.target_paths import hermite_path, placement_path, posture_path
from forward.toes import actuation_of, has_toes
from forward.weights import LIBRARY_NAMES, PhaseWeights, PhysicalWeights, Weights

# Contact velocity damping only: a position gain would pull a foot to where the reference put it,
# which the simulated foot need not be (Crocoddyl's biped uses the same [0, 50]). The drift the
# damping leaves scales as 1/Kd: at 10 ms knots Kd 25 lets a pivoting toe slide 8-11 mm over its
# phase, 50 up to 5.6 mm; 100 (deadbeat) is no better and slows FDDP (s06: 464 iterations, 195).
BAUMGARTE_GAINS = np.array([0.0, 50.0])
# Support areas of a 6D contact, as fractions of the heel-toe distance (length, width): the sole
# between heel and metatarsal heads for a flat foot, the forefoot around the toe point.
SOLE_BOX = (1.0, 0.4)
FOREFOOT_BOX = (0.3, 0.4)
# Tracking weighs velocities (rad/s) well below positions (rad): MoCap velocities are the noisier.
TRACKING_VELOCITY_WEIGHT = 0.01
# The velocity and torque barriers start short of each joint's admissible speed and torque, so
# that the little a quadratic barrier lets through stays within them; at 0.95 the knee's 18.6 rad/s
# still let it turn 10.1 deg in one 10 ms knot.
LIMIT_MARGIN = 0.9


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
    """The shooting problem of a phase plan on a model, with re-weightable cost terms.

    `limits` are the admissible sets (4a)-(4c): joint ranges, speeds and torques enter as quadratic
    barriers (speeds and torques from LIMIT_MARGIN of their limits); by default the model's own.
    `posture` is the posture term's per-DoF profile.
    """

    def __init__(self, model: pin.Model, plan: PhasePlan, weights: Weights,
                 physical: PhysicalWeights | None = None, posture_final_factor: float = 100.0,
                 posture: PostureProfile | None = None, limits: JointLimits | None = None,
                 tracking_xs: list[np.ndarray] | None = None, tracking_weight: float = 0.0,
                 criteria: tuple[str, ...] | None = None) -> None:
        self._given_model = model
        # The library criteria with items on the knots: those the weights' basis names, or more
        # (weighted 0 until re-weighted) if given.
        self.criteria = tuple(n for n in LIBRARY_NAMES if n in (criteria or ()) or n in weights.names)
        self.limits = limits or JointLimits.from_model(model)
        self.model = self.limits.applied_to(with_sole_frames(model))
        self.posture = posture or PostureProfile.uniform(self.model)
        self.plan = plan
        self.physical = physical or PhysicalWeights()
        # The paper's posture weight at the last knot of a half cycle (10) over a6 (0.1).
        self.posture_final_factor = posture_final_factor
        self.state = crocoddyl.StateMultibody(self.model)
        self.actuation = actuation_of(self.state)
        self.nu = self.actuation.nu
        self.knots: list[Knot] = []
        self.ground_m = contact_levels(plan, has_toe_tip(self.model))
        self.weight_n = 9.81 * float(pin.computeTotalMass(self.model))
        self.admissible = Admissible(np.vstack([self.limits.lower_rad, self.limits.upper_rad]),
                                     LIMIT_MARGIN * self.limits.velocity_rad_s, LIMIT_MARGIN * self.limits.effort_nm,
                                     self.posture.weights)
        # Not part of the paper's OCP: a pull towards given states per knot, which projects a
        # trajectory the model cannot follow exactly (a MoCap reference) onto its dynamics.
        self.tracking_xs = tracking_xs
        self.tracking_weight = float(tracking_weight)
        self._target_paths()
        running = []
        switches = set(plan.contact_switches())
        for i, phase in enumerate(plan.phases):
            if i in switches:
                running.append(self._impulse_knot(i, phase))
            # The state at the end of the last phase is the terminal knot's: it takes that
            # phase's end-of-half-cycle costs.
            ends = phase.ends_half_cycle and i < len(plan.phases) - 1
            for k in range(phase.knots):
                # The last running knot of a phase carries its end targets (fraction 1).
                last = k == phase.knots - 1
                costs = self._phase_costs(phase, ends and last, self.knot_targets(i, (k + 1) / phase.knots))
                after = plan.phases[i + 1] if last and i + 1 < len(plan.phases) else None
                running.append(self._running_knot(i, phase, costs, after))
        last = len(plan.phases) - 1
        terminal = self._terminal_knot(last, plan.phases[last])
        self.problem = crocoddyl.ShootingProblem(np.asarray(plan.x0, dtype=float), running, terminal)
        self.set_weights(weights)

    def __reduce__(self) -> tuple:
        # Crocoddyl's models do not pickle: a copy (e.g. for a worker process) is rebuilt from
        # what built this one, with its current weights.
        return (GaitProblem, (self._given_model, self.plan, self._weights, self.physical, self.posture_final_factor,
                              self.posture, self.limits, self.tracking_xs, self.tracking_weight, self.criteria))

    @property
    def weights(self) -> Weights:
        """The six weights (or one set per phase) the problem is weighted with."""
        return self._weights

    def item_weights(self) -> list[dict[str, float]]:
        """Per knot, every cost item's weight under the current weights (`forward.cost_spec.item_weight`)."""
        terms = {phase.name: term_weights(self._weights.for_phase(phase.name), self.physical, self.tracking_weight)
                 for phase in self.plan.phases}
        return [{item: item_weight(item, factor, terms[self.plan.phases[knot.phase].name])
                 for item, factor in knot.costs.multipliers.items()} for knot in self.knots]

    def knot_cost_data(self, knot: Knot, data) -> tuple[dict, float]:
        """A knot's cost items' data (by item name) in its action data, and the factor of their costs in the
        problem's: dt on a running knot, 1 on an impulse or terminal knot, which carry their costs unscaled."""
        if knot.kind == "running":
            return data.differential.costs.costs, self.plan.dt_s
        return (data.costs.costs if knot.kind == "impulse" else data.differential.costs.costs), 1.0

    def terms_with_items(self) -> set[str]:
        """The criteria (a1..a6 and the physical terms) with a cost item on at least one knot."""
        return {term_of(item) for knot in self.knots for item in knot.costs.multipliers}

    def phase_names(self) -> tuple[str, ...]:
        """The contact phases' names in cycle order (what PhaseWeights are keyed by)."""
        return tuple(phase.name for phase in self.plan.phases)

    def set_weights(self, weights: Weights) -> None:
        """Re-weight every cost item in place (a1..a6, of the knot's phase if per phase, times each item's multiplier)."""
        if isinstance(weights, PhaseWeights):
            missing = [p for p in self.phase_names() if p not in weights.phases]
            if missing:
                raise ValueError(f"PhaseWeights for phases {', '.join(weights.phases)} leave this plan's "
                                 f"{', '.join(missing)} without weights")
        missing = [n for n in weights.names if n in LIBRARY_NAMES and n not in self.criteria]
        if missing:
            raise ValueError(f"weights on {', '.join(missing)}: this problem was built without them; build it "
                             "with weights (or `criteria`) that name them")
        self._weights = weights
        for knot, item_weights in zip(self.knots, self.item_weights()):
            for item, weight in item_weights.items():
                knot.costs.sum.costs[item].weight = weight

    def set_physical(self, physical: PhysicalWeights) -> None:
        """Re-weight the physical terms in place (the six weights stay as they are)."""
        self.physical = physical
        self.set_weights(self._weights)

    def contact_frame(self, point: str, kind: str) -> int:
        """The frame a contact acts on (forward.contacts.contact_frame_name)."""
        return self.model.getFrameId(contact_frame_name(self.model, point, kind))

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

    def _target_paths(self) -> None:
        """The CoM, posture and swinging-foot paths through the plan's phase-end targets (forward.target_paths)."""
        model, plan = self.model, self.plan
        data = model.createData()
        q0, v0 = np.asarray(plan.x0[: model.nq], dtype=float), np.asarray(plan.x0[model.nq:], dtype=float)
        pin.centerOfMass(model, data, q0, v0)
        com0, vcom0 = data.com[0].copy(), data.vcom[0].copy()
        pin.framesForwardKinematics(model, data, q0)
        start = {p: data.oMf[model.getFrameId(p)].homogeneous.copy() for p in FOOT_POINTS}
        self.boundaries_s = np.array([0.0] + [end for _, end in plan.phase_times_s()])
        self._com = hermite_path(self.boundaries_s, [com0] + [p.com_m for p in plan.phases], start_rate=vcom0)
        self._posture = posture_path(model, self.boundaries_s, [q0] + [p.q_end for p in plan.phases], v0)
        # One path per swing (consecutive phases with the same swinging foot) for that foot's heel
        # frame; its toe's targets ride on it, so the tracked point may change from phase to phase.
        self._swing: list = []
        i = 0
        while i < len(plan.phases):
            side = plan.phases[i].swing_side
            j = i
            while j + 1 < len(plan.phases) and plan.phases[j + 1].swing_side == side:
                j += 1
            heel = f"{side}_heel"
            nodes = [start[heel] if i == 0 else plan.phases[i - 1].placements[heel]]
            nodes += [plan.phases[k].placements[heel] for k in range(i, j + 1)]
            path = placement_path(self.boundaries_s[i: j + 2], nodes, end_at_rest=plan.phases[j].ends_half_cycle)
            self._swing += [path] * (j - i + 1)
            i = j + 1
        # A stance foot rolling over its forefoot point alone: its heel frame's path from lying flat
        # (the previous phase's end) through this phase's end to the next's.
        self._rolling = {}
        for i, phase in enumerate(plan.phases):
            point = rolling_heel(phase)
            if point is not None and i >= 1:
                nodes = [plan.phases[k].placements[point] for k in range(i - 1, min(i + 2, len(plan.phases)))]
                self._rolling[i] = placement_path(self.boundaries_s[i: i + len(nodes)], nodes)

    def knot_targets(self, i: int, fraction: float) -> KnotTargets:
        """The targets `fraction` of the way through phase i, on the paths through the phase-end targets."""
        time_s = self.boundaries_s[i] + fraction * (self.boundaries_s[i + 1] - self.boundaries_s[i])
        phase = self.plan.phases[i]
        swing = self._swing[i](time_s)
        if phase.tracked_point.endswith("_toe"):
            swing = swing @ self._heel_to_toe(phase.swing_side)
        rolling = self._rolling[i](time_s) if i in self._rolling else None
        return KnotTargets(self._com(time_s), swing, self._posture(time_s), rolling)

    def _heel_to_toe(self, side: str) -> np.ndarray:
        """The toe frame's placement in the heel frame's (the two ride on the same foot)."""
        heel = self.model.frames[self.model.getFrameId(f"{side}_heel")].placement
        toe = self.model.frames[self.model.getFrameId(f"{side}_toe")].placement
        return (heel.inverse() * toe).homogeneous

    def rotation_scale_m(self, side: str) -> float:
        """The foot's heel-to-toe length: the swing-foot rotation error (rad) is weighted by its square."""
        heel = self.model.frames[self.model.getFrameId(f"{side}_heel")].placement.translation
        toe = self.model.frames[self.model.getFrameId(f"{side}_toe")].placement.translation
        return float(np.linalg.norm(toe - heel))

    def _phase_costs(self, phase: PhaseSpec, half_cycle_end: bool, targets: KnotTargets) -> KnotCosts:
        costs = KnotCosts(self.state, self.nu)
        for item in state_items(phase, half_cycle_end, self.ground_m, self.posture_final_factor, targets,
                                self.rotation_scale_m(phase.swing_side), self.admissible, has_toes(self.model)):
            costs.add(item)
        return costs

    def _running_knot(self, i: int, phase: PhaseSpec, costs: KnotCosts,
                      after: PhaseSpec | None = None) -> crocoddyl.ActionModelAbstract:
        """A knot of phase i; the phase's last knot (`after` the next phase) also unloads what that lets go."""
        items = control_items(phase, self.admissible, self.weight_n) + (release_items(phase, after) if after else [])
        items += running_items(self.criteria, self.model.nv, self.limits.effort_nm)
        for item in items:
            costs.add(item, self.contact_cone(item.point, phase.contacts[item.point]) if item.point in phase.contacts else None)
        return self._integrated(i, "running", phase, costs, self.plan.dt_s)

    def contact_cone(self, point: str, kind: str) -> tuple[int, crocoddyl.FrictionCone | crocoddyl.WrenchCone]:
        """(frame, cone) of a contact: the friction pyramid of a point, the wrench cone of a foot."""
        frame = self.contact_frame(point, kind)
        # The inscribed pyramid: inside it, the force is inside the true circular cone.
        if kind == "6D":
            return frame, crocoddyl.WrenchCone(np.eye(3), self.physical.friction_mu, self.support_box_m(point), 4, True)
        return frame, crocoddyl.FrictionCone(np.eye(3), self.physical.friction_mu, 4, True)

    def _terminal_knot(self, i: int, phase: PhaseSpec) -> crocoddyl.ActionModelAbstract:
        costs = self._phase_costs(phase, phase.ends_half_cycle, self.knot_targets(i, 1.0))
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
        """A landing (heel strike, foot flat): velocities jump so that the new phase's contacts stop."""
        impulses = crocoddyl.ImpulseModelMultiple(self.state)
        for point, kind in phase.contacts.items():
            fid = self.contact_frame(point, kind)
            model = (crocoddyl.ImpulseModel6D if kind == "6D" else crocoddyl.ImpulseModel3D)(
                self.state, fid, pin.LOCAL_WORLD_ALIGNED)
            impulses.addImpulse(point, model)
        costs = KnotCosts(self.state, 0)
        previous = self.plan.phases[i - 1]
        for item in impulse_items(previous, self.rotation_scale_m(previous.swing_side), self.admissible):
            costs.add(item)
        for item in landing_items(self.criteria, previous, phase, self.plan.x0[: self.model.nq], self.model):
            costs.add(item)
        self._add_tracking(costs)
        self.knots.append(Knot(i, "impulse", costs))
        return crocoddyl.ActionModelImpulseFwdDynamics(self.state, impulses, costs.sum, 0.0, 1e-12, True)


def contact_levels(plan: PhasePlan, toe_tip: bool = False) -> dict[str, float]:
    """Each point's height when it stands on the ground: the median over the phases ending in contact.

    A `toe_tip` (forward.forefoot) stands where it lies with its foot flat (a 6D heel contact):
    the person's poses put it under the floor wherever their toes bend, which is every phase it
    ends in contact.
    """
    levels = {}
    for point in FOOT_POINTS:
        side, part = point.split("_")
        if toe_tip and part == "toe":
            z = [p.placements[point][2, 3] for p in plan.phases if p.contacts.get(f"{side}_heel") == "6D"]
        else:
            z = [p.placements[point][2, 3] for p in plan.phases if point in p.contacts]
        levels[point] = float(np.median(z)) if z else 0.0
    return levels


def interpolated_guess(model: pin.Model, plan: PhasePlan, problem: crocoddyl.ShootingProblem) -> list[np.ndarray]:
    """States moving from x0 through each phase-end posture in turn (the problem's own targets).

    A standing guess leaves the CoM half a metre behind its targets and costs FDDP a hundred
    iterations to catch up; this one starts walking. Velocities are the interpolation's.
    """
    switches = set(plan.contact_switches())
    qs = []
    q_start = np.asarray(plan.x0[: model.nq])
    for i, phase in enumerate(plan.phases):
        if i in switches:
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
