"""s02's whole gait cycle (8 phases, 4 landings) at the paper's weights: it converges and walks, physically."""

from __future__ import annotations

import pytest

from ioc.report import failed_checks, subject_row
from ioc.simulate import build_simulation
from ioc.weights import load_weights


@pytest.mark.slow
def test_full_cycle_converges_and_passes_every_physical_check() -> None:
    sim = build_simulation("s02", "normal", load_weights("paper"))
    solution = sim.solve()
    assert solution.converged, solution.reason
    report = sim.report(solution)
    row = subject_row({**report, "subject": "s02"})
    assert failed_checks(row) == [], row
    # It moves on: the pelvis travels forward over the cycle as the subject's does.
    travel = solution.xs[-1][0] - solution.xs[0][0]
    assert travel > 0.8 * report["stride_length_m"]["ref"]
    # A Table I ROM in the paper's range of agreement with the person (its mean difference is 4.8 deg).
    assert report["mean_abs_rom_diff_deg"] < 12.0
