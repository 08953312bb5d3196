"""A lab's own data: relabelled c3d files with a marker map, no marked events, study folders, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import ezc3d
import numpy as np
import pytest

from ioc.cli.main import main
from ioc.mocap.subjects import STUDY_ENV, get_subject

SUBJECT = "s05"


def _relabelled(source: Path, target: Path, drop_events: bool) -> dict[str, str]:
    """Rewrite a c3d with every marker label changed (and no EVENT group); the map that undoes it."""
    c3d = ezc3d.c3d(str(source))
    labels = c3d["parameters"]["POINT"]["LABELS"]["value"]
    relabelled = [f"LAB_{label.split(':')[-1].strip()[::-1]}" for label in labels]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = relabelled
    if drop_events:
        del c3d["parameters"]["EVENT"]
    c3d.write(str(target))
    return {label.split(":")[-1].strip(): new for label, new in zip(labels, relabelled)}


@pytest.fixture(scope="module")
def own_trial(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """s05's static and normal trials relabelled, events removed, with the map and the CLI's own-trial options."""
    from ioc.mocap.marker_map import marker_set

    folder = tmp_path_factory.mktemp("own")
    subject = get_subject(SUBJECT)
    mapping = _relabelled(subject.trial_path("static"), folder / "static.c3d", drop_events=False)
    mapping.update(_relabelled(subject.trial_path("normal"), folder / "walk.c3d", drop_events=True))
    mapping = {name: label for name, label in mapping.items() if name in marker_set()}
    (folder / "map.json").write_text(json.dumps(mapping))
    options = ["--c3d", str(folder / "walk.c3d"), "--static", str(folder / "static.c3d"),
               "--height", str(subject.height_m), "--mass", str(subject.mass_kg), "--sex", subject.gender]
    return {"folder": folder, "map": mapping, "options": options}


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def _reference_entries() -> set[str]:
    from ioc.paths import cache_dir

    return {p.name for p in (cache_dir() / "reference").glob("*")} if (cache_dir() / "reference").is_dir() else set()


def test_relabelled_event_free_trial_gives_the_shipped_reference(own_trial, capsys, monkeypatch) -> None:
    monkeypatch.delenv(STUDY_ENV, raising=False)
    code, out, err = _run(["reference", "--subject", SUBJECT, "--json"], capsys)
    assert code == 0, err
    shipped = json.loads(out)
    code, out, err = _run(["reference", *own_trial["options"], "--marker-map", str(own_trial["folder"] / "map.json"),
                           "--trial-name", "lab-walk", "--json"], capsys)
    assert code == 0, err
    own = json.loads(out)
    assert own["subject"] == "lab-walk" and "own trial" in err
    assert own["marker_rms_mm"]["median"] == pytest.approx(shipped["marker_rms_mm"]["median"], abs=0.5)
    for angle, rom in shipped["rom_deg"].items():
        assert own["rom_deg"][angle] == pytest.approx(rom, abs=1.5), angle
    # The same 8 phases, from detected instead of marked events.
    assert [p["name"] for p in own["phases"]] == [p["name"] for p in shipped["phases"]]
    for mine, marked in zip(own["phases"], shipped["phases"]):
        assert abs(mine["start_s"] - marked["start_s"]) < 0.020 and abs(mine["end_s"] - marked["end_s"]) < 0.020


def test_detected_events_name_their_source(own_trial, monkeypatch) -> None:
    from ioc.mocap.c3d import read_trial
    from ioc.mocap.events import detect_events

    trial = read_trial(own_trial["folder"] / "walk.c3d", require_events=False, marker_map=own_trial["map"])
    assert trial.events == []
    events = detect_events(trial)
    marked = read_trial(get_subject(SUBJECT).trial_path("normal")).events
    assert {e.source for e in events} == {"plate", "kinematics"}
    assert all(e.source == "kinematics" for e in events if e.kind == "off")
    for event in marked:
        nearest = min((e for e in events if (e.side, e.kind) == (event.side, event.kind)),
                      key=lambda e: abs(e.time_s - event.time_s))
        assert abs(nearest.time_s - event.time_s) < 0.030


def test_a_study_folder_is_listed_and_its_map_used(own_trial, tmp_path: Path, capsys, monkeypatch) -> None:
    study = tmp_path / "study"
    study.mkdir()
    for name in ("static.c3d", "walk.c3d"):
        (study / name).write_bytes((own_trial["folder"] / name).read_bytes())
    (study / "marker_map.json").write_text(json.dumps(own_trial["map"]))
    (study / "participants.csv").write_text(
        "subject,source_id,sex,age_y,height_m,mass_kg,bmi,leg_length_right_m,leg_length_left_m,cohort,"
        "static_trial,normal_trial,fast_trial\n"
        "p01,lab01,W,,1.70,60,,,,own,static.c3d,walk.c3d,\n"
    )
    monkeypatch.delenv(STUDY_ENV, raising=False)
    code, out, err = _run(["subjects", "--data", str(study), "--json"], capsys)
    assert code == 0, err
    (row,) = json.loads(out)
    assert row["id"] == "p01" and row["bmi"] == pytest.approx(60 / 1.70**2) and row["age_y"] is None
    monkeypatch.setenv(STUDY_ENV, str(study))
    assert get_subject("p01").marker_map == own_trial["map"]
    monkeypatch.delenv(STUDY_ENV)
    code, out, err = _run(["subjects", "--data", str(study), "--cohort", "own", "--json"], capsys)
    assert code == 0 and [row["id"] for row in json.loads(out)] == ["p01"]
    code, out, err = _run(["subjects", "--data", str(study), "--cohort", "paper9"], capsys)
    assert code == 2 and "unknown cohort 'paper9': the cohorts of" in err and "are all, own" in err
    code, out, err = _run(["reference", "--data", str(study), "--subject", "p01", "--trial", "fast"], capsys)
    assert code == 2 and "subject p01 has no fast trial" in err


@pytest.mark.parametrize("case, edit, message", [
    ("unknown marker", lambda m: {**m, "R_KNEE": "RKNE"},
     r"'R_KNEE' is not a marker of this toolkit's set"),
    ("label not in the files", lambda m: {**m, "R_FLE": "RKNE"},
     r"the marker map's labels 'RKNE' \(R_FLE\) are not in the static trial"),
    ("segment without its landmarks", lambda m: {k: v for k, v in m.items() if k != "R_FLE"},
     r"leaves segment 'right_thigh' without R_FLE: the calibration needs R_FLE on it for the knee "
     r"centre, and the map gives it R_FTC, R_FME"),
    ("one label twice", lambda m: {**m, "R_FME": m["R_FLE"]}, r"is given to both 'R_FLE' and 'R_FME'"),
])
def test_a_bad_marker_map_is_refused(own_trial, tmp_path: Path, capsys, case, edit, message) -> None:
    import re

    path = tmp_path / "map.json"
    path.write_text(json.dumps(edit(own_trial["map"])))
    before = _reference_entries()
    code, _, err = _run(["reference", *own_trial["options"], "--marker-map", str(path), "--no-cache"], capsys)
    assert code == 2 and re.search(message, err), err
    assert "Traceback" not in err and _reference_entries() == before


@pytest.mark.parametrize("change, message", [
    (("--height", "189"), r"--height 189 is outside the human range \[1, 2.5\] m: give it in m"),
    (("--mass", "89900"), r"--mass 89900 is outside the human range \[25, 250\] kg"),
    (("--static", None), r"--c3d needs --static too"),
])
def test_bad_anthropometrics_are_refused(own_trial, capsys, change, message) -> None:
    import re

    options = list(own_trial["options"])
    at = options.index(change[0])
    if change[1] is None:
        del options[at : at + 2]
    else:
        options[at + 1] = change[1]
    code, _, err = _run(["reference", *options, "--marker-map", str(own_trial["folder"] / "map.json")], capsys)
    assert code == 2 and re.search(message, err), err


@pytest.mark.parametrize("argv, message", [
    (["reference", "--subject", "s05", "--static", "x.c3d"], "--static describe an own trial: give it with --c3d"),
    (["simulate", "--subject", "s05", "--height", "1.8", "--sex", "m"],
     "--height, --sex describe an own trial: give it with --c3d"),
    (["reference", "--data", "/nonexistent-study", "--subject", "p01"], "--data /nonexistent-study: no participants.csv"),
])
def test_own_trial_options_without_their_trial(argv, message, capsys) -> None:
    """Options that only make sense with --c3d, and a study folder that is none."""
    code, _, err = _run(argv, capsys)
    assert code == 2 and message in err, err


def test_an_unknown_map_name_lists_the_shipped_ones(own_trial, capsys) -> None:
    code, _, err = _run(["reference", *own_trial["options"], "--marker-map", "vicon"], capsys)
    assert code == 2 and "marker map vicon: no such file, nor a shipped map (shipped: plug_in_gait, plug_in_gait_lower_body, schreiber2019)" in err


def test_c3d_and_data_or_fast_trial_are_refused(own_trial, tmp_path: Path, capsys) -> None:
    (tmp_path / "participants.csv").write_text("subject\n")
    code, _, err = _run(["reference", *own_trial["options"], "--data", str(tmp_path)], capsys)
    assert code == 2 and "give --c3d or --data, not both" in err, err
    code, _, err = _run(["simulate", *own_trial["options"], "--trial", "fast"], capsys)
    assert code == 2 and "--c3d is the trial itself: leave out --trial" in err, err


def test_a_static_trial_that_walks_is_refused(own_trial, capsys) -> None:
    options = list(own_trial["options"])
    options[options.index("--static") + 1] = str(own_trial["folder"] / "walk.c3d")
    before = _reference_entries()
    code, _, err = _run(["reference", *options, "--marker-map", str(own_trial["folder"] / "map.json")], capsys)
    assert code == 2 and "is not a standing trial: its pelvis travels" in err, err
    assert _reference_entries() == before


def test_a_moving_marker_in_a_static_trial_is_refused(tmp_path: Path) -> None:
    from ioc.errors import DataFileError
    from ioc.mocap.c3d import PELVIS_MARKERS, Trial
    from ioc.mocap.pipeline import _check_standing

    frames = 50
    still = {name: np.tile([0.1 * i, 0.0, 1.0], (frames, 1)) for i, name in enumerate(PELVIS_MARKERS)}
    hand = np.tile([0.0, 0.3, 0.9], (frames, 1))
    hand[40:, 2] += 0.15  # the hand is raised for the last 10 frames
    trial = Trial(tmp_path / "static.c3d", 100.0, np.arange(frames) / 100.0, 0.0, {**still, "R_HM2": hand},
                  [], [], np.eye(3))
    with pytest.raises(DataFileError, match=r"marker 'R_HM2' moves 15 cm from its median position \(more than 10 cm\)"):
        _check_standing(get_subject("s02"), trial)
    hand[40:, 2] -= 0.12  # 3 cm of sway: standing still
    _check_standing(get_subject("s02"), trial)


def test_the_shipped_identity_map_covers_the_marker_set() -> None:
    from ioc.mocap.marker_map import marker_set, read_marker_map
    from ioc.paths import models_dir

    from ioc.mocap.marker_map import TRACKING_ONLY

    # Every marker of the set but those the dataset lacks: the sacral marker, the wands and clusters.
    beyond = {"SACR"} | TRACKING_ONLY
    assert read_marker_map(models_dir() / "marker_maps" / "schreiber2019.json") == {
        m: m for m in marker_set() if m not in beyond}


def test_a_plug_in_gait_subset_gives_a_reference(tmp_path: Path, capsys, monkeypatch) -> None:
    """s05 with only the 27 markers Plug-in Gait shares with the set, under their Plug-in Gait labels."""
    from ioc.paths import models_dir

    pig_map = models_dir() / "marker_maps" / "plug_in_gait.json"
    pig = json.loads(pig_map.read_text())
    subject = get_subject(SUBJECT)
    files = {}
    for trial in ("static", "normal"):
        c3d = ezc3d.c3d(str(subject.trial_path(trial)))
        labels = c3d["parameters"]["POINT"]["LABELS"]["value"]
        c3d["parameters"]["POINT"]["LABELS"]["value"] = [
            pig.get(label.split(":")[-1].strip(), f"UNMAPPED{i}") for i, label in enumerate(labels)]
        files[trial] = tmp_path / f"{trial}.c3d"
        c3d.write(str(files[trial]))
    monkeypatch.delenv(STUDY_ENV, raising=False)
    code, out, err = _run(["reference", "--subject", SUBJECT, "--json"], capsys)
    full = json.loads(out)
    code, out, err = _run(["reference", "--c3d", str(files["normal"]), "--static", str(files["static"]),
                           "--height", str(subject.height_m), "--mass", str(subject.mass_kg), "--sex",
                           subject.gender, "--marker-map", "plug_in_gait", "--json"], capsys)
    assert code == 0, err
    sparse = json.loads(out)
    assert sparse["absent_markers"] == [] and code == 0
    assert sparse["marker_rms_mm"]["median"] < 10.0
    # Measured: 3.9 deg at most (hip rotation, ankle dorsiflexion), hip and knee flexion within 1.2 deg.
    for angle, rom in full["rom_deg"].items():
        assert sparse["rom_deg"][angle] == pytest.approx(rom, abs=5.0), angle
        if angle.startswith(("hip", "knee")) and angle.endswith("_flexion"):
            assert sparse["rom_deg"][angle] == pytest.approx(rom, abs=1.5), angle


def test_estimated_medial_landmarks_land_near_the_real_ones() -> None:
    from ioc.mocap.c3d import read_trial
    from ioc.mocap.scaling import estimated_landmarks
    from ioc.mocap.subjects import load_subjects

    errors = {"FME": [], "TAM": [], "HME": []}
    for subject in load_subjects():
        static = read_trial(subject.trial_path("static"), require_events=False)
        markers = {k: np.nanmean(v, axis=0) for k, v in static.markers.items()}
        sparse = {k: v for k, v in markers.items() if k[2:] not in ("FME", "TAM", "HME", "FM1", "FM5", "HM5")}
        estimated = estimated_landmarks(sparse, subject.height_m, subject.id)
        assert set(estimated) == {f"{s}_{m}" for s in "RL" for m in ("FME", "TAM", "HME", "FM1", "FM5", "HM5")}
        for name in errors:
            errors[name] += [np.linalg.norm(estimated[f"{s}_{name}"] - markers[f"{s}_{name}"]) for s in "RL"]
    # Measured means over the 36 sides: 22, 20 and 21 mm (the distance between the twins: 135, 95, 85 mm).
    for name, mean_m in (("FME", 0.025), ("TAM", 0.025), ("HME", 0.025)):
        assert np.mean(errors[name]) < mean_m, name
    assert estimated_landmarks(markers, 1.8, "full") == {}


@pytest.mark.slow
def test_detected_events_over_the_36_trials() -> None:
    from ioc.mocap.subjects import load_subjects
    from ioc.study.event_check import error_summary, event_errors

    errors = event_errors(load_subjects(), ("normal", "fast"))
    assert len(errors) == 36 * 7 and errors["error_ms"].notna().all()
    summary = error_summary(errors).set_index(["kind", "source"])
    assert summary.loc[("all", "all"), "mean_abs_ms"] < 10.0
    assert summary.loc[("strike", "plate"), "max_abs_ms"] < 30.0
    assert summary.loc[("strike", "kinematics"), "max_abs_ms"] < 30.0
    # Two foot offs are marked 31 and 41 ms after the kinematics (and 72 and 92 ms after the plate unloads).
    assert (errors["error_ms"].abs() > 30.0).sum() <= 2 and summary.loc[("all", "all"), "max_abs_ms"] < 45.0
