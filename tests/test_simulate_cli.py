"""`ioc simulate` on bad input: one clear message, a non-zero exit, nothing in the cache or --out."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from forward.weights import CostWeights
from ioc.assets import WeightsError, load_weights

PAPER = {"a1_com": 1.7e5, "a2_swing_foot": 1e5, "a3_clearance": 5e5, "a4_toe_velocity": 1e5,
         "a5_torque": 1e-3, "a6_posture": 0.1}


def _ioc(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ioc", *args], capture_output=True, text=True,
                          timeout=120, check=False)


def _simulation_cache() -> Path:
    return Path(os.environ["IOC_CACHE_DIR"]) / "simulation"


def _cached_files() -> set[Path]:
    return set(_simulation_cache().iterdir()) if _simulation_cache().exists() else set()


def test_named_sets_are_the_two_readings_of_the_paper() -> None:
    assert load_weights("paper").as_dict() == PAPER
    assert load_weights("paper-e6").as_dict() == {**PAPER, "a1_com": 1.7e6, "a2_swing_foot": 1e6,
                                                  "a3_clearance": 5e6, "a4_toe_velocity": 1e6}


def test_a_weights_file_round_trips(tmp_path) -> None:
    path = tmp_path / "w.json"
    path.write_text(json.dumps({"weights": PAPER}))  # the layout `ioc fit --out` writes
    assert load_weights(str(path)) == CostWeights(**PAPER)


@pytest.mark.parametrize(("content", "message"), [
    ({k: v for k, v in PAPER.items() if k != "a3_clearance"}, "'a3_clearance' must be a number, got None"),
    ({**PAPER, "a5_torque": -1.0}, "'a5_torque' must be finite and >= 0, got -1.0"),
    ({**PAPER, "a1_com": "heavy"}, "'a1_com' must be a number, got 'heavy'"),
    ({**PAPER, "a7_joy": 1.0}, "unknown weight(s) a7_joy"),
])
def test_bad_weights_files_are_refused_by_name(tmp_path, content, message) -> None:
    path = tmp_path / "w.json"
    path.write_text(json.dumps(content))
    with pytest.raises(WeightsError) as error:
        load_weights(str(path))
    assert message in str(error.value) and str(path) in str(error.value)
    res = _ioc("simulate", "--subject", "s02", "--weights", str(path), "--out", str(tmp_path / "out"))
    assert res.returncode == 2 and message in res.stderr
    assert not (tmp_path / "out").exists()


def test_unknown_weight_set_and_subject(tmp_path) -> None:
    cached = _cached_files()
    res = _ioc("simulate", "--subject", "s02", "--weights", "hand-tuned")
    assert res.returncode == 2
    assert "unknown weight set 'hand-tuned': use one of paper, paper-e6 or the path" in res.stderr
    res = _ioc("simulate", "--subject", "s99", "--weights", "paper")
    assert res.returncode == 2 and "s99" in res.stderr
    assert _cached_files() == cached


def test_invalid_json_names_the_file(tmp_path) -> None:
    path = tmp_path / "w.json"
    path.write_text("{a1_com: 1")
    res = _ioc("simulate", "--subject", "s02", "--weights", str(path))
    assert res.returncode == 2 and f"weights file {path} is not valid JSON" in res.stderr


def test_a_solve_stopped_by_its_budget_says_so_and_caches_nothing(tmp_path) -> None:
    out = tmp_path / "out"
    cached = _cached_files()
    res = _ioc("simulate", "--subject", "s02", "--weights", "paper", "--max-iterations", "3",
               "--json", "--out", str(out))
    assert res.returncode == 3, res.stderr
    report = json.loads(res.stdout)
    assert report["converged"] is False and report["iterations"] == 3
    assert "iteration limit (3)" in report["reason"]
    for key in ("rom_sim_deg", "rom_ref_deg", "rom_diff_deg", "rmse_deg", "min_normal_force_n",
                "min_swing_clearance_m", "max_abs_torque_nm_per_kg", "com_error_m", "stride_length_m",
                "cost_terms", "dynamics_gap_max", "stop", "solve_time_s", "max_contact_slide_mm",
                "max_contact_rotation_deg", "max_velocity_limit_ratio", "max_torque_limit_ratio",
                "max_angle_jump_deg", "pelvis_trunk_rom_diff_deg"):
        assert key in report
    assert not out.exists()
    assert _cached_files() == cached


def test_ipopt_stopped_by_its_budget_says_so_with_its_status_and_caches_nothing(tmp_path) -> None:
    out = tmp_path / "out"
    # From FDDP's converged gait IPOPT needs 2 iterations at 50 ms knots (measured): 1 stops it short.
    res = _ioc("simulate", "--subject", "s02", "--backend", "casadi", "--dt", "0.05", "--weights", "paper",
               "--max-iterations", "1", "--json", "--out", str(out))
    assert res.returncode == 3, res.stderr
    report = json.loads(res.stdout)  # nothing but the report on stdout (no IPOPT banner)
    assert report["converged"] is False and report["iterations"] == 1
    assert report["ipopt_status"] == "Maximum_Iterations_Exceeded"
    assert report["constraint_violation_max"] > 0 and report["constraints"] == "soft"
    assert "Maximum_Iterations_Exceeded" in report["reason"]
    # IPOPT started from FDDP's solution, which may be cached; IPOPT's own is not.
    assert report["ipopt_start"] == "fddp" and report["start_cost"] > 0
    assert not out.exists()
    assert not list(_simulation_cache().glob("*_ipopt_*"))


def test_an_nlp_too_large_for_the_machine_is_refused_with_its_estimate() -> None:
    cached = _cached_files()
    res = _ioc("simulate", "--subject", "s02", "--backend", "casadi", "--dt", "0.0005")
    assert res.returncode == 2
    assert "needs about" in res.stderr and "GB are available" in res.stderr and "--dt" in res.stderr
    # Refused before any solve: the session's cache holds what the other tests left, nothing more.
    assert _cached_files() == cached


def test_a_cached_solve_says_it_is_cached_and_when(capsys) -> None:
    from ioc.cli.main import main

    first = main(["simulate", "--subject", "s02"]), capsys.readouterr().out
    again = main(["simulate", "--subject", "s02"]), capsys.readouterr().out
    assert first[0] == again[0] == 0
    # The first run solved or read it; the second reads it and names when it was solved, no later than now.
    when = re.search(r"read from the cache, solved (\d{4}-\d\d-\d\d \d\d:\d\d) UTC: \d+ FDDP iterations", again[1])
    assert when, again[1]
    assert time.strptime(when.group(1), "%Y-%m-%d %H:%M") <= time.gmtime()
    assert re.sub(r"read from the cache, solved [^:]+:\d\d UTC: ", "", again[1]) == \
        re.sub(r"read from the cache, solved [^:]+:\d\d UTC: ", "", first[1])
