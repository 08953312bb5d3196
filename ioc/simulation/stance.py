"""The stance foot's roll-over, simulated against the person: heel off, the stance knee, the push-off ankle.

Each side's stance in the 8 phases (named after the swinging foot W, S the stance foot):
swinging_heel_WF (S flat) -> flexing_WF -> landing_heel_WF (S heel off) -> landing_toes_WF
(W heel strike), then swinging_heel_SF ends with S's toe off. Times are compared as % of the
cycle, on the reference's phase times, so that the simulated and human events share one axis.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from forward.phase_plan import SWING_SIDES, PhasePlan
from forward.solution import Solution
from ioc.mocap.phases import HEEL_TOLERANCE_M
from ioc.mocap.reference import Reference

_SUFFIX = {side: suffix for suffix, side in SWING_SIDES.items()}
_OTHER = {"right": "left", "left": "right"}


def _phase_index(plan: PhasePlan, name: str) -> int:
    return [p.name for p in plan.phases].index(name)


def _percent(reference: Reference, time_s: float) -> float:
    start, end = reference.cycle["start_s"], reference.cycle["end_s"]
    return 100.0 * (time_s - start) / (end - start)


def _phase_span_pct(reference: Reference, name: str) -> tuple[float, float]:
    phase = next(p for p in reference.phases if p["name"] == name)
    return _percent(reference, phase["start_s"]), _percent(reference, phase["end_s"])


def simulated_heel_off_pct(solution: Solution, heel_z_m: np.ndarray, plan: PhasePlan, side: str) -> float:
    """When the stance heel (its height per knot, `heel_z_m`) first rises HEEL_TOLERANCE_M above its flat-foot level (% of the cycle).

    The level is the heel's median height while its foot lies flat (flexing_WF); the search runs
    from heel off as planned to the other heel's foot flat. A heel that never rises there rises
    at toe off, the end of the window.
    """
    swing = _SUFFIX[_OTHER[side]]
    flat, first, last = (_phase_index(plan, f"{kind}_{swing}") for kind in ("flexing", "landing_heel", "landing_toes"))
    keep = solution.mask("running", "terminal")
    pct, z = solution.cycle_percent(), heel_z_m
    level = float(np.median(z[keep & (solution.phase_index == flat)]))
    window = np.flatnonzero(keep & (solution.phase_index >= first) & (solution.phase_index <= last))
    above = np.flatnonzero(z[window] > level + HEEL_TOLERANCE_M)
    if above.size == 0:
        return float(pct[window[-1]])
    k = window[above[0]]
    if k == window[0]:
        return float(pct[k])
    before = k - 1 if keep[k - 1] else k - 2  # an impulse knot shares the next knot's time
    fraction = (level + HEEL_TOLERANCE_M - z[before]) / (z[k] - z[before])
    return float(pct[before] + fraction * (pct[k] - pct[before]))


def stance_metrics(solution: Solution, reference: Reference, model: pin.Model, plan: PhasePlan,
                   sim_deg: dict[str, np.ndarray], ref_deg: dict[str, np.ndarray], axis_pct: np.ndarray) -> dict:
    """Per side and as the larger-magnitude side: heel-off error (% cycle), stance knee minimum and toe-off ankle differences (deg).

    The stance knee's minimum is taken from the stance foot's foot flat to the other heel's
    strike (mid and terminal stance, where a person's knee extends); the ankle is read at the
    stance foot's toe off. `sim_deg`/`ref_deg` are the angles on the cycle axis `axis_pct`.
    """
    paths = solution.point_paths_m(model)  # forward kinematics over every knot, once for both sides
    per_side = {}
    for side in ("right", "left"):
        s, swing = side[0], _SUFFIX[_OTHER[side]]
        heel_off_ref = _percent(reference, next(b["time_s"] for b in reference.cycle["boundaries"]
                                                if b["event"] == f"{side}_heel_off"))
        heel_off_sim = simulated_heel_off_pct(solution, paths[f"{side}_heel"][:, 2], plan, side)
        start, _ = _phase_span_pct(reference, f"swinging_heel_{swing}")
        _, end = _phase_span_pct(reference, f"landing_heel_{swing}")
        span = (axis_pct >= start) & (axis_pct <= end)
        knee = f"knee_{s}_flexion"
        _, toe_off = _phase_span_pct(reference, f"swinging_heel_{_SUFFIX[side]}")
        ankle = f"ankle_{s}_dorsiflexion"
        per_side[side] = {
            "heel_off_sim_pct": heel_off_sim,
            "heel_off_ref_pct": heel_off_ref,
            "heel_off_error_pct": heel_off_sim - heel_off_ref,
            "stance_knee_min_sim_deg": float(np.min(sim_deg[knee][span])),
            "stance_knee_min_ref_deg": float(np.min(ref_deg[knee][span])),
            "stance_knee_min_diff_deg": float(np.min(sim_deg[knee][span]) - np.min(ref_deg[knee][span])),
            "toe_off_ankle_sim_deg": float(np.interp(toe_off, axis_pct, sim_deg[ankle])),
            "toe_off_ankle_ref_deg": float(np.interp(toe_off, axis_pct, ref_deg[ankle])),
        }
        per_side[side]["toe_off_ankle_diff_deg"] = (per_side[side]["toe_off_ankle_sim_deg"]
                                                    - per_side[side]["toe_off_ankle_ref_deg"])
    worst = {key: max((per_side[side][key] for side in per_side), key=abs)
             for key in ("heel_off_error_pct", "stance_knee_min_diff_deg", "toe_off_ankle_diff_deg")}
    return {**worst, "stance": per_side}
