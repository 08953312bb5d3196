"""`ioc fit --cohort`'s files: the cohort table, every subject's summary, the weights figure."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from forward.weights import COST_NAMES
from ioc.storage.atomic import json_safe, write_directory
from ioc.outputs.figures import DEFAULT_FIGURE_FORMAT, figure, save_figure
from ioc.outputs.reference import FLOAT_FORMAT


def write_cohort(summaries: list[dict], table: pd.DataFrame, stats: dict, out_dir: Path,
                 figure_format: str = DEFAULT_FIGURE_FORMAT) -> list[Path]:
    """cohort.csv / .md / .json (every subject's summary), the weights and RMSE figures, each subject's
    angles; all or none."""
    from ioc.outputs.fit import angles_figure
    from ioc.study.cohort_fit import fitted_subjects

    def fill(staging: Path) -> None:
        table.to_csv(staging / "cohort.csv", index=False, float_format=FLOAT_FORMAT)
        (staging / "cohort.md").write_text(cohort_markdown(table, stats))
        (staging / "cohort.json").write_text(json.dumps(json_safe({**stats, "subjects": summaries}), indent=2) + "\n")
        fitted = [s for s in summaries if "error" not in s]
        if all(n in table for n in COST_NAMES):  # one set per subject (per-phase weights are in cohort.csv)
            weights_by_subject_figure(fitted_subjects(table), fitted[0]["paper_weights"], staging, figure_format)
        rmse_by_subject_figure(table, staging, figure_format)
        (staging / "subjects").mkdir()
        for s in fitted:
            curves = {gait: {n: np.asarray(a) for n, a in angles.items()} for gait, angles in s["curves"].items()}
            angles_figure(curves, staging / "subjects", f"{s['subject']}_angles",
                          f"{s['subject']} {s['trial']}: RMSE fitted {s['rmse_deg_fitted']:.1f} deg, "
                          f"paper {s['rmse_deg_paper']:.1f} deg", s.get("phases"), figure_format)

    return write_directory(out_dir, fill)


def cohort_markdown(table: pd.DataFrame, stats: dict) -> str:
    """The cohort table and its paired tests as Markdown."""
    columns = [c for c in ("subject", "rmse_deg_fitted", "rmse_deg_paper", "mean_abs_rom_diff_fitted_deg",
                           "mean_abs_rom_diff_paper_deg", "rmse_deg_test_fitted", "rmse_deg_test_paper", *COST_NAMES)
               if c in table]
    lines = ["# Fitted against the paper's weights", "", table[columns].to_markdown(index=False, floatfmt=".3g"), ""]
    for label, key in (("angle RMSE", "rmse_paired_t_test_p"), ("mean |ROM difference|", "rom_paired_t_test_p"),
                       ("test-trial angle RMSE", "test_rmse_paired_t_test_p")):
        if stats.get(key) is not None:
            lines.append(f"- {label}: paired t-test p = {stats[key]:.3g}")
    lines += [f"- {subject}: no result ({reason})" for subject, reason in stats.get("failed", {}).items()]
    return "\n".join(lines) + "\n"


def rmse_by_subject_figure(table: pd.DataFrame, folder: Path, figure_format: str = DEFAULT_FIGURE_FORMAT) -> Path:
    """Each subject's angle RMSE with the paper's weights and with its own, on the fitted and the test trial."""
    from ioc.study.cohort_fit import fitted_subjects

    fitted = fitted_subjects(table)
    panels = [("fitted trial", "rmse_deg_paper", "rmse_deg_fitted")]
    if "rmse_deg_test_fitted" in fitted:
        panels.append(("test trial (never seen by the fit)", "rmse_deg_test_paper", "rmse_deg_test_fitted"))
    with figure(5.5 * len(panels), 4.5) as fig:
        axes = fig.subplots(1, len(panels), squeeze=False, sharey=True)
        for ax, (title, paper, own) in zip(axes[0], panels):
            for row in fitted.itertuples():
                before, after = getattr(row, paper), getattr(row, own)
                ax.plot([0, 1], [before, after], "-o", color="tab:green" if after < before else "tab:red", ms=4)
                ax.annotate(row.subject, (1.03, after), fontsize=7, va="center")
            ax.set_xticks([0, 1], ["paper's weights", "fitted weights"])
            ax.set_xlim(-0.2, 1.3)
            ax.set_title(title)
        axes[0, 0].set_ylabel("angle RMSE against the MoCap (deg)")
        fig.suptitle("green: the fitted weights do better, red: worse")
        return save_figure(fig, folder, "rmse_by_subject", figure_format)


def weights_by_subject_figure(table: pd.DataFrame, paper: dict, folder: Path,
                              figure_format: str = DEFAULT_FIGURE_FORMAT) -> Path:
    """Each subject's fitted weights (dots) against the paper's (bars), log scale."""
    with figure(9, 4.5) as fig:
        ax = fig.subplots()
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
        return save_figure(fig, folder, "weights_by_subject", figure_format)
