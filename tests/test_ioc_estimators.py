"""The inverse problems on short pieces of s02's gait: exact forward solutions with known weights.

A piece is the plan's first two phases (no half-cycle end in it, so the toe-velocity cost has no
knot: the built-in unidentifiable weight). The forward solutions are real FDDP solves of the same
problem the estimators analyse.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from forward.gait_solver import GaitSolver
from forward.weights import CostWeights, PhaseWeights
from ioc.estimators.bilevel import BilevelIOC
from ioc.estimators.demonstration import (Demonstration, DemonstrationError, from_reference, from_solution,
                                          gait_loss)
from ioc.estimators.kkt import FitError, KKTResidualIOC
from ioc.estimators.stationarity import stationarity
from ioc.simulation.simulate import Simulation, build_simulation, gait_problem
from ioc.assets import load_weights

# Known weights, two decades below the paper's tracking weights: the fits start from the paper's.
TRUE = CostWeights(a1_com=1.7e3, a2_swing_foot=1e3, a3_clearance=5e3, a4_toe_velocity=1e3, a5_torque=1e-3,
                   a6_posture=0.1)


@pytest.fixture(scope="module")
def piece() -> Simulation:
    """s02's first two phases as a Simulation, solved with the true weights to a tight tolerance.

    On the metatarsal-pivot plan the swing toe meets its clearance bound in the flexing phase, so
    four weights are identifiable; rolling onto the toe tip it barely touches it (a3's cost 2e-4
    on the piece) and the KKT fit finds a3 flat.
    """
    full = build_simulation("s02", "normal", TRUE, contacts="rolling")
    plan = full.plan.first(2)
    problem = gait_problem(full.model, plan, TRUE, full.reference.body_mass_kg)
    solver = GaitSolver(problem, max_iterations=400, th_stop=1e-9, warm_th_stop=1e-9)
    return Simulation(full.reference, full.model, plan, problem, solver, full.reference_key)


@pytest.fixture(scope="module")
def exact(piece):
    solution = piece.solve(TRUE)
    assert solution.converged, solution.reason
    return from_solution(piece, solution, "s02 two phases, known weights")


def test_stationarity_vanishes_at_the_true_weights(exact) -> None:
    """The assembled conditions are the solver's: at the true weights the costates zero them."""
    from scipy.sparse.linalg import splu

    st = stationarity(exact.problem, exact.xs, exact.us)
    w = np.array(list(TRUE.as_dict().values()))
    rows = st.G @ w + st.e
    lam = splu((st.B.T @ st.B).tocsc()).solve(np.asarray(st.B.T @ -rows))
    assert np.linalg.norm(rows + st.B @ lam) < 1e-4 * np.linalg.norm(st.G @ w)
    assert st.dynamics_gap < 1e-8


def test_kkt_recovers_the_weights_of_an_exact_solution(exact) -> None:
    kkt = KKTResidualIOC(start=load_weights("paper")).fit(exact)
    fitted, true = kkt.weights_.as_dict(), TRUE.as_dict()
    for name in ("a1_com", "a2_swing_foot", "a3_clearance", "a6_posture"):
        assert kkt.identifiability_["weights"][name]["identifiable"], name
        assert fitted[name] == pytest.approx(true[name], rel=0.05), name
    assert fitted["a5_torque"] == true["a5_torque"]  # the normaliser
    assert kkt.residual_ < 1e-3


def test_kkt_flags_a_weight_without_a_knot_and_holds_it(exact) -> None:
    """No knot of the piece ends a half cycle: the toe-velocity weight cannot be learned."""
    start = load_weights("paper")
    kkt = KKTResidualIOC(start=start).fit(exact)
    assert kkt.identifiability_["weights"]["a4_toe_velocity"]["identifiable"] is False
    assert kkt.identifiability_["weights"]["a4_toe_velocity"]["cause"] == "inactive"
    assert kkt.unidentifiable_ == ["a4_toe_velocity"]
    assert kkt.weights_.a4_toe_velocity == start.a4_toe_velocity


def test_kkt_holds_an_unidentifiable_weight_where_the_data_allow(exact) -> None:
    """Noisy conditions leave weights undetermined but bounded: not sent back to a start 100 times too large."""
    st = stationarity(exact.problem, exact.xs, exact.us)
    w = np.array(list(TRUE.as_dict().values()))
    noise = np.random.default_rng(0).standard_normal(len(st.e)) * 0.3 * np.abs(st.G @ w)
    start = load_weights("paper")
    kkt = KKTResidualIOC(start=start).fit_stationarity(replace(st, e=st.e + noise))
    held = [name for name in kkt.unidentifiable_ if name != "a4_toe_velocity"]
    assert held and "a4_toe_velocity" in kkt.unidentifiable_, kkt.unidentifiable_
    # The noise leaves them some curvature, too little against its scatter.
    assert {kkt.identifiability_["weights"][name]["cause"] for name in held} == {"uncertain"}
    fitted, true, first = kkt.weights_.as_dict(), TRUE.as_dict(), start.as_dict()
    for name in held:
        # Held within two standard errors of its estimate (kkt.HOLD_WITHIN_SE), which the data
        # put near the truth: a few times it at most, far from the start.
        assert fitted[name] < 5 * true[name] < 0.1 * first[name], name
    assert fitted["a4_toe_velocity"] == first["a4_toe_velocity"]  # no knot: nothing bounds it


def test_kkt_does_not_depend_on_a_common_scale_of_the_conditions(exact) -> None:
    st = stationarity(exact.problem, exact.xs, exact.us)
    a = KKTResidualIOC(start=load_weights("paper")).fit_stationarity(st).weights_.as_dict()
    b = KKTResidualIOC(start=load_weights("paper")).fit_stationarity(st.scaled(1e3)).weights_.as_dict()
    for name in a:
        assert b[name] == pytest.approx(a[name], rel=1e-6), name


def test_kkt_on_mocap_reports_the_gap_it_ignores(piece) -> None:
    """IK states and inverse-dynamics torques do not follow the model's dynamics: the gap is large."""
    kkt = KKTResidualIOC(start=load_weights("paper")).fit(from_reference(piece))
    assert kkt.dynamics_gap_ > 1.0
    assert np.isfinite(kkt.residual_)
    assert all(w >= 0.0 for w in kkt.weights_.as_dict().values())


def test_the_reconstruction_closes_the_mocap_gaps_and_stays_near_it(piece) -> None:
    """The KKT fit's input follows the model's dynamics and still looks like the person."""
    from ioc.estimators.reconstruction import reconstruct

    raw = from_reference(piece)
    paper = piece.solve(load_weights("paper"))
    rec = reconstruct(raw, paper, max_iterations=100)
    assert rec.raw_dynamics_gap > 1.0
    assert rec.dynamics_gap < 1e-6
    assert stationarity(piece.problem, rec.demonstration.xs, rec.demonstration.us).dynamics_gap < 1e-6
    nq = piece.model.nq

    def joint_rms_deg(xs) -> float:
        return float(np.degrees(np.sqrt(np.mean((np.asarray(xs)[:, 7:nq] - np.asarray(raw.xs)[:, 7:nq]) ** 2))))

    # (Table I angles are on the whole cycle's axis, which a two-phase piece does not span.)
    assert joint_rms_deg(rec.demonstration.xs) < min(3.0, 0.5 * joint_rms_deg(paper.xs))


def test_bilevel_decreases_its_loss_within_its_budget(piece, exact) -> None:
    start = TRUE.scaled({"a6_posture": 10.0, "a1_com": 0.2})
    given = (exact.problem.weights, exact.problem.item_weights())
    bilevel = BilevelIOC(start=start, max_solves=8, max_iterations=60, th_stop=1e-9, warm_th_stop=1e-9,
                         assess_identifiability=False, progress=False).fit(exact)
    assert bilevel.n_solves_ <= 8 and len(bilevel.history_) == bilevel.n_solves_
    # Better than the start solved the same way (from its own solve, the search's first call).
    assert bilevel.history_[1].weights == pytest.approx(start.as_dict())
    assert bilevel.loss_ < min(bilevel.history_[1].loss, bilevel.start_loss_)
    assert bilevel.loss_ == min(e.loss for e in bilevel.history_)
    # The search solved with its own solver and gave the demonstration's problem back as it was.
    assert (exact.problem.weights, exact.problem.item_weights()) == given
    assert piece.solver.max_iterations == 400


def test_a_bilevel_loss_depends_on_the_weights_not_on_when_they_were_tried(piece, exact) -> None:
    start = TRUE.scaled({"a6_posture": 10.0, "a1_com": 0.2})
    bilevel = BilevelIOC(start=start, max_solves=6, max_iterations=5, th_stop=1e-9, warm_th_stop=1e-9,
                         assess_identifiability=False, progress=False).fit(exact)
    first_search = bilevel.history_[2]  # after the start, and the start again from its own solve
    piece.solver.max_iterations = 5
    try:
        again = piece.solve(CostWeights(**first_search.weights), warm=bilevel.start_solution_)
    finally:
        piece.solver.max_iterations = 400
    assert not again.converged  # the inner solves stop on their budget, where order could matter
    assert gait_loss(again, exact) == pytest.approx(first_search.loss, rel=1e-9)


@pytest.mark.parametrize("kwargs, message", [
    ({"free": ("a9_bogus",)}, "subset of"),
    ({"free": ("a1_com",), "normalise": "a5_torque"}, "normalise='a5_torque'"),
    ({"start": None}, "give the six weights to start from"),
])
def test_kkt_bad_options(exact, kwargs, message) -> None:
    with pytest.raises(FitError, match=message):
        KKTResidualIOC(**{"start": load_weights("paper"), **kwargs}).fit(exact)


def test_least_squares_bilevel_from_the_demonstration_recovers_the_weights(exact) -> None:
    """Solves from an optimum stay there at its weights and move away at others: the loss's zero."""
    start = TRUE.scaled({"a1_com": 2.0, "a2_swing_foot": 0.6, "a3_clearance": 1.5, "a6_posture": 0.5})
    bilevel = BilevelIOC(start=start, max_solves=40, max_iterations=60, th_stop=1e-9, warm_th_stop=1e-9,
                         outer="least-squares", warm_start="demonstration", progress=False).fit(exact)
    assert bilevel.n_solves_ <= 40 + 2 * len(bilevel.free)  # the budget, then the sensitivity solves
    assert bilevel.loss_ < 0.01 * bilevel.start_loss_
    fitted, true = bilevel.weights_.as_dict(), TRUE.as_dict()
    for name in ("a2_swing_foot", "a3_clearance", "a6_posture"):
        assert bilevel.identifiability_[name]["identifiable"], name
        assert fitted[name] == pytest.approx(true[name], rel=0.01), name
    # The angles hardly see the CoM weight on two phases (doubling it moves their RMSE by 0.02 deg).
    assert fitted["a1_com"] == pytest.approx(true["a1_com"], rel=0.10)
    a4 = bilevel.identifiability_["a4_toe_velocity"]  # no knot of its term in the piece
    assert (a4["identifiable"], a4["cause"], a4["loss_change_half"], a4["loss_change_double"]) == (False, "inactive", 0, 0)


def test_sensitivity_bilevel_recovers_the_weights_in_a_solve_an_iteration(exact) -> None:
    """Gauss-Newton on the Riccati sensitivities: each outer iteration is one solve, whatever the free weights."""
    start = TRUE.scaled({"a1_com": 2.0, "a2_swing_foot": 0.6, "a3_clearance": 1.5, "a6_posture": 0.5})
    bilevel = BilevelIOC(start=start, max_solves=20, max_iterations=60, th_stop=1e-9, warm_th_stop=1e-9,
                         outer="sensitivity", warm_start="demonstration", progress=False).fit(exact)
    assert bilevel.n_solves_ <= 20  # no solve for the Jacobians, none for the identifiability
    assert bilevel.loss_ < 0.01 * bilevel.start_loss_
    fitted, true = bilevel.weights_.as_dict(), TRUE.as_dict()
    for name in ("a2_swing_foot", "a3_clearance", "a6_posture"):
        assert bilevel.identifiability_[name]["identifiable"], name
        assert fitted[name] == pytest.approx(true[name], rel=0.01), name


def test_the_search_stops_at_its_ceiling(exact) -> None:
    """A weight whose truth lies above the ceiling is searched up to the ceiling, never past it."""
    start = TRUE.scaled({"a6_posture": 0.1})
    bilevel = BilevelIOC(start=start, free=("a6_posture",), max_solves=10, max_iterations=60, th_stop=1e-9,
                         warm_th_stop=1e-9, outer="sensitivity", warm_start="demonstration", max_decades=0.5,
                         assess_identifiability=False, progress=False).fit(exact)
    ceiling = 10**0.5 * start.a6_posture  # a third of the true weight
    assert max(e.weights["a6_posture"] for e in bilevel.history_) <= ceiling * (1 + 1e-12)
    assert bilevel.weights_.a6_posture == pytest.approx(ceiling, rel=0.02)
    assert bilevel.loss_ < bilevel.start_loss_
    with pytest.raises(FitError, match="positive number of decades"):
        BilevelIOC(start=start, max_decades=0).fit(exact)


def test_the_sensitivity_jacobian_follows_re_solves(exact) -> None:
    """d(state)/d(log10 w) from one Riccati pass against central differences of converged re-solves.

    With the Lagrangian's exact Hessian it is the optimum's sensitivity (measured 1.8e-4 to 6.4e-4
    here, the same at h = 3e-3); FDDP's Gauss-Newton Hessians, with no residual or dynamics second
    derivatives, give it to within 28-42 %, still a descent direction for the outer Gauss-Newton.
    """
    from ioc.estimators.sensitivity import weight_sensitivities

    problem, h = exact.problem, 1e-2
    names = ("a1_com", "a2_swing_foot", "a6_posture")
    problem.set_weights(TRUE)  # the module's problem, as the other tests may have left it
    S = weight_sensitivities(problem, exact.xs, exact.us, names, hessian="exact")
    S_gn = weight_sensitivities(problem, exact.xs, exact.us, names)
    solver = GaitSolver(problem, max_iterations=200, th_stop=1e-14, warm_th_stop=1e-14)
    initial = (exact.xs, exact.us)
    try:
        for j, name in enumerate(names):
            up, down = (solver.solve(TRUE.scaled({name: 10.0**d}), initial=initial) for d in (h, -h))
            assert up.converged and down.converged
            change = np.array([problem.state.diff(a, b) for a, b in zip(down.xs, up.xs)]) / (2 * h)
            assert np.linalg.norm(change - S[j]) < 1e-3 * np.linalg.norm(change), name
            assert np.linalg.norm(change - S_gn[j]) < 0.5 * np.linalg.norm(change), name
            cosine = np.sum(change * S_gn[j]) / (np.linalg.norm(change) * np.linalg.norm(S_gn[j]))
            assert cosine > 0.9, (name, cosine)
    finally:
        problem.set_weights(TRUE)


def test_an_unknown_sensitivity_hessian_is_refused(exact) -> None:
    from ioc.estimators.sensitivity import weight_sensitivities

    with pytest.raises(ValueError, match="hessian='newton': use one of gauss-newton, exact"):
        weight_sensitivities(exact.problem, exact.xs, exact.us, ("a1_com",), hessian="newton")


@pytest.mark.parametrize("kwargs, message", [
    ({"max_solves": 1}, "max_solves=1"),
    ({"free": ()}, "subset of"),
    ({"outer": "newton"}, "unknown outer method"),
    ({"warm_start": "best"}, "unknown warm_start"),
    ({"sensitivity_hessian": "newton"}, "unknown sensitivity_hessian 'newton': use one of gauss-newton, exact"),
    ({"phase_search": "all"}, "unknown phase_search 'all': use one of level, each"),
    ({"phase_search": "each", "outer": "sensitivity"}, "give PhaseWeights starts"),
    ({"start": "paper"}, "must be CostWeights"),
])
def test_bilevel_bad_options(exact, kwargs, message) -> None:
    with pytest.raises(FitError, match=message):
        BilevelIOC(**{"start": TRUE, **kwargs}).fit(exact)


def test_a_trajectory_from_another_plan_is_refused(exact) -> None:
    with pytest.raises(DemonstrationError, match="same phase plan"):
        Demonstration(exact.problem, exact.xs[:-3], exact.us[:-3], exact.angles_deg, "short")


@pytest.fixture(scope="module")
def exact_per_phase(piece):
    """The piece solved with weights that differ between its two phases."""
    first, second = piece.problem.phase_names()
    true = PhaseWeights((first, second), (TRUE, TRUE.scaled({"a1_com": 3.0, "a6_posture": 0.4})))
    solution = piece.solve(true)
    piece.problem.set_weights(TRUE)
    assert solution.converged, solution.reason
    return true, from_solution(piece, solution, "s02 two phases, per-phase weights")


def test_a_problem_weighted_per_phase_weights_each_knot_with_its_phase(piece) -> None:
    problem = piece.problem
    first, second = problem.phase_names()
    problem.set_weights(TRUE)
    one_set = problem.item_weights()
    problem.set_weights(PhaseWeights((first, second), (TRUE, TRUE.scaled({"a1_com": 3.0}))))
    per_phase = problem.item_weights()
    problem.set_weights(TRUE)
    for knot, a, b in zip(problem.knots, one_set, per_phase):
        factor = 3.0 if problem.plan.phases[knot.phase].name == second else 1.0
        for item in a:
            assert b[item] == pytest.approx(a[item] * (factor if item.split(":")[0] == "a1_com" else 1.0)), item
    with pytest.raises(ValueError, match=f"leave this plan's {second} without weights"):
        problem.set_weights(PhaseWeights((first,), (TRUE,)))


def test_kkt_per_phase_recovers_weights_that_change_between_phases(exact_per_phase) -> None:
    true, demonstration = exact_per_phase
    kkt = KKTResidualIOC(start=load_weights("paper"), weights_per="phase").fit(demonstration)
    assert isinstance(kkt.weights_, PhaseWeights) and kkt.weights_.phases == true.phases
    report = kkt.identifiability_["weights"]
    for phase in true.phases:
        fitted, expected = kkt.weights_.for_phase(phase).as_dict(), true.for_phase(phase).as_dict()
        for name in ("a1_com", "a6_posture"):
            assert report[f"{phase}/{name}"]["identifiable"], (phase, name)
            assert fitted[name] == pytest.approx(expected[name], rel=0.05), (phase, name)
        # No knot of the piece ends a half cycle: the toe-velocity term is absent from both phases.
        assert report[f"{phase}/a4_toe_velocity"]["cause"] == "inactive"
        assert fitted["a4_toe_velocity"] == load_weights("paper").a4_toe_velocity
    # One set for both phases cannot match both: its residual is far larger.
    one_set = KKTResidualIOC(start=load_weights("paper")).fit(demonstration)
    assert kkt.residual_ < 1e-3 < one_set.residual_


def test_kkt_weights_per_typo(exact) -> None:
    with pytest.raises(FitError, match="unknown weights_per 'phases': use one of cycle, phase"):
        KKTResidualIOC(start=load_weights("paper"), weights_per="phases").fit(exact)


def test_a_per_phase_bilevel_moves_each_term_over_its_phase_profile(exact_per_phase) -> None:
    true, demonstration = exact_per_phase
    start = PhaseWeights(true.phases, tuple(w.scaled({"a1_com": 2.0, "a6_posture": 0.5}) for w in true.weights))
    bilevel = BilevelIOC(start=start, free=("a1_com", "a6_posture"), max_solves=8, max_iterations=20,
                         warm_start="demonstration", assess_identifiability=False, progress=False).fit(demonstration)
    assert isinstance(bilevel.weights_, PhaseWeights) and bilevel.weights_.phases == true.phases
    first, second = true.phases
    for name in ("a1_com", "a6_posture"):
        ratio = bilevel.weights_.for_phase(second).as_dict()[name] / bilevel.weights_.for_phase(first).as_dict()[name]
        assert ratio == pytest.approx(start.for_phase(second).as_dict()[name] / start.for_phase(first).as_dict()[name])
    assert bilevel.loss_ < bilevel.start_loss_
    with pytest.raises(FitError, match="or all PhaseWeights"):
        BilevelIOC(start=start, extra_starts=(TRUE,)).fit(demonstration)


def test_a_search_of_each_phase_s_weights_recovers_a_profile_the_start_lacks(exact_per_phase) -> None:
    """From the same weights in both phases, the sensitivity search over phase x term finds the change between them.

    The solves start from the start's gait: from the demonstration, which is the true gait here, a
    solve whose weights leave FDDP no step stays on it and scores 0.
    """
    true, demonstration = exact_per_phase
    start = PhaseWeights.uniform(TRUE.scaled({"a1_com": 2.0, "a6_posture": 0.5}), true.phases)
    bilevel = BilevelIOC(start=start, free=("a1_com", "a6_posture"), max_solves=20, max_iterations=60, th_stop=1e-9,
                         warm_th_stop=1e-9, outer="sensitivity", phase_search="each", progress=False).fit(demonstration)
    first, second = true.phases
    assert bilevel.parameters_ == (f"{first}/a1_com", f"{first}/a6_posture", f"{second}/a1_com", f"{second}/a6_posture")
    assert set(bilevel.identifiability_) == set(bilevel.parameters_)
    assert bilevel.loss_ < 0.01 * bilevel.start_loss_
    for phase in true.phases:
        fitted, expected = bilevel.weights_.for_phase(phase).as_dict(), true.for_phase(phase).as_dict()
        for name in ("a1_com", "a6_posture"):
            assert fitted[name] == pytest.approx(expected[name], rel=0.05), (phase, name)


def test_phase_weights_scale_a_term_in_one_phase_or_in_all() -> None:
    weights = PhaseWeights(("a", "b"), (TRUE, TRUE))
    scaled = weights.scaled({"b/a1_com": 3.0, "a6_posture": 0.5})
    assert scaled.for_phase("a").a1_com == TRUE.a1_com and scaled.for_phase("b").a1_com == 3.0 * TRUE.a1_com
    assert scaled.for_phase("a").a6_posture == scaled.for_phase("b").a6_posture == 0.5 * TRUE.a6_posture
    with pytest.raises(ValueError, match="no phase c; they cover a, b"):
        weights.scaled({"c/a1_com": 2.0})


def test_the_weight_sensitivities_are_the_solvers_own_newton_step(exact) -> None:
    """The Riccati sensitivity of a converged gait equals the change of FDDP's (Gauss-Newton) step with the weight."""
    from ioc.estimators.sensitivity import weight_sensitivities

    problem, h = exact.problem, 1e-3
    S = weight_sensitivities(problem, exact.xs, exact.us, ("a1_com",))[0]
    fddp = GaitSolver(problem, max_iterations=1).fddp

    def newton_step(weights: CostWeights) -> np.ndarray:
        problem.set_weights(weights)
        fddp.setCandidate([np.asarray(x) for x in exact.xs], [np.asarray(u) for u in exact.us], True)
        fddp.computeDirection(True)
        step = [np.zeros(problem.state.ndx)]
        for k, (model, data) in enumerate(zip(problem.problem.runningModels, problem.problem.runningDatas)):
            du = -np.asarray(fddp.k[k]) - np.asarray(fddp.K[k]) @ step[k] if model.nu else np.zeros(0)
            step.append(np.asarray(data.Fx) @ step[k] + (np.asarray(data.Fu) @ du if model.nu else 0.0))
        return np.array(step)

    try:
        change = (newton_step(TRUE.scaled({"a1_com": 10.0**h})) - newton_step(TRUE)) / h
    finally:
        problem.set_weights(TRUE)
    assert np.linalg.norm(change - S) < 0.01 * np.linalg.norm(change)


def test_single_level_recovers_the_weights_of_an_exact_solution(exact) -> None:
    from ioc.estimators.single_level import SingleLevelIOC

    start = TRUE.scaled({"a1_com": 2.0, "a2_swing_foot": 0.6, "a3_clearance": 1.5, "a6_posture": 0.5})
    fit = SingleLevelIOC(start=start, max_iterations=25, th_stop=1e-9, progress=False).fit(exact)
    assert fit.loss_ < 0.01 * fit.start_loss_
    fitted, true = fit.weights_.as_dict(), TRUE.as_dict()
    for name in ("a2_swing_foot", "a3_clearance", "a6_posture"):
        assert fit.identifiability_[name]["identifiable"], name
        assert fitted[name] == pytest.approx(true[name], rel=0.05), name
    assert fit.identifiability_["a4_toe_velocity"] == {**fit.identifiability_["a4_toe_velocity"],
                                                       "identifiable": False, "cause": "inactive"}
    assert all(later.loss < earlier.loss for earlier, later in zip(
        [h for h in fit.history_ if h.accepted], [h for h in fit.history_ if h.accepted][1:]))


def test_the_nelder_mead_search_is_the_same_on_two_workers(exact) -> None:
    """Solving the simplex, and each point beside the search's guess of the next, changes nothing the search sees."""
    start = TRUE.scaled({"a1_com": 2.0, "a2_swing_foot": 0.6, "a3_clearance": 1.5, "a6_posture": 0.5})
    options = dict(start=start, extra_starts=(TRUE.scaled({"a1_com": 0.5}),), max_solves=14, max_iterations=10,
                   assess_identifiability=False, progress=False)
    one, two = BilevelIOC(**options).fit(exact), BilevelIOC(**options, workers=2).fit(exact)
    assert [(e.weights, e.loss) for e in one.history_] == [(e.weights, e.loss) for e in two.history_]
    assert one.weights_ == two.weights_ and one.loss_ == two.loss_
    assert one.n_unused_guesses_ == 0  # one process guesses nothing: a guess would cost its whole solve
