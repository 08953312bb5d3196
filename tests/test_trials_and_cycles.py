"""Named walking trials (participants.csv columns, trials.csv), every gait cycle, one fit over several trials."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ioc.cli.main import main
from ioc.mocap.c3d import GaitEvent
from ioc.mocap.subjects import STUDY_ENV, get_subject

S02 = Path(__file__).resolve().parents[1] / "data" / "schreiber2019" / "c3d" / "2014004"
S02_SUBJECT = get_subject("s02")  # read before any test points the toolkit at a study of its own


def _study(folder: Path, trials: list[tuple[str, str, str]] | None, extra_columns: dict[str, str] | None = None) -> Path:
    """s02's files as subject p02 of a study folder, with a trials.csv (subject, trial, file) when given."""
    folder.mkdir(parents=True, exist_ok=True)
    files = {"static.c3d": "2014004_ST.c3d", "comfortable.c3d": "2014004_C4_02.c3d", "fast.c3d": "2014004_C5_01.c3d",
             "comfortable_repeat.c3d": "2014004_C4_02.c3d"}
    for target, source in files.items():
        shutil.copyfile(S02 / source, folder / target)
    s02 = S02_SUBJECT
    row = {"subject": "p02", "source_id": "p02", "sex": s02.sex, "age_y": "", "height_m": s02.height_m,
           "mass_kg": s02.mass_kg, "bmi": "", "leg_length_right_m": "", "leg_length_left_m": "", "cohort": "own",
           "static_trial": "static.c3d", "normal_trial": "", "fast_trial": "", **(extra_columns or {})}
    with (folder / "participants.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(row))
        writer.writeheader()
        writer.writerow(row)
    if trials is not None:
        with (folder / "trials.csv").open("w", newline="") as f:
            csv.writer(f).writerows([("subject", "trial", "file"), *trials])
    return folder


THREE = [("p02", "comfortable", "comfortable.c3d"), ("p02", "fast", "fast.c3d"),
         ("p02", "comfortable_repeat", "comfortable_repeat.c3d")]


def test_a_study_names_its_trials(tmp_path, monkeypatch) -> None:
    from ioc.errors import UnknownTrialError

    study = _study(tmp_path / "long", THREE)
    monkeypatch.setenv(STUDY_ENV, str(study))
    subject = get_subject("p02")
    assert subject.walking_trials == ("comfortable", "fast", "comfortable_repeat")
    assert subject.trial_path("fast") == study / "fast.c3d"  # the trials.csv's, where the column is empty
    with pytest.raises(UnknownTrialError, match=r"subject p02 has no trial 'comfortabel': did you mean comfortable\? its "
                                        r"walking trials are comfortable, fast, comfortable_repeat"):
        subject.trial_path("comfortabel")
    wide = _study(tmp_path / "wide", None, {"slow_trial": "comfortable.c3d"})
    monkeypatch.setenv(STUDY_ENV, str(wide))
    assert get_subject("p02").walking_trials == ("slow",)


@pytest.mark.parametrize("rows, message", [
    ([("p03", "slow", "x.c3d")], r"line 2: subject 'p03' is not in participants.csv"),
    ([("p02", "slow", "a.c3d"), ("p02", "slow", "b.c3d")], r"line 3: subject p02 already has a trial 'slow'"),
    ([("p02", "all", "a.c3d")], r"trial name 'all' must be up to 64 letters.*none of static, both, all"),
])
def test_a_bad_trials_file_is_refused(tmp_path, monkeypatch, capsys, rows, message) -> None:
    import re

    study = _study(tmp_path / "study", rows)
    code = main(["subjects", "--data", str(study)])
    err = capsys.readouterr().err
    assert code == 2 and re.search(message, err) and "trials.csv" in err, err


def test_every_cycle_the_events_bound() -> None:
    from ioc.mocap.phases import cycle_windows

    def events(pattern: str) -> list[GaitEvent]:
        return [GaitEvent(0.1 * i, side, {"S": "strike", "O": "off"}[kind])
                for i, (side, kind) in enumerate(zip(pattern[::2], pattern[1::2]))]

    assert cycle_windows(events("rSlOlSrOrSlOlS")) == [0]  # the shipped trials' seven events
    # Nine: a cycle from each of the first two strikes (the later ones lack the events after them).
    assert cycle_windows(events("rSlOlSrOrSlOlSrOrS")) == [0, 2]
    assert cycle_windows(events("rSlOrOlSrSlOlS")) == []  # the right foot off before the left strikes
    counts = []
    from ioc.mocap.c3d import read_trial
    from ioc.mocap.subjects import load_subjects

    for subject in load_subjects():
        for trial in ("normal", "fast"):
            counts.append(len(cycle_windows(read_trial(subject.trial_path(trial)).events)))
    assert counts == [1] * 36  # each shipped trial marks one complete cycle


def test_reference_cycle_all_and_a_cycle_past_the_last(capsys, tmp_path) -> None:
    import pandas as pd

    code = main(["reference", "--subject", "s07", "--cycle", "all", "--json", "--out", str(tmp_path / "cycles")])
    out, err = capsys.readouterr()
    assert code == 0, err
    summary = json.loads(out)
    assert summary["n_cycles"] == 1 and len(summary["cycles"]) == 1
    assert summary["rom_deg_mean"] == summary["cycles"][0]["rom_deg"]
    assert set(summary["rom_deg_sd"].values()) == {None}  # one cycle: no spread to report
    assert "s07 normal: 1 complete cycle in its events" in err
    rom = pd.read_csv(tmp_path / "cycles" / "rom_cycles.csv")
    assert list(rom["cycle"]) == [1] and rom["knee_r_flexion_rom_deg"][0] == pytest.approx(
        summary["rom_deg_mean"]["knee_r_flexion"], abs=1e-3)  # written to 6 digits
    assert (tmp_path / "cycles" / "cycle_1" / "angles.csv").is_file()
    code = main(["reference", "--subject", "s07", "--cycle", "2"])
    err = capsys.readouterr().err
    assert code == 2 and "its events bound 1 complete cycle, so there is no cycle 2; use --cycle 1 or all" in err


def _ioc(*argv: str, env: dict | None = None) -> subprocess.CompletedProcess:
    import os

    return subprocess.run([sys.executable, "-m", "ioc", *argv], capture_output=True, text=True, timeout=900,
                          env={**os.environ, "OMP_NUM_THREADS": "1", **(env or {})})


def test_one_set_of_weights_over_two_named_trials_scores_the_third(tmp_path) -> None:
    study = _study(tmp_path / "study", THREE)
    short = ("--max-iterations", "3", "--no-ipopt-finish")
    common = ("fit", "--data", str(study), "--subject", "p02", "--method", "kkt")
    res = _ioc(*common, "--trial", "comfortable,fast", "--test-trial", "comfortable_repeat", *short, "--json",
               env={"IOC_CACHE_DIR": str(tmp_path / "cache")})
    assert res.returncode == 3, res.stderr  # a 3-iteration budget converges nowhere
    summary = json.loads(res.stdout)
    assert summary["trials"] == ["comfortable", "fast"] and set(summary["per_trial"]) == {"comfortable", "fast"}
    assert 0.0 < summary["kkt_residual"] < 1.0
    # The KKT fit over both lies between the two trials' own fits' residuals.
    alone = [t["kkt_residual_alone"] for t in summary["per_trial"].values()]
    assert min(alone) <= summary["kkt_residual"] <= max(alone)
    assert set(summary["weights"]) == set(summary["paper_weights"])
    assert summary["weights"]["a5_torque"] == summary["paper_weights"]["a5_torque"]  # the scale the fit holds
    # The held-out trial is the comfortable walk's file under another name: the same gait, the same score.
    assert summary["rmse_deg_test_fitted"] == pytest.approx(summary["per_trial"]["comfortable"]["rmse_deg_fitted"])
    for argv, message in (((*common, "--trial", "comfortable,fast", "--method", "both"),
                           "a fit over several trials is a KKT fit (--method kkt)"),
                          ((*common, "--trial", "comfortable,comfortable"), "names a trial twice"),
                          ((*common, "--trial", "comfortable,fast", "--test-trial", "fast"),
                           "--test-trial fast is one of the trials fitted"),
                          ((*common, "--trial", "comfortable,slow"), "subject p02 has no trial 'slow'")):
        res = _ioc(*argv, env={"IOC_CACHE_DIR": str(tmp_path / "cache")})
        assert res.returncode == 2 and message in res.stderr, res.stderr
