"""Files of `ioc fit --out`: the fitted weights, Table I rows and angles of reference, paper and fitted gaits."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from forward.weights import COST_NAMES, weight_columns
from ioc.storage.atomic import json_safe, write_directory
from ioc.outputs.reference import FLOAT_FORMAT, SAGITTAL, SIDES
from ioc.simulation.evaluation import cycle_percent
from ioc.study.fit import SubjectFit

COLOURS = {"reference": "0.25", "paper": "#c0392b", "fitted": "#1f6fb4"}


def write_fit_outputs(fit: SubjectFit, summary: dict, out_dir: Path) -> list[Path]:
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
        angles_figure(curves, staging / "angles_reference_paper_fitted.png",
                      f"{fit.subject} {fit.trial}: reference, paper weights and fitted weights")
        if is_per_phase(summary["weights"]):
            phase_weights_figure(summary, staging / "weights.png")
        else:
            weights_figure(summary, staging / "weights.png")
        write_gait_view(staging / "gait.html", fit.simulation.reference, fit.simulation.model, fit.fitted,
                        f"{fit.subject} {fit.trial}: reference and simulated with the fitted weights")

    return write_directory(out_dir, fill)


def angles_figure(curves: dict[str, dict[str, np.ndarray]], path: Path, title: str) -> None:
    """Hip, knee and ankle sagittal angles, both sides: reference vs paper vs fitted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pct = cycle_percent()
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    for row, side in enumerate(SIDES):
        for col, (label, pattern) in enumerate(SAGITTAL):
            name = pattern.format(s=side[0])
            ax = axes[row, col]
            for gait, angles in curves.items():
                ax.plot(pct, angles[name], color=COLOURS[gait], lw=2.2 if gait == "reference" else 1.6,
                        ls="-" if gait != "paper" else "--", label=gait)
            ax.set_title(f"{side} {label.lower()}")
            ax.set_ylabel("deg")
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("gait cycle (%)")
        ax.set_xlim(0, 100)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def is_per_phase(weights: dict) -> bool:
    """Whether a summary's weights are one set per phase ({phase: {term: value}})."""
    return all(isinstance(v, dict) for v in weights.values())


def phase_weights_figure(summary: dict, path: Path) -> None:
    """Per-phase weights: each term's fitted value through the cycle's phases against the paper's (dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    phases = list(summary["weights"])
    x = np.arange(len(phases))
    fig, ax = plt.subplots(figsize=(10, 4.5))
    for i, name in enumerate(COST_NAMES):
        colour = f"C{i}"
        ax.plot(x, [max(summary["weights"][p][name], 1e-12) for p in phases], "o-", color=colour, label=name)
        ax.axhline(summary["paper_weights"][name], color=colour, ls="--", lw=0.8)
    ax.set_yscale("log")
    ax.set_xticks(x, phases, rotation=25, ha="right")
    ax.set_ylabel("weight")
    ax.set_title(f"{summary['subject']}: weights per contact phase (dashed: the paper's)")
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def weights_figure(summary: dict, path: Path) -> None:
    """The six weights on a log scale: paper's, KKT's and the final fit's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sets = {"paper": summary["paper_weights"], "fitted": summary["weights"]}
    if summary.get("kkt_weights"):
        sets = {"paper": sets["paper"], "KKT": summary["kkt_weights"], "fitted": sets["fitted"]}
    names = list(summary["weights"])
    x = np.arange(len(names))
    width = 0.8 / len(sets)
    fig, ax = plt.subplots(figsize=(9, 4))
    for i, (label, values) in enumerate(sets.items()):
        ax.bar(x + (i - (len(sets) - 1) / 2) * width, [max(values[n], 1e-12) for n in names], width, label=label)
    ax.set_yscale("log")
    ax.set_xticks(x, names, rotation=20)
    ax.set_ylabel("weight")
    ax.set_title(f"{summary['subject']}: weights of the six costs")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
