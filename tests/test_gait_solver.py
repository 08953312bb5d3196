"""FDDP on short pieces of s02's gait at the paper's weights: the physics of the solutions, warm starts, determinism.

A piece of the cycle is the plan's first phases (with the shipped posture profile and admissible
sets), so these tests run in seconds. The full cycle is in the slow set.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from forward.gait_solver import GaitSolver
from ioc.simulation.simulate import gait_problem, load_solution, save_solution
from ioc.assets import load_weights

MU = 0.8


def _solver(s02, n_phases: int, **physical) -> GaitSolver:
    from dataclasses import replace

    model, plan = s02
    problem = gait_problem(model, plan.first(n_phases), load_weights("paper"), pin.computeTotalMass(model))
    if physical:
        problem.set_physical(replace(problem.physical, **physical))
    return GaitSolver(problem, max_iterations=600)


@pytest.fixture(scope="module")
def two_phases(s02):
    solver = _solver(s02, 2)
    return solver, solver.solve()


@pytest.fixture(scope="module")
def with_heel_strike(s02):
    solver = _solver(s02, 5)
    return solver, solver.solve()


def _check_physics(model, solution) -> None:
    physics = solution.physics(model, MU)
    assert physics["min_normal_force_n"] >= -1.0, physics
    assert physics["max_friction_cone_violation_n"] < 1.0, physics
    assert physics["min_swing_clearance_m"] >= -0.005, physics


def _assert_contacts_at_rest(model, x: np.ndarray, contacts: dict[str, str], tol: float) -> None:
    """Every contact of the state moves slower than tol (m/s; a 6D one turns slower than tol rad/s)."""
    from forward.contacts import contact_frame_name, with_sole_frames

    soles = with_sole_frames(model)
    data = soles.createData()
    pin.forwardKinematics(soles, data, x[: soles.nq], x[soles.nq:])
    for point, kind in contacts.items():
        velocity = pin.getFrameVelocity(soles, data, soles.getFrameId(contact_frame_name(soles, point, kind)),
                                        pin.LOCAL_WORLD_ALIGNED)
        assert np.linalg.norm(velocity.linear) < tol, (point, velocity)
        if kind == "6D":
            assert np.linalg.norm(velocity.angular) < tol, (point, velocity)


def test_two_phases_converge_with_vanishing_gaps_and_pushing_contacts(s02, two_phases) -> None:
    _, solution = two_phases
    assert solution.converged, solution.reason
    assert solution.dynamics_gap_max < 1e-6
    _check_physics(s02[0], solution)


def test_cost_decreases_from_the_initial_guess(s02, two_phases) -> None:
    solver, solution = two_phases
    shooting = solver.problem.problem
    from forward.gait_problem import interpolated_guess

    xs = interpolated_guess(s02[0], solver.problem.plan, shooting)
    initial = shooting.calc(xs, list(shooting.quasiStatic(xs[:-1])))
    assert solution.cost < 0.5 * initial
    assert solution.cost == pytest.approx(shooting.calc(list(solution.xs), list(solver.fddp.us)), rel=1e-9)


def test_contact_forces_carry_the_body(s02, two_phases) -> None:
    """Newton on the whole body, knot by knot: sum of ground forces = m (CoM acceleration - g).

    The knot's acceleration is exactly (v[k+1] - v[k]) / dt (semi-implicit Euler), so the CoM
    acceleration from Pinocchio at (q, v, a) must match the contact forces to rounding.
    """
    model, plan = s02
    _, solution = two_phases
    data = model.createData()
    mass = pin.computeTotalMass(model)
    gravity = np.array([0.0, 0.0, -9.81])
    nq = model.nq
    for k in range(len(solution.xs) - 1):
        if solution.kinds[k] != "running":
            continue
        x, x_next = solution.xs[k], solution.xs[k + 1]
        a = (x_next[nq:] - x[nq:]) / plan.dt_s
        pin.centerOfMass(model, data, x[:nq], x[nq:], a)
        ground = sum(solution.forces_n[p][k] for p in solution.contacts[k])
        np.testing.assert_allclose(ground, mass * (data.acom[0] - gravity), atol=1e-4 * mass * 9.81)
        assert ground[2] > 0.3 * mass * 9.81


def test_landings_stop_the_foot_and_contacts_stay_put(s02, with_heel_strike) -> None:
    """A heel strike and a foot flat: the impulse stops the new contacts, which then hold their place."""
    model, plan = s02
    _, solution = with_heel_strike
    assert solution.converged, solution.reason
    assert solution.dynamics_gap_max < 1e-6
    _check_physics(model, solution)
    impulses = [k for k, kind in enumerate(solution.kinds) if kind == "impulse"]
    assert len(impulses) == 2  # the heel strike (landing_toes) and the foot flat (swinging_heel)
    landing = plan.phases[2].tracked_point  # the heel that strikes after landing_heel
    heel_z = solution.point_paths_m(model)[landing][impulses[0], 2]
    assert abs(heel_z - plan.phases[2].placements[landing][2, 3]) < 0.01
    for k in impulses:
        # After the impulse the new contacts do not move: the jump stopped them.
        _assert_contacts_at_rest(model, solution.xs[k + 1], solution.contacts[k], 1e-6)
    for motion in solution.contact_motion(model):
        assert motion["floor_slide_m"] < 0.002, motion
        # Short of the 5 mm: the Euler step's second-order term sinks a loaded contact
        # (a pivoting toe by 5.0 mm over its phase here; README, "Status").
        assert motion["slide_m"] < 0.006, motion
        assert motion["rotation_rad"] < np.radians(2.0), motion


@pytest.mark.parametrize("subject, trial", [("s03", "normal"), ("s01", "fast")])
def test_the_initial_state_rests_on_its_contacts_within_the_admissible_speeds(subject, trial) -> None:
    """The MoCap state the cycle starts from has its contacts stopped without a joint past its speed.

    s03's straight stance knee and s01's fast trial are where other projections failed (the
    joints alone: an ankle at 3.4 times its limit; the mass metric: 2.3 times).
    """
    from ioc.simulation.gait_plan import initial_state, plan_from_reference
    from ioc.mocap.pipeline import build_reference
    from ioc.assets import joint_limits

    reference = build_reference(subject, trial)
    model = reference.model()
    plan = plan_from_reference(reference)
    _assert_contacts_at_rest(model, plan.x0, plan.phases[0].contacts, 1e-9)
    v = plan.x0[model.nq:]
    assert np.max(np.abs(v[6:]) / joint_limits(model, reference.body_mass_kg).velocity_rad_s) <= 1.0
    # The pelvis keeps its walking speed: the body is not stopped to stop the foot.
    moving = initial_state(reference)[model.nq:]
    assert np.linalg.norm(v[:3] - moving[:3]) < 0.2 * np.linalg.norm(moving[:3])


def test_admissible_speeds_and_torques_hold_where_the_optimum_would_pass_them(s02, two_phases) -> None:
    """At toe off the optimum spins the ankle and kicks the hips past their limits unless the barriers hold them."""
    from ioc.simulation.evaluation import limit_ratios

    solver, solution = two_phases
    assert solution.converged, solution.reason
    held = limit_ratios(solution, solver.problem.limits)
    assert held["max_velocity_limit_ratio"] <= 1.0 and held["max_torque_limit_ratio"] <= 1.0, held
    free_solver = _solver(s02, 2, velocity_limits=0.0, torque_limits=0.0)
    free = limit_ratios(free_solver.solve(), free_solver.problem.limits)
    assert max(free.values()) > 1.0, free


def test_a_cold_solve_puts_the_cone_barriers_back_after_its_first_stage(s02, two_phases) -> None:
    from forward.cost_spec import term_of

    solver, solution = two_phases
    physical = solver.problem.physical
    cone_weights = [(knot.costs.sum.costs[item].weight, factor) for knot in solver.problem.knots
                    for item, factor in knot.costs.multipliers.items() if term_of(item) == "friction_cone"]
    assert cone_weights and all(w == factor * physical.friction_cone > 0 for w, factor in cone_weights)
    assert solution.cost_terms["friction_cone"] < 1e-3


def test_warm_resolve_after_reweighting_is_faster_and_reuses_the_problem(two_phases) -> None:
    solver, solution = two_phases
    problem = solver.problem.problem
    factors = np.random.default_rng(2019).uniform(0.8, 1.25, 6)
    weights = solver.problem.weights.scaled(dict(zip(solver.problem.weights.as_dict(), factors)))
    warm = solver.solve(weights, warm=solution)
    cold = solver.solve(weights)
    assert solver.problem.problem is problem
    assert warm.converged and cold.converged
    assert warm.iterations < cold.iterations
    # Non-convex: a warm start may find a better local optimum, never a much worse one.
    assert warm.cost < 1.005 * cold.cost


def test_a_warm_resolve_stops_on_its_looser_test_next_to_the_tight_optimum(two_phases) -> None:
    solver, solution = two_phases
    factors = np.random.default_rng(2019).uniform(0.8, 1.25, 6)
    weights = solver.problem.weights.scaled(dict(zip(solver.problem.weights.as_dict(), factors)))
    loose = solver.solve(weights, warm=solution)
    saved, solver.warm_th_stop = solver.warm_th_stop, solver.th_stop
    try:
        tight = solver.solve(weights, warm=solution)
    finally:
        solver.warm_th_stop = saved
    assert loose.converged and tight.converged
    assert loose.stop < solver.warm_th_stop and tight.stop < solver.th_stop
    assert loose.iterations <= tight.iterations
    assert loose.cost == pytest.approx(tight.cost, rel=1e-3)


def test_same_inputs_same_numbers(s02) -> None:
    a, b = _solver(s02, 2).solve(), _solver(s02, 2).solve()
    assert a.iterations == b.iterations
    np.testing.assert_array_equal(a.xs, b.xs)


def test_solution_round_trips_through_the_cache_file(tmp_path, two_phases) -> None:
    _, solution = two_phases
    path = tmp_path / "solution.npz"
    save_solution(solution, path)
    back = load_solution(path)
    np.testing.assert_array_equal(back.xs, solution.xs)
    np.testing.assert_array_equal(back.forces_n["right_toe"], solution.forces_n["right_toe"])
    assert back.cost_terms == solution.cost_terms and back.kinds == solution.kinds
    assert back.contacts == solution.contacts
    assert [p.name for p in tmp_path.iterdir()] == ["solution.npz"]
