"""`ioc criteria`'s files: the criteria table, the leave-one-subject-out predictions, the figure."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from forward.criteria import CRITERIA
from ioc.outputs.figures import DEFAULT_FIGURE_FORMAT, figure, save_figure
from ioc.outputs.reference import FLOAT_FORMAT
from ioc.storage.atomic import json_safe, write_directory


def write_criteria(table: pd.DataFrame, stats: dict, loso: list[dict], library_fits: list[dict],
                   out_dir: Path, figure_format: str = DEFAULT_FIGURE_FORMAT) -> list[Path]:
    """criteria.csv / .md / .json, loso.csv and the criteria figure; all or none."""
    def fill(staging: Path) -> None:
        table.to_csv(staging / "criteria.csv", index=False, float_format=FLOAT_FORMAT)
        pd.DataFrame(loso).to_csv(staging / "loso.csv", index=False, float_format=FLOAT_FORMAT)
        (staging / "criteria.md").write_text(criteria_markdown(table, stats))
        (staging / "criteria.json").write_text(json.dumps(json_safe({**stats, "criteria": table.to_dict(orient="records"),
                                                                     "loso": loso}), indent=2) + "\n")
        criteria_figure(table, library_fits, staging, figure_format)

    return write_directory(out_dir, fill)


def criteria_markdown(table: pd.DataFrame, stats: dict) -> str:
    """The table and the cohort's summary as Markdown."""
    shown = table.assign(definition=[CRITERIA[n].definition for n in table["criterion"]])
    columns = ["criterion", "selected_subjects", "median_weight", "weight_q1", "weight_q3", "kkt_residual_median",
               "kkt_residual_median_without", "loso_rmse_without_deg", "loso_rmse_change_deg"]
    n = stats["subjects"]
    lines = [
        f"# The library of criteria over {n} subjects", "",
        shown[columns].to_markdown(index=False, floatfmt=".3g"), "",
        f"- angle RMSE of the 12 Table I rotations, mean over the {n}: fitted with the library "
        f"{stats['mean_rmse_deg_fitted']:.2f} deg, the paper's weights {stats['mean_rmse_deg_paper']:.2f} deg "
        f"({100 * stats['rmse_reduction_vs_paper']:.1f} % below; lower on {stats['fitted_better_than_paper']}/{n})",
        f"- fast trials, never seen by the fits: fitted {stats['mean_rmse_deg_test_fitted']:.2f} deg, paper "
        f"{stats['mean_rmse_deg_test_paper']:.2f} deg (better on {stats['test_better_than_paper']}/"
        f"{stats['test_subjects']})",
        f"- leave one subject out (the other subjects' geometric mean weights): {stats['loso_rmse_deg']:.2f} deg, "
        f"paper {stats['loso_rmse_deg_paper']:.2f} deg (better on {stats['loso_better_than_paper']}/"
        f"{stats['loso_subjects']})",
    ]
    if stats.get("kkt_residual_median_library") is not None:
        lines.append(f"- KKT relative residual, median: with the library {stats['kkt_residual_median_library']:.3f}, "
                     f"the six alone {stats['kkt_residual_median_six']:.3f} (lower on {stats['kkt_library_lower_on']})")
    if stats.get("kkt_residual_median_selected") is not None:
        lines.append(f"- KKT relative residual with the six and the criteria each fit selected, median "
                     f"{stats['kkt_residual_median_selected']:.3f} (lower than the six alone on "
                     f"{stats['kkt_selected_lower_on']}/{stats['kkt_selected_subjects']})")
    lines.append("- selected: a fitted weight of at least 1e-3 of a typical paper term; the removal is "
                 "cross-validated for the (at most three) most selected of those selected on a third of the subjects "
                 f"at least: {', '.join(stats['assessed']) or 'none'}")
    return "\n".join(lines) + "\n"


def criteria_figure(table: pd.DataFrame, library_fits: list[dict], folder: Path,
                    figure_format: str = DEFAULT_FIGURE_FORMAT) -> Path:
    """On how many subjects each criterion is kept, and its fitted weights subject by subject."""
    with figure(11, 4) as fig:
        _criteria_axes(fig, table, library_fits)
        return save_figure(fig, folder, "criteria", figure_format)


def _criteria_axes(fig, table: pd.DataFrame, library_fits: list[dict]) -> None:
    """The two panels of the criteria figure."""
    names = list(table["criterion"])
    count, spread = fig.subplots(1, 2)
    count.barh(names, table["selected_subjects"], color="tab:blue")
    count.set_xlabel(f"subjects whose fit keeps it (of {len(library_fits)})")
    count.invert_yaxis()
    for i, name in enumerate(names):
        values = np.array([f["weights"].get(name, 0.0) for f in library_fits])
        kept = values >= 1e-3
        jitter = np.linspace(-0.2, 0.2, len(values))
        spread.plot(np.log10(np.maximum(values[kept], 1e-3)), i + jitter[kept], "o", ms=4, color="tab:blue")
        spread.plot(np.full((~kept).sum(), -3.0), i + jitter[~kept], "x", ms=4, color="0.6")
    spread.set_yticks(range(len(names)), names)
    spread.invert_yaxis()
    spread.set_xlabel("log10 weight (0: a typical paper term; x: left out)")
    fig.suptitle("The library's criteria, fitted subject by subject")
