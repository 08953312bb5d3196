"""Files of `ioc fit --out`: the fitted weights, Table I rows and angles of reference, paper and fitted gaits."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from forward.weights import COST_NAMES, weight_columns
from ioc.storage.atomic import json_safe, write_directory
from ioc.outputs.figures import (ANGLE_PANEL, DEFAULT_FIGURE_FORMAT, Series, figure, phase_key, plot_panel, save_figure,
                                 style_handles)
from ioc.outputs.reference import FLOAT_FORMAT
from ioc.outputs.simulation import backend_label
from ioc.simulation.evaluation import cycle_percent
from ioc.study.fit import SubjectFit



def write_fit_outputs(fit: SubjectFit, summary: dict, out_dir: Path,
                      figure_format: str = DEFAULT_FIGURE_FORMAT) -> list[Path]:
    """weights.json, fit.json, table_i.csv, angles.csv, the search's history (bilevel or single-level), the figures
    and the 3D view (gait.html); all or none."""
    from ioc.outputs.viewer import write_gait_view

    curves = fit.curves()

    def fill(staging: Path) -> None:
        weights = {"subject": fit.subject, "trial": fit.trial, "method": fit.options.method,
                   "weights": fit.weights.as_dict()}
        (staging / "weights.json").write_text(json.dumps(weights, indent=2) + "\n")
        (staging / "fit.json").write_text(json.dumps(json_safe(summary), indent=2) + "\n")
        pd.DataFrame(summary["table_i"]).to_csv(staging / "table_i.csv", index=False, float_format=FLOAT_FORMAT)
        columns = {"cycle_percent": cycle_percent()}
        for name in curves["reference"]:
            for gait, angles in curves.items():
                columns[f"{name}_{gait}_deg"] = angles[name]
        pd.DataFrame(columns).to_csv(staging / "angles.csv", index=False, float_format=FLOAT_FORMAT)
        if "bilevel_history" in summary:
            rows = [{"solve": i + 1, "rmse_deg": e["loss"], "converged": e["converged"],
                     "iterations": e["iterations"], **weight_columns(e["weights"])}
                    for i, e in enumerate(summary["bilevel_history"])]
            pd.DataFrame(rows).to_csv(staging / "bilevel_history.csv", index=False, float_format=FLOAT_FORMAT)
        if "single_level_history" in summary:
            rows = [{"iteration": i + 1, "rmse_deg": e["loss"], "accepted": e["accepted"],
                     "fddp_iterations": e["fddp_iterations"], "fddp_converged": e["fddp_converged"],
                     "step_decades": e["step_decades"], **e["weights"]}
                    for i, e in enumerate(summary["single_level_history"])]
            pd.DataFrame(rows).to_csv(staging / "single_level_history.csv", index=False, float_format=FLOAT_FORMAT)
        angles_figure(curves, staging, "angles_reference_paper_fitted",
                      f"{fit.subject} {fit.trial}: reference, the paper's weights and the fitted weights "
                      f"({backend_label({}, fit.fitted)})", summary.get("phases"), figure_format)
        if is_per_phase(summary["weights"]):
            phase_weights_figure(summary, staging, figure_format)
        else:
            weights_figure(summary, staging, figure_format)
        write_gait_view(staging / "gait.html", fit.simulation.reference, fit.simulation.model, fit.fitted,
                        f"{fit.subject} {fit.trial}: reference and simulated with the fitted weights")

    return write_directory(out_dir, fill)


def write_trials_fit_outputs(summary: dict, out_dir: Path) -> list[Path]:
    """A fit over several trials: weights.json, fit.json and trials.csv (each trial's RMSE, fitted and paper)."""
    def fill(staging: Path) -> None:
        weights = {"subject": summary["subject"], "trials": summary["trials"], "method": summary["method"],
                   "weights": summary["weights"]}
        (staging / "weights.json").write_text(json.dumps(weights, indent=2) + "\n")
        (staging / "fit.json").write_text(json.dumps(json_safe(summary), indent=2) + "\n")
        rows = [{"trial": trial, "fitted_on": True, **scores} for trial, scores in summary["per_trial"].items()]
        if "test_trial" in summary:
            rows.append({"trial": summary["test_trial"], "fitted_on": False,
                         "rmse_deg_fitted": summary["rmse_deg_test_fitted"],
                         "rmse_deg_paper": summary["rmse_deg_test_paper"]})
        pd.DataFrame(rows).to_csv(staging / "trials.csv", index=False, float_format=FLOAT_FORMAT)

    return write_directory(out_dir, fill)


GAIT_STYLES = {"reference": ("reference (MoCap IK)", "--", 1.4), "paper": ("paper's weights", ":", 1.8),
               "fitted": ("fitted weights", "-", 2.0)}


def angles_figure(curves: dict[str, dict[str, np.ndarray]], folder: Path, stem: str, title: str,
                  phases: list[dict] | None = None, figure_format: str = DEFAULT_FIGURE_FORMAT) -> Path:
    """The pelvis, hip, knee and ankle angles of both sides: reference, paper's and fitted weights' gaits."""
    pct = cycle_percent()
    series = [Series(GAIT_STYLES[gait][0], pct, angles, *GAIT_STYLES[gait][1:]) for gait, angles in curves.items()]
    phases = phases or []
    with figure(12, 9.5) as fig:
        plot_panel(fig, ANGLE_PANEL, series, [(p["start_pct"], p["end_pct"]) for p in phases], "angle (deg)")
        phase_key(fig, [p["name"] for p in phases], style_handles(series))
        fig.suptitle(title)
        return save_figure(fig, folder, stem, figure_format)


def is_per_phase(weights: dict) -> bool:
    """Whether a summary's weights are one set per phase ({phase: {term: value}})."""
    return all(isinstance(v, dict) for v in weights.values())


def phase_weights_figure(summary: dict, folder: Path, figure_format: str = DEFAULT_FIGURE_FORMAT) -> Path:
    """Per-phase weights: each term's fitted value through the cycle's phases against the paper's (dashed)."""
    phases = list(summary["weights"])
    x = np.arange(len(phases))
    with figure(10, 4.5) as fig:
        ax = fig.subplots()
        for i, name in enumerate(COST_NAMES):
            colour = f"C{i}"
            ax.plot(x, [max(summary["weights"][p][name], 1e-12) for p in phases], "o-", color=colour, label=name)
            ax.axhline(summary["paper_weights"][name], color=colour, ls="--", lw=0.8)
        ax.set_yscale("log")
        ax.set_xticks(x, [f"{i + 1} {p.replace('_', ' ')}" for i, p in enumerate(phases)], rotation=25, ha="right")
        ax.set_ylabel("weight")
        ax.set_title(f"{summary['subject']}: weights per contact phase (dashed: the paper's)")
        ax.legend(fontsize=7, ncol=3)
        return save_figure(fig, folder, "weights", figure_format)


def weights_figure(summary: dict, folder: Path, figure_format: str = DEFAULT_FIGURE_FORMAT) -> Path:
    """The weights on a log scale: paper's, KKT's and the final fit's."""
    sets = {"paper": summary["paper_weights"], "fitted": summary["weights"]}
    if summary.get("kkt_weights"):
        sets = {"paper": sets["paper"], "KKT": summary["kkt_weights"], "fitted": sets["fitted"]}
    names = list(summary["weights"])
    x = np.arange(len(names))
    width = 0.8 / len(sets)
    with figure(9, 4) as fig:
        ax = fig.subplots()
        for i, (label, values) in enumerate(sets.items()):
            ax.bar(x + (i - (len(sets) - 1) / 2) * width, [max(values.get(n, 0.0), 1e-12) for n in names], width,
                   label=label)
        ax.set_yscale("log")
        ax.set_xticks(x, names, rotation=20)
        ax.set_ylabel("weight")
        ax.set_title(f"{summary['subject']}: the cost weights")
        ax.legend()
        return save_figure(fig, folder, "weights", figure_format)
