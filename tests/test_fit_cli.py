"""`ioc fit` on bad input and on a budget too small to converge (the notebook end to end: tests/test_notebook.py)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest


def _ioc(*args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ioc", *args], capture_output=True, text=True,
                          timeout=timeout, check=False)


def _cached_fits() -> set[Path]:
    cache = Path(os.environ["IOC_CACHE_DIR"]) / "fit"
    return set(cache.iterdir()) if cache.exists() else set()


@pytest.mark.parametrize("args, message", [
    (("--subject", "s99"), "unknown subject 's99'"),
    (("--subject", "s02", "--method", "newton"), "invalid choice: 'newton'"),
    (("--subject", "s02", "--cohort", "paper9"), "not allowed with argument"),
    ((), "one of the arguments --subject --cohort --c3d --trc is required"),
    (("--subject", "s02", "--test-trial", "normal"), "a test trial must be one the fit never sees"),
    (("--subject", "s02", "--method", "single_level"), "invalid choice: 'single_level'"),
    (("--subject", "s02", "--weights-per", "phases"), "invalid choice: 'phases' (choose from 'cycle', 'phase')"),
    (("--subject", "s02", "--weights-per", "phase", "--method", "bilevel"), "use --method kkt or both"),
    (("--subject", "s02", "--criteria", "angular_momentun"), "unknown criterion 'angular_momentun' (did you mean "
                                                             "'angular_momentum'?)"),
    (("--subject", "s02", "--criteria", "all", "--method", "single-level"), "searches the paper's six weights"),
    (("--subject", "s02", "--outer", "newton"), "invalid choice: 'newton'"),
    (("--subject", "s02", "--phase-search", "each"), "use it with --weights-per phase and --outer sensitivity"),
    (("--subject", "s02", "--sensitivity-hessian", "newton"), "invalid choice: 'newton' (choose from 'gauss-newton', "
                                                              "'exact')"),
])
def test_bad_input_is_refused_with_a_message(args, message) -> None:
    res = _ioc("fit", *args, timeout=60)
    assert res.returncode == 2 and message in res.stderr, res.stderr


@pytest.mark.parametrize("args, message", [
    (("--outer", "newton"), "unknown outer method 'newton'"),
    (("--warm-start", "best"), "unknown warm_start 'best'"),
    (("--max-solves", "1"), "max_solves=1 leaves no room"),
    (("--inner-iterations", "0"), "argument --inner-iterations: 0 is out of range: give an integer >= 1"),
    (("--workers", "0"), "argument --workers: 0 is out of range: give an integer >= 1"),
    (("--search-start", "truth"), "invalid choice: 'truth'"),
])
def test_validate_synthetic_refuses_bad_options_before_solving(args, message) -> None:
    res = _ioc("dev", "validate-synthetic", *args, timeout=60)
    assert res.returncode == 2 and message in res.stderr, res.stderr


def test_a_budget_too_small_writes_nothing_and_says_so(tmp_path) -> None:
    out = tmp_path / "fit"
    cached = _cached_fits()
    res = _ioc("fit", "--subject", "s02", "--max-solves", "4", "--inner-iterations", "3",
               "--max-iterations", "3", "--no-ipopt-finish", "--out", str(out), "--json")
    assert res.returncode == 3, res.stderr
    summary = json.loads(res.stdout)
    assert summary["converged"] is False and "iteration limit (3)" in summary["reason"]
    assert summary["method"] == "both" and set(summary["weights"]) == set(summary["paper_weights"])
    # The search's solves, then the full-budget solves of its best and of its start unless that is the
    # paper's (whose solve is reused); every final solve says whether it converged and why not.
    history = summary["bilevel_history"]
    start, best = (min(h, key=lambda e: e["loss"])["weights"] for h in (history[:2], history))
    solved = ["fitted"] + (["start"] if start not in (best, summary["paper_weights"]) else [])
    assert summary["final_solved"] == solved
    assert summary["n_solves"] == len(summary["bilevel_history"]) + len(solved)
    # The search's start is a candidate of its own unless it is the result (then it is "fitted").
    starts = {"start"} if start != best or start == summary["paper_weights"] else set()
    assert set(summary["solves"]) == {"paper", "fitted"} | starts
    assert all(f"{name}: FDDP stopped on its iteration limit (3)" in summary["reason"]
               for name, s in summary["solves"].items() if not s["converged"])
    assert summary["chosen"] in summary["final_losses"]
    assert summary["final_losses"][summary["chosen"]] == min(summary["final_losses"].values())
    assert summary["bilevel_loss"] <= summary["bilevel_start_loss"]
    assert not out.exists() and "not writing" in res.stderr
    assert _cached_fits() == cached


def test_a_fit_in_a_log_names_each_stage_and_quiet_prints_the_result_only() -> None:
    short = ("fit", "--subject", "s02", "--max-solves", "4", "--inner-iterations", "3", "--max-iterations", "3",
             "--no-ipopt-finish")
    logged = _ioc(*short, timeout=600)
    assert logged.returncode == 3, logged.stderr  # a 3-iteration budget does not converge
    lines = [line.strip() for line in logged.stderr.splitlines()]
    # A heartbeat ("<stage>, 25 s") comes between the stages on a slow machine.
    stages = [line for line in lines if line.startswith("s02: ") and not re.search(r", \d+ s$", line)]
    assert stages[:5] == ["s02: solving the gait with the paper's weights...",
                          "s02: reconstructing the reference's dynamics...", "s02: KKT fit...",
                          "s02: bilevel search...", "s02: final solves with the full iteration budget..."]
    quiet = _ioc(*short, "--quiet", timeout=600)
    assert quiet.returncode == 3 and quiet.stderr == ""
    # The same result (but its last line, the wall time).
    assert quiet.stdout.splitlines()[:-1] == logged.stdout.splitlines()[:-1]
    assert "RMSE of the 12 Table I rotations" in quiet.stdout


def test_a_long_step_reports_at_least_every_heartbeat() -> None:
    import io
    import time

    from ioc.progress import reported

    stream, solves = io.StringIO(), []
    with reported("s02: bilevel search", lambda: f"{len(solves)} solves", every_s=0.05, stream=stream):
        # However slow the machine, the block lasts until three beats came (or a minute passed).
        deadline = time.monotonic() + 60
        while stream.getvalue().count("\n") < 4 and time.monotonic() < deadline:
            time.sleep(0.01)
            solves.append(1)
    lines = stream.getvalue().splitlines()
    assert lines[0] == "  s02: bilevel search..."
    beats = lines[1:]
    assert len(beats) >= 3 and all(re.fullmatch(r"  s02: bilevel search, \d+ solves, \d+ s", b) for b in beats)
    quiet = io.StringIO()
    with reported("s02: KKT fit", enabled=False, stream=quiet):
        time.sleep(0.06)
    assert quiet.getvalue() == ""


@pytest.mark.parametrize("method, weights_per", [("both", "cycle"), ("both", "phase"), ("single-level", "cycle")])
def test_the_fit_files_hold_what_the_summary_says(tmp_path, capsys, method, weights_per) -> None:
    """What `ioc fit --out` writes, from a real (if short) fit: every file, the history's RMSEs, the weights."""
    import pandas as pd

    from forward.weights import COST_NAMES, PhaseWeights
    from ioc.cli.fit import _print_fit
    from ioc.outputs.fit import write_fit_outputs
    from ioc.study.fit import FitOptions, fit_subject

    options = FitOptions(method=method, max_solves=4, inner_iterations=3, final_iterations=3,
                         reconstruction_iterations=3, single_level_iterations=3, single_level_fddp_iterations=3,
                         weights_per=weights_per, ipopt_finish=False)
    fit = fit_subject("s02", options=options)
    summary = fit.summary()
    searches = ["reconstruction", "proposal", "search"] if method == "both" else ["single_level"]
    assert list(summary["stage_times_s"]) == ["paper_solve", *searches, "final_solves", "choice"]
    _print_fit(summary)
    printed = capsys.readouterr().out
    if weights_per == "phase":
        phases = fit.simulation.problem.phase_names()
        assert isinstance(fit.weights, PhaseWeights) and list(summary["weights"]) == list(phases)
        assert set(summary["identifiability"]["weights"]) == {f"{p}/{n}" for p in phases for n in COST_NAMES
                                                              if n != "a5_torque"}
        assert "weights per phase" in printed and all(p in printed for p in phases)
    elif method == "single-level":
        assert "identifiable (KKT, single-level)" in printed and "single-level: " in printed
        assert summary["single_level_iterations"] == len(summary["single_level_history"]) <= 3
        assert summary["single_level_loss"] <= summary["single_level_start_loss"]
    else:
        assert "identifiable (KKT, bilevel)" in printed
    reports = [(summary["identifiability"] or {}).get("weights", {}), summary.get("bilevel_identifiability") or {},
               summary.get("single_level_identifiability") or {}]
    for report in reports:  # a weight not identified says why
        for name, entry in report.items():
            assert entry["identifiable"] or entry["cause"] in ("inactive", "flat", "uncertain"), (name, entry)
            if weights_per == "cycle" and not entry["identifiable"]:
                assert f"no ({entry['cause']})" in printed
    written = write_fit_outputs(fit, summary, tmp_path / "fit")
    searched = "single_level" if method == "single-level" else "bilevel"
    assert sorted(p.name for p in written) == sorted(["angles.csv", "angles_reference_paper_fitted.png",
                                                      f"{searched}_history.csv", "fit.json", "gait.html",
                                                      "table_i.csv", "weights.json", "weights.png"])
    weights = json.loads((tmp_path / "fit" / "weights.json").read_text())
    assert weights["weights"] == summary["weights"] and weights["subject"] == "s02"
    history = pd.read_csv(tmp_path / "fit" / f"{searched}_history.csv")
    # The CSV keeps 6 significant digits (FLOAT_FORMAT): rounded by up to 5e-6 relative.
    assert list(history["rmse_deg"]) == pytest.approx([e["loss"] for e in summary[f"{searched}_history"]], rel=5e-6)
    assert json.loads((tmp_path / "fit" / "fit.json").read_text())["rmse_deg_fitted"] == summary["rmse_deg_fitted"]


def test_a_fit_with_library_criteria_reports_the_kkt_residual_with_those_it_selected() -> None:
    """The `selection` stage: the criteria the chosen weights keep, the KKT residual with the six and them alone."""
    from ioc.study.criteria import kept_criteria
    from ioc.study.fit import FitOptions, fit_subject

    options = FitOptions(max_solves=4, inner_iterations=3, final_iterations=3, reconstruction_iterations=3,
                         ipopt_finish=False, criteria="angular_momentum,knee_strike_extension")
    fit = fit_subject("s02", options=options)
    summary = fit.summary()
    assert list(summary["stage_times_s"])[-2:] == ["choice", "selection"]
    assert summary["kkt_selected"] == list(kept_criteria(fit.weights, ("angular_momentum", "knee_strike_extension")))
    residuals = summary["kkt_residuals_without"]
    assert set(residuals) == {"library", "angular_momentum", "knee_strike_extension", "selected"}
    if not summary["kkt_selected"]:
        assert residuals["selected"] == residuals["library"]  # the six alone, refitted the same way
    elif len(summary["kkt_selected"]) == 2:
        assert residuals["selected"] == pytest.approx(summary["kkt_residual"], rel=1e-9)
    else:
        left_out = ({"angular_momentum", "knee_strike_extension"} - set(summary["kkt_selected"])).pop()
        assert residuals["selected"] == residuals[left_out]


def test_the_fit_options_refuse_an_unknown_sensitivity_hessian_and_keep_the_default_key() -> None:
    from ioc.errors import IocError
    from ioc.study.fit import FitOptions, fit_key

    with pytest.raises(IocError, match="unknown sensitivity Hessian 'newton': use one of gauss-newton, exact"):
        FitOptions(sensitivity_hessian="newton")
    # The default's fits keep the keys they were cached under; the exact one's are its own.
    assert fit_key("s02", "normal", FitOptions(sensitivity_hessian="gauss-newton", phase_search="level"), None) == \
        fit_key("s02", "normal", FitOptions(), None) != fit_key("s02", "normal", FitOptions(sensitivity_hessian="exact"), None)
    each = FitOptions(weights_per="phase", phase_search="each")
    assert fit_key("s02", "normal", each, None) != fit_key("s02", "normal", FitOptions(weights_per="phase"), None)


def test_a_fit_stage_without_its_inputs_is_refused() -> None:
    """The stages say what they read: run out of order, a stage names the fields no stage wrote."""
    from ioc.assets import load_weights
    from ioc.study.fit import FitOptions
    from ioc.study.fit_stages import STAGES, FitState, run_stages

    final = next(stage for stage in STAGES if stage.name == "final_solves")
    with pytest.raises(RuntimeError, match="'final_solves' reads weights, simulation, which no stage before it"):
        run_stages(FitState("s02", "normal", FitOptions(), load_weights("paper"), ()), (final,))


def test_a_subject_that_cannot_be_fitted_is_a_cohort_row_with_its_reason(tmp_path, monkeypatch) -> None:
    """s03 without its c3d files fails alone: its row says why, the table, tests and files hold the others."""
    import pandas as pd

    from ioc import paths
    from ioc.cli.fit import _fit_one
    from ioc.outputs.cohort import write_cohort
    from ioc.study.cohort_fit import cohort_table
    from ioc.study.fit import FitOptions, fit_subject

    short = FitOptions(max_solves=4, inner_iterations=3, final_iterations=3, reconstruction_iterations=3,
                       ipopt_finish=False)
    fitted = fit_subject("s02", options=short).summary()
    (tmp_path / "data" / "schreiber2019").mkdir(parents=True)
    csv = paths.data_dir() / "schreiber2019" / "participants.csv"
    (tmp_path / "data" / "schreiber2019" / "participants.csv").write_bytes(csv.read_bytes())
    monkeypatch.setenv("IOC_DATA_DIR", str(tmp_path / "data"))
    failed = _fit_one("s03", "normal", {}, None)
    assert failed["converged"] is False and "s03" in failed["error"] and ".c3d" in failed["error"]
    table, stats = cohort_table([fitted, failed])
    assert list(table["subject"]) == ["s02", "s03"] and pd.isna(table.loc[1, "rmse_deg_fitted"])
    assert stats["n_subjects"] == 2 and stats["n_fitted"] == 1 and stats["failed"]["s03"] == failed["error"]
    assert stats["mean_rmse_deg_fitted"] == fitted["rmse_deg_fitted"]
    written = write_cohort([fitted, failed], table, stats, tmp_path / "cohort")
    assert [p.name for p in written] == ["cohort.csv", "cohort.json", "cohort.md", "rmse_by_subject.png", "subjects",
                                         "weights_by_subject.png"]
    assert [p.name for p in (tmp_path / "cohort" / "subjects").iterdir()] == ["s02_angles.png"]
    write_cohort([fitted, failed], table, stats, tmp_path / "cohort")  # again, over the first
    markdown = (tmp_path / "cohort" / "cohort.md").read_text()
    assert "| s02 " in markdown and f"s03: no result ({failed['error']})" in markdown
    from ioc.outputs.results_page import write_results_page

    page = write_results_page([], [tmp_path / "cohort"], None, tmp_path / "results.md").read_text()
    assert f"Mean angle RMSE fitted **{fitted['rmse_deg_fitted']:.2f}°**" in page
    assert f"{int(fitted['converged'])}/2 fits converged" in page
    dashes = "- | " * (5 if fitted.get("kkt_residual") is not None else 4)  # the KKT residual's column
    assert f"| s03 | {dashes}no result: {failed['error']} | - |" in page
    if fitted.get("kkt_residual") is not None:
        assert "KKT relative residual" in page
        assert f"| {fitted['kkt_residual']:.2f} | {'yes' if fitted['converged'] else 'NO'} |" in page
