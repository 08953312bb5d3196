"""`ioc report`'s files: Table I as CSV and Markdown, every subject's checks, the mean ± SD curves."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from ioc.study.table_i import subject_row


def markdown_table(table: pd.DataFrame) -> str:
    """Table I as Markdown, as the paper lays it out (mean ± SD)."""
    lines = ["| rotation | simulation (deg) | reference (deg) | difference (deg) | paired t-test p | Shapiro-Wilk p |",
             "| --- | --- | --- | --- | --- | --- |"]
    for r in table.itertuples():
        lines.append(f"| {r.rotation} | {r.sim_mean_deg:.1f} ± {r.sim_sd_deg:.1f} | {r.ref_mean_deg:.1f} ± "
                     f"{r.ref_sd_deg:.1f} | {r.diff_mean_deg:+.1f} | {r.t_test_p:.3f} | {r.shapiro_p:.3f} |")
    return "\n".join(lines) + "\n"


def write_report(reports: list[dict], table: pd.DataFrame, summary: dict, out_dir: Path,
                 figure_format: str = "png") -> list[Path]:
    """table_i.csv, table_i.md, subjects.csv, report.json and the mean ± SD curves figure; all or nothing."""
    from ioc.storage.atomic import json_safe, write_directory
    from ioc.outputs.reference import FLOAT_FORMAT

    def fill(staging: Path) -> None:
        table.to_csv(staging / "table_i.csv", index=False, float_format=FLOAT_FORMAT)
        (staging / "table_i.md").write_text(f"# {summary['title']}\n\n" + markdown_table(table))
        pd.DataFrame([subject_row(r) for r in reports]).to_csv(staging / "subjects.csv", index=False,
                                                               float_format=FLOAT_FORMAT)
        (staging / "report.json").write_text(json.dumps(json_safe(summary), indent=2) + "\n")
        _curves_figure(reports, staging, summary["title"], figure_format)

    return write_directory(out_dir, fill)


def _curves_figure(reports: list[dict], folder: Path, title: str, figure_format: str) -> Path:
    """The cohort's mean ± SD angles, simulated against the reference, with the subjects' mean phases."""
    from ioc.outputs.figures import ANGLE_PANEL, Series, figure, phase_key, plot_panel, save_figure, style_handles
    from ioc.simulation.evaluation import cycle_percent

    pct = cycle_percent()
    reports, mirrored = _on_one_lead_foot(reports)
    names = list(reports[0]["curves"])
    series = []
    # The reference's spread is the band a simulation is judged against; the simulation is its mean.
    for key, label, style, width in (("ref", "reference, mean ± SD", "--", 1.4), ("sim", "simulation, mean", "-", 2.0)):
        curves = {n: np.array([r["curves"][n][key] for r in reports]) for n in names}
        series.append(Series(f"{label} over {len(reports)}", pct, {n: c.mean(axis=0) for n, c in curves.items()},
                             style, width, band={n: c.std(axis=0) for n, c in curves.items()} if key == "ref" else None))
    phases = reports[0].get("phases") or []
    spans = [(float(np.mean([r["phases"][i]["start_pct"] for r in reports])),
              float(np.mean([r["phases"][i]["end_pct"] for r in reports]))) for i in range(len(phases))]
    with figure(12, 9.5) as fig:
        plot_panel(fig, ANGLE_PANEL, series, spans, "angle (deg)")
        phase_key(fig, [p["name"] for p in phases], style_handles(series))
        flipped = f"; mirrored to start on the same foot: {', '.join(mirrored)}" if mirrored else ""
        fig.suptitle(f"{title} (Crocoddyl FDDP); phases: the subjects' mean{flipped}")
        return save_figure(fig, folder, "mean_sd_curves", figure_format)


def _on_one_lead_foot(reports: list[dict]) -> tuple[list[dict], list[str]]:
    """The reports with every cycle on the first one's leading foot (others mirrored), and who was mirrored."""
    from ioc.simulation.sides import lead_foot, mirrored

    first, out, flipped = lead_foot(reports[0].get("phases") or []), [], []
    for r in reports:
        if lead_foot(r.get("phases") or []) == first:
            out.append(r)
            continue
        by_key = {key: mirrored({n: pair[key] for n, pair in r["curves"].items()}) for key in ("sim", "ref")}
        # Its phases are the same events of the other foot: their spans stay as they are.
        out.append({**r, "curves": {n: {key: by_key[key][n] for key in by_key} for n in by_key["sim"]}})
        flipped.append(r.get("subject", "?"))
    return out, flipped
