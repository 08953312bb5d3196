"""`ioc fit --cohort`: the weights of every subject side by side, their spread, fitted vs paper."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from forward.weights import COST_NAMES
from ioc.atomic import write_directory
from ioc.reference_outputs import FLOAT_FORMAT


def cohort_table(summaries: list[dict]) -> tuple[pd.DataFrame, dict]:
    """One row per subject (weights, RMSE and ROM difference, fitted and paper) and cohort statistics."""
    from scipy import stats

    rows = []
    for s in summaries:
        row = {"subject": s["subject"], "converged": s["converged"], **s["weights"],
               "rmse_deg_fitted": s["rmse_deg_fitted"], "rmse_deg_paper": s["rmse_deg_paper"],
               "mean_abs_rom_diff_fitted_deg": s["mean_abs_rom_diff_fitted_deg"],
               "mean_abs_rom_diff_paper_deg": s["mean_abs_rom_diff_paper_deg"], "n_solves": s["n_solves"],
               "fit_time_s": s["fit_time_s"]}
        if "test_trial" in s:
            row.update(rmse_deg_test_fitted=s["rmse_deg_test_fitted"], rmse_deg_test_paper=s["rmse_deg_test_paper"])
        rows.append(row)
    table = pd.DataFrame(rows)
    fitted, paper = table["rmse_deg_fitted"].to_numpy(), table["rmse_deg_paper"].to_numpy()
    out = {
        "mean_rmse_deg_fitted": float(fitted.mean()), "mean_rmse_deg_paper": float(paper.mean()),
        "rmse_reduction": float(1.0 - fitted.mean() / paper.mean()),
        "subjects_better_than_paper": int(np.sum(fitted < paper)),
        "mean_abs_rom_diff_fitted_deg": float(table["mean_abs_rom_diff_fitted_deg"].mean()),
        "mean_abs_rom_diff_paper_deg": float(table["mean_abs_rom_diff_paper_deg"].mean()),
        "rmse_paired_t_test_p": float(stats.ttest_rel(fitted, paper).pvalue) if len(table) >= 3 else None,
        # Weights span decades: their spread is that of log10(weight).
        "weights_geometric_mean": {n: float(10 ** np.log10(np.maximum(table[n], 1e-300)).mean()) for n in COST_NAMES},
        "weights_log10_sd": {n: float(np.log10(np.maximum(table[n], 1e-300)).std(ddof=1)) if len(table) > 1 else None
                             for n in COST_NAMES},
    }
    if "rmse_deg_test_fitted" in table:
        tf, tp = table["rmse_deg_test_fitted"].to_numpy(), table["rmse_deg_test_paper"].to_numpy()
        out.update(mean_rmse_deg_test_fitted=float(tf.mean()), mean_rmse_deg_test_paper=float(tp.mean()),
                   test_subjects_better_than_paper=int(np.sum(tf < tp)))
    return table, out


def write_cohort(summaries: list[dict], table: pd.DataFrame, stats: dict, out_dir: Path) -> list[Path]:
    """cohort.csv, cohort.json (every subject's summary) and the weights figure; all or none."""
    from ioc.fit import json_safe

    def fill(staging: Path) -> None:
        table.to_csv(staging / "cohort.csv", index=False, float_format=FLOAT_FORMAT)
        (staging / "cohort.json").write_text(json.dumps(json_safe({**stats, "subjects": summaries}), indent=2) + "\n")
        weights_by_subject_figure(table, summaries[0]["paper_weights"], staging / "weights_by_subject.png")

    return write_directory(out_dir, fill)


def weights_by_subject_figure(table: pd.DataFrame, paper: dict, path: Path) -> None:
    """Each subject's fitted weights (dots) against the paper's (bars), log scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.5))
    x = np.arange(len(COST_NAMES))
    ax.bar(x, [paper[n] for n in COST_NAMES], 0.6, color="0.85", label="paper")
    for i, row in table.iterrows():
        jitter = (i - (len(table) - 1) / 2) * 0.04
        ax.plot(x + jitter, [max(row[n], 1e-12) for n in COST_NAMES], "o", ms=4, label=row["subject"])
    ax.set_yscale("log")
    ax.set_xticks(x, COST_NAMES, rotation=20)
    ax.set_ylabel("weight")
    ax.set_title("fitted weights per subject")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
