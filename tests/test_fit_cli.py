"""`ioc fit` on bad input and on a budget too small to converge; the notebook end to end."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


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
    ((), "one of the arguments --subject --cohort is required"),
    (("--subject", "s02", "--test-trial", "normal"), "a test trial must be one the fit never sees"),
])
def test_bad_input_is_refused_with_a_message(args, message) -> None:
    res = _ioc("fit", *args, timeout=60)
    assert res.returncode == 2 and message in res.stderr, res.stderr


@pytest.mark.parametrize("args, message", [
    (("--outer", "newton"), "unknown outer method 'newton'"),
    (("--warm-start", "best"), "unknown warm_start 'best'"),
    (("--max-solves", "1"), "max_solves=1 leaves no room"),
])
def test_validate_synthetic_refuses_bad_options_before_solving(args, message) -> None:
    res = _ioc("dev", "validate-synthetic", *args, timeout=60)
    assert res.returncode == 2 and message in res.stderr, res.stderr


def test_a_budget_too_small_writes_nothing_and_says_so(tmp_path) -> None:
    out = tmp_path / "fit"
    cached = _cached_fits()
    res = _ioc("fit", "--subject", "s02", "--max-solves", "4", "--inner-iterations", "3",
               "--max-iterations", "3", "--out", str(out), "--json")
    assert res.returncode == 3, res.stderr
    summary = json.loads(res.stdout)
    assert summary["converged"] is False and "iteration limit (3)" in summary["reason"]
    assert summary["method"] == "both" and set(summary["weights"]) == set(summary["paper_weights"])
    # The search's solves, then the full-budget solves of its best and its start (the paper's is reused).
    assert summary["n_solves"] == len(summary["bilevel_history"]) + len(summary["final_losses"]) - 1
    assert summary["chosen"] in summary["final_losses"]
    assert summary["final_losses"][summary["chosen"]] == min(summary["final_losses"].values())
    assert summary["bilevel_loss"] <= summary["bilevel_start_loss"]
    assert not out.exists() and "not writing" in res.stderr
    assert _cached_fits() == cached


def test_the_fit_files_hold_what_the_summary_says(tmp_path) -> None:
    """What `ioc fit --out` writes, from a real (if short) fit: every file, the history's RMSEs, the weights."""
    import pandas as pd

    from ioc.outputs.fit import write_fit_outputs
    from ioc.study.fit import FitOptions, fit_subject

    options = FitOptions(max_solves=4, inner_iterations=3, final_iterations=3, reconstruction_iterations=3)
    fit = fit_subject("s02", options=options)
    summary = fit.summary()
    written = write_fit_outputs(fit, summary, tmp_path / "fit")
    assert sorted(p.name for p in written) == ["angles.csv", "angles_reference_paper_fitted.png", "bilevel_history.csv",
                                               "fit.json", "table_i.csv", "weights.json", "weights.png"]
    weights = json.loads((tmp_path / "fit" / "weights.json").read_text())
    assert weights["weights"] == summary["weights"] and weights["subject"] == "s02"
    history = pd.read_csv(tmp_path / "fit" / "bilevel_history.csv")
    assert list(history["rmse_deg"]) == pytest.approx([e["loss"] for e in summary["bilevel_history"]])
    assert json.loads((tmp_path / "fit" / "fit.json").read_text())["rmse_deg_fitted"] == summary["rmse_deg_fitted"]


def test_the_notebook_runs_end_to_end() -> None:
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(REPO / "notebooks" / "learned_vs_hand_tuned.ipynb", as_version=4)
    options = {"method": "both", "max_solves": 4, "inner_iterations": 3, "final_iterations": 3,
               "reconstruction_iterations": 3}
    env = {"IOC_NOTEBOOK_SUBJECTS": "s02", "IOC_NOTEBOOK_OPTIONS": json.dumps(options)}
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(REPO)}}).execute()
    finally:
        for k, v in saved.items():
            os.environ.pop(k) if v is None else os.environ.__setitem__(k, v)
    printed = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert "1 fits (both)" in printed and "beat the hand-tuned ones on" in printed
