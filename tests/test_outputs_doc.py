"""ioc/docs/outputs.md against what `ioc reference|simulate|fit|report --out` write: every file, every column."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest

from forward.angles import TABLE_I, angle_names
from ioc.cli.main import main

DOC = Path(__file__).resolve().parents[1] / "ioc" / "docs" / "outputs.md"


def _alternatives(names) -> str:
    return "(?:" + "|".join(re.escape(n) for n in sorted(names, key=len, reverse=True)) + ")"


PLACEHOLDERS = {
    "angle": _alternatives(angle_names()),
    "rotation": _alternatives(TABLE_I),
    "moment": f"(?:{_alternatives(angle_names())}|(?:left|right|middle)_[a-z_]+_[XYZ])_moment",
    "side": "(?:right|left)", "axis": "[xyz]", "point": "(?:right|left)_[a-z]+",
    "marker": "[A-Z][A-Za-z0-9_]*", "weight": "[a-z][a-z0-9_]*", "gait": "(?:reference|paper|fitted)",
}


def documented() -> dict[str, dict]:
    """Per command: its files ({name: optional}) and, per CSV, its column patterns."""
    commands, command, table = {}, None, None
    for line in DOC.read_text().splitlines():
        if m := re.match(r"## `ioc (\w+) --out DIR`", line):
            command = commands.setdefault(m.group(1), {"files": {}, "columns": {}})
            table = None
        elif line.startswith("## "):
            command = None
        elif command is not None and (m := re.match(r"### `([^`]+)`", line)):
            table = command["columns"].setdefault(m.group(1), [])
        elif command is not None and (m := re.match(r"\| `([^`]+)` \| ([^|]*)\|", line)):
            if table is None:
                command["files"][m.group(1)] = m.group(2).strip().startswith("*with")
            else:
                table.append(m.group(1))
    return commands


def _regex(pattern: str) -> re.Pattern:
    parts = re.split(r"\{(\w+)\}", pattern)
    return re.compile("".join(PLACEHOLDERS[p] if i % 2 else re.escape(p) for i, p in enumerate(parts)))


def _check(folder: Path, doc: dict) -> None:
    written = sorted(p.name for p in folder.iterdir())
    assert set(written) <= set(doc["files"]), sorted(set(written) - set(doc["files"]))
    assert {n for n, optional in doc["files"].items() if not optional} <= set(written)
    for name in written:
        if not name.endswith(".csv"):
            continue
        assert name in doc["columns"], f"{name}: no column table"
        patterns = [_regex(p) for p in doc["columns"][name]]
        columns = list(pd.read_csv(folder / name, nrows=1).columns)
        loose = [c for c in columns if not any(r.fullmatch(c) for r in patterns)]
        assert not loose, f"{name}: columns not in outputs.md: {loose}"
        unused = [p.pattern for p in patterns if not any(p.fullmatch(c) for c in columns)]
        assert not unused, f"{name}: documented columns it does not write: {unused}"


@pytest.fixture(scope="module")
def doc() -> dict:
    found = documented()
    assert set(found) == {"reference", "simulate", "fit", "report"}
    return found


@pytest.mark.parametrize("command", ["reference", "simulate", "report"])
def test_a_command_writes_what_outputs_md_lists(command, doc, tmp_path) -> None:
    who = ["--subjects", "s02"] if command == "report" else ["--subject", "s02"]
    assert main([command, *who, "--out", str(tmp_path / command)]) == 0
    _check(tmp_path / command, doc[command])


def test_a_fit_writes_what_outputs_md_lists(doc, tmp_path) -> None:
    from ioc.outputs.fit import write_fit_outputs
    from ioc.provenance import end_run, start_run
    from ioc.study.fit import FitOptions, fit_subject

    options = FitOptions(max_solves=4, inner_iterations=3, final_iterations=3, reconstruction_iterations=3,
                         ipopt_finish=False)
    fit = fit_subject("s02", options=options)
    run = start_run(["fit", "--subject", "s02", "--out", str(tmp_path / "fit")], {})  # as the command does
    try:
        write_fit_outputs(fit, fit.summary(), tmp_path / "fit")
    finally:
        end_run(run)
    _check(tmp_path / "fit", doc["fit"])


def test_the_placeholders_are_not_too_loose(doc) -> None:
    # The patterns would catch the old names: bare angles, the solver's joint names for torques.
    angle = _regex("{angle}_deg")
    assert angle.fullmatch("hip_r_flexion_deg") and not angle.fullmatch("hip_r_flexion")
    moment = _regex("{moment}_nm_per_kg")
    assert moment.fullmatch("ankle_l_eversion_moment_nm_per_kg")
    assert moment.fullmatch("middle_cervical_Z_moment_nm_per_kg")
    assert not moment.fullmatch("left_ankle_X_nm_per_kg")
