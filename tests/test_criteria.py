"""The library of candidate criteria (forward.criteria) on s02's gait problem.

Each criterion's Crocoddyl derivatives against finite differences at a perturbed state; the CasADi
backend's values and gradients equal Crocoddyl's at a shared converged trajectory; weight 0 on
every library criterion reproduces the paper's six-criteria solve exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

from forward.criteria import CRITERIA, library_values
from forward.gait_problem import GaitProblem
from forward.gait_solver import GaitSolver
from forward.weights import COST_NAMES, LIBRARY_NAMES, CostWeights, PhysicalWeights
from test_forward_costs import EXTRAS, _numerical_gradients, _perturbed_state


def _alone(s02, criterion: str) -> GaitProblem:
    """The first five phases (a heel strike and a foot flat among them) weighted by one criterion."""
    model, plan = s02
    weights = CostWeights(*([0.0] * len(COST_NAMES)), library=((criterion, 1.0),))
    return GaitProblem(model, plan.first(5), weights, PhysicalWeights(**dict.fromkeys(EXTRAS, 0.0)))


@pytest.mark.parametrize("criterion", LIBRARY_NAMES)
def test_criterion_derivatives_match_finite_differences(s02, criterion: str) -> None:
    gp = _alone(s02, criterion)
    x = _perturbed_state(gp)
    u = np.random.default_rng(4).normal(0.0, 60.0, gp.nu)
    models = list(gp.problem.runningModels)

    def controls(k: int) -> np.ndarray:
        return u if gp.knots[k].kind == "running" else np.zeros(0)

    def cost(k: int) -> float:
        data = models[k].createData()
        models[k].calc(data, x, controls(k))
        return data.cost

    knots = [k for k, knot in enumerate(gp.knots[:-1]) if criterion in knot.costs.multipliers]
    assert knots, f"{criterion} has no item on the piece"
    k = max(knots, key=cost)
    data = models[k].createData()
    models[k].calc(data, x, controls(k))
    assert data.cost > 1e-6, f"{criterion} is not active at the test state: the check would be empty"
    models[k].calcDiff(data, x, controls(k))
    lx, lu = _numerical_gradients(models[k], data, gp.state, x, controls(k))
    scale = max(np.max(np.abs(lx)), np.max(np.abs(lu), initial=0.0), 1e-8)
    assert np.max(np.abs(data.Lx - lx)) < 1e-4 * scale, criterion
    if len(lu):
        assert np.max(np.abs(data.Lu - lu)) < 1e-4 * scale, criterion


def test_a_problem_refuses_weights_on_criteria_it_was_built_without(s02) -> None:
    model, plan = s02
    gp = GaitProblem(model, plan.first(2), CostWeights(*([1.0] * 6)))
    with pytest.raises(ValueError, match="head_rotation"):
        gp.set_weights(gp.weights.with_criteria({"head_rotation": 1.0}))
    with pytest.raises(ValueError, match="unknown weight"):
        CostWeights.from_dict({**gp.weights.as_dict(), "happiness": 1.0})


@pytest.fixture(scope="module")
def library_solve(s02):
    """FDDP on the first five phases with the paper's weights and every library criterion at 0.1."""
    import pinocchio as pin

    from ioc.assets import load_weights
    from ioc.simulation.simulate import gait_problem

    model, plan = s02
    weights = load_weights("paper").with_criteria(dict.fromkeys(LIBRARY_NAMES, 0.1))
    problem = gait_problem(model, plan.first(5), weights, pin.computeTotalMass(model))
    solution = GaitSolver(problem, max_iterations=500).solve()
    return problem, solution


def test_casadi_reads_every_criterion_as_crocoddyl_does(library_solve) -> None:
    from forward.casadi.derivatives import knot_derivatives
    from forward.casadi.problem import CasadiGaitProblem
    from ioc.estimators.stationarity import crocoddyl_derivatives

    problem, solution = library_solve
    assert solution.converged, solution.reason
    assert all(solution.cost_terms[n] > 0.0 for n in LIBRARY_NAMES)
    at = CasadiGaitProblem(problem, "soft").evaluate(solution)
    assert at.constraint_violation_max < 1e-8
    for term in LIBRARY_NAMES + COST_NAMES:
        assert at.solution.cost_terms[term] == pytest.approx(solution.cost_terms[term], rel=1e-8), term
    xs, us = solution.trajectory()
    crocoddyl_knots = crocoddyl_derivatives(problem, xs, us)
    casadi_knots = knot_derivatives(CasadiGaitProblem(problem, build=False), xs, us)
    compared = set()
    for ours, theirs in zip(crocoddyl_knots, casadi_knots):
        theirs_by_name = {g.name: g for g in theirs.items}
        for g in ours.items:
            if g.name.split(":")[0] in LIBRARY_NAMES:
                other = theirs_by_name[g.name]
                scale = max(np.max(np.abs(g.Lx)), 1e-12)
                assert np.max(np.abs(g.Lx - other.Lx)) < 1e-6 * scale, g.name
                if len(g.Lu):
                    assert np.max(np.abs(g.Lu - other.Lu)) < 1e-6 * max(np.max(np.abs(g.Lu)), 1e-12), g.name
                compared.add(g.name.split(":")[0])
    assert compared == set(LIBRARY_NAMES)


def test_each_scale_gives_its_measured_value(library_solve) -> None:
    """library_values reads each criterion's unscaled value: scaled and weighted, it is the solver's cost term."""
    problem, solution = library_solve
    values = library_values(problem, *solution.trajectory())
    for name, value in values.items():
        assert 0.1 * CRITERIA[name].scale * value == pytest.approx(solution.cost_terms[name], rel=1e-9), name


def test_zero_weights_on_the_library_reproduce_the_six_criteria_solve(s02) -> None:
    import pinocchio as pin

    from ioc.assets import load_weights
    from ioc.simulation.simulate import gait_problem

    model, plan = s02
    paper = load_weights("paper")
    zeros = paper.with_criteria(dict.fromkeys(LIBRARY_NAMES, 0.0))
    assert zeros.names == COST_NAMES + LIBRARY_NAMES
    runs = []
    for weights in (paper, zeros):
        problem = gait_problem(model, plan.first(3), weights, pin.computeTotalMass(model))
        runs.append(GaitSolver(problem, max_iterations=300).solve())
    six, library = runs
    assert six.iterations == library.iterations and six.iterations > 5
    assert np.array_equal(six.xs, library.xs) and np.array_equal(np.nan_to_num(six.us), np.nan_to_num(library.us))
    assert six.cost_terms == {t: v for t, v in library.cost_terms.items() if t not in LIBRARY_NAMES}
    assert all(library.cost_terms.get(n, 0.0) == 0.0 for n in LIBRARY_NAMES)


def test_the_kkt_fit_recovers_two_library_criteria_and_proposes_them_alone(s02) -> None:
    """A gait solved with two library criteria on: the KKT fit over the whole library finds those two."""
    import pinocchio as pin

    from ioc.assets import load_weights
    from ioc.estimators.demonstration import Demonstration
    from ioc.estimators.kkt import KKTResidualIOC
    from ioc.simulation.simulate import gait_problem
    from ioc.study.criteria import kept_criteria, kkt_residual_dropping, proposed_weights

    model, plan = s02
    true = CostWeights(a1_com=1.7e3, a2_swing_foot=1e3, a3_clearance=5e3, a4_toe_velocity=1e3, a5_torque=1e-3,
                       a6_posture=0.1, library=(("joint_acceleration", 0.5), ("angular_momentum", 2.0)))
    problem = gait_problem(model, plan.first(2), true, pin.computeTotalMass(model), criteria=LIBRARY_NAMES)
    solution = GaitSolver(problem, max_iterations=400, th_stop=1e-9, warm_th_stop=1e-9).solve()
    assert solution.converged, solution.reason
    xs, us = solution.trajectory()
    demonstration = Demonstration(problem, xs, us, {}, "s02 two phases, two library criteria on")
    kkt = KKTResidualIOC(start=load_weights("paper")).fit(demonstration)
    fitted = kkt.weights_.as_dict()
    for name in ("joint_acceleration", "angular_momentum"):
        assert kkt.identifiability_["weights"][name]["identifiable"], name
        assert fitted[name] == pytest.approx(true[name], rel=0.05), name
    assert kkt.residual_ < 1e-3
    weights, proposed = proposed_weights(kkt, LIBRARY_NAMES)
    assert proposed == ("joint_acceleration", "angular_momentum")
    assert all(weights[n] == 0.0 for n in LIBRARY_NAMES if n not in proposed)
    # The residual with the selected criteria (the fit's `selection` stage): the two switched on explain
    # the gait as the whole library does; the six alone, or without one of the two, do not.
    assert kept_criteria(weights, LIBRARY_NAMES) == proposed
    dropped = tuple(n for n in LIBRARY_NAMES if n not in proposed)
    assert kkt_residual_dropping(kkt, dropped) < 1e-3
    assert kkt_residual_dropping(kkt, ()) == pytest.approx(kkt.residual_, rel=1e-9)
    assert kkt_residual_dropping(kkt, (*dropped, "angular_momentum")) > 10 * kkt.residual_
    assert kkt_residual_dropping(kkt, LIBRARY_NAMES) > 10 * kkt.residual_


def test_the_docs_table_lists_every_criterion_with_its_scale() -> None:
    """ioc/docs/criteria.md's table is the library's: each criterion, its scale as the code has it."""
    import re
    from pathlib import Path

    rows = {}
    for line in (Path(__file__).parents[1] / "ioc" / "docs" / "criteria.md").read_text().splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))]
        if len(cells) == 6 and cells[0].startswith("`"):
            rows[cells[0].strip("`")] = float(cells[4])
    assert rows == {name: CRITERIA[name].scale for name in LIBRARY_NAMES}


def test_leave_one_subject_out_weights_are_the_others_geometric_mean() -> None:
    from ioc.study.criteria import LOSO_FLOOR, loso_weights

    paper = {"a1_com": 1e5, "knee_strike_extension": 0.0}
    fits = [{"subject": s, "paper_weights": paper, "weights": {"a1_com": a1, "knee_strike_extension": knee}}
            for s, a1, knee in (("s01", 1e2, 4.0), ("s02", 1e4, 0.0), ("s03", 1e6, 1.0))]
    held_out = loso_weights(fits, "s02")
    assert held_out["a1_com"] == pytest.approx(1e4) and held_out["knee_strike_extension"] == pytest.approx(2.0)
    with_zero = loso_weights(fits, "s03")
    assert with_zero["knee_strike_extension"] == pytest.approx(np.sqrt(4.0 * LOSO_FLOOR))
    assert loso_weights(fits, "s01", without="knee_strike_extension")["knee_strike_extension"] == 0.0
