"""The gait OCP's cost items as plain data: which term, what it measures, where, towards what.

Both backends read these items (Crocoddyl in `forward.gait_problem`, CasADi in
`forward.casadi_problem`), so a cost, its target or its weight multiplier is declared once. An
item's weight is its term's weight (a1..a6 or a physical extra) times its multiplier; running
knots integrate it over dt, impulse and terminal knots take it once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forward.phase_plan import PhaseSpec

# What an item measures, with its activation:
#   com_position          0.5 ||c(q) - target||^2
#   point_position        0.5 ||p(q) - target||^2 of a heel/toe point
#   point_above           0.5 min(z(q) - target, 0)^2 (quadratic barrier on a point's height)
#   point_velocity        0.5 ||spatial velocity of a point||^2 (its local frame)
#   control               0.5 ||tau||^2
#   posture               0.5 ||q (-) target||^2 without the pelvis position
#   joint_limits          0.5 ||q_joint outside the model's range||^2
#   contact_cone          0.5 ||cone rows of a contact's force/wrench outside the cone||^2
#   velocity              0.5 ||v||^2
KINDS = ("com_position", "point_position", "point_above", "point_velocity", "control", "posture",
         "joint_limits", "contact_cone", "velocity")


@dataclass(frozen=True)
class CostItem:
    """One cost of one knot: `name` is `<term>` or `<term>:<point>`."""

    name: str
    kind: str
    point: str | None = None
    target: np.ndarray | float | None = None
    multiplier: float = 1.0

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


# How the CoM (F1) and swing-foot (F2) targets run through a phase: "interpolated" moves them at a
# constant rate from where the phase starts (the previous phase's end targets, the initial
# state's for the first phase) to the phase's end targets, as Crocoddyl's biped example does;
# "phase-end" holds the end targets from the phase's first knot, the paper's text read literally;
# "pivoting" interpolates too, with the swing heel's end target held consistent with its pinned
# toe (see `end_points`). All use nothing but the phase-end targets and the initial state.
TARGET_PATHS = ("interpolated", "phase-end", "pivoting")


@dataclass(frozen=True)
class PhaseStart:
    """Where the CoM and the heel and toe points are when a phase begins."""

    com_m: np.ndarray
    points_m: dict[str, np.ndarray]

    @classmethod
    def after(cls, phase: PhaseSpec, pivot_from: PhaseStart | None = None) -> PhaseStart:
        """The start of the phase that follows this one: its end targets (see `end_points`)."""
        return cls(np.asarray(phase.com_m, dtype=float), end_points(phase, pivot_from))


def end_points(phase: PhaseSpec, pivot_from: PhaseStart | None = None) -> dict[str, np.ndarray]:
    """Where each heel and toe point ends a phase: the reference's placements, or pivoted.

    Pivoted from the phase's start, a point in contact stays where it started, and a free point
    whose foot stands on its other point keeps the reference's offset from that pivot instead of
    its absolute position: the model's toe point sits under the metatarsal heads while a person
    rolls on over the toe tips, so the reference's heel at toe off is out of reach of a heel
    pivoting on a pinned toe point (it would stand the foot on end).
    """
    points = {p: _xyz(phase, p) for p in phase.placements}
    if pivot_from is None:
        return points
    ends = dict(points)
    for point in phase.contacts:
        ends[point] = pivot_from.points_m[point].copy()
    for point in phase.free_points:
        pivot = other_point(point)
        if pivot in phase.contacts:
            ends[point] = pivot_from.points_m[pivot] + points[point] - points[pivot]
    return ends


def other_point(point: str) -> str:
    """The other contact point of the same foot (heel <-> toe)."""
    side, part = point.split("_")
    return f"{side}_{'toe' if part == 'heel' else 'heel'}"


def state_items(phase: PhaseSpec, half_cycle_end: bool, ground_m: dict[str, float],
                posture_final_factor: float, end: PhaseStart, start: PhaseStart | None = None,
                fraction: float = 1.0) -> list[CostItem]:
    """The items on the state of a running or terminal knot of a phase (Sec. V's F1, F2, F3, F4, F6).

    With a `start`, the CoM and swing-foot targets are `fraction` of the way from it to the
    phase's `end` ("interpolated", "pivoting"); without one they are the end targets ("phase-end").
    """
    begin = start or end
    items = [CostItem("a1_com", "com_position", target=begin.com_m + fraction * (end.com_m - begin.com_m))]
    tracked = phase.tracked_point
    if tracked not in phase.contacts:
        target = begin.points_m[tracked] + fraction * (end.points_m[tracked] - begin.points_m[tracked])
        items.append(CostItem("a2_swing_foot", "point_position", tracked, target))
    for point in phase.free_points:
        if point.startswith(phase.swing_side):
            # F3 keeps a point above its phase-end height; capped at the ground, since a
            # mid-swing end height right after toe off makes the optimum whip the foot up.
            height = min(phase.placements[point][2, 3], ground_m[point])
            items.append(CostItem(f"a3_clearance:{point}", "point_above", point, float(height)))
        items.append(CostItem(f"floor:{point}", "point_above", point, 0.0))
    if half_cycle_end:
        items.append(CostItem("a4_toe_velocity", "point_velocity", f"{phase.swing_side}_toe"))
    items.append(CostItem("a6_posture", "posture", target=np.asarray(phase.q_end, dtype=float),
                          multiplier=posture_final_factor if half_cycle_end else 1.0))
    items.append(CostItem("joint_limits", "joint_limits"))
    items.append(CostItem("state_reg", "velocity"))
    return items


def control_items(phase: PhaseSpec) -> list[CostItem]:
    """The items on the controls of a running knot: torque (F5) and each contact's cone."""
    return [CostItem("a5_torque", "control")] + [
        CostItem(f"friction_cone:{point}", "contact_cone", point) for point in phase.contacts]


def impulse_items(previous: PhaseSpec) -> list[CostItem]:
    """The items of a heel-strike knot: the landing point on its placement, limits, damping."""
    landing = previous.tracked_point
    return [CostItem("a2_swing_foot", "point_position", landing, _xyz(previous, landing)),
            CostItem("joint_limits", "joint_limits"), CostItem("state_reg", "velocity")]


def _xyz(phase: PhaseSpec, point: str) -> np.ndarray:
    return np.asarray(phase.placements[point], dtype=float)[:3, 3].copy()
