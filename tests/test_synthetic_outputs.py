"""Tests of the synthetic check's tables: a case is recovered only when every identifiable weight is within tolerance."""

from __future__ import annotations

import pandas as pd
import pytest

from forward.weights import COST_NAMES
from ioc.outputs.synthetic import TOLERANCE, case_rows, text_table, write_synthetic_outputs


def _report(seed: int, errors: dict[str, dict[str, float]], flagged: dict[str, set[str]],
            converged: bool = True) -> dict:
    """A validate_synthetic report whose fitted weights are off the truth by the given relative errors."""
    weights = {}
    for k, name in enumerate(COST_NAMES):
        true = 10.0 ** k
        row = {"true": true}
        for method in TOLERANCE:
            error = errors.get(method, {}).get(name, 0.0)
            identifiable = name not in flagged.get(method, set())
            row.update({method: true * (1 + error), f"{method}_relative_error": error,
                        f"{method}_identifiable": identifiable, f"{method}_cause": None if identifiable else "flat"})
        weights[name] = row
    return {"subject": "s07", "seed": seed, "converged": converged, "polish": {"ipopt_status": "Solve_Succeeded"},
            "weights": weights, "kkt_fit_time_s": 2.0, "bilevel_fit_time_s": 200.0, "single_level_fit_time_s": 3.0}


def test_a_case_is_missed_only_by_an_identifiable_weight_outside_its_tolerance() -> None:
    reports = [
        _report(0, {"bilevel": {"a1_com": 0.09}}, {}),  # inside the bilevel's 10 %
        _report(1, {"kkt": {"a2_swing_foot": 0.06}}, {}),  # outside the KKT's 5 %
        _report(2, {"single_level": {"a3_clearance": 26.0}}, {"single_level": {"a3_clearance"}}),  # flagged: no miss
        _report(3, {}, {}, converged=False),
    ]
    cases = case_rows(reports).set_index("seed")
    assert cases.loc[0, ["kkt_recovered", "bilevel_recovered", "single_level_recovered"]].all()
    assert cases.loc[0, "bilevel_max_error_identifiable"] == pytest.approx(0.09)
    assert not cases.loc[1, "kkt_recovered"] and cases.loc[1, "bilevel_recovered"]
    assert cases.loc[2, "single_level_recovered"] and cases.loc[2, "single_level_identifiable"] == 4
    assert not cases.loc[3, ["kkt_recovered", "bilevel_recovered", "single_level_recovered"]].any()
    assert cases.loc[0, "kkt_identifiable"] == 5  # the held torque weight is no recovery
    text = text_table(case_rows(reports))
    assert "KKT 2/4" in text and "bilevel 3/4" in text and "single-level 3/4" in text


def test_the_outputs_are_tidy_and_complete(tmp_path) -> None:
    reports = [_report(0, {"bilevel": {"a6_posture": 0.5}}, {"bilevel": {"a6_posture"}}), _report(1, {}, {})]
    written = write_synthetic_outputs(reports, tmp_path / "synthetic")
    assert sorted(p.name for p in written) == ["synthetic.json", "synthetic_cases.csv", "synthetic_recovery.png",
                                               "synthetic_weights.csv"]
    tidy = pd.read_csv(tmp_path / "synthetic" / "synthetic_weights.csv")
    assert len(tidy) == 2 * len(COST_NAMES) * len(TOLERANCE)
    row = tidy[(tidy.seed == 0) & (tidy.method == "bilevel") & (tidy.weight == "a6_posture")].iloc[0]
    assert row.cause == "flat" and not row.identifiable and not row.within_tolerance
    assert (tmp_path / "synthetic" / "synthetic_recovery.png").stat().st_size > 10_000
