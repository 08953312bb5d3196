"""The CasADi/IPOPT backend against the Crocoddyl/FDDP one on a short piece of s02's gait.

Both read the same cost specification, so at FDDP's trajectory the NLP must give Crocoddyl's cost
terms and satisfy its own constraints; solved, both must land on the same optimum; in hard mode
the inequalities hold.
"""

from __future__ import annotations

import numpy as np
import pytest

from forward.casadi.derivatives import knot_derivatives
from forward.casadi.problem import CasadiGaitProblem
from forward.gait_problem import GaitProblem
from forward.gait_solver import GaitSolver
from ioc.estimators.kkt import KKTResidualIOC
from ioc.estimators.stationarity import crocoddyl_derivatives, stationarity
from ioc.assets import load_weights


def _piece(s02, n_phases: int) -> GaitProblem:
    import pinocchio as pin

    from ioc.simulation.simulate import gait_problem

    model, plan = s02
    return gait_problem(model, plan.first(n_phases), load_weights("paper"), pin.computeTotalMass(model))


@pytest.fixture(scope="module")
def fddp(s02):
    problem = _piece(s02, 2)
    # A tight stop: the default 1e-5 leaves this piece's cost 10 % above its optimum.
    solver = GaitSolver(problem, max_iterations=500, th_stop=1e-12, warm_th_stop=1e-12)
    return problem, solver.solve()


@pytest.fixture(scope="module")
def soft(fddp):
    return CasadiGaitProblem(fddp[0], "soft")


def test_the_nlp_at_fddps_trajectory_has_crocoddyls_costs_and_no_violation(fddp, soft) -> None:
    problem, solution = fddp
    assert solution.converged, solution.reason
    at = soft.evaluate(solution)
    assert at.solution.cost_terms.keys() == solution.cost_terms.keys()
    for term, value in solution.cost_terms.items():
        assert at.solution.cost_terms[term] == pytest.approx(value, rel=1e-8, abs=1e-12), term
    # Same dynamics: FDDP's states, torques and contact forces satisfy the NLP's equalities.
    assert at.constraint_violation_max < 1e-8


def test_ipopt_from_the_guess_finds_fddps_optimum(fddp, soft) -> None:
    problem, solution = fddp
    result = soft.solve()
    assert result.status == "Solve_Succeeded", result.status
    assert result.constraint_violation_max < 1e-6
    assert result.solution.dynamics_gap_max < 1e-8
    rms_deg = np.degrees(np.sqrt(np.mean((result.solution.q()[:, 7:] - solution.q()[:, 7:]) ** 2)))
    assert rms_deg < 0.5
    # IPOPT's tolerance stops it in the optimum's flat valley (1.2 % above it); FDDP started
    # there reaches FDDP's own optimum: one basin, one optimum.
    assert result.solution.cost == pytest.approx(solution.cost, rel=0.02)
    back = GaitSolver(problem, max_iterations=500, th_stop=1e-12, warm_th_stop=1e-12).solve(warm=result.solution)
    assert back.converged and back.cost == pytest.approx(solution.cost, rel=1e-6)


def test_hard_mode_keeps_its_inequalities(fddp) -> None:
    problem, solution = fddp
    hard = CasadiGaitProblem(problem, "hard")
    result = hard.solve(warm=solution)
    assert result.status == "Solve_Succeeded", result.status
    assert result.constraint_violation_max < 1e-6
    physics = result.solution.physics(problem.model, problem.physical.friction_mu)
    assert physics["min_normal_force_n"] >= -1e-5
    assert physics["min_swing_clearance_m"] >= -1e-6
    lower, upper = problem.model.lowerPositionLimit[7:], problem.model.upperPositionLimit[7:]
    joints = result.solution.q()[:, 7:]
    assert np.all(joints >= lower - 1e-6) and np.all(joints <= upper + 1e-6)
    assert "friction_cone" not in result.solution.cost_terms


def test_an_unknown_mode_is_refused(fddp) -> None:
    with pytest.raises(ValueError, match="constraints must be one of soft, hard"):
        CasadiGaitProblem(fddp[0], "stiff")


@pytest.fixture(scope="module")
def unfinished(s02):
    """Five phases (a heel strike, a half-cycle end) after 30 FDDP iterations: far from optimal."""
    problem = _piece(s02, 5)
    solution = GaitSolver(problem, max_iterations=30).solve()
    return problem, list(solution.xs), solution.controls(), solution


def test_the_nlp_holds_at_fddps_trajectory_through_a_heel_strike(unfinished) -> None:
    """The heel strike's impulses are recovered from FDDP's velocity jump, so its equalities hold too."""
    problem, _, _, solution = unfinished
    assert solution.dynamics_gap_max < 1e-9
    at = CasadiGaitProblem(problem, "soft").evaluate(solution)
    assert "impulse" in solution.kinds
    assert at.constraint_violation_max < 1e-8
    for term, value in solution.cost_terms.items():
        assert at.solution.cost_terms[term] == pytest.approx(value, rel=1e-8, abs=1e-12), term


def test_casadi_derivatives_are_crocoddyls(unfinished) -> None:
    """Per knot and cost item, the CasADi gradients and dynamics Jacobians equal calcDiff's."""
    problem, xs, us, _ = unfinished
    ours = knot_derivatives(CasadiGaitProblem(problem, build=False), xs, us)
    theirs = crocoddyl_derivatives(problem, xs, us)
    kinds = set()
    for a, b in zip(theirs, ours):
        kinds.add(a.kind)
        by_name = {name: (lx, lu) for name, _, lx, lu in a.items}
        assert sorted(by_name) == sorted(name for name, *_ in b.items)
        for name, _, lx, lu in b.items:
            for expected, got in zip(by_name[name], (lx, lu)):
                assert np.allclose(got, expected, rtol=1e-6, atol=1e-6 * max(np.max(np.abs(expected), initial=0), 1e-9)), name
        for attr in ("Fx", "Fu"):
            expected, got = getattr(a, attr), getattr(b, attr)
            assert (expected is None) == (got is None)
            if expected is not None:
                assert np.max(np.abs(got - expected)) < 1e-8 * np.max(np.abs(expected)), (a.kind, attr)
    assert kinds == {"running", "impulse", "terminal"}


def test_kkt_fits_agree_across_derivative_backends(unfinished) -> None:
    problem, xs, us, _ = unfinished
    fits = [KKTResidualIOC(start=load_weights("paper")).fit_stationarity(stationarity(problem, xs, us, backend)) for backend in ("crocoddyl", "casadi")]
    a, b = (f.weights_.as_dict() for f in fits)
    for name in a:
        assert b[name] == pytest.approx(a[name], rel=1e-6), name
    assert fits[1].residual_ == pytest.approx(fits[0].residual_, rel=1e-6)


def test_an_nlp_larger_than_the_memory_is_refused_up_front(fddp, monkeypatch) -> None:
    import forward.casadi.memory as memory

    monkeypatch.setattr(memory, "available_memory_gb", lambda: 1.0)
    with pytest.raises(memory.NlpTooLarge, match=r"needs about \d+\.\d GB .* 1\.0 GB are available"):
        CasadiGaitProblem(fddp[0], "soft")


@pytest.mark.slow
def test_ipopt_refines_fddps_full_cycle_to_an_optimum_fddp_accepts() -> None:
    """s02's whole cycle at the paper's weights and 20 ms knots: IPOPT from FDDP's solution.

    FDDP's converged gait must be within 1 % of the optimum IPOPT, with the exact Hessian, finds
    from it with its constraints met, and FDDP started there must find nothing to improve.
    """
    from ioc.simulation.simulate import build_simulation

    weights = load_weights("paper")
    sim = build_simulation("s02", "normal", weights, dt_s=0.02, max_iterations=1000)
    fddp = sim.solve()
    assert fddp.converged, fddp.reason
    result = CasadiGaitProblem(sim.problem, "soft").solve(weights, warm=fddp)
    assert result.status == "Solve_Succeeded", result.status
    assert result.constraint_violation_max < 1e-6
    assert result.solution.dynamics_gap_max < 1e-8
    assert result.solution.cost <= fddp.cost <= 1.01 * result.solution.cost
    physics = result.solution.physics(sim.model, sim.problem.physical.friction_mu)
    assert physics["min_normal_force_n"] > 0.0  # the feet push on the ground
    # The trailing heel leaves its 6D-held stance below the floor, and the toe tip its pre-swing
    # (15 mm, measured): the contacts' drift (see tests/test_gait_cycle.py), larger at 20 ms knots
    # than at 10, within the 17 mm it is allowed.
    assert physics["min_swing_clearance_m"] > -0.017
    sim.solver.warm_th_stop = sim.solver.th_stop  # the cold solve's test, not a re-weighting's
    back = sim.solve(warm=result.solution)
    assert back.converged and back.iterations <= 2, back.reason
    assert back.cost == pytest.approx(result.solution.cost, rel=1e-6)  # IPOPT stops at its tol 1e-6
    assert np.degrees(np.max(np.abs(back.q()[:, 7:] - result.solution.q()[:, 7:]))) < 0.1


def test_the_posture_profile_costs_the_same_in_both_backends(fddp) -> None:
    """The per-DoF posture profile (models/posture_profile.json) is one item, read alike by both backends."""
    problem, _ = fddp
    nlp = CasadiGaitProblem(problem, build=False)
    rng = np.random.default_rng(7)
    nq, nv = problem.model.nq, problem.model.nv
    checked = set()
    for k, knot in enumerate(problem.knots):
        if knot.kind != "running" or "a6_posture" not in knot.costs.multipliers:
            continue
        fn = nlp.knot_functions[k]
        weights = next(i.weights for i in knot.costs.items if i.name == "a6_posture")
        key = weights.tobytes()
        if key in checked:
            continue
        checked.add(key)
        column = [i.name for i in fn.items].index("a6_posture")
        model, data = problem.problem.runningModels[k], problem.problem.runningDatas[k]
        for _ in range(3):
            x = problem.state.integrate(problem.plan.x0, 0.2 * rng.standard_normal(2 * nv))
            u = rng.normal(0.0, 10.0, problem.nu)
            model.calc(data, x, u)
            expected = problem.plan.dt_s * data.differential.costs.costs["a6_posture"].cost
            f = np.zeros(sum(fn.sizes))
            got = float(fn.terms(x[:nq], np.zeros(nv), x[nq:], np.zeros(nv), u, f, nlp.targets[k])[column])
            assert got == pytest.approx(expected, rel=1e-10, abs=1e-14)
    # The pelvis orientation and the spine are held far more strongly than the legs, and rest is
    # asked of every joint's velocity.
    profile = problem.posture
    dof = {name: i for i, name in enumerate(profile.dofs)}
    assert profile.position[dof["pelvis_rx"]] > 100 * profile.position[dof["left_knee_Z"]]
    assert profile.position[dof["middle_lumbar_X"]] > 100 * profile.position[dof["left_knee_Z"]]
    assert profile.position[dof["pelvis_tx"]] == 0.0 and np.all(profile.velocity[6:] > 0)


def test_ipopt_finishes_an_fddp_solve_that_stopped_short(s02, fddp, tmp_path) -> None:
    from forward.ipopt_finish import finish
    from ioc.simulation.simulate import load_solution, save_solution

    problem, optimum = fddp
    paper = load_weights("paper")
    short = GaitSolver(problem, max_iterations=3).solve(paper)
    assert not short.converged
    done = finish(problem, paper, short)
    assert done.converged and done.reason == "" and done.finish.startswith("IPOPT Solve_Succeeded")
    assert done.iterations > short.iterations
    # The physics of a solution: the dynamics closed, the ground pushing, the cost down to FDDP's optimum.
    assert done.dynamics_gap_max < 1e-8
    stance = np.concatenate([f[done.mask("running"), 2] for f in done.forces_n.values()])
    assert stance.min() > -1e-3
    assert done.cost < short.cost and done.cost == pytest.approx(optimum.cost, rel=1e-4)
    # A converged solve is left as it is; one IPOPT cannot converge keeps FDDP's gait and says both.
    assert finish(problem, paper, optimum) is optimum
    stuck = finish(problem, paper, short, max_iterations=1)
    assert not stuck.converged and np.array_equal(stuck.xs, short.xs)
    assert short.reason in stuck.reason and "IPOPT" in stuck.reason
    save_solution(done, tmp_path / "done.npz")  # the cache keeps what finished it
    assert load_solution(tmp_path / "done.npz").finish == done.finish
