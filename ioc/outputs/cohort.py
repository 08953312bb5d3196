"""`ioc fit --cohort`'s files: the cohort table, every subject's summary, the weights figure."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from forward.weights import COST_NAMES
from ioc.storage.atomic import json_safe, write_directory
from ioc.outputs.reference import FLOAT_FORMAT


def write_cohort(summaries: list[dict], table: pd.DataFrame, stats: dict, out_dir: Path) -> list[Path]:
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
            weights_by_subject_figure(fitted_subjects(table), fitted[0]["paper_weights"],
                                      staging / "weights_by_subject.png")
        rmse_by_subject_figure(table, staging / "rmse_by_subject.png")
        (staging / "subjects").mkdir()
        for s in fitted:
            curves = {gait: {n: np.asarray(a) for n, a in angles.items()} for gait, angles in s["curves"].items()}
            angles_figure(curves, staging / "subjects" / f"{s['subject']}_angles.png",
                          f"{s['subject']} {s['trial']}: RMSE fitted {s['rmse_deg_fitted']:.1f} deg, "
                          f"paper {s['rmse_deg_paper']:.1f} deg")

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


def rmse_by_subject_figure(table: pd.DataFrame, path: Path) -> None:
    """Each subject's angle RMSE with the paper's weights and with its own, on the fitted and the test trial."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ioc.study.cohort_fit import fitted_subjects

    fitted = fitted_subjects(table)
    panels = [("fitted trial", "rmse_deg_paper", "rmse_deg_fitted")]
    if "rmse_deg_test_fitted" in fitted:
        panels.append(("test trial (never seen by the fit)", "rmse_deg_test_paper", "rmse_deg_test_fitted"))
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4.5), squeeze=False, sharey=True)
    for ax, (title, paper, own) in zip(axes[0], panels):
        for row in fitted.itertuples():
            before, after = getattr(row, paper), getattr(row, own)
            ax.plot([0, 1], [before, after], "-o", color="tab:green" if after < before else "tab:red", ms=4)
            ax.annotate(row.subject, (1.03, after), fontsize=7, va="center")
        ax.set_xticks([0, 1], ["paper's weights", "fitted weights"])
        ax.set_xlim(-0.2, 1.3)
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("angle RMSE against the MoCap (deg)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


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
