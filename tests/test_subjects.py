"""Tests of the subject table, trial paths and the `ioc subjects` command."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from ioc import paths
from ioc.errors import DataFileError, IocError, UnknownSubjectError, UnknownTrialError
from ioc.mocap.subjects import TRIALS, cohort, get_subject, load_subjects

EXPECTED_IDS = [f"s{i:02d}" for i in range(1, 19)]


def _run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "ioc", *args], capture_output=True, text=True, timeout=60
    )


def test_eighteen_subjects_in_order():
    assert [s.id for s in load_subjects()] == EXPECTED_IDS


def test_cohorts():
    assert [s.id for s in cohort("paper9")] == EXPECTED_IDS[:9]
    assert [s.id for s in cohort("extra")] == EXPECTED_IDS[9:]
    assert len(cohort("all")) == 18
    with pytest.raises(IocError, match=r"unknown cohort 'nobody': the cohorts of .*participants.csv are all, paper9, extra"):
        cohort("nobody")


@pytest.mark.parametrize("subject", load_subjects(), ids=lambda s: s.id)
def test_every_trial_file_exists(subject):
    for trial in TRIALS:
        path = subject.trial_path(trial)
        assert path.is_file() and path.suffix == ".c3d"
        assert path.parent.name == subject.source_id


def test_s07_matches_csv():
    s07 = get_subject("s07")
    assert s07.source_id == "2015032"
    assert s07.height_m == pytest.approx(1.72)
    assert s07.mass_kg == pytest.approx(50.8)
    assert (s07.sex, s07.gender, s07.cohort) == ("M", "m", "paper9")
    assert s07.normal_trial == "2015032_C4_03.c3d"
    assert s07.fast_trial == "2015032_C5_01.c3d"


def test_gender_maps_women_to_f():
    assert get_subject("s04").sex == "W"
    assert get_subject("s04").gender == "f"
    assert {s.gender for s in load_subjects()} == {"m", "f"}


def test_unknown_subject_message():
    with pytest.raises(UnknownSubjectError) as info:
        get_subject("s99")
    assert str(info.value) == (
        "unknown subject 's99': did you mean s09? known subjects are s01..s18 (see `ioc subjects`)"
    )
    assert isinstance(info.value, IocError)


def test_unknown_trial_message():
    with pytest.raises(UnknownTrialError) as info:
        get_subject("s01").trial_path("slow")
    assert str(info.value) == ("subject s01 has no trial 'slow': its walking trials are normal, fast (a study names "
                               "more in participants.csv, as <name>_trial columns, or in a trials.csv beside it)")
    with pytest.raises(UnknownTrialError, match="has no trial 'fats': did you mean fast?"):
        get_subject("s01").trial_path("fats")


def test_missing_trial_file(tmp_path, monkeypatch):
    # A data dir holding only the participants table: every c3d is missing.
    (tmp_path / "schreiber2019").mkdir()
    csv = paths.data_dir() / "schreiber2019" / "participants.csv"
    (tmp_path / "schreiber2019" / "participants.csv").write_bytes(csv.read_bytes())
    monkeypatch.setenv("IOC_DATA_DIR", str(tmp_path))
    with pytest.raises(DataFileError) as info:
        get_subject("s03").trial_path("fast")
    message = str(info.value)
    assert "s03" in message
    assert str(tmp_path / "schreiber2019" / "c3d" / "2014014" / "2014014_C5_04.c3d") in message
    assert "restore data/" in message


def test_missing_participants_table(tmp_path, monkeypatch):
    monkeypatch.setenv("IOC_DATA_DIR", str(tmp_path))
    with pytest.raises(DataFileError, match="participants.csv is missing"):
        load_subjects()


def test_cache_dir_is_isolated(tmp_path, monkeypatch):
    assert paths.cache_dir().is_dir()
    assert ".cache/gait-ioc" not in str(paths.cache_dir())
    monkeypatch.setenv("IOC_CACHE_DIR", str(tmp_path / "nested" / "cache"))
    assert paths.cache_dir() == tmp_path / "nested" / "cache"
    assert paths.cache_dir().is_dir()


def test_cli_subjects_json():
    result = _run_cli("subjects", "--json")
    assert result.returncode == 0, result.stderr
    rows = json.loads(result.stdout)
    assert len(rows) == 18
    assert [r["id"] for r in rows] == EXPECTED_IDS
    assert rows[6]["mass_kg"] == pytest.approx(50.8)


def test_cli_subjects_table_cohort():
    result = _run_cli("subjects", "--cohort", "extra")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].split()[:3] == ["id", "sex", "age"]
    assert [line.split()[0] for line in lines[1:]] == EXPECTED_IDS[9:]


def test_cli_selected_subjects():
    result = _run_cli("subjects", "s07", "s18", "--json")
    assert result.returncode == 0, result.stderr
    assert [r["id"] for r in json.loads(result.stdout)] == ["s07", "s18"]


def test_cli_unknown_subject_exits_nonzero():
    result = _run_cli("subjects", "s99")
    assert result.returncode == 2
    assert result.stdout == ""
    assert result.stderr.strip() == (
        "error: unknown subject 's99': did you mean s09? known subjects are s01..s18 (see `ioc subjects`)"
    )


def test_cli_rejects_subjects_with_cohort():
    result = _run_cli("subjects", "s01", "--cohort", "extra")
    assert result.returncode == 2
    assert "not both" in result.stderr
