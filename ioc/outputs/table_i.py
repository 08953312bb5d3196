"""`ioc report`'s files: Table I as CSV and Markdown, every subject's checks, the mean ± SD curves."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from ioc.study.table_i import CURVES, subject_row


def markdown_table(table: pd.DataFrame) -> str:
    """Table I as Markdown, as the paper lays it out (mean ± SD)."""
    lines = ["| rotation | simulation (deg) | reference (deg) | difference (deg) | paired t-test p | Shapiro-Wilk p |",
             "| --- | --- | --- | --- | --- | --- |"]
    for r in table.itertuples():
        lines.append(f"| {r.rotation} | {r.sim_mean_deg:.1f} ± {r.sim_sd_deg:.1f} | {r.ref_mean_deg:.1f} ± "
                     f"{r.ref_sd_deg:.1f} | {r.diff_mean_deg:+.1f} | {r.t_test_p:.3f} | {r.shapiro_p:.3f} |")
    return "\n".join(lines) + "\n"


def write_report(reports: list[dict], table: pd.DataFrame, summary: dict, out_dir: Path) -> list[Path]:
    """table_i.csv, table_i.md, subjects.csv, report.json and the mean ± SD curves figure; all or nothing."""
    from ioc.storage.atomic import json_safe, write_directory
    from ioc.outputs.reference import FLOAT_FORMAT

    def fill(staging: Path) -> None:
        table.to_csv(staging / "table_i.csv", index=False, float_format=FLOAT_FORMAT)
        (staging / "table_i.md").write_text(f"# {summary['title']}\n\n" + markdown_table(table))
        pd.DataFrame([subject_row(r) for r in reports]).to_csv(staging / "subjects.csv", index=False,
                                                               float_format=FLOAT_FORMAT)
        (staging / "report.json").write_text(json.dumps(json_safe(summary), indent=2) + "\n")
        _curves_figure(reports, staging / "mean_sd_curves.png", summary["title"])

    return write_directory(out_dir, fill)


def _curves_figure(reports: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ioc.simulation.evaluation import cycle_percent

    pct = cycle_percent()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for ax, name in zip(axes, CURVES):
        for key, colour, label in (("ref", "0.3", "reference"), ("sim", "#1f6fb4", "simulation")):
            curves = np.array([r["curves"][name][key] for r in reports])
            mean, sd = curves.mean(axis=0), curves.std(axis=0)
            ax.fill_between(pct, mean - sd, mean + sd, color=colour, alpha=0.2, lw=0)
            ax.plot(pct, mean, color=colour, lw=2, label=f"{label} (mean ± SD)")
        ax.set_title(name.replace("_", " "))
        ax.set_xlabel("gait cycle (%)")
        ax.set_ylabel("angle (deg)")
        ax.set_xlim(0, 100)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
