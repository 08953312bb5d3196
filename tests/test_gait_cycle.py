"""A whole gait cycle of s02 (8 phases, 2 heel strikes) with FDDP: it walks, physically.

Convergence to FDDP's tolerance and the 3 cm CoM bar are not asserted: neither holds yet for
every weight reading (README, "Status").
"""

from __future__ import annotations

import pytest

from ioc.simulate import build_simulation
from ioc.weights import load_weights


@pytest.mark.slow
def test_full_cycle_walks_physically() -> None:
    sim = build_simulation("s02", "normal", load_weights("paper-e0"), max_iterations=200)
    solution = sim.solve()
    report = sim.report(solution)
    assert solution.dynamics_gap_max < 1e-6
    assert report["min_normal_force_n"] >= -1.0
    assert report["max_friction_cone_violation_n"] < 1.0
    assert report["min_swing_clearance_m"] >= -0.005
    assert report["max_abs_torque_nm_per_kg"] < 4.0
    stride = report["stride_length_m"]
    assert abs(stride["sim"] - stride["ref"]) < 0.15 * stride["ref"]
    # It moves on: the pelvis travels forward over the cycle as the subject's does.
    travel = solution.xs[-1][0] - solution.xs[0][0]
    assert travel > 0.8 * stride["ref"]
