"""`ioc report`: Table I's statistics, and the command end to end on three subjects."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from forward.angles import TABLE_I
from ioc.outputs.table_i import markdown_table
from ioc.study.table_i import table_i


def _fake_reports(n: int = 9) -> list[dict]:
    rng = np.random.default_rng(0)
    reports = []
    for i in range(n):
        ref = {name: 20.0 + 5.0 * rng.standard_normal() for name in TABLE_I}
        sim = {name: ref[name] + 3.0 + rng.standard_normal() for name in TABLE_I}
        reports.append({"subject": f"s{i:02d}", "rom_sim_deg": sim, "rom_ref_deg": ref})
    return reports


def test_table_i_is_the_paired_comparison_of_roms() -> None:
    reports = _fake_reports()
    table = table_i(reports).set_index("rotation")
    sim = np.array([r["rom_sim_deg"]["knee_r_flexion"] for r in reports])
    ref = np.array([r["rom_ref_deg"]["knee_r_flexion"] for r in reports])
    row = table.loc["knee_r_flexion"]
    assert row["sim_mean_deg"] == pytest.approx(sim.mean()) and row["ref_sd_deg"] == pytest.approx(ref.std(ddof=1))
    assert row["diff_mean_deg"] == pytest.approx((sim - ref).mean())
    assert row["t_test_p"] == pytest.approx(stats.ttest_rel(sim, ref).pvalue)
    assert row["shapiro_p"] == pytest.approx(stats.shapiro(sim - ref).pvalue)
    # A systematic +3 deg on a 1 deg spread: the paired test must see it.
    assert (table["t_test_p"] < 1e-3).all()
    assert markdown_table(table.reset_index()).count("\n") == 2 + len(TABLE_I)


def test_report_command_on_three_subjects(tmp_path) -> None:
    out = tmp_path / "t1"
    res = subprocess.run([sys.executable, "-m", "ioc", "report", "--subjects", "s02", "s05", "s07",
                          "--weights", "paper", "--max-iterations", "3", "--json", "--out", str(out)],
                         capture_output=True, text=True, timeout=600, check=False)
    assert res.returncode == 3, res.stderr  # 3 iterations do not converge, and the exit says so
    summary = json.loads(res.stdout)
    assert [row["rotation"] for row in summary["table"]] == list(TABLE_I)
    assert summary["converged"] == [] and len(summary["subjects"]) == 3
    assert summary["mean_abs_rom_diff_deg"] == pytest.approx(
        np.mean([row["abs_diff_mean_deg"] for row in summary["table"]]))
    assert sorted(p.name for p in out.iterdir()) == ["mean_sd_curves.png", "report.json", "run.json", "subjects.csv",
                                                     "table_i.csv", "table_i.md"]
    # The written summary is the printed one (what `ioc dev results` reads back).
    assert json.loads((out / "report.json").read_text())["table"] == summary["table"]
    rows = pd.read_csv(out / "subjects.csv")
    assert list(rows["subject"]) == ["s02", "s05", "s07"] and not rows["converged"].any()
    # Every physical check of a subject is a column, as in the JSON.
    assert list(rows.columns) == list(summary["subjects"][0])
    for column in ("dynamics_gap_max", "min_swing_clearance_m", "max_friction_cone_violation_n", "stride_sim_m"):
        assert rows[column].notna().all(), column

    # The results page is rendered from these files alone, numbers as the report wrote them.
    page = tmp_path / "results.md"
    res = subprocess.run([sys.executable, "-m", "ioc", "dev", "results", "--report", str(out), "--out", str(page)],
                         capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    text = page.read_text()
    assert f"## {summary['title']}" in text and "0/3 converged" in text
    assert f"**{summary['table_i_difference_deg']:.1f}°**" in text
    assert "ioc report --subjects s02 s05 s07 --trial normal --weights paper --contacts rolling-tip" in text
    # The stance foot's roll-over is counted from the subjects' rows.
    heel = sum(abs(s["heel_off_error_pct"]) <= 5.0 for s in summary["subjects"])
    assert f"heel off within 5 % of the cycle on {heel}/3" in text
    assert f"measured on {summary['code']}" in text and summary["code"].startswith("gait-ioc ")
    for row in summary["table"]:
        assert f"| {row['rotation']} | {row['sim_mean_deg']:.1f} ± {row['sim_sd_deg']:.1f} |" in text


def test_the_results_page_refuses_a_directory_no_run_wrote(tmp_path) -> None:
    res = subprocess.run([sys.executable, "-m", "ioc", "dev", "results", "--report", str(tmp_path),
                          "--out", str(tmp_path / "results.md")], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "report.json does not exist" in res.stderr and "ioc report --out" in res.stderr
    assert not (tmp_path / "results.md").exists()
