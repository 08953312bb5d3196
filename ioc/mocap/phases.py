"""Split a walking trial's gait cycle into the 8 contact phases of Boukheddimi et al. (Sec. III, Fig. 2).

A cycle runs from a foot flat to the next foot flat of the same foot, side A: the side of the
first c3d event (a strike). Each half cycle is the support step of a stance foot S while the
other foot W swings, in four phases named after the swinging foot (LF or RF):

    swinging_heel_WF  S foot flat  -> W toe off      {S_heel: 6D, W_toe: 3D}
    flexing_WF        W toe off    -> S heel off     {S_heel: 6D}
    landing_heel_WF   S heel off   -> W heel strike  {S_toe: 6D}
    landing_toes_WF   W heel strike -> W foot flat   {S_toe: 3D, W_heel: 3D}

Toe offs and heel strikes are the c3d events (checked against the force plates); foot flats and
heel offs come from the heights of the heel and toe contact points (z ~ 0 on the ground). The
reference records the paper's contacts; the forward problem takes its contact plan
(`forward.phase_plan.CONTACT_PLANS`) on these phase times.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from forward.phase_plan import CONTACT_PLANS, phase_contacts
from ioc.errors import IocError
from ioc.mocap.c3d import ForcePlate, GaitEvent

# The heel point's stance level drifts up slowly before heel off (heel pad unloading, rolling
# on the calcaneus): 1 cm keeps every heel off between the contralateral toe off and strike.
HEEL_TOLERANCE_M = 0.01
# The forefoot lands at 0.3-1.3 m/s within a frame or two of the contralateral toe off in fast
# walking; 1 cm puts s01's fast foot flat 11 ms after it, 2 cm (a foot pitch under ~7 deg) keeps
# the order in all 36 trials. No speed condition: |vz| < 0.1 m/s breaks it in 15 of 72 landings.
TOE_TOLERANCE_M = 0.02
# Low percentile of a point's z over its stance: its loaded level, robust to a few low frames.
LEVEL_PERCENTILE = 10.0
# The dataset's plate signals are zeroed below ~50 N, so any threshold under that marks the
# 50 N crossing; the c3d toe offs trail it by up to 0.08 s (the zeroing hides the end of the
# push-off), hence the wide window pairing a plate crossing with an event.
PLATE_THRESHOLD_N = 20.0
PLATE_MATCH_S = 0.15
# Horizontal COP distance to the foot's heel-toe segment under which the plate carries that foot.
PLATE_REACH_M = 0.10

POINTS = ("right_heel", "right_toe", "left_heel", "left_toe")
_SIDES = {"r": "right", "l": "left"}
_SWING_SUFFIX = {"right": "RF", "left": "LF"}
_PATTERN = [
    ("A", "strike"), ("B", "off"), ("B", "strike"), ("A", "off"),
    ("A", "strike"), ("B", "off"), ("B", "strike"),
]  # fmt: skip


class PhaseDetectionError(IocError):
    """A trial whose events or contact points do not give the 8 contact phases of a gait cycle."""


@dataclass
class Phase:
    """One contact phase: its time span and the active contacts (point -> '6D' | '3D')."""

    name: str
    start_s: float
    end_s: float
    contacts: dict[str, str]
    com_m: list[float] | None = None  # filled later by the pipeline (phase-end targets)
    placements: dict[str, list[list[float]]] | None = None
    q_end: list[float] | None = None


@dataclass
class GaitCycle:
    """A gait cycle from one foot flat to the next of the same foot, as 8 contiguous phases."""

    first_side: str  # "right" | "left": the foot whose foot flat starts the cycle
    start_s: float
    end_s: float
    phases: list[Phase]
    boundaries: list[dict]  # event, time_s, source, plate_onset_s, plate_diff_s (plate - event)
    stance_fraction: dict[str, float]  # "r"/"l": share of the cycle in contact, by the phases
    # Stance over stride time, c3d events, of the stride the cycle holds: A strike to strike, B toe
    # off to toe off (B's strike-to-strike stride lies half outside the cycle, and successive
    # strides of one foot differ by up to 0.08 in these trials).
    events_stance_fraction: dict[str, float]


def detect_cycle(
    time_s: np.ndarray,
    events: Sequence[GaitEvent],
    points: dict[str, np.ndarray],
    plates: Sequence[ForcePlate],
    source: str,
    *,
    heel_tolerance_m: float = HEEL_TOLERANCE_M,
    toe_tolerance_m: float = TOE_TOLERANCE_M,
    cycle: int = 0,
) -> GaitCycle:
    """Detect the 8 contact phases of side A's cycle from the c3d events and the heel/toe points.

    cycle: which of the complete cycles the events bound (`cycle_windows`), 0 the first.
    """
    time_s = np.asarray(time_s, dtype=float)
    cycle_events = _cycle_events(events, time_s, source, cycle)
    strike_a1, off_b1, strike_b, off_a, strike_a2, off_b2, _ = cycle_events
    a, b = _SIDES[strike_a1.side], _SIDES[off_b1.side]
    z = _heights(points, time_s, strike_a1.time_s, source)
    end = float(time_s[-1])

    def foot_flat(side: str, strike: GaitEvent, stop: float) -> float:
        return _first_down(time_s, z[f"{side}_toe"], strike.time_s, stop, toe_tolerance_m)

    def heel_off(side: str, strike: GaitEvent, off: GaitEvent) -> float:
        return _last_up(time_s, z[f"{side}_heel"], strike.time_s, off.time_s, heel_tolerance_m)

    marks: list[tuple[str, float, GaitEvent | None]] = [
        (f"{a}_foot_flat", foot_flat(a, strike_a1, off_a.time_s), None),
        (f"{b}_toe_off", off_b1.time_s, off_b1),
        (f"{a}_heel_off", heel_off(a, strike_a1, off_a), None),
        (f"{b}_heel_strike", strike_b.time_s, strike_b),
        (f"{b}_foot_flat", foot_flat(b, strike_b, off_b2.time_s), None),
        (f"{a}_toe_off", off_a.time_s, off_a),
        (f"{b}_heel_off", heel_off(b, strike_b, off_b2), None),
        (f"{a}_heel_strike", strike_a2.time_s, strike_a2),
        (f"{a}_foot_flat", foot_flat(a, strike_a2, end), None),
    ]
    _check_order(marks, source)
    times = [float(t) for _, t, _ in marks]
    phases = _half_cycle(a, b, times[:5]) + _half_cycle(b, a, times[4:])
    boundaries = [_boundary(name, t, event, time_s, points, plates) for name, t, event in marks]
    event_fractions = {
        strike_a1.side: (off_a.time_s - strike_a1.time_s) / (strike_a2.time_s - strike_a1.time_s),
        strike_b.side: (off_b2.time_s - strike_b.time_s) / (off_b2.time_s - off_b1.time_s),
    }
    return GaitCycle(
        first_side=a,
        start_s=times[0],
        end_s=times[-1],
        phases=phases,
        boundaries=boundaries,
        stance_fraction={side: _contact_fraction(phases, name) for side, name in _SIDES.items()},
        events_stance_fraction={side: event_fractions[side] for side in _SIDES},
    )


def cycle_windows(events: Sequence[GaitEvent]) -> list[int]:
    """Where each complete cycle's 7 events start among the time-sorted events: one per foot strike
    followed by off B, strike B, off A, strike A, off B, strike B (A its side, B the other)."""
    events = sorted(events, key=lambda event: event.time_s)
    starts = []
    for first in range(len(events) - len(_PATTERN) + 1):
        window = events[first : first + len(_PATTERN)]
        side_of = {"A": window[0].side, "B": window[1].side}
        expected = [(side_of[role], kind) for role, kind in _PATTERN]
        if side_of["A"] != side_of["B"] and [(event.side, event.kind) for event in window] == expected:
            starts.append(first)
    return starts


def _cycle_events(events: Sequence[GaitEvent], time_s: np.ndarray, source: str, cycle: int = 0) -> list[GaitEvent]:
    """The 7 consecutive events strike A, off B, strike B, off A, strike A, off B, strike B of one cycle."""
    events = sorted(events, key=lambda event: event.time_s)
    starts = cycle_windows(events)
    if starts and cycle >= len(starts):
        raise PhaseDetectionError(
            f"{source}: its events bound {len(starts)} complete cycle{'s' if len(starts) > 1 else ''}, so there "
            f"is no cycle {cycle + 1}; use --cycle 1{f'..{len(starts)}' if len(starts) > 1 else ''} or all")
    if starts:
        window = events[starts[cycle] : starts[cycle] + len(_PATTERN)]
    else:
        found = ", ".join(f"{event.side} {event.kind} {event.time_s:.3f} s" for event in events) or "none"
        marked = all(event.source in ("c3d", "file") for event in events)
        remedy = ("Re-mark the foot strikes and foot offs in the c3d, detect them (--events detect)"
                  if marked else "Mark the foot strikes and foot offs in the c3d (--events c3d)")
        raise PhaseDetectionError(
            f"{source}: the {'c3d' if marked else 'detected'} events do not contain a full gait "
            "cycle; it needs 7 consecutive events strike A, off B, strike B, off A, strike A, off "
            f"B, strike B (A, B the two sides) and has {len(events)}: {found}. {remedy}, or use a "
            "trial that covers a whole cycle."
        )
    if window[0].time_s <= time_s[0] or window[-1].time_s >= time_s[-1]:
        raise PhaseDetectionError(
            f"{source}: the gait events span {window[0].time_s:.3f}-{window[-1].time_s:.3f} s but "
            f"the markers only {time_s[0]:.3f}-{time_s[-1]:.3f} s; the events do not belong to "
            "these markers (wrong clock or file). Pass the events and markers of the same trial."
        )
    return window


def _heights(
    points: dict[str, np.ndarray], time_s: np.ndarray, start_s: float, source: str
) -> dict[str, np.ndarray]:
    """The z of the four contact points, checked present and gap-free from the cycle's first strike."""
    missing = [name for name in POINTS if name not in points]
    if missing:
        raise PhaseDetectionError(
            f"{source}: contact points {', '.join(missing)} are missing; detect_cycle needs the "
            f"world trajectories (T, 3) of {', '.join(POINTS)}."
        )
    heights = {}
    for name in POINTS:
        z = np.asarray(points[name], dtype=float)[:, 2]
        gaps = np.flatnonzero(~np.isfinite(z) & (time_s >= start_s))
        if gaps.size:
            raise PhaseDetectionError(
                f"{source}: the {name} point has {gaps.size} missing frames within the cycle "
                f"(first at {time_s[gaps[0]]:.3f} s); fill the foot markers' gaps before "
                "detecting the phases."
            )
        heights[name] = z
    return heights


def _stance_threshold(
    time_s: np.ndarray, z: np.ndarray, start_s: float, stop_s: float, tolerance_m: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """Frames of a stance and whether the point is down there (z below its stance level + tolerance)."""
    frames = np.flatnonzero((time_s >= start_s) & (time_s <= stop_s))
    threshold = float(np.percentile(z[frames], LEVEL_PERCENTILE)) + tolerance_m
    return frames, z[frames] <= threshold, threshold


def _first_down(
    time_s: np.ndarray, z: np.ndarray, start_s: float, stop_s: float, tolerance_m: float
) -> float:
    """Time the point first comes down to its stance level + tolerance after start_s (a foot flat)."""
    frames, down, threshold = _stance_threshold(time_s, z, start_s, stop_s, tolerance_m)
    # The level is a percentile of these frames, so some of them are down.
    before = frames[int(np.argmax(down))] - 1
    if z[before] > threshold:
        return max(start_s, crossing(time_s, z, before, threshold))
    # Already within the tolerance at the strike but still landing: the middle of what is left of
    # the descent, rather than the strike itself, which would make the phase vanish.
    level = threshold - tolerance_m
    halfway = level + 0.5 * (z[frames[0]] - level)
    below = np.flatnonzero(z[frames] <= halfway)
    if below.size == 0 or below[0] == 0:
        return start_s  # a flat-foot landing: the order check reports it
    return crossing(time_s, z, frames[below[0]] - 1, halfway)


def _last_up(
    time_s: np.ndarray, z: np.ndarray, start_s: float, stop_s: float, tolerance_m: float
) -> float:
    """Time the point rises above its stance level + tolerance for good before stop_s (a heel off)."""
    frames, down, threshold = _stance_threshold(time_s, z, start_s, stop_s, tolerance_m)
    last = frames[len(down) - 1 - int(np.argmax(down[::-1]))]
    if last + 1 == len(z) or z[last + 1] <= threshold:
        return stop_s  # still down at the toe off: the order check reports it
    return min(stop_s, crossing(time_s, z, last, threshold))


def crossing(time_s: np.ndarray, signal: np.ndarray, frame: int, level: float) -> float:
    """Sub-frame time where the signal crosses level between frame and frame + 1 (linear)."""
    fraction = (level - signal[frame]) / (signal[frame + 1] - signal[frame])
    return float(time_s[frame] + fraction * (time_s[frame + 1] - time_s[frame]))


def _check_order(marks: list[tuple[str, float, GaitEvent | None]], source: str) -> None:
    """Raise unless the 9 boundaries are strictly increasing in time."""
    for (name, t, event), (next_name, next_t, next_event) in zip(marks, marks[1:]):
        if t < next_t:
            continue
        origin = ", ".join(
            f"{label} from the {'heel/toe point heights' if ev is None else ev.source + ' events'}"
            for label, ev in ((name, event), (next_name, next_event))
        )
        raise PhaseDetectionError(
            f"{source}: {name} at {t:.3f} s is not before {next_name} at {next_t:.3f} s ({origin}), "
            "but the 8-phase model needs the order " + " < ".join(m[0] for m in marks) + ". Check "
            "the gait events and the foot markers around these times (gaps, a flat-foot landing), "
            "adjust heel_tolerance_m / toe_tolerance_m, or leave the trial out."
        )


def _half_cycle(stance: str, swing: str, times: list[float]) -> list[Phase]:
    """The 4 phases of a support step of the stance foot, between 5 boundary times."""
    suffix = _SWING_SUFFIX[swing]
    spans = zip(CONTACT_PLANS["paper"], times, times[1:])
    return [Phase(f"{kind}_{suffix}", start, end, phase_contacts("paper", kind, swing)) for kind, start, end in spans]


def _contact_fraction(phases: list[Phase], side: str) -> float:
    """Share of the cycle during which any point of the foot is in contact."""
    loaded = sum(p.end_s - p.start_s for p in phases if any(c.startswith(side + "_") for c in p.contacts))
    return loaded / (phases[-1].end_s - phases[0].start_s)


def _boundary(
    name: str, time: float, event: GaitEvent | None,
    time_s: np.ndarray, points: dict[str, np.ndarray], plates: Sequence[ForcePlate],
) -> dict:  # fmt: skip
    """A boundary's record, with the plate loading (strike) or unloading (off) time if one sees the foot."""
    plate_s = None if event is None else _plate_time(event, time_s, points, plates)
    return {
        "event": name,
        "time_s": time,
        "source": "heel/toe point" if event is None else f"{event.source} event",
        "plate_onset_s": plate_s,
        "plate_diff_s": None if plate_s is None else plate_s - time,
    }


def _plate_time(
    event: GaitEvent, time_s: np.ndarray, points: dict[str, np.ndarray], plates: Sequence[ForcePlate]
) -> float | None:
    """Nearest threshold crossing, in the event's direction, of a plate whose COP is under that foot."""
    side = _SIDES[event.side]
    heel, toe = (np.asarray(points[f"{side}_{part}"], dtype=float)[:, :2] for part in ("heel", "toe"))
    best = None
    for plate in plates:
        fz = plate.force_n[:, 2]
        loaded = fz > PLATE_THRESHOLD_N
        for frame in np.flatnonzero(loaded[1:] != loaded[:-1]):
            if loaded[frame + 1] != (event.kind == "strike"):
                continue
            t = crossing(time_s, fz, frame, PLATE_THRESHOLD_N)
            carrier = frame + 1 if event.kind == "strike" else frame  # the loaded frame
            reach = distance_to_segment(plate.cop_m[carrier, :2], heel[carrier], toe[carrier])
            if abs(t - event.time_s) <= PLATE_MATCH_S and reach <= PLATE_REACH_M:
                if best is None or abs(t - event.time_s) < abs(best - event.time_s):
                    best = t
    return best


def distance_to_segment(point: np.ndarray, start: np.ndarray, end: np.ndarray) -> float:
    """Distance from a point to the segment [start, end] (NaN if any is NaN)."""
    direction = end - start
    along = np.clip((point - start) @ direction / (direction @ direction), 0.0, 1.0)
    return float(np.linalg.norm(point - start - along * direction))
