"""Tests of ioc.mocap.phases on the 36 walking trials of the repository (real c3d data, no mocks)."""

from __future__ import annotations

import re
from functools import cache

import numpy as np
import pytest

from ioc.errors import IocError
from ioc.mocap.c3d import GaitEvent, Trial, read_trial
from ioc.mocap.phases import GaitCycle, PhaseDetectionError, detect_cycle
from ioc.mocap.subjects import get_subject, load_subjects

WALKS = [(subject.id, trial) for subject in load_subjects() for trial in ("normal", "fast")]
SIDE = {"r": "right", "l": "left"}
OTHER = {"right": "left", "left": "right"}

# Sec. III / Fig. 2 of the paper, for a cycle that starts on the right foot flat.
RIGHT_FIRST = [
    ("swinging_heel_LF", {"right_heel": "6D", "left_toe": "3D"}),
    ("flexing_LF", {"right_heel": "6D"}),
    ("landing_heel_LF", {"right_toe": "6D"}),
    ("landing_toes_LF", {"right_toe": "3D", "left_heel": "3D"}),
    ("swinging_heel_RF", {"left_heel": "6D", "right_toe": "3D"}),
    ("flexing_RF", {"left_heel": "6D"}),
    ("landing_heel_RF", {"left_toe": "6D"}),
    ("landing_toes_RF", {"left_toe": "3D", "right_heel": "3D"}),
]
RIGHT_FIRST_BOUNDARIES = [
    "right_foot_flat", "left_toe_off", "right_heel_off", "left_heel_strike", "left_foot_flat",
    "right_toe_off", "left_heel_off", "right_heel_strike", "right_foot_flat",
]  # fmt: skip


def _mirror(name: str) -> str:
    """Swap left and right in a phase, point or boundary name."""
    swapped = {"right": "left", "left": "right", "RF": "LF", "LF": "RF"}
    return re.sub(r"right|left|RF|LF", lambda match: swapped[match.group()], name)


def _expected(first_side: str) -> tuple[list[tuple[str, dict[str, str]]], list[str]]:
    """Phases (name, contacts) and boundary names of a cycle starting on first_side."""
    if first_side == "right":
        return RIGHT_FIRST, RIGHT_FIRST_BOUNDARIES
    phases = [(_mirror(name), {_mirror(p): c for p, c in contacts.items()}) for name, contacts in RIGHT_FIRST]
    return phases, [_mirror(name) for name in RIGHT_FIRST_BOUNDARIES]


@cache
def _trial(subject_id: str, trial: str) -> Trial:
    return read_trial(get_subject(subject_id).trial_path(trial))


@cache
def _points(subject_id: str, trial: str) -> dict[str, np.ndarray]:
    """Heel (FCC) and toe (FM1/FM5 midpoint) points, lowered to their lowest height in the trial."""
    markers = _trial(subject_id, trial)
    points = {}
    for side, prefix in (("right", "R"), ("left", "L")):
        heel = markers.marker(f"{prefix}_FCC").copy()
        toe = (markers.marker(f"{prefix}_FM1") + markers.marker(f"{prefix}_FM5")) / 2.0
        for name, xyz in ((f"{side}_heel", heel), (f"{side}_toe", toe)):
            xyz[:, 2] -= np.nanmin(xyz[:, 2])
            points[name] = xyz
    return points


def _detect(subject_id: str, trial: str, events: list[GaitEvent] | None = None, **options: float) -> GaitCycle:
    """detect_cycle on a trial with the marker-based points, optionally with other events."""
    data = _trial(subject_id, trial)
    chosen = data.events if events is None else events
    return detect_cycle(data.time_s, chosen, _points(subject_id, trial), data.plates, str(data.path), **options)


@cache
def _cycle(subject_id: str, trial: str) -> GaitCycle:
    return _detect(subject_id, trial)


def test_the_walking_trials_are_the_36_of_the_18_subjects():
    assert len(WALKS) == 36


@pytest.mark.parametrize(("subject_id", "trial"), WALKS)
def test_cycle_is_8_contiguous_phases_in_the_paper_order(subject_id: str, trial: str):
    cycle = _cycle(subject_id, trial)
    events = _trial(subject_id, trial).events
    assert cycle.first_side == SIDE[events[0].side]
    phases, boundary_names = _expected(cycle.first_side)
    assert [(p.name, p.contacts) for p in cycle.phases] == phases
    assert [b["event"] for b in cycle.boundaries] == boundary_names

    assert cycle.phases[0].start_s == cycle.start_s and cycle.phases[-1].end_s == cycle.end_s
    for previous, phase in zip(cycle.phases, cycle.phases[1:]):
        assert phase.start_s == previous.end_s
    assert all(p.end_s > p.start_s for p in cycle.phases)
    assert [b["time_s"] for b in cycle.boundaries] == [p.start_s for p in cycle.phases] + [cycle.end_s]

    # The cycle starts after side A's first strike and ends after its second one.
    assert events[0].time_s <= cycle.start_s < events[1].time_s
    assert events[4].time_s < cycle.end_s < events[5].time_s


@pytest.mark.parametrize(("subject_id", "trial"), WALKS)
def test_toe_offs_and_heel_strikes_are_the_c3d_events(subject_id: str, trial: str):
    cycle = _cycle(subject_id, trial)
    event_times = {(SIDE[e.side], e.kind, e.time_s) for e in _trial(subject_id, trial).events}
    for boundary in cycle.boundaries:
        side, _, kind = boundary["event"].partition("_")
        if kind in ("toe_off", "heel_strike"):
            assert boundary["source"] == "c3d event"
            assert (side, "off" if kind == "toe_off" else "strike", boundary["time_s"]) in event_times
        else:
            assert boundary["source"] == "heel/toe point"
            assert boundary["plate_onset_s"] is None and boundary["plate_diff_s"] is None


def test_contacts_of_a_left_first_cycle_are_the_mirror_image():
    cycle = _cycle("s01", "fast")
    assert cycle.first_side == "left"
    assert cycle.phases[0].name == "swinging_heel_RF"
    assert cycle.phases[0].contacts == {"left_heel": "6D", "right_toe": "3D"}
    assert cycle.phases[2].contacts == {"left_toe": "6D"}
    assert cycle.phases[3].contacts == {"left_toe": "3D", "right_heel": "3D"}
    assert cycle.phases[7].name == "landing_toes_LF"
    assert cycle.phases[7].contacts == {"right_toe": "3D", "left_heel": "3D"}


@pytest.mark.parametrize(("subject_id", "trial"), WALKS)
def test_stance_fractions_match_the_events(subject_id: str, trial: str):
    cycle = _cycle(subject_id, trial)
    events = _trial(subject_id, trial).events
    a, b = events[0].side, events[1].side
    strike_a1, off_b1, strike_b, off_a, strike_a2, off_b2, _ = (e.time_s for e in events)
    assert cycle.events_stance_fraction[a] == pytest.approx((off_a - strike_a1) / (strike_a2 - strike_a1))
    # B's stride in the cycle runs toe off to toe off: its strike-to-strike stride lies half outside
    # the cycle, and differs from this one by up to 0.08 (s11 normal: swings of 0.50 s, then 0.38 s).
    assert cycle.events_stance_fraction[b] == pytest.approx((off_b2 - strike_b) / (off_b2 - off_b1))
    for side in (a, b):
        assert abs(cycle.stance_fraction[side] - cycle.events_stance_fraction[side]) < 0.02


@pytest.mark.parametrize(("subject_id", "trial"), WALKS)
def test_plates_confirm_the_events_they_see(subject_id: str, trial: str):
    cycle = _cycle(subject_id, trial)
    seen = {b["event"]: b for b in cycle.boundaries if b["plate_onset_s"] is not None}
    a, b = cycle.first_side, OTHER[cycle.first_side]
    # The two plates carry the first stance of each foot: B's strike and A's toe off in the cycle.
    assert set(seen) == {f"{b}_heel_strike", f"{a}_toe_off"}
    for boundary in seen.values():
        assert boundary["plate_diff_s"] == pytest.approx(boundary["plate_onset_s"] - boundary["time_s"])
    # Measured: strikes -0.010..+0.024 s; toe offs -0.080..-0.002 s, the plates being zeroed below
    # ~50 N in these files, which cuts the end of the push-off.
    assert abs(seen[f"{b}_heel_strike"]["plate_diff_s"]) < 0.025
    assert -0.09 < seen[f"{a}_toe_off"]["plate_diff_s"] < 0.005


def test_truncated_events_are_refused_with_the_events_found():
    events = _trial("s02", "normal").events[:5]
    with pytest.raises(PhaseDetectionError, match="do not contain a full gait cycle") as error:
        _detect("s02", "normal", events)
    message = str(error.value)
    assert "2014004_C4_02.c3d" in message
    found = "l strike 0.050 s, r off 0.180 s, r strike 0.560 s, l off 0.720 s, l strike 1.130 s."
    assert f"has 5: {found}" in message


def test_a_removed_event_is_refused():
    events = list(_trial("s02", "normal").events)
    del events[2]  # the right strike between the two double supports
    with pytest.raises(PhaseDetectionError, match=r"2014004_C4_02\.c3d: the c3d events .* has 6: "):
        _detect("s02", "normal", events)


def test_a_mislabelled_side_is_refused():
    events = list(_trial("s02", "normal").events)
    events[3] = GaitEvent(events[3].time_s, "r", "off")  # the left toe off, labelled right
    with pytest.raises(PhaseDetectionError, match=r"r off 0\.720 s"):
        _detect("s02", "normal", events)


def test_events_outside_the_markers_are_refused():
    data = _trial("s02", "normal")
    points = {name: xyz[:100] for name, xyz in _points("s02", "normal").items()}
    spans = r"events span 0\.050-1\.660 s but the markers only 0\.000-0\.990 s"
    with pytest.raises(PhaseDetectionError, match=spans):
        detect_cycle(data.time_s[:100], data.events, points, data.plates, str(data.path))


def test_a_foot_flat_after_the_contralateral_toe_off_is_refused():
    # With a 1 cm toe tolerance, s01's fast left forefoot lands 11 ms after the right toe off.
    with pytest.raises(PhaseDetectionError) as error:
        _detect("s01", "fast", toe_tolerance_m=0.01)
    message = str(error.value)
    assert "2014001_C5_01.c3d: left_foot_flat at 0.101 s is not before right_toe_off at 0.090 s" in message
    assert "left_foot_flat from the heel/toe point heights, right_toe_off from the c3d events" in message
    assert isinstance(error.value, IocError)


def test_a_gap_in_a_contact_point_is_refused():
    data = _trial("s02", "normal")
    points = dict(_points("s02", "normal"))
    points["right_heel"] = points["right_heel"].copy()
    points["right_heel"][60:63] = np.nan
    with pytest.raises(PhaseDetectionError, match=r"right_heel point has 3 missing frames .* at 0\.600 s"):
        detect_cycle(data.time_s, data.events, points, data.plates, str(data.path))
