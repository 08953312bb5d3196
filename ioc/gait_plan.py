"""The forward problem's phase plan from a subject's reference: phase durations and end targets."""

from __future__ import annotations

import numpy as np

from forward.phase_plan import PhasePlan, PhaseSpec, knots_for
from ioc.reference import Reference

DEFAULT_DT_S = 0.01


def plan_from_reference(reference: Reference, dt_s: float = DEFAULT_DT_S) -> PhasePlan:
    """The 8 phases of the reference's cycle on a knot grid of dt_s, starting from its first state."""
    phases = []
    for p in reference.phases:
        phases.append(PhaseSpec(
            name=p["name"], knots=knots_for(p["end_s"] - p["start_s"], dt_s), contacts=dict(p["contacts"]),
            com_m=np.asarray(p["com_m"], dtype=float),
            placements={n: np.asarray(m, dtype=float) for n, m in p["placements"].items()},
            q_end=np.asarray(p["q_end"], dtype=float),
        ))
    return PhasePlan(x0=initial_state(reference), dt_s=dt_s, phases=tuple(phases))


def initial_state(reference: Reference) -> np.ndarray:
    """The reference state (q, v) at the frame nearest the cycle's start."""
    t = int(np.argmin(np.abs(reference.time_s - reference.cycle["start_s"])))
    return np.concatenate([reference.q[t], reference.v[t]])
