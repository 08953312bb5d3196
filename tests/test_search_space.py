"""The bilevel search's space: log10 weights under a ceiling MAX_DECADES above each weight's typical scale."""

from __future__ import annotations

import numpy as np
import pytest

from forward.weights import CostWeights, PhaseWeights
from ioc.estimators.search_space import LIBRARY_FLOOR, search_space

PAPER = CostWeights(a1_com=1.7e5, a2_swing_foot=1e5, a3_clearance=5e5, a4_toe_velocity=1e5, a5_torque=1e-3,
                    a6_posture=0.1)


def test_ceilings_are_six_decades_above_the_paper_and_a_typical_term() -> None:
    kkt = PAPER.scaled({"a1_com": 1e-11}).with_criteria({"angular_momentum": 0.0, "knee_strike_extension": 30.0})
    paper = PAPER.with_criteria({"angular_momentum": 0.0, "knee_strike_extension": 0.0})
    free = ("a1_com", "a6_posture", "angular_momentum", "knee_strike_extension")
    space = search_space(kkt, (kkt, paper), free, free, "level", max_decades=6.0)
    # The KKT's a1 at 1e-11 of the paper's, the unproposed angular momentum at LIBRARY_FLOOR.
    assert space.x0 == pytest.approx(np.log10([1.7e-6, 0.1, LIBRARY_FLOOR, 30.0]))
    assert space.upper == pytest.approx(np.log10([1.7e11, 1e5, 1e6, 1e6]))
    held = space.weights_at(space.upper + 3.0).as_dict()
    assert (held["a1_com"], held["angular_momentum"]) == pytest.approx((1.7e11, 1e6))
    assert held["a5_torque"] == 1e-3  # not free: as it starts


def test_a_start_above_the_ceiling_raises_it_to_the_start() -> None:
    start = PAPER.with_criteria({"knee_strike_extension": 1e8})
    space = search_space(start, (start,), ("knee_strike_extension",), ("knee_strike_extension",), "level", 6.0)
    assert space.upper == pytest.approx([8.0])
    assert space.x0 == pytest.approx([8.0])


def test_per_phase_ceilings_cap_the_largest_phase() -> None:
    profile = PhaseWeights(("a", "b"), (PAPER, PAPER.scaled({"a6_posture": 10.0})))
    level = search_space(profile, (profile,), ("a6_posture",), ("a6_posture",), "level", 6.0)
    # x scales both phases; the larger (b, at 1.0) reaches 1e6 x the largest start value (1.0) first.
    assert level.upper == pytest.approx([6.0])
    each = search_space(profile, (profile,), ("a6_posture",), ("a/a6_posture", "b/a6_posture"), "each", 6.0)
    assert each.upper == pytest.approx([6.0, 6.0])
    assert each.x0 == pytest.approx([-1.0, 0.0])
    top = each.weights_at(np.array([9.0, 9.0]))
    assert (top.for_phase("a").a6_posture, top.for_phase("b").a6_posture) == pytest.approx((1e6, 1e6))
