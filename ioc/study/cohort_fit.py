"""`ioc fit --cohort`: the weights of every subject side by side, their spread, fitted vs paper."""

from __future__ import annotations

import numpy as np
import pandas as pd

from forward.weights import COST_NAMES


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
