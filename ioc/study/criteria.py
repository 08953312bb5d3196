"""The library of candidate criteria in a fit: which the KKT fit proposes, what each adds to it, and the
cohort's table of them (`ioc criteria`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from forward.weights import LIBRARY_NAMES, PhaseWeights, Weights

if TYPE_CHECKING:
    from ioc.estimators.kkt import KKTResidualIOC

PROPOSE_AT_LEAST = 1e-3  # a library weight the KKT fit proposes, in typical paper terms (forward.criteria)
LOSO_FLOOR = 1e-6  # a library weight at 0 in a geometric mean, in typical paper terms


def proposed_weights(kkt: KKTResidualIOC, library: tuple[str, ...]) -> tuple[Weights, tuple[str, ...]]:
    """The KKT weights with the library criteria it does not propose at exactly 0, and those it proposes.

    Proposed: selected by the KKT fit (identified, or set apart from 0 by the data: `KKTResidualIOC`)
    at PROPOSE_AT_LEAST of a typical paper term at least (their scale makes that 1) in some phase; on
    an exact synthetic gait the criteria switched off come out at 2e-6 to 1e-5, the solver's tolerance.
    """
    left_out = {n.rsplit("/", 1)[-1] for n in kkt.unidentifiable_}
    proposed = tuple(n for n in kept_criteria(kkt.weights_, library) if n not in left_out)
    dropped = {n: 0.0 for n in library if n not in proposed}
    if isinstance(kkt.weights_, PhaseWeights):
        sets = kkt.weights_.weights
        return PhaseWeights(kkt.weights_.phases, tuple(w.with_criteria(dropped) for w in sets)), proposed
    return kkt.weights_.with_criteria(dropped), proposed


def kkt_residuals_without(kkt: KKTResidualIOC, library: tuple[str, ...]) -> dict[str, float]:
    """The KKT fit's relative residual on the same conditions with each library criterion left out (held at 0),
    and with all of them ("library": the paper's six alone)."""
    out = {}
    for left_out in ("library", *library):
        out[left_out] = kkt_residual_dropping(kkt, library if left_out == "library" else (left_out,))
    return out


def kkt_residual_dropping(kkt: KKTResidualIOC, dropped: tuple[str, ...]) -> float:
    """The KKT fit's relative residual refitted on the same conditions with the `dropped` criteria held at 0."""
    from ioc.estimators.kkt import KKTResidualIOC

    st = kkt.stationarity_
    free = tuple(n for n in st.names if n not in dropped)
    refit = KKTResidualIOC(start=kkt.start, free=free, normalise=kkt.normalise, barriers=kkt.barriers,
                           max_relative_error=kkt.max_relative_error, weights_per=kkt.weights_per)
    return refit.fit_stationarity(st).residual_


def kept_criteria(weights: Weights, library: tuple[str, ...]) -> tuple[str, ...]:
    """The library criteria a fit's weights keep (`selected` in some phase)."""
    sets = weights.weights if isinstance(weights, PhaseWeights) else (weights,)
    return tuple(n for n in library if any(selected(w.as_dict(), n) for w in sets))


def selected(weights: dict[str, float], name: str) -> bool:
    """Whether a fit keeps a library criterion: its weight at PROPOSE_AT_LEAST of a typical paper term."""
    return weights.get(name, 0.0) >= PROPOSE_AT_LEAST


def loso_weights(fits: list[dict], left_out: str, without: str | None = None) -> dict[str, float]:
    """The geometric mean of the other subjects' fitted weights (one set each), `without` a criterion (at 0).

    A weight at 0 (a criterion a fit leaves out) enters at LOSO_FLOOR of a typical paper term for a
    library criterion, 1e-8 of the paper's weight for one of the six: a geometric mean has no zero.
    """
    others = [f for f in fits if f["subject"] != left_out]
    out = {}
    for name in others[0]["weights"]:
        floor = LOSO_FLOOR if name in LIBRARY_NAMES else 1e-8 * others[0]["paper_weights"][name]
        values = np.maximum([f["weights"][name] for f in others], floor)
        out[name] = float(np.exp(np.mean(np.log(values))))
    if without is not None:
        out[without] = 0.0
    return out


def loso_tasks(fits: list[dict], assessed: tuple[str, ...],
               most: int = 3) -> list[tuple[str, ...]]:
    """(subject, variant, weights as JSON) of every leave-one-subject-out prediction: with the others' weights,
    and without each assessed criterion (the `most` kept by the most fits)."""
    import json

    tasks = []
    for fit in fits:
        subject = fit["subject"]
        variants = {"library": loso_weights(fits, subject)}
        variants.update({f"without {n}": loso_weights(fits, subject, n) for n in assessed[:most]})
        tasks += [(subject, variant, json.dumps(w, sort_keys=True)) for variant, w in variants.items()]
    return tasks


def loso_prediction(subject_id: str, variant: str, weights_json: str, trial: str = "normal") -> dict:
    """One leave-one-subject-out prediction (a Dask task): the subject's gait with those weights, its RMSE."""
    import json

    from forward.weights import CostWeights
    from ioc.errors import IocError
    from ioc.simulation.simulate import build_simulation, cached_solve

    try:
        weights = CostWeights.from_dict(json.loads(weights_json))
        library = tuple(n for n in weights.names if n in LIBRARY_NAMES)
        sim = build_simulation(subject_id, trial, weights, nthreads=1, criteria=library)
        solution = cached_solve(sim, weights)
    except IocError as exc:
        return {"subject": subject_id, "variant": variant, "converged": False, "error": str(exc)}
    return {"subject": subject_id, "variant": variant, "converged": bool(solution.converged),
            "rmse_deg": sim.report(solution)["rmse_deg"]}


def criteria_table(fits: list[dict], loso: list[dict], assessed: tuple[str, ...]) -> tuple[pd.DataFrame, dict]:
    """Per library criterion over the cohort's fits (`--criteria all`): on how many it is kept, its median
    weight and quartiles, the KKT residual with and without it, the leave-one-subject-out RMSE without it;
    and the cohort's summary against the paper's weights."""
    by_variant: dict[str, dict[str, float]] = {}
    for row in loso:
        if row.get("converged"):
            by_variant.setdefault(row["variant"], {})[row["subject"]] = row["rmse_deg"]
    predicted = by_variant.get("library", {})
    paper = {f["subject"]: f["rmse_deg_paper"] for f in fits}
    with_kkt = [f for f in fits if f.get("kkt_residuals_without")]
    rows = []
    for name in LIBRARY_NAMES:
        weights = np.array([f["weights"].get(name, 0.0) for f in fits])
        row = {"criterion": name, "selected_subjects": sum(selected(f["weights"], name) for f in fits),
               "subjects": len(fits), "median_weight": float(np.median(weights)),
               "weight_q1": float(np.quantile(weights, 0.25)), "weight_q3": float(np.quantile(weights, 0.75)),
               "kkt_residual_median": float(np.median([f["kkt_residual"] for f in with_kkt])) if with_kkt else np.nan,
               "kkt_residual_median_without": (float(np.median([f["kkt_residuals_without"][name] for f in with_kkt]))
                                               if with_kkt else np.nan),
               "loso_rmse_without_deg": np.nan, "loso_rmse_change_deg": np.nan}
        without = by_variant.get(f"without {name}", {})
        common = sorted(set(predicted) & set(without))
        if common:
            row["loso_rmse_without_deg"] = float(np.mean([without[s] for s in common]))
            row["loso_rmse_change_deg"] = row["loso_rmse_without_deg"] - float(np.mean([predicted[s] for s in common]))
        rows.append(row)

    def mean(key: str) -> float:
        values = [f[key] for f in fits if key in f]
        return float(np.mean(values)) if values else float("nan")

    tested = [f for f in fits if "rmse_deg_test_fitted" in f]
    kkt = [(f["kkt_residual"], f["kkt_residuals_without"]["library"]) for f in with_kkt]
    # The bar's comparison: the six with the criteria each fit selected, against the six alone.
    chosen = [(f["kkt_residuals_without"]["selected"], f["kkt_residuals_without"]["library"])
              for f in with_kkt if "selected" in f["kkt_residuals_without"]]
    stats = {
        "subjects": len(fits),
        "mean_rmse_deg_paper": mean("rmse_deg_paper"), "mean_rmse_deg_fitted": mean("rmse_deg_fitted"),
        "fitted_better_than_paper": sum(f["rmse_deg_fitted"] < f["rmse_deg_paper"] for f in fits),
        "mean_rmse_deg_test_paper": mean("rmse_deg_test_paper"), "mean_rmse_deg_test_fitted": mean("rmse_deg_test_fitted"),
        "test_subjects": len(tested),
        "test_better_than_paper": sum(f["rmse_deg_test_fitted"] < f["rmse_deg_test_paper"] for f in tested),
        "kkt_residual_median_library": float(np.median([a for a, _ in kkt])) if kkt else None,
        "kkt_residual_median_six": float(np.median([b for _, b in kkt])) if kkt else None,
        "kkt_library_lower_on": sum(a < b for a, b in kkt),
        "kkt_residual_median_selected": float(np.median([a for a, _ in chosen])) if chosen else None,
        "kkt_selected_subjects": len(chosen),
        "kkt_selected_lower_on": sum(a < b for a, b in chosen),
        "loso_subjects": len(predicted),
        "loso_rmse_deg": float(np.mean(list(predicted.values()))) if predicted else float("nan"),
        "loso_rmse_deg_paper": float(np.mean([paper[s] for s in predicted])) if predicted else float("nan"),
        "loso_better_than_paper": sum(predicted[s] < paper[s] for s in predicted),
        "assessed": [n for n in assessed if f"without {n}" in by_variant],
    }
    stats["rmse_reduction_vs_paper"] = 1.0 - stats["mean_rmse_deg_fitted"] / stats["mean_rmse_deg_paper"]
    return pd.DataFrame(rows), stats


def assessed_criteria(fits: list[dict]) -> tuple[str, ...]:
    """The criteria whose removal the cross-validation measures: those kept by at least a third of the fits,
    the most kept first."""
    kept = {n: sum(selected(f["weights"], n) for f in fits) for n in LIBRARY_NAMES}
    return tuple(sorted((n for n in LIBRARY_NAMES if 3 * kept[n] >= len(fits)), key=lambda n: -kept[n]))
