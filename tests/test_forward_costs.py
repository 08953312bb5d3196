"""Each cost term's derivatives against finite differences, on a real knot of s02's gait problem.

One term is weighted at a time (the others at zero), so a wrong residual, activation or weight
multiplier shows as a mismatch between Crocoddyl's analytical Lx, Lu and the numerical ones.
The state is pushed 4 cm into the ground with bent joints, so that the barriers are active.
"""

from __future__ import annotations

import numpy as np
import pytest

from forward.cost_spec import other_point
from forward.gait_problem import GaitProblem
from forward.weights import COST_NAMES, CostWeights, PhysicalWeights

EXTRAS = ("joint_limits", "friction_cone", "floor", "state_reg")
EPS = 1e-6


def _problem(s02, term: str) -> GaitProblem:
    model, plan = s02
    weights = CostWeights(**{n: (1.0 if n == term else 0.0) for n in COST_NAMES})
    physical = PhysicalWeights(**{n: (1.0 if n == term else 0.0) for n in EXTRAS})
    return GaitProblem(model, plan.first(5), weights, physical)  # a heel strike, a half-cycle end


def _perturbed_state(gp: GaitProblem) -> np.ndarray:
    rng = np.random.default_rng(3)
    dx = np.concatenate([[0.0, 0.0, -0.04], 0.02 * rng.standard_normal(3), 0.3 * rng.standard_normal(gp.state.nv - 6),
                         0.5 * rng.standard_normal(gp.state.nv)])
    return gp.state.integrate(gp.plan.x0, dx)


def _numerical_gradients(model, data, state, x, u):
    def cost(xx, uu):
        model.calc(data, xx, uu)
        return data.cost

    lx = np.zeros(state.ndx)
    for i in range(state.ndx):
        e = np.zeros(state.ndx)
        e[i] = EPS
        lx[i] = (cost(state.integrate(x, e), u) - cost(state.integrate(x, -e), u)) / (2 * EPS)
    lu = np.zeros(len(u))
    for i in range(len(u)):
        e = np.zeros(len(u))
        e[i] = EPS
        lu[i] = (cost(x, u + e) - cost(x, u - e)) / (2 * EPS)
    return lx, lu


@pytest.mark.parametrize("term", COST_NAMES + EXTRAS)
def test_term_derivatives_match_finite_differences(s02, term: str) -> None:
    gp = _problem(s02, term)
    k = next(i for i, knot in enumerate(gp.knots)
             if knot.kind == "running" and any(item.split(":")[0] == term for item in knot.costs.multipliers))
    model = gp.problem.runningModels[k]
    data = model.createData()
    x = _perturbed_state(gp)
    u = np.random.default_rng(4).normal(0.0, 20.0, model.nu)
    model.calc(data, x, u)
    assert data.cost > 1e-8, f"{term} is not active at the test state: the check would be empty"
    model.calcDiff(data, x, u)
    lx, lu = _numerical_gradients(model, data, gp.state, x, u)
    scale = max(np.max(np.abs(lx)), np.max(np.abs(lu)), 1e-8)
    assert np.max(np.abs(data.Lx - lx)) < 1e-4 * scale, term
    assert np.max(np.abs(data.Lu - lu)) < 1e-4 * scale, term


def test_set_weights_rescales_terms_in_place(s02) -> None:
    """Doubling a1 doubles the CoM cost of every knot, on the same built models."""
    gp = _problem(s02, "a1_com")
    models = list(gp.problem.runningModels)
    x, u = _perturbed_state(gp), np.zeros(gp.nu)
    before = []
    for m in models[:5]:
        d = m.createData()
        m.calc(d, x, u)
        before.append(d.cost)
    gp.set_weights(gp.weights.scaled({"a1_com": 2.0}))
    assert all(a is b for a, b in zip(models, gp.problem.runningModels))
    for m, c in zip(models[:5], before):
        d = m.createData()
        m.calc(d, x, u)
        assert d.cost == pytest.approx(2.0 * c, rel=1e-12)


def _targets(gp: GaitProblem, item: str) -> list[tuple[int, np.ndarray]]:
    return [(knot.phase, next(i.target for i in knot.costs.items if i.name == item))
            for knot in gp.knots if knot.kind != "impulse" and item in knot.costs.multipliers]


def test_interpolated_targets_move_from_each_phase_start_to_its_end(s02) -> None:
    import pinocchio as pin

    model, plan = s02
    plan = plan.first(3)
    gp = GaitProblem(model, plan, CostWeights(*([1.0] * 6)))
    com = _targets(gp, "a1_com")
    data = gp.model.createData()
    com0 = pin.centerOfMass(gp.model, data, plan.x0[: gp.model.nq])
    first = plan.phases[0]
    np.testing.assert_allclose(com[0][1], com0 + (first.com_m - com0) / first.knots, atol=1e-12)
    for i, phase in enumerate(plan.phases):
        in_phase = [t for p, t in com if p == i]
        start = com0 if i == 0 else plan.phases[i - 1].com_m
        # Equal steps along the segment from the phase's start to its end target, ending on it.
        steps = np.diff(np.vstack([start] + in_phase[: phase.knots]), axis=0)
        np.testing.assert_allclose(steps, np.tile((phase.com_m - start) / phase.knots, (phase.knots, 1)), atol=1e-12)
    swing = _targets(gp, "a2_swing_foot")
    for i, phase in enumerate(plan.phases):
        last = [t for p, t in swing if p == i][phase.knots - 1] if phase.tracked_point not in phase.contacts else None
        if last is not None:
            np.testing.assert_allclose(last, phase.placements[phase.tracked_point][:3, 3], atol=1e-12)


def test_pivoting_targets_keep_a_rising_heel_within_reach_of_its_pinned_toe(s02) -> None:
    model, plan = s02
    plan = plan.first(3)
    gp = GaitProblem(model, plan, CostWeights(*([1.0] * 6)), targets="pivoting")
    swing = _targets(gp, "a2_swing_foot")
    starts, _ = gp.phase_spans()
    pivoting = 0
    for i, phase in enumerate(plan.phases):
        tracked = phase.tracked_point
        if tracked in phase.contacts:
            continue
        last = [t for p, t in swing if p == i][phase.knots - 1]
        end = phase.placements[tracked][:3, 3]
        pivot = other_point(tracked)
        if pivot not in phase.contacts:
            np.testing.assert_allclose(last, end, atol=1e-12)
            continue
        # The heel keeps the reference's offset from its pinned toe, so the target is at the
        # foot's own heel-toe distance; s02's reference heel at toe off is out of its reach.
        pivoting += 1
        held = starts[i].points_m[pivot]
        np.testing.assert_allclose(last - held, end - phase.placements[pivot][:3, 3], atol=1e-12)
        foot_m = np.linalg.norm(end - phase.placements[pivot][:3, 3])
        assert np.linalg.norm(last - held) == pytest.approx(foot_m, rel=1e-9)
        assert np.linalg.norm(end - held) > foot_m + 0.005
    assert pivoting == 1


def test_phase_end_targets_hold_the_end_target_at_every_knot(s02) -> None:
    model, plan = s02
    plan = plan.first(3)
    gp = GaitProblem(model, plan, CostWeights(*([1.0] * 6)), targets="phase-end")
    for phase, target in _targets(gp, "a1_com"):
        np.testing.assert_array_equal(target, plan.phases[phase].com_m)
    with pytest.raises(ValueError, match="targets 'linear': expected one of interpolated, phase-end"):
        GaitProblem(model, plan, CostWeights(*([1.0] * 6)), targets="linear")
