"""Foot strikes and foot offs of a walking trial whose c3d has none marked.

Foot strikes come from the force plates where a foot lands on one: the vertical force crossing
`PLATE_THRESHOLD_N` upwards with the centre of pressure under that foot's heel-toe line. Elsewhere,
and for every foot off, they come from the foot markers relative to the sacrum along the walking
direction (Zeni, Richards & Higginson 2008): a strike at the heel's most forward excursion, a
foot off at the toe's most backward one, each corrected by the lag its extremum has behind the
marked events of the 36 shipped trials (`ioc dev events` measures it).

Foot offs are not taken from the plates: in the shipped trials a plate's unloading leads the
marked foot off by 19 ms on average and by up to 92 ms (a foot rolling off the plate's edge,
the plates' signals zeroed below 50 N), against 7 ms and 41 ms for the kinematics.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import find_peaks

from ioc.errors import DataFileError
from ioc.mocap.c3d import GaitEvent, Trial, pelvis_markers
from ioc.mocap.filtering import butter_zero_lag
from ioc.mocap.phases import PLATE_REACH_M, PLATE_THRESHOLD_N, crossing, distance_to_segment

# A strike is the plate's loading through phases.PLATE_THRESHOLD_N (3 ms after the marked
# strikes on average, 24 ms at most), its centre of pressure within phases.PLATE_REACH_M of the foot.
# A plate strike and a kinematic strike of the same foot closer than this are the same strike.
SAME_EVENT_S = 0.2
# The extremum of Zeni's signals precedes the marked event by these, on the 36 shipped trials.
STRIKE_LEAD_S = 0.029
OFF_LEAD_S = 0.010
# Marker filter for the extrema: the cut-off of the reference pipeline.
CUTOFF_HZ = 6.0
# Successive strikes of one foot are a stride apart (0.9 s or more in walking): extrema closer
# than this are one event. An extremum counts only in the upper half of the signal's range (a
# prominence would miss the last strike, a frame or two before the trial's end).
MIN_STRIDE_S = 0.5

HEEL = "{side}_FCC"
# The toe: the second metatarsal head, else the fifth or the first (an offset along the foot
# moves the extremum of its position relative to the sacrum by little).
TOES = ("{side}_FM2", "{side}_FM5", "{side}_FM1")
_SIDES = (("r", "R"), ("l", "L"))


def detect_events(trial: Trial) -> list[GaitEvent]:
    """Foot strikes and foot offs of both feet from the plates and the markers, sorted by time."""
    markers = _filtered(trial)
    sacrum_x = markers["sacrum"][:, 0]
    plate_strikes = _plate_strikes(trial, markers)
    events = list(plate_strikes)
    for side, prefix in _SIDES:
        heel = markers[HEEL.format(side=prefix)]
        toe = markers[f"{prefix}_toe"]
        for t in _extrema(trial, heel[:, 0] - sacrum_x):
            strike = t + STRIKE_LEAD_S
            if all(e.side != side or abs(e.time_s - strike) > SAME_EVENT_S for e in plate_strikes):
                events.append(GaitEvent(strike, side, "strike", "kinematics"))
        for t in _extrema(trial, sacrum_x - toe[:, 0]):
            events.append(GaitEvent(t + OFF_LEAD_S, side, "off", "kinematics"))
    inside = [e for e in events if trial.time_s[0] < e.time_s < trial.time_s[-1]]
    return sorted(inside, key=lambda event: event.time_s)


def _filtered(trial: Trial) -> dict[str, np.ndarray]:
    """The heels, toes ('R_toe', 'L_toe') and sacrum ('sacrum'), low-pass filtered, checked present and gap-free."""
    sacrum = [name for name in pelvis_markers(trial.markers) if not name.endswith("_IAS")]
    toes = {p: next((t.format(side=p) for t in TOES if t.format(side=p) in trial.markers), TOES[0].format(side=p))
            for _, p in _SIDES}
    names = sacrum + [name for _, p in _SIDES for name in (HEEL.format(side=p), toes[p])]
    out = {}
    for name in names:
        xyz = trial.markers.get(name)
        if xyz is None or np.isnan(xyz).any():
            state = "absent" if xyz is None else f"missing in {int(np.isnan(xyz).any(axis=1).sum())} frames"
            raise DataFileError(
                f"{trial.path}: marker {name!r} is {state}; detecting the gait events needs the "
                f"heel, toe and sacrum markers {', '.join(names)} in every frame. Fill the gaps, "
                "or mark the events in the capture software and use --events c3d."
            )
        out[name] = butter_zero_lag(xyz, trial.rate_hz, CUTOFF_HZ)
    out["sacrum"] = np.mean([out[name] for name in sacrum], axis=0)
    for _, p in _SIDES:
        out[f"{p}_toe"] = out[toes[p]]
    return out


def _extrema(trial: Trial, signal: np.ndarray) -> list[float]:
    """Sub-frame times of the signal's maxima (a parabola through the peak and its neighbours)."""
    distance = max(1, int(MIN_STRIDE_S * trial.rate_hz))
    peaks, _ = find_peaks(signal, distance=distance, height=0.5 * (signal.max() + signal.min()))
    dt = 1.0 / trial.rate_hz
    times = []
    for i in peaks:
        before, at, after = signal[i - 1 : i + 2]
        curvature = before - 2.0 * at + after
        shift = 0.5 * (before - after) / curvature if curvature < 0.0 else 0.0
        times.append(float(trial.time_s[i] + shift * dt))
    return times


def _plate_strikes(trial: Trial, markers: dict[str, np.ndarray]) -> list[GaitEvent]:
    """Upward crossings of PLATE_THRESHOLD_N whose centre of pressure lies under a foot."""
    strikes = []
    for plate in trial.plates:
        fz = plate.force_n[:, 2]
        loaded = fz > PLATE_THRESHOLD_N
        for frame in np.flatnonzero(~loaded[:-1] & loaded[1:]):
            time = crossing(trial.time_s, fz, frame, PLATE_THRESHOLD_N)
            cop = plate.cop_m[frame + 1, :2]
            for side, prefix in _SIDES:
                heel = markers[HEEL.format(side=prefix)][frame + 1, :2]
                toe = markers[f"{prefix}_toe"][frame + 1, :2]
                if distance_to_segment(cop, heel, toe) <= PLATE_REACH_M:
                    strikes.append(GaitEvent(float(time), side, "strike", "plate"))
    return strikes

