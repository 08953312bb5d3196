"""Lower-body and sparse marker sets: held trunk and arms, a sacral marker, clusters, one metatarsal head."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import ezc3d
import numpy as np
import pytest

from ioc.cli.main import main
from ioc.errors import DataFileError
from ioc.mocap.subjects import STUDY_ENV, get_subject
from ioc.paths import models_dir

SUBJECT = "s05"
PIG_LOWER = json.loads((models_dir() / "marker_maps" / "plug_in_gait_lower_body.json").read_text())
# The dataset has no cluster: its greater trochanter, fibular head and tibial tuberosity markers
# stand for one (two proximal shank markers, 5 cm apart: a weak cluster).
CLUSTER = {"R_FTC": "R_TH1", "L_FTC": "L_TH1", "R_FAX": "R_SK1", "L_FAX": "L_SK1", "R_TTC": "R_SK2", "L_TTC": "L_SK2"}
LANDMARKS_OUT_OF_WALKS = {f"{s}_{m}" for s in "RL" for m in ("FLE", "FME", "FAL", "TAM")}


def _relabelled(source: Path, target: Path, labels: dict[str, str], sacral: bool = False,
                drop: set[str] = frozenset()) -> None:
    """The c3d with only the markers `labels` maps (under their new labels) and, with `sacral`, a SACR
    at the PSIS' midpoint (where Plug-in Gait places it) instead of them."""
    c3d = ezc3d.c3d(str(source))
    names = [label.split(":")[-1].strip() for label in c3d["parameters"]["POINT"]["LABELS"]["value"]]
    points = c3d["data"]["points"]
    keep = [(new, points[:, names.index(old)]) for old, new in labels.items() if old in names and old not in drop]
    if sacral:
        sacrum = 0.5 * (points[:, names.index("R_IPS")] + points[:, names.index("L_IPS")])
        keep.append(("SACR", sacrum))
    c3d["parameters"]["POINT"]["LABELS"]["value"] = [label for label, _ in keep]
    c3d["parameters"]["POINT"]["DESCRIPTIONS"]["value"] = [""] * len(keep)
    c3d["data"]["points"] = np.stack([xyz for _, xyz in keep], axis=1)
    meta = c3d["data"]["meta_points"]
    c3d["data"]["meta_points"] = {"residuals": np.zeros((1, len(keep), points.shape[2])),
                                  "camera_masks": np.zeros((meta["camera_masks"].shape[0], len(keep), points.shape[2]),
                                                           dtype=bool)}
    c3d.write(str(target))


def _own(folder: Path, marker_map: str) -> list[str]:
    subject = get_subject(SUBJECT)
    return ["--c3d", str(folder / "walk.c3d"), "--static", str(folder / "static.c3d"), "--height",
            str(subject.height_m), "--mass", str(subject.mass_kg), "--sex", subject.gender, "--marker-map", marker_map]


def _reference(argv: list[str], capsys) -> dict:
    code = main(["reference", *argv, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


@pytest.fixture(scope="module")
def full_rom() -> dict[str, float]:
    from forward.angles import TABLE_I
    from ioc.mocap.pipeline import build_reference

    ref = build_reference(SUBJECT, "normal")
    cycle = ref.cycle_mask()
    return {n: float(np.ptp(ref.angles_deg[n][cycle])) for n in TABLE_I}


def test_plug_in_gait_lower_body_holds_the_trunk_and_arms(tmp_path, capsys, monkeypatch, full_rom) -> None:
    """s05 under Plug-in Gait's lower-body labels: its 12 landmarks (the dataset has no THI/TIB wands)."""
    monkeypatch.delenv(STUDY_ENV, raising=False)
    labels = {name: label for name, label in PIG_LOWER.items() if name != "SACR"}
    subject = get_subject(SUBJECT)
    _relabelled(subject.trial_path("static"), tmp_path / "static.c3d", labels)
    _relabelled(subject.trial_path("normal"), tmp_path / "walk.c3d", labels)
    out = tmp_path / "out"
    code = main(["reference", *_own(tmp_path, "plug_in_gait_lower_body"), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 0, err
    summary = _reference(_own(tmp_path, "plug_in_gait_lower_body"), capsys)
    assert summary["held_segments"] == ["trunk", "right_arm", "left_arm"]
    assert "elbow_r_flexion" in summary["held_angles"] and "hip_r_flexion" not in summary["held_angles"]
    assert summary["absent_markers"] == [] and summary["marker_rms_mm"]["median"] < 10.0
    # Measured: 4.4 deg at most (hip abduction), hip and knee flexion within 0.9, ankle within 3.7.
    for angle, rom in full_rom.items():
        assert summary["rom_deg"][angle] == pytest.approx(rom, abs=5.0), angle
        if angle.startswith(("hip", "knee")) and angle.endswith("_flexion"):
            assert summary["rom_deg"][angle] == pytest.approx(rom, abs=1.5), angle
    columns = open(out / "angles.csv").readline().strip().split(",")
    assert "elbow_r_flexion_held_deg" in columns and "hip_r_flexion_deg" in columns and "elbow_r_flexion_deg" not in columns
    angles = np.genfromtxt(out / "angles.csv", delimiter=",", names=True)
    assert np.ptp(angles["elbow_r_flexion_held_deg"]) > 5.0  # the cohort's swing, not a frozen arm
    assert "elbow_r_flexion_moment_held_nm_per_kg" in open(out / "torques.csv").readline()


def test_a_sacral_marker_and_clusters_without_epicondyles_in_the_walk(tmp_path, capsys, monkeypatch, full_rom) -> None:
    """Both PSIS replaced by SACR; the walk without epicondyles and malleoli, tracked by the clusters
    and a fifth metatarsal head that the static trial calibrated."""
    monkeypatch.delenv(STUDY_ENV, raising=False)
    labels = {name: label for name, label in PIG_LOWER.items() if name not in ("SACR", "R_IPS", "L_IPS")}
    labels.update({old: f"CL_{new}" for old, new in CLUSTER.items()})
    labels.update({"R_FM5": "RMT5", "L_FM5": "LMT5"})
    subject = get_subject(SUBJECT)
    _relabelled(subject.trial_path("static"), tmp_path / "static.c3d", labels, sacral=True)
    _relabelled(subject.trial_path("normal"), tmp_path / "walk.c3d", labels, sacral=True, drop=LANDMARKS_OUT_OF_WALKS)
    mapping = {name: label for name, label in PIG_LOWER.items() if name not in ("R_IPS", "L_IPS")}
    mapping.update({new: f"CL_{new}" for new in CLUSTER.values()} | {"R_FM5": "RMT5", "L_FM5": "LMT5"})
    (tmp_path / "map.json").write_text(json.dumps(mapping))
    summary = _reference(_own(tmp_path, str(tmp_path / "map.json")), capsys)
    assert sorted(summary["absent_markers"]) == ["L_FAL", "L_FLE", "R_FAL", "R_FLE"]
    # Measured: 4.3 deg at most (left hip rotation), the flexions within 2.2.
    for angle, rom in full_rom.items():
        assert summary["rom_deg"][angle] == pytest.approx(rom, abs=5.0), angle


def test_the_lower_body_needs_and_their_alternatives() -> None:
    from ioc.mocap.marker_map import check_coverage, held_groups, unmet_needs

    lower = {name: label for name, label in PIG_LOWER.items() if name != "SACR"}
    check_coverage(lower, "map")  # nothing above the pelvis: accepted, the upper body held
    assert held_groups(lower) == ("trunk", "right_arm", "left_arm")
    sacral = {k: v for k, v in PIG_LOWER.items() if k not in ("R_IPS", "L_IPS")}
    check_coverage(sacral, "map")
    fifth = {**{k: v for k, v in lower.items() if k != "R_FM2"}, "R_FM5": "RMT5"}
    check_coverage(fifth, "map")
    with pytest.raises(DataFileError, match=r"map leaves segment 'pelvis' without R_IPS and L_IPS, or SACR: "
                                            r"the calibration needs R_IPS and L_IPS, or SACR on it"):
        check_coverage({k: v for k, v in lower.items() if k != "L_IPS"}, "map")
    with pytest.raises(DataFileError, match=r"leaves segment 'right_foot' without R_FM2, or R_FM5, or R_FM1"):
        check_coverage({k: v for k, v in lower.items() if k != "R_FM2"}, "map")
    assert [segment for segment, _, _ in unmet_needs(["R_IAS", "L_IAS", "SACR"])][:2] == ["right_thigh", "right_shank"]
    # One arm's landmarks short: that arm is held, the trunk and the other arm tracked.
    full = json.loads((models_dir() / "marker_maps" / "schreiber2019.json").read_text())
    assert held_groups({k for k in full if k != "L_HM2"}) == ("left_arm",)
    assert held_groups({k for k in full if k != "SXS"}) == ("trunk", "right_arm", "left_arm")


def test_one_metatarsal_head_places_the_other() -> None:
    """The midpoint of the first and fifth metatarsal heads from one of them, on the 36 static sides."""
    from ioc.mocap.c3d import read_trial
    from ioc.mocap.landmarks import estimated_landmarks
    from ioc.mocap.subjects import load_subjects

    errors = {"FM5": [], "FM1": []}
    for subject in load_subjects():
        static = read_trial(subject.trial_path("static"), require_events=False)
        markers = {k: np.nanmean(v, axis=0) for k, v in static.markers.items()}
        for given, placed in (("FM5", "FM1"), ("FM1", "FM5")):
            sparse = {k: v for k, v in markers.items() if k[2:] not in ("FM2", placed)}
            estimated = estimated_landmarks(sparse, subject.height_m, subject.id)
            for s in "RL":
                mid = 0.5 * (estimated[f"{s}_{placed}"] + markers[f"{s}_{given}"])
                real = 0.5 * (markers[f"{s}_FM1"] + markers[f"{s}_FM5"])
                errors[given].append(np.linalg.norm((mid - real)[:2]))
    # Measured: 4.7 mm (max 13) from the fifth, 4.2 mm (max 12) from the first.
    for given in errors:
        assert np.mean(errors[given]) < 0.006 and np.max(errors[given]) < 0.015, given


def test_events_detected_from_a_sacral_marker_and_the_fifth_metatarsal() -> None:
    from ioc.mocap.c3d import read_trial
    from ioc.mocap.events import detect_events

    trial = read_trial(get_subject(SUBJECT).trial_path("normal"))
    markers = {k: v for k, v in trial.markers.items() if k not in ("R_IPS", "L_IPS", "R_FM2", "L_FM2")}
    markers["SACR"] = 0.5 * (trial.markers["R_IPS"] + trial.markers["L_IPS"])
    sparse = detect_events(replace(trial, markers=markers))
    full = detect_events(trial)
    assert [(e.side, e.kind) for e in sparse] == [(e.side, e.kind) for e in full]
    # The fifth head sits 2 cm behind the second: a foot off found 0-40 ms earlier, strikes unchanged.
    assert all(abs(a.time_s - b.time_s) < 0.04 for a, b in zip(sparse, full))


def test_a_held_joint_follows_the_pattern_on_each_stride() -> None:
    from ioc.mocap.held import PATTERN_POINTS, _table, held_motion, stride_fraction

    time_s = np.linspace(0.0, 3.0, 301)
    fraction = stride_fraction(time_s, [0.5, 1.6])
    assert fraction[50] == pytest.approx(0.0) and fraction[105] == pytest.approx(0.5)
    assert fraction[0] == pytest.approx((-0.5 / 1.1) % 1.0)
    assert fraction[250] == pytest.approx(((time_s[250] - 0.5) / 1.1) % 1.0)
    from ioc.mocap.pipeline import build_reference

    ref = build_reference(SUBJECT, "normal")
    model = ref.model()
    q = held_motion(model, ref.q, ref.time_s, {"r": [0.5, 1.6], "l": [1.05]}, ("right_elbow_Z", "left_elbow_Z"))
    pattern = _table()["pattern_rad"]
    right, left = (model.idx_qs[model.getJointId(j)] for j in ("right_elbow_Z", "left_elbow_Z"))
    at = int(np.argmin(np.abs(ref.time_s - 0.5)))
    grid = np.linspace(0.0, 1.0, PATTERN_POINTS)
    assert q[at, right] == pytest.approx(np.interp(stride_fraction(ref.time_s[at:at + 1], [0.5, 1.6])[0], grid,
                                                   pattern["right_elbow_Z"]))
    # The left foot's one strike borrows the right's stride time.
    t = ref.time_s[at]
    expected = np.interp(((t - 1.05) / 1.1) % 1.0, grid, pattern["left_elbow_Z"])
    assert q[at, left] == pytest.approx(expected)
    untouched = [i for i in range(model.nq) if i not in (right, left)]
    assert np.array_equal(q[:, untouched], ref.q[:, untouched])
