"""`ioc dev bench`: time the pipeline's steps on one subject (a table of numbers, never a test)."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from ioc.mocap.reference import ReferenceOptions

if TYPE_CHECKING:
    from forward.solution import Solution
    from forward.weights import CostWeights
    from ioc.simulation.simulate import Simulation


def run_bench(subject_id: str = "s02", weights: str = "paper", solver: bool = True,
              fit_subject_id: str | None = None, casadi: bool = False, cohort: bool = False) -> list[dict]:
    """Rows {what, value, unit}: the reference pipeline's steps, the forward solver's, the IOC fits'."""
    from ioc.assets import load_weights

    rows = reference_rows(subject_id)
    named = load_weights(weights)
    if solver:
        solver, sim, cold = solver_rows(subject_id, weights, named)
        rows += solver + kkt_rows(sim, cold, named)
    if casadi:
        rows += backend_rows(subject_id, weights, named)
    if fit_subject_id:
        rows += fit_rows(fit_subject_id)
    if cohort:
        rows += cohort_rows()
    return rows


def _no_op(i: int) -> int:
    return i


def cohort_rows(subject_ids: tuple[str, ...] = ("s01", "s02", "s03", "s04"), n_empty: int = 200) -> list[dict]:
    """Dask's cost per task (empty tasks) against a reference task, and references on 1 vs 2 local workers."""
    from ioc.study.parallel import dask_client, map_tasks
    from ioc.study.references import reference_summary

    with dask_client(2) as client:
        client.gather(client.map(_no_op, range(10)))  # the workers' first task imports what tasks need
        start = time.perf_counter()
        client.gather(client.map(_no_op, range(n_empty)))
        per_task = (time.perf_counter() - start) / n_empty
    start = time.perf_counter()
    reference_summary(subject_ids[0], "normal", use_cache=False)
    task = time.perf_counter() - start
    walls = {}
    for workers in (1, 2):
        start = time.perf_counter()
        map_tasks(reference_summary, [(s, "normal") for s in subject_ids], workers, use_cache=False)
        walls[workers] = time.perf_counter() - start
    n = len(subject_ids)
    return [
        {"what": f"Dask per-task overhead ({n_empty} empty tasks, 2 local workers)", "value": 1000 * per_task,
         "unit": "ms"},
        {"what": f"one reference task ({subject_ids[0]} normal, no cache)", "value": task, "unit": "s"},
        {"what": "overhead / reference task", "value": 100 * per_task / task, "unit": "%"},
        {"what": f"{n} references on 1 local worker (cluster start included)", "value": walls[1], "unit": "s"},
        {"what": f"{n} references on 2 local workers (cluster start included)", "value": walls[2], "unit": "s"},
        {"what": "speed-up, 2 workers against 1", "value": walls[1] / walls[2], "unit": "ratio"},
    ]


def kkt_rows(sim: Simulation, forward: Solution, weights: CostWeights) -> list[dict]:
    """The KKT fit on a simulation's trial: reconstruction of the reference from `forward`, then the QP."""
    from ioc.estimators.demonstration import from_reference
    from ioc.estimators.kkt import KKTResidualIOC
    from ioc.estimators.reconstruction import reconstruct

    subject_id = sim.reference.subject
    start = time.perf_counter()
    rec = reconstruct(from_reference(sim), forward)
    kkt = KKTResidualIOC(start=weights).fit(rec.demonstration)
    total = time.perf_counter() - start
    return [
        {"what": f"{subject_id} reconstruction of the reference (FDDP tracking)", "value": rec.solve_time_s, "unit": "s"},
        {"what": f"{subject_id} KKT assembly + QP", "value": kkt.fit_time_s_, "unit": "s"},
        {"what": f"{subject_id} KKT fit, total", "value": total, "unit": "s"},
    ]


def backend_rows(subject_id: str, weights_name: str, weights: CostWeights, dt_s: float = 0.02) -> list[dict]:
    """FDDP, then IPOPT soft and hard from its solution, on the same knots."""
    from forward.casadi.problem import CasadiGaitProblem
    from ioc.simulation.simulate import build_simulation

    sim = build_simulation(subject_id, "normal", weights, dt_s, max_iterations=1000)
    label = f"{subject_id} {weights_name}, {sim.plan.n_knots} knots of {1000 * dt_s:.0f} ms"
    fddp = sim.solve()
    rows = _solve_rows(f"{label}: FDDP", fddp)
    for mode in ("soft", "hard"):
        start = time.perf_counter()
        nlp = CasadiGaitProblem(sim.problem, mode)
        build_s = time.perf_counter() - start
        result = nlp.solve(weights, warm=fddp)
        name = f"{label}: IPOPT {mode} from FDDP's"
        rows.append({"what": f"{name}, NLP build + expansion", "value": build_s + result.setup_time_s, "unit": "s"})
        rows += _solve_rows(name, result.solution)
        rows.append({"what": f"{name}, constraint violation", "value": result.constraint_violation_max, "unit": ""})
    return rows


def _solve_rows(name: str, solution: Solution) -> list[dict]:
    """Solve time, iterations, time per iteration, convergence and cost of one solve."""
    return [
        {"what": f"{name}, solve", "value": solution.solve_time_s, "unit": "s"},
        {"what": f"{name}, iterations", "value": solution.iterations, "unit": "iterations"},
        {"what": f"{name}, time per iteration", "value": 1e3 * solution.solve_time_s / max(solution.iterations, 1),
         "unit": "ms"},
        {"what": f"{name}, converged", "value": float(solution.converged), "unit": "1 = yes"},
        {"what": f"{name}, cost", "value": solution.cost, "unit": ""},
    ]


def fit_rows(subject_id: str) -> list[dict]:
    """`ioc fit --subject <id>` (both methods, default budget), as a user runs it."""
    from ioc.study.fit import fit_subject

    start = time.perf_counter()
    fit = fit_subject(subject_id)
    total = time.perf_counter() - start
    return [{"what": f"ioc fit --subject {subject_id} (both)", "value": total, "unit": "s"},
            {"what": f"{subject_id} fit forward solves", "value": fit.summary()["n_solves"], "unit": "solves"}]


def reference_rows(subject_id: str) -> list[dict]:
    """c3d reading, calibration and IK speed on the normal trial."""
    from ioc.mocap.c3d import read_trial
    from ioc.mocap.pipeline import calibrate_subject, track_markers
    from ioc.mocap.subjects import get_subject

    subject = get_subject(subject_id)
    rows = []
    start = time.perf_counter()
    trial = read_trial(subject.trial_path("normal"))
    rows.append({"what": f"read c3d ({subject_id} normal)", "value": time.perf_counter() - start, "unit": "s"})
    start = time.perf_counter()
    sm, static = calibrate_subject(subject)
    rows.append({"what": "scale + calibrate (static trial)", "value": time.perf_counter() - start, "unit": "s"})
    model = sm.build()
    tracked = track_markers(sm, model, static, trial, ReferenceOptions())
    n = len(trial.time_s)
    rows.append({"what": f"IK over {n} frames", "value": tracked["ms_per_frame"], "unit": "ms/frame"})
    return rows


def solver_rows(subject_id: str, weights_name: str, weights: CostWeights,
                seed: int = 0) -> tuple[list[dict], Simulation, Solution]:
    """FDDP on the subject's full cycle, cold and warm after a weight change, and Talos's cycle.

    Returns the rows, the simulation and its cold solution (the KKT rows' reconstruction starts from it).
    """
    import numpy as np

    from ioc.simulation.simulate import build_simulation

    sim = build_simulation(subject_id, "normal", weights)
    cold = sim.solve()
    factors = np.random.default_rng(seed).uniform(0.8, 1.25, 6)
    warm = sim.solve(weights.scaled(dict(zip(weights.as_dict(), factors))), warm=cold)
    talos = talos_biped_cycle()
    label = f"{subject_id} FDDP ({weights_name}, {sim.plan.n_knots} knots)"
    per_iteration = 1e3 * cold.solve_time_s / max(cold.iterations, 1)
    rows = [
        {"what": f"{label} cold solve", "value": cold.solve_time_s, "unit": "s"},
        {"what": f"{label} cold iterations", "value": cold.iterations, "unit": "iterations"},
        {"what": f"{label} cold converged", "value": float(cold.converged), "unit": "1 = yes"},
        {"what": f"{label} time per iteration", "value": per_iteration, "unit": "ms"},
        {"what": f"{label} warm re-solve, weights x U[0.8, 1.25]", "value": warm.solve_time_s, "unit": "s"},
        {"what": f"{label} warm iterations", "value": warm.iterations, "unit": "iterations"},
        {"what": f"{label} warm converged", "value": float(warm.converged), "unit": "1 = yes"},
        {"what": f"Crocoddyl Talos-legs biped cycle ({talos['knots']} knots, nv {talos['nv']})",
         "value": talos["solve_s"], "unit": "s"},
        {"what": "Talos iterations", "value": talos["iterations"], "unit": "iterations"},
        {"what": "Talos time per iteration", "value": talos["ms_per_iteration"], "unit": "ms"},
        {"what": "ours / Talos, time per iteration", "value": per_iteration / talos["ms_per_iteration"], "unit": "ratio"},
        {"what": "ours / Talos, cold solve", "value": cold.solve_time_s / talos["solve_s"], "unit": "ratio"},
    ]
    return rows, sim, cold


def talos_biped_cycle(nthreads: int = 2) -> dict[str, float]:
    """Crocoddyl's own SimpleBipedGaitProblem walking cycle on Talos: the speed anchor."""
    import crocoddyl
    import example_robot_data
    import numpy as np
    from crocoddyl.utils.biped import SimpleBipedGaitProblem

    # The clock starts after the imports: they are paid once per process, not per problem.
    start = time.perf_counter()
    # Crocoddyl's biped examples all walk the legs-only Talos, not the full humanoid.
    model = example_robot_data.load("talos_legs").model
    x0 = np.concatenate([model.referenceConfigurations["half_sitting"], np.zeros(model.nv)])
    gait = SimpleBipedGaitProblem(model, "right_sole_link", "left_sole_link")
    # stepLength, stepHeight, timeStep, stepKnots, supportKnots: one walking cycle (two steps).
    problem = gait.createWalkingProblem(x0, 0.6, 0.1, 0.03, 25, 2)
    if hasattr(problem, "nthreads"):
        problem.nthreads = nthreads
    solver = crocoddyl.SolverFDDP(problem)
    solver.th_stop = 1e-7  # the example's threshold, looser than the 1e-9 default
    xs = [x0] * (problem.T + 1)
    us = problem.quasiStatic([x0] * problem.T)
    build_s = time.perf_counter() - start

    start = time.perf_counter()
    converged = solver.solve(xs, us, 100, False)
    solve_s = time.perf_counter() - start
    return {
        "build_s": build_s,
        "solve_s": solve_s,
        "iterations": solver.iter,
        "ms_per_iteration": 1e3 * solve_s / max(solver.iter, 1),
        "knots": problem.T,
        "nv": model.nv,
        "converged": bool(converged),
        "stop": solver.stop,
    }
