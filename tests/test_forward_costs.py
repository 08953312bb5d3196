"""Each cost term's derivatives against finite differences, on a real knot of s02's gait problem.

One term is weighted at a time (the others at zero), so a wrong residual, activation or weight
multiplier shows as a mismatch between Crocoddyl's analytical Lx, Lu and the numerical ones.
The state is pushed 25 cm down with bent joints and some joints past their speed limits, so that the
barriers are active.
"""

from __future__ import annotations

import numpy as np
import pytest

from forward.gait_problem import GaitProblem
from forward.weights import COST_NAMES, CostWeights, PhysicalWeights

EXTRAS = ("joint_limits", "velocity_limits", "torque_limits", "friction_cone", "contact_force", "contact_release",
          "floor")
EPS = 1e-6


def _problem(s02, term: str) -> GaitProblem:
    model, plan = s02
    weights = CostWeights(**{n: (1.0 if n == term else 0.0) for n in COST_NAMES})
    physical = PhysicalWeights(**{n: (1.0 if n == term else 0.0) for n in EXTRAS})
    return GaitProblem(model, plan.first(5), weights, physical)  # a heel strike, a half-cycle end


def _perturbed_state(gp: GaitProblem) -> np.ndarray:
    rng = np.random.default_rng(3)
    dv = 0.5 * rng.standard_normal(gp.state.nv)
    dv[6:] += 1.2 * gp.limits.velocity_rad_s * np.sign(dv[6:]) * (rng.random(gp.state.nv - 6) < 0.2)
    dx = np.concatenate([[0.0, 0.0, -0.25], 0.02 * rng.standard_normal(3), 0.3 * rng.standard_normal(gp.state.nv - 6),
                         dv])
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
    x = _perturbed_state(gp)
    u = np.random.default_rng(4).normal(0.0, 60.0, gp.nu)

    def cost(k: int) -> float:
        model = gp.problem.runningModels[k]
        data = model.createData()
        model.calc(data, x, u)
        return data.cost

    # The knot where the term (the only one weighted) costs most at the test state: it is active there.
    k = max((i for i, knot in enumerate(gp.knots)
             if knot.kind == "running" and any(item.split(":")[0] == term for item in knot.costs.multipliers)), key=cost)
    model = gp.problem.runningModels[k]
    data = model.createData()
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
            for knot in gp.knots if knot.kind == "running" and item in knot.costs.multipliers]


def test_targets_pass_through_every_phase_end_target_without_corners(s02) -> None:
    """The CoM, swing-foot and posture targets end each phase on its end targets, and their rate is continuous."""
    import pinocchio as pin

    model, plan = s02
    gp = GaitProblem(model, plan, CostWeights(*([1.0] * 6)))
    com = _targets(gp, "a1_com")
    for i, phase in enumerate(plan.phases):
        last = [t for p, t in com if p == i][-1]
        np.testing.assert_allclose(last, phase.com_m, atol=1e-12)
        end = gp.knot_targets(i, 1.0)
        np.testing.assert_allclose(end.swing_m, phase.placements[phase.tracked_point], atol=1e-9)
        np.testing.assert_allclose(pin.difference(gp.model, end.q, phase.q_end), 0.0, atol=1e-9)
    # A corner shows as a jump of the knot-to-knot step at a phase boundary: straight lines through
    # the same phase-end targets jump by their velocity change times dt.
    def largest_step_change(path: np.ndarray) -> float:
        return float(np.max(np.linalg.norm(np.diff(np.diff(path, axis=0), axis=0), axis=1)))

    times = np.concatenate([[0.0], np.cumsum([p.knots for p in plan.phases])]) * plan.dt_s
    knots_s = np.arange(1, len(com) + 1) * plan.dt_s
    nodes = np.vstack([[pin.centerOfMass(gp.model, gp.model.createData(), plan.x0[: gp.model.nq])]]
                      + [p.com_m for p in plan.phases])
    straight = np.column_stack([np.interp(knots_s, times, nodes[:, a]) for a in range(3)])
    assert largest_step_change(np.array([t for _, t in com])) < 0.5 * largest_step_change(straight)
    rotation = _targets(gp, "a2_swing_foot:rotation")
    turn = [np.linalg.norm(pin.log3(a.T @ b)) for (i, a), (j, b) in zip(rotation, rotation[1:]) if i == j]
    assert np.max(turn) < np.radians(6.0)  # the foot turns at most ~9 rad/s, never jumps


def test_a_pivoting_foot_is_placed_by_its_orientation_alone(s02) -> None:
    """While the swing foot stands on its other point its tracked point's position is not a target."""
    model, plan = s02
    gp = GaitProblem(model, plan.first(4), CostWeights(*([1.0] * 6)))
    for knot in gp.knots:
        if knot.kind != "running":
            continue
        phase = plan.phases[knot.phase]
        names = {i.name for i in knot.costs.items}
        pivot = phase.tracked_point.replace("heel", "X").replace("toe", "heel").replace("X", "toe")
        if phase.tracked_point in phase.contacts:
            assert "a2_swing_foot:rotation" not in names
        elif pivot in phase.contacts:
            assert "a2_swing_foot:rotation" in names and "a2_swing_foot" not in names
        else:
            assert {"a2_swing_foot", "a2_swing_foot:rotation"} <= names
