"""The reference pipeline end to end on real trials, its cache, and its errors on bad input."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from forward.angles import TABLE_I
from ioc.mocap.c3d import read_trial
from ioc.mocap.pipeline import build_reference
from ioc.mocap.reference import ReferenceOptions, cache_key
from ioc.mocap.scaling import SparseMarkerSetError, calibrate
from ioc.mocap.subjects import get_subject

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def s02():
    return build_reference("s02", "normal")


def test_s02_reference_is_physical(s02):
    summary = s02.summary()
    assert summary["marker_rms_mm"]["median"] < 13.0
    assert summary["marker_max_mm"] < 60.0
    assert len(summary["phases"]) == 8
    starts = [p["start_s"] for p in summary["phases"]]
    ends = [p["end_s"] for p in summary["phases"]]
    assert np.allclose(starts[1:], ends[:-1]) and all(e > s for s, e in zip(starts, ends))
    first = summary["first_side"][0]
    assert abs(summary["stance_fraction"][first] - summary["events_stance_fraction"][first]) < 0.02
    # The plates explain the motion: the pelvis needs little help where both feet are measured.
    assert summary["residual_force_rms_n"] < 0.10 * summary["body_weight_n"]
    assert summary["peak_lower_limb_torque_nm_per_kg"] < 2.5
    assert 50 < summary["rom_deg"]["knee_r_flexion"] < 72
    assert set(TABLE_I) <= set(summary["rom_deg"])
    # Feet stand on the floor: the loaded contact points sit within 2 cm of it.
    for side in ("right", "left"):
        loaded = s02.grf[side]["force_n"][:, 2] > 0.5 * summary["body_weight_n"]
        heel = s02.contact_points_m[f"{side}_heel"][loaded, 2]
        toe = s02.contact_points_m[f"{side}_toe"][loaded, 2]
        assert np.min(np.minimum(heel, toe)) > -0.02
        assert np.median(np.minimum(heel, toe)) < 0.02


def test_phase_targets_are_the_state_at_phase_end(s02):
    model = s02.model()
    import pinocchio as pin

    data = model.createData()
    for phase in s02.phases:
        q = np.array(phase["q_end"])
        assert abs(s02.time_s[phase["end_frame"]] - phase["end_s"]) <= 0.5 / s02.rate_hz + 1e-9
        assert np.allclose(pin.centerOfMass(model, data, q), phase["com_m"])
        assert set(phase["placements"]) == {"right_heel", "right_toe", "left_heel", "left_toe"}


def test_cache_gives_identical_numbers(s02):
    again = build_reference("s02", "normal")
    for name in ("q", "v", "a", "tau", "marker_errors_m"):
        assert np.array_equal(getattr(s02, name), getattr(again, name), equal_nan=True)
    assert again.summary() == s02.summary()
    subject = get_subject("s02")
    assert cache_key(subject, "normal", ReferenceOptions()) != cache_key(
        subject, "normal", ReferenceOptions(cutoff_hz=8.0)
    )


def test_missing_walking_markers_are_not_invented():
    ref = build_reference("s07", "normal")
    assert {"R_FME", "L_FME", "R_TAM", "L_TAM"} <= set(ref.absent_markers)
    assert not {"R_FME", "R_TAM"} & set(ref.marker_names)
    assert ref.summary()["marker_rms_mm"]["median"] < 13.0


def test_sparse_static_marker_set_names_marker_and_segment():
    static = read_trial(get_subject("s02").trial_path("static"), require_events=False)
    markers = {k: v[0] for k, v in static.markers.items() if k != "R_FLE"}
    with pytest.raises(SparseMarkerSetError, match="'R_FLE' is missing, so segment 'right_thigh'"):
        calibrate("s02", 1.77, 72.5, "m", markers, "s02 static trial")


def _ioc(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ioc", *args], capture_output=True, text=True,
                          env={**os.environ, **(env or {})}, timeout=300)


def test_cli_unknown_subject_and_trial():
    res = _ioc("reference", "--subject", "s99")
    assert res.returncode != 0 and "unknown subject 's99'" in res.stderr
    res = _ioc("reference", "--subject", "s02", "--trial", "slow")
    assert res.returncode == 2 and "subject s02 has no trial 'slow': its walking trials are normal, fast" in res.stderr
    assert "building" not in res.stderr  # refused before any work


@pytest.fixture
def broken_data(tmp_path):
    """A copy of the data folder whose s02 files can be damaged."""
    data = tmp_path / "data"
    shutil.copytree(DATA / "schreiber2019" / "c3d" / "2014004", data / "schreiber2019" / "c3d" / "2014004")
    shutil.copy(DATA / "schreiber2019" / "participants.csv", data / "schreiber2019")
    return data


@pytest.mark.parametrize("damage, message", [
    ("delete", "2014004_C4_02.c3d"),
    ("truncate", "2014004_C4_02.c3d"),
])
def test_cli_bad_c3d_writes_nothing(broken_data, tmp_path, damage, message):
    trial = broken_data / "schreiber2019" / "c3d" / "2014004" / "2014004_C4_02.c3d"
    if damage == "delete":
        trial.unlink()
    else:
        trial.write_bytes(trial.read_bytes()[:600])
    cache, out = tmp_path / "cache", tmp_path / "out"
    res = _ioc("reference", "--subject", "s02", "--out", str(out),
               env={"IOC_DATA_DIR": str(broken_data), "IOC_CACHE_DIR": str(cache)})
    assert res.returncode == 2
    assert message in res.stderr and "Traceback" not in res.stderr
    assert not out.exists() or not any(out.iterdir())
    assert not cache.exists() or not any(p.is_file() for p in cache.rglob("*"))


def test_cli_json_summary(s02, tmp_path):
    res = _ioc("reference", "--subject", "s02", "--json")
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    for key in ("subject", "trial", "frames", "marker_rms_mm", "marker_max_mm", "worst_marker", "phases",
                "stance_fraction", "rom_deg", "residual_force_rms_n", "residual_moment_rms_nm",
                "body_weight_n", "peak_torque_nm_per_kg", "ik_ms_per_frame"):
        assert key in summary
    assert summary["frames"] == len(s02.time_s)


@pytest.mark.slow
def test_every_trial_gives_a_reference():
    """All 36 walking trials: phases, marker errors, stance and (normal trials) residuals within the bars."""
    from ioc.mocap.subjects import load_subjects

    medians = []
    for subject in load_subjects():
        for trial in ("normal", "fast"):
            summary = build_reference(subject.id, trial).summary()
            assert len(summary["phases"]) == 8, (subject.id, trial)
            assert summary["marker_rms_mm"]["median"] < 20.0, (subject.id, trial)
            assert summary["marker_max_mm"] < 60.0, (subject.id, trial)
            for side in ("r", "l"):
                diff = abs(summary["stance_fraction"][side] - summary["events_stance_fraction"][side])
                assert diff < 0.02, (subject.id, trial, side)
            if trial == "normal":
                assert summary["residual_force_rms_n"] < 0.10 * summary["body_weight_n"], subject.id
                assert summary["peak_lower_limb_torque_nm_per_kg"] < 2.5, subject.id
            medians.append(summary["marker_rms_mm"]["median"])
    assert np.median(medians) < 13.0
