"""The synthetic check's results as tidy tables and one figure: which weights each estimator recovers, case by case."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

METHODS = ("kkt", "bilevel", "single_level")
LABELS = {"kkt": "KKT", "bilevel": "bilevel", "single_level": "single-level"}
# The bars: an identifiable weight is recovered when within 5 % (KKT, single-level) or
# 10 % (bilevel, whose inner solves stop on a budget) of the truth.
TOLERANCE = {"kkt": 0.05, "bilevel": 0.10, "single_level": 0.05}


def weight_rows(reports: list[dict]) -> pd.DataFrame:
    """One row per case, weight and estimator: true and fitted values, relative error, identifiability and its cause."""
    rows = []
    for report in reports:
        for name, row in report["weights"].items():
            for method in METHODS:
                rows.append({"subject": report["subject"], "seed": report["seed"], "weight": name, "method": method,
                             "true": row["true"], "fitted": row[method],
                             "relative_error": row[f"{method}_relative_error"],
                             "identifiable": bool(row[f"{method}_identifiable"]),
                             "cause": row[f"{method}_cause"] or "",
                             "within_tolerance": row[f"{method}_relative_error"] <= TOLERANCE[method]})
    return pd.DataFrame(rows)


def case_rows(reports: list[dict]) -> pd.DataFrame:
    """One row per case: convergence, and per estimator its identifiable weights, their largest error and whether all are recovered."""
    rows = []
    for report in reports:
        row = {"subject": report["subject"], "seed": report["seed"], "converged": report["converged"],
               "polish": (report.get("polish") or {}).get("ipopt_status", "")}
        case = weight_rows([report])
        # The torque weight is held at the truth by every estimator: not a recovery.
        free = case[case.weight != "a5_torque"]
        for method in METHODS:
            mine = free[free.method == method]
            identified = mine[mine.identifiable]
            row[f"{method}_identifiable"] = len(identified)
            row[f"{method}_max_error_identifiable"] = float(identified.relative_error.max()) if len(identified) else 0.0
            row[f"{method}_recovered"] = bool(report["converged"] and identified.within_tolerance.all())
        row["fit_time_s"] = sum(report.get(f"{m}_fit_time_s", 0.0) for m in METHODS)
        row["code"] = report.get("code", "not recorded")
        rows.append(row)
    return pd.DataFrame(rows)


def text_table(cases: pd.DataFrame) -> str:
    """The cases as aligned text: per estimator, identifiable weights and the largest error among them."""
    head = f"  {'case':<12} {'converged':<10}" + "".join(f" {LABELS[m]:>22}" for m in METHODS)
    lines = [head, f"  {'':<12} {'':<10}" + "".join(f" {'identified, max err %':>22}" for _ in METHODS)]
    for r in cases.to_dict("records"):
        cells = "".join(f" {r[f'{m}_identifiable']:>5}/5 {100 * r[f'{m}_max_error_identifiable']:9.2f}"
                        f" {'ok' if r[f'{m}_recovered'] else 'MISS':>4}" for m in METHODS)
        lines.append(f"  {r['subject'] + ' seed ' + str(r['seed']):<12} {'yes' if r['converged'] else 'NO':<10}{cells}")
    passed = {m: int(cases[f"{m}_recovered"].sum()) for m in METHODS}
    lines.append("  recovered every identifiable weight: "
                 + ", ".join(f"{LABELS[m]} {passed[m]}/{len(cases)}" for m in METHODS)
                 + " (tolerance " + ", ".join(f"{LABELS[m]} {100 * TOLERANCE[m]:.0f} %" for m in METHODS) + ")")
    return "\n".join(lines)


def write_synthetic_outputs(reports: list[dict], out_dir: Path) -> list[Path]:
    """synthetic_cases.csv, synthetic_weights.csv, synthetic.json and synthetic_recovery.png; all or nothing."""
    import json

    from ioc.storage.atomic import json_safe, write_directory
    from ioc.outputs.reference import FLOAT_FORMAT

    def fill(staging: Path) -> None:
        case_rows(reports).to_csv(staging / "synthetic_cases.csv", index=False, float_format=FLOAT_FORMAT)
        weight_rows(reports).to_csv(staging / "synthetic_weights.csv", index=False, float_format=FLOAT_FORMAT)
        (staging / "synthetic.json").write_text(json.dumps(json_safe(reports), indent=2))
        recovery_figure(reports, staging / "synthetic_recovery.png")

    return write_directory(out_dir, fill)


def recovery_figure(reports: list[dict], path: Path) -> None:
    """Relative error of every fitted weight, per estimator (filled: identifiable; hollow: not), against its tolerance."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    weights = weight_rows(reports)
    weights = weights[weights.weight != "a5_torque"]
    names = list(dict.fromkeys(weights.weight))
    colours = {"kkt": "#1f6fb4", "bilevel": "#c0392b", "single_level": "#27ae60"}
    fig, axes = plt.subplots(1, len(METHODS), figsize=(4.2 * len(METHODS), 3.6), sharey=True)
    floor = 1e-8  # exact recoveries drawn on the axis's floor, not lost below it
    for ax, method in zip(axes, METHODS):
        mine = weights[weights.method == method]
        for k, name in enumerate(names):
            cell = mine[mine.weight == name]
            jitter = np.linspace(-0.25, 0.25, len(cell)) if len(cell) > 1 else np.zeros(len(cell))
            errors = np.maximum(cell.relative_error.to_numpy(float), floor)
            known = cell.identifiable.to_numpy(bool)
            ax.scatter(k + jitter[known], errors[known], s=22, color=colours[method])
            ax.scatter(k + jitter[~known], errors[~known], s=22, facecolors="none", edgecolors=colours[method])
        ax.axhline(TOLERANCE[method], color="0.3", ls="--", lw=1)
        ax.set_yscale("log")
        ax.set_xticks(range(len(names)), [n.split("_", 1)[0] for n in names])
        ax.set_title(f"{LABELS[method]} (tolerance {100 * TOLERANCE[method]:.0f} %)")
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("relative error of the fitted weight")
    fig.suptitle(f"Synthetic recovery, {len(reports)} cases (hollow: flagged not identifiable)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
