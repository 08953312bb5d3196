"""The gait OCP's cost items as plain data: which term, what it measures, where, towards what.

Both backends read these items (Crocoddyl in `forward.gait_problem`, CasADi in
`forward.casadi.problem`), so a cost, its target or its weight multiplier is declared once. An
item's weight is its term's weight (a1..a6 or a physical extra) times its multiplier; running
knots integrate it over dt, impulse and terminal knots take it once.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from forward.phase_plan import PhaseSpec
from forward.weights import LIBRARY_NAMES, CostWeights, PhysicalWeights

# What an item measures, with its activation:
#   com_position          0.5 ||c(q) - target||^2
#   point_position        0.5 ||p(q) - target||^2 of a heel/toe point (world frame)
#   point_rotation        0.5 ||log3(target^T R(q))||^2 of a heel/toe point's frame (rad)
#   point_above           0.5 min(z(q) - target, 0)^2 (quadratic barrier on a point's height)
#   point_velocity        0.5 sum_i w_i v_i^2 of a point's spatial velocity (its local frame; w = 1 unless given)
#   control               0.5 sum_i w_i tau_i^2 (w = 1 unless given)
#   joint_acceleration    0.5 sum_i w_i a_i^2 of the generalized acceleration (running knots)
#   joint_power           sum_j sqrt(target^2 + (tau_j v_j)^2): smooth |power| per actuated joint (W)
#   angular_momentum      0.5 ||angular momentum about the CoM||^2 (world-aligned axes)
#   landing_impulse       0.5 ||impulse||^2 of the landing points of an impulse knot (N s)
#   posture               0.5 sum_i w_i (x (-) target)_i^2: the per-DoF profile over q and v
#   joint_limits          0.5 ||q_joint outside its range||^2
#   velocity_limits       0.5 ||v_joint outside its admissible speed||^2
#   torque_limits         0.5 ||tau outside its admissible torques||^2
#   contact_force         0.5 sum_i w_i (f - target)_i^2 of a contact's force/wrench (world-aligned axes, N, N m)
#   contact_cone          0.5 ||cone rows of a contact's force/wrench outside the cone||^2
KINDS = ("com_position", "point_position", "point_rotation", "point_above", "point_velocity", "control",
         "posture", "joint_limits", "velocity_limits", "torque_limits", "contact_force", "contact_cone",
         "joint_acceleration", "joint_power", "angular_momentum", "landing_impulse")
ROTATION = "rotation"  # the suffix of the swing foot's orientation item: "a2_swing_foot:rotation"


@dataclass(frozen=True)
class CostItem:
    """One cost of one knot: `name` is `<term>` or `<term>:<point>`."""

    name: str
    kind: str
    point: str | None = None
    target: np.ndarray | float | None = None
    multiplier: float = 1.0
    weights: np.ndarray | None = None  # per-component activation weights (the posture profile)
    points: tuple[str, ...] = ()  # a landing_impulse item's landing points

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"cost item {self.name}: unknown kind {self.kind!r}; kinds are {', '.join(KINDS)}")

    @property
    def term(self) -> str:
        """The criterion the item belongs to ('a3_clearance:left_toe' -> 'a3_clearance')."""
        return term_of(self.name)


def term_of(item: str) -> str:
    """The criterion an item name belongs to."""
    return item.split(":", 1)[0]


def term_weights(weights: CostWeights, physical: PhysicalWeights, tracking: float = 0.0) -> dict[str, float]:
    """Every term's weight by name: a1..a6, the library's (0 where the weights' basis lacks one),
    the physical extras and the tracking pull."""
    return {**asdict(physical), **dict.fromkeys(LIBRARY_NAMES, 0.0), **weights.as_dict(), "tracking": tracking}


def item_weight(item: str, multiplier: float, terms: dict[str, float]) -> float:
    """An item's weight: its term's weight times its multiplier (the one rule of both backends)."""
    return multiplier * terms[term_of(item)]


@dataclass(frozen=True)
class KnotTargets:
    """Where a knot's CoM, swing-foot placement and posture targets are (see `GaitProblem.knot_targets`).

    The CoM, the swinging foot's placement and the posture move at a constant rate through a
    phase, from where it starts (the previous phase's end targets, the initial state's for the
    first) to its end targets, as in Crocoddyl's biped example: the OCP sees no other reference
    data than the phase-end targets and the initial state.
    """

    com_m: np.ndarray  # (3,)
    swing_m: np.ndarray  # (4, 4) world placement of the phase's tracked point
    q: np.ndarray  # (nq,) posture
    rolling_m: np.ndarray | None = None  # (4, 4) the rolling stance foot's heel placement, in such a phase


@dataclass(frozen=True)
class Admissible:
    """What the OCP reads of the admissible sets (4a)-(4b) and of the posture profile, per knot."""

    q_bounds: np.ndarray  # (2, nj): lower and upper joint positions (rad)
    v_bounds: np.ndarray  # (nj,): the speed at which the velocity barrier starts (rad/s)
    tau_bounds: np.ndarray  # (nj,): the torque at which the torque barrier starts (N m)
    posture_weights: np.ndarray  # (2 nv,): the posture profile over (q, v)


def state_items(phase: PhaseSpec, half_cycle_end: bool, ground_m: dict[str, float], posture_final_factor: float,
                targets: KnotTargets, rotation_scale_m: float, admissible: Admissible,
                toes: bool = False) -> list[CostItem]:
    """The items on the state of a running or terminal knot of a phase (Sec. V's F1, F2, F3, F4, F6).

    The swing foot (F2) tracks its whole placement: its point's position and its frame's
    orientation, the rotation error (rad) weighted by `rotation_scale_m`^2, so that a tilt of
    the foot costs what moving its point by the tilt times that length would; a stance foot
    rolling over its forefoot point (`rolling_heel`) tracks its orientation alone. On a model with
    `toes` a toe point's contact acts on the toes (forward.toes), so the point itself may sink.
    """
    items = [CostItem("a1_com", "com_position", target=targets.com_m)]
    tracked = phase.tracked_point
    if tracked not in phase.contacts:
        items += swing_items(tracked, targets.swing_m, rotation_scale_m, pivoting=other_point(tracked) in phase.contacts)
    if targets.rolling_m is not None:
        # F2 also places the stance foot rolling over its forefoot point, by its orientation alone as a
        # pivoting swing foot is: free, its roll and yaw about the point are left to the posture term.
        point = rolling_heel(phase)
        items.append(CostItem(f"a2_swing_foot:{ROTATION}:{point}", "point_rotation", point,
                              np.asarray(targets.rolling_m)[:3, :3].copy(), multiplier=rotation_scale_m**2))
    for point in phase.free_points:
        if phase.contacts.get(other_point(point)) == "6D":
            continue  # on a foot held flat by a 6D contact the point cannot move
        if point.startswith(phase.swing_side):
            # F3 keeps a point above its phase-end height; capped at the ground, since a
            # mid-swing end height right after toe off makes the optimum whip the foot up.
            height = min(phase.placements[point][2, 3], ground_m[point])
            items.append(CostItem(f"a3_clearance:{point}", "point_above", point, float(height)))
        # A point may not go below the floor, nor below where it stands when in contact (its
        # calibrated level can be a few mm under z = 0).
        items.append(floor_item(point, ground_m))
    if toes:
        items += [floor_item(point, ground_m) for point in phase.contacts if point.endswith("_toe")]
    if half_cycle_end:
        items.append(CostItem("a4_toe_velocity", "point_velocity", f"{phase.swing_side}_toe"))
    # The paper's heavier posture weight at a half cycle's last knot holds the posture, not rest:
    # it multiplies the position block only.
    weights = np.array(admissible.posture_weights, dtype=float)
    if half_cycle_end:
        weights[: len(weights) // 2] *= posture_final_factor
    items.append(CostItem("a6_posture", "posture", target=np.asarray(targets.q, dtype=float), weights=weights))
    return items + limit_items(admissible)


def floor_item(point: str, ground_m: dict[str, float]) -> CostItem:
    """The floor barrier of a point: not below the floor, nor below where it stands in contact."""
    return CostItem(f"floor:{point}", "point_above", point, min(0.0, ground_m[point]))


def limit_items(admissible: Admissible) -> list[CostItem]:
    """The barriers of the admissible joint positions and velocities."""
    return [CostItem("joint_limits", "joint_limits", target=admissible.q_bounds),
            CostItem("velocity_limits", "velocity_limits", target=admissible.v_bounds)]


def swing_items(point: str, placement: np.ndarray, rotation_scale_m: float, pivoting: bool = False) -> list[CostItem]:
    """F2 on one point: its position and its frame's orientation towards a world placement.

    A foot `pivoting` on its other point, pinned by a contact, is placed by its orientation
    alone: the position target would lie on the chord of the arc the point must follow.
    """
    placement = np.asarray(placement, dtype=float)
    rotation = CostItem(f"a2_swing_foot:{ROTATION}", "point_rotation", point, placement[:3, :3].copy(),
                        multiplier=rotation_scale_m**2)
    if pivoting:
        return [rotation]
    return [CostItem("a2_swing_foot", "point_position", point, placement[:3, 3].copy()), rotation]


def rolling_heel(phase: PhaseSpec) -> str | None:
    """The heel of a stance foot that rolls over its forefoot point alone (single support on a 3D toe), if any."""
    if len(phase.contacts) == 1:
        (point, kind), = phase.contacts.items()
        if kind == "3D" and point.endswith("_toe"):
            return other_point(point)
    return None


def other_point(point: str) -> str:
    """The other contact point of the same foot (heel <-> toe)."""
    side, part = point.split("_")
    return f"{side}_{'toe' if part == 'heel' else 'heel'}"


def control_items(phase: PhaseSpec, admissible: Admissible, weight_n: float) -> list[CostItem]:
    """The items on the controls of a running knot: torque (F5), its limits, each contact's cone and load.

    The load item pulls each contact's wrench towards an equal share of the body weight
    (`weight_n`), which the contact forces, free in the paper's OCP, would otherwise trade
    knot to knot for tiny tracking gains (two body weights, then none, 10 ms apart).
    """
    items = [CostItem("a5_torque", "control"), CostItem("torque_limits", "torque_limits", target=admissible.tau_bounds)]
    for point, kind in phase.contacts.items():
        size = 6 if kind == "6D" else 3
        share = np.zeros(size)
        share[2] = weight_n / len(phase.contacts)
        items.append(CostItem(f"friction_cone:{point}", "contact_cone", point))
        items.append(CostItem(f"contact_force:{point}", "contact_force", point, share, weights=np.ones(size)))
    return items


def release_items(phase: PhaseSpec, after: PhaseSpec) -> list[CostItem]:
    """The items of a phase's last knot that unload what the next phase's contacts let go.

    A contact the next phase lacks (a toe off) carries no force when it lets go, nor does a 6D
    contact that becomes a point (the stance toe at the other heel's strike) carry a moment: a
    load dropped within one knot is a jolt the body answers with one-knot torque spikes.
    """
    items = []
    for point, kind in phase.contacts.items():
        size = 6 if kind == "6D" else 3
        handed_over = after.contacts.get(other_point(point)) == "3D"  # the sole's load onto the forefoot point
        if point not in after.contacts and not (kind == "6D" and handed_over):
            mask = np.ones(size)
        elif kind == "6D" and (handed_over or after.contacts.get(point) == "3D"):
            mask = np.r_[np.zeros(3), np.ones(3)]
        else:
            continue
        items.append(CostItem(f"contact_release:{point}", "contact_force", point, np.zeros(size), weights=mask))
    return items


def impulse_items(previous: PhaseSpec, rotation_scale_m: float, admissible: Admissible) -> list[CostItem]:
    """The items of a contact switch: the landing point on its phase-end placement, and the limits."""
    landing = previous.tracked_point
    pivoting = other_point(landing) in previous.contacts
    return swing_items(landing, previous.placements[landing], rotation_scale_m, pivoting) + limit_items(admissible)
