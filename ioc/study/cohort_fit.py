"""`ioc fit --cohort`: the weights of every subject side by side, their spread, fitted vs paper."""

from __future__ import annotations

import numpy as np
import pandas as pd

from forward.weights import COST_NAMES, LIBRARY_NAMES, weight_columns


def fitted_subjects(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of the cohort table that have a fit (not those of a subject that failed before one)."""
    return table[table["rmse_deg_fitted"].notna()] if "rmse_deg_fitted" in table else table.iloc[:0]


def cohort_table(summaries: list[dict]) -> tuple[pd.DataFrame, dict]:
    """One row per subject (weights, RMSE and ROM difference, fitted and paper; or why it has none)
    and the statistics of the subjects that were fitted."""
    from scipy import stats

    rows = []
    for s in summaries:
        if "error" in s:
            rows.append({"subject": s["subject"], "converged": False, "reason": s["error"]})
            continue
        row = {"subject": s["subject"], "converged": s["converged"], "reason": s["reason"], **weight_columns(s["weights"]),
               "rmse_deg_fitted": s["rmse_deg_fitted"], "rmse_deg_paper": s["rmse_deg_paper"],
               "mean_abs_rom_diff_fitted_deg": s["mean_abs_rom_diff_fitted_deg"],
               "mean_abs_rom_diff_paper_deg": s["mean_abs_rom_diff_paper_deg"], "n_solves": s["n_solves"],
               "fit_time_s": s["fit_time_s"], "contacts": s.get("contacts"), "model": s.get("model", "human"),
               "kkt_residual": s.get("kkt_residual")}
        if "test_trial" in s:
            row.update(rmse_deg_test_fitted=s["rmse_deg_test_fitted"], rmse_deg_test_paper=s["rmse_deg_test_paper"])
        rows.append(row)
    table = pd.DataFrame(rows)
    fitted_rows = fitted_subjects(table)
    out = {"n_subjects": len(table), "n_fitted": len(fitted_rows), "n_converged": int(table["converged"].sum()),
           "failed": {r.subject: r.reason for r in table.itertuples() if not r.converged}}
    if fitted_rows.empty:
        return table, out

    def paired(fitted_column: str, paper_column: str, name: str) -> dict:
        fitted, paper = fitted_rows[fitted_column].to_numpy(), fitted_rows[paper_column].to_numpy()
        return {f"mean_{name}_fitted": float(fitted.mean()), f"mean_{name}_paper": float(paper.mean()),
                f"subjects_{name}_better_than_paper": int(np.sum(fitted < paper)),
                f"{name}_paired_t_test_p": float(stats.ttest_rel(fitted, paper).pvalue) if len(fitted) >= 3 else None}

    # The weight columns: a1..a6, or "<phase>/<term>" for weights per phase.
    weights = [c for c in table if c.rsplit("/", 1)[-1] in COST_NAMES + LIBRARY_NAMES]
    rmse = paired("rmse_deg_fitted", "rmse_deg_paper", "rmse_deg")
    rom = paired("mean_abs_rom_diff_fitted_deg", "mean_abs_rom_diff_paper_deg", "abs_rom_diff_deg")
    out.update({
        "mean_rmse_deg_fitted": rmse["mean_rmse_deg_fitted"], "mean_rmse_deg_paper": rmse["mean_rmse_deg_paper"],
        "rmse_reduction": float(1.0 - rmse["mean_rmse_deg_fitted"] / rmse["mean_rmse_deg_paper"]),
        "subjects_better_than_paper": rmse["subjects_rmse_deg_better_than_paper"],
        "rmse_paired_t_test_p": rmse["rmse_deg_paired_t_test_p"],
        "mean_abs_rom_diff_fitted_deg": rom["mean_abs_rom_diff_deg_fitted"],
        "mean_abs_rom_diff_paper_deg": rom["mean_abs_rom_diff_deg_paper"],
        "subjects_rom_better_than_paper": rom["subjects_abs_rom_diff_deg_better_than_paper"],
        "rom_paired_t_test_p": rom["abs_rom_diff_deg_paired_t_test_p"],
        # Weights span decades: their spread is that of log10(weight).
        "weights_geometric_mean": {n: float(10 ** np.log10(np.maximum(fitted_rows[n], 1e-300)).mean())
                                   for n in weights},
        "weights_log10_sd": {n: float(np.log10(np.maximum(fitted_rows[n], 1e-300)).std(ddof=1))
                             if len(fitted_rows) > 1 else None for n in weights},
    })
    if "rmse_deg_test_fitted" in fitted_rows:
        test = paired("rmse_deg_test_fitted", "rmse_deg_test_paper", "rmse_deg_test")
        out.update(mean_rmse_deg_test_fitted=test["mean_rmse_deg_test_fitted"],
                   mean_rmse_deg_test_paper=test["mean_rmse_deg_test_paper"],
                   test_subjects_better_than_paper=test["subjects_rmse_deg_test_better_than_paper"],
                   test_rmse_paired_t_test_p=test["rmse_deg_test_paired_t_test_p"])
    return table, out
