"""A gait cycle as plain data: phases of knots with their contacts and phase-end targets.

This is all the optimal-control problem is told about a person (Sec. III of the paper): the
contact sequence, the phase durations, and at each phase's end the CoM, the heel and toe
placements and the posture. The reference trajectory itself never enters the problem.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

CONTACT_KINDS = ("3D", "6D")
FOOT_POINTS = ("right_heel", "right_toe", "left_heel", "left_toe")
# The swinging foot's point that tracks its phase-end placement, by the phase's first word.
_TRACKED_PART = {"swinging_heel": "heel", "flexing": "toe", "landing_heel": "heel", "landing_toes": "toe"}
SWING_SIDES = {"LF": "left", "RF": "right"}
# Contact plans: each phase kind's contacts, S the stance foot's points and W the swinging foot's.
# The paper's holds the stance foot flat from its foot flat to the other heel's strike (a 6D toe
# contact after heel off); the rolling plan lets it pivot on its forefoot point from heel off on,
# as the heel rises over the metatarsal heads in human walking (a 3D point: the foot may pitch,
# roll and yaw about it; F2 tracks its orientation, forward.cost_spec.rolling_heel).
CONTACT_PLANS: dict[str, dict[str, dict[str, str]]] = {
    "paper": {"swinging_heel": {"S_heel": "6D", "W_toe": "3D"}, "flexing": {"S_heel": "6D"},
              "landing_heel": {"S_toe": "6D"}, "landing_toes": {"S_toe": "3D", "W_heel": "3D"}},
    "rolling": {"swinging_heel": {"S_heel": "6D", "W_toe": "3D"}, "flexing": {"S_heel": "6D"},
                "landing_heel": {"S_toe": "3D"}, "landing_toes": {"S_toe": "3D", "W_heel": "3D"}},
}
# rolling-tip, the default: the rolling plan on a rigid foot whose toe point is its toe tip (forward.forefoot).
CONTACT_PLANS["rolling-tip"] = CONTACT_PLANS["rolling"]
TOE_TIP_PLANS = ("rolling-tip",)
DEFAULT_CONTACTS = "rolling-tip"


@dataclass(frozen=True)
class PhaseSpec:
    """One contact phase: its knots, contacts and the reference state at its end."""

    name: str  # e.g. "flexing_LF": the phase kind and the swinging foot
    knots: int
    contacts: dict[str, str]  # point name -> "3D" | "6D"
    com_m: np.ndarray  # (3,) CoM at the phase's end
    placements: dict[str, np.ndarray]  # point name -> (4, 4) world placement at the phase's end
    q_end: np.ndarray  # (nq,) posture at the phase's end

    @property
    def kind(self) -> str:
        """The phase kind, the name without its swinging foot ('flexing_LF' -> 'flexing')."""
        return self.name.rsplit("_", 1)[0]

    @property
    def swing_side(self) -> str:
        """The foot that swings in this half cycle ('left' for *_LF)."""
        return SWING_SIDES[self.name.rsplit("_", 1)[1]]

    @property
    def tracked_point(self) -> str:
        """The swinging foot's heel or toe point that tracks its phase-end placement."""
        return f"{self.swing_side}_{_TRACKED_PART[self.kind]}"

    @property
    def free_points(self) -> list[str]:
        """Heel and toe points not in contact during the phase."""
        return [p for p in FOOT_POINTS if p not in self.contacts]

    @property
    def ends_half_cycle(self) -> bool:
        """True for the landing_toes phases, whose last knot ends a half cycle (foot flat)."""
        return self.name.startswith("landing_toes")


@dataclass(frozen=True)
class PhasePlan:
    """A gait cycle: the initial state, the knot length and the phases in order."""

    x0: np.ndarray  # (nq + nv,) the reference state at the cycle's start
    dt_s: float
    phases: tuple[PhaseSpec, ...]

    def __post_init__(self) -> None:
        if not self.phases:
            raise ValueError("a phase plan needs at least one phase")
        for phase in self.phases:
            if phase.knots < 1:
                raise ValueError(f"phase {phase.name}: {phase.knots} knots; every phase needs >= 1")
            bad = {p: k for p, k in phase.contacts.items() if p not in FOOT_POINTS or k not in CONTACT_KINDS}
            if bad:
                raise ValueError(f"phase {phase.name}: unknown contacts {bad}; points are "
                                 f"{', '.join(FOOT_POINTS)}, kinds {', '.join(CONTACT_KINDS)}")
            missing = [p for p in FOOT_POINTS if p not in phase.placements]
            if missing:
                raise ValueError(f"phase {phase.name}: no phase-end placement for {', '.join(missing)}")

    @property
    def n_knots(self) -> int:
        """Running knots over the cycle (impulse knots excluded)."""
        return sum(p.knots for p in self.phases)

    def first(self, n_phases: int) -> PhasePlan:
        """The piece of the cycle made of its first n phases (same start, same knots)."""
        return PhasePlan(self.x0, self.dt_s, self.phases[:n_phases])

    @property
    def n_action_models(self) -> int:
        """Knots of the shooting problem: running, one impulse per contact switch, the terminal one."""
        return self.n_knots + len(self.contact_switches()) + 1

    def contact_switches(self) -> list[int]:
        """Indices of the phases that start with a landing: a heel strike or a foot flat.

        A contact lands when its foot was free in the previous phase (a heel strike) or when a
        point contact becomes a 6D one (a foot coming flat on its heel point): either way the
        moving foot must stop at once, which an impulse knot does. A foot held flat that moves its
        6D contact from heel to toe (heel off) is at rest already.
        """
        out = []
        for i in range(1, len(self.phases)):
            before, now = self.phases[i - 1].contacts, self.phases[i].contacts
            held = {p.split("_")[0] for p, kind in before.items() if kind == "6D"}
            if any((p not in before and p.split("_")[0] not in held) or (kind == "6D" and before.get(p) == "3D")
                   for p, kind in now.items()):
                out.append(i)
        return out

    def phase_times_s(self) -> list[tuple[float, float]]:
        """Start and end time of each phase on the knot grid."""
        out, t = [], 0.0
        for phase in self.phases:
            out.append((t, t + phase.knots * self.dt_s))
            t += phase.knots * self.dt_s
        return out

    def phase_spans_pct(self) -> list[dict]:
        """Each phase's name, start_pct and end_pct in % of the cycle (as figures shade them)."""
        times = self.phase_times_s()
        total = times[-1][1]
        return [{"name": p.name, "start_pct": 100 * a / total, "end_pct": 100 * b / total}
                for p, (a, b) in zip(self.phases, times)]


def phase_contacts(plan_name: str, kind: str, swing_side: str) -> dict[str, str]:
    """The contacts of a phase kind in a named contact plan, for the foot that swings."""
    if plan_name not in CONTACT_PLANS:
        raise ValueError(f"unknown contact plan {plan_name!r}: choose from {', '.join(CONTACT_PLANS)}")
    stance = "left" if swing_side == "right" else "right"
    sides = {"S": stance, "W": swing_side}
    return {f"{sides[p[0]]}{p[1:]}": k for p, k in CONTACT_PLANS[plan_name][kind].items()}


def contacts_of_phase(plan_name: str, phase_name: str) -> dict[str, str]:
    """The contacts of a named phase ('flexing_LF') in a named contact plan."""
    kind, suffix = phase_name.rsplit("_", 1)
    return phase_contacts(plan_name, kind, SWING_SIDES[suffix])


def with_contacts(plan: PhasePlan, plan_name: str) -> PhasePlan:
    """The plan with every phase's contacts taken from a named contact plan (durations and targets kept)."""
    phases = tuple(replace(p, contacts=contacts_of_phase(plan_name, p.name)) for p in plan.phases)
    return PhasePlan(plan.x0, plan.dt_s, phases)


def knots_for(duration_s: float, dt_s: float) -> int:
    """A phase duration rounded to whole knots (at least one)."""
    return max(1, round(duration_s / dt_s))
