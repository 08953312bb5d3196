"""Forgiving identifiers and honest messages: subject ids and sexes as a lab types them, misspelt options, own files."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ioc.cli.main import build_parser
from ioc.paths import data_dir


def _ioc(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ioc", *args], capture_output=True, text=True, timeout=600,
                          check=False, cwd=cwd, env=os.environ.copy())


@pytest.mark.parametrize("typed", ["s02", "s2", "S02", "S2", "s002"])
def test_a_subject_id_is_read_however_it_is_typed(typed) -> None:
    res = _ioc("reference", "--subject", typed, "--json")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["subject"] == "s02"
    assert "building the reference of s02 " in res.stderr


def test_an_unknown_subject_names_the_closest() -> None:
    res = _ioc("reference", "--subject", "s77")
    assert res.returncode == 2
    assert "unknown subject 's77': did you mean s17? known subjects are s01..s18" in res.stderr


@pytest.mark.parametrize(("typed", "read"), [("m", "m"), ("M", "m"), ("male", "m"), ("f", "f"), ("W", "f"),
                                             ("w", "f"), ("Female", "f"), ("woman", "f")])
def test_sex_takes_every_usual_spelling(typed, read) -> None:
    args = build_parser().parse_args(["reference", "--c3d", "w.c3d", "--static", "s.c3d", "--height", "1.7",
                                      "--mass", "70", "--sex", typed])
    assert args.sex == read


def test_an_unknown_sex_is_refused_with_the_spellings() -> None:
    res = _ioc("reference", "--c3d", "w.c3d", "--static", "s.c3d", "--height", "1.7", "--mass", "70",
               "--sex", "x")
    assert res.returncode == 2
    assert "argument --sex: 'x' is not a sex: give M, W, m, f, male, female" in res.stderr


def test_a_study_table_may_spell_sex_as_it_likes(tmp_path, monkeypatch) -> None:
    from ioc.mocap.subjects import load_subjects

    study = tmp_path / "schreiber2019"
    shutil.copytree(data_dir() / "schreiber2019", study, ignore=shutil.ignore_patterns("c3d"))
    table = (study / "participants.csv").read_text().splitlines()
    header, rows = table[0], table[1:]
    sex = header.split(",").index("sex")
    spelled = ["male", "female", "m", "f", "M", "W"]
    for i, row in enumerate(rows):
        cells = row.split(",")
        cells[sex] = spelled[i % len(spelled)] if cells[sex] else cells[sex]
        rows[i] = ",".join(cells)
    (study / "participants.csv").write_text("\n".join([header, *rows]) + "\n")
    monkeypatch.setenv("IOC_DATA_DIR", str(tmp_path))
    sexes = [s.sex for s in load_subjects()]
    assert sexes[:6] == ["M", "W", "M", "W", "M", "W"]  # one convention inside, whatever the table says


@pytest.mark.parametrize(("words", "hint"), [
    (["simulate", "--subject", "s02", "--wieghts", "paper"], "--wieghts: did you mean --weights?"),
    (["fit", "--subjct", "s02"], "--subjct: did you mean --subject?"),
    (["dev", "simulate", "--subject", "s02", "--max-iteratons", "3"], "--max-iteratons: did you mean --max-iterations?"),
])
def test_a_misspelt_option_is_named_with_its_closest(words, hint) -> None:
    res = _ioc(*words)
    assert res.returncode == 2 and hint in res.stderr, res.stderr
    command = " ".join(w for w in words[:2] if not w.startswith("-"))
    assert f"usage: ioc {command}" in res.stderr  # the command's own usage, not the top level's


def test_an_own_file_is_named_as_its_user_typed_it(tmp_path) -> None:
    c3d = data_dir() / "schreiber2019" / "c3d" / "2014004"
    shutil.copyfile(c3d / "2014004_ST.c3d", tmp_path / "static.c3d")
    walk = (c3d / "2014004_C4_02.c3d").read_bytes()
    (tmp_path / "walk.c3d").write_bytes(walk[: len(walk) // 2])
    res = _ioc("reference", "--c3d", "walk.c3d", "--static", "static.c3d", "--height", "1.75", "--mass", "72",
               "--sex", "M", "--marker-map", "schreiber2019", cwd=tmp_path)
    assert res.returncode == 2
    error = next(line for line in res.stderr.splitlines() if line.startswith("error:"))
    assert error.startswith("error: walk.c3d: truncated c3d file"), res.stderr
    assert "studies" not in error  # not the cache's copy of it
