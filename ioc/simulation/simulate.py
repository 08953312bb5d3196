"""Forward simulation of a subject's gait cycle with given weights: set-up, solve, cache, report."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from forward.phase_plan import DEFAULT_CONTACTS
from forward.model_variants import DEFAULT_MODEL, MODELS
from forward.solution import Solution
from forward.weights import PhysicalWeights, Weights
from ioc.storage.atomic import write_npz
from ioc.progress import terminal_bar
from ioc.storage.cache import entry_path, read_entry, read_json, write_entry, write_json, written_at
from ioc.errors import IocError
from ioc.simulation import DT_RANGE_S

if TYPE_CHECKING:  # the solver stack is imported only when a simulation is built
    import pinocchio as pin

    from forward.gait_problem import GaitProblem
    from forward.gait_solver import GaitSolver
    from forward.limits import JointLimits
    from forward.phase_plan import PhasePlan
    from ioc.mocap.reference import Reference

FORWARD_VERSION = 8
# Where IPOPT starts: FDDP's solution (as the fddp backend gives it), or FDDP's cold guess.
IPOPT_STARTS = ("fddp", "guess")


@dataclass
class Simulation:
    """Everything built once for a subject's trial: reference, model, plan, problem and solver."""

    reference: Reference
    model: pin.Model
    plan: PhasePlan
    problem: GaitProblem
    solver: GaitSolver
    reference_key: str
    model_name: str = DEFAULT_MODEL  # forward.model_variants.MODELS

    def solve(self, weights: Weights | None = None, warm: Solution | None = None,
              progress: bool = False, initial: tuple[list[np.ndarray], list[np.ndarray]] | None = None) -> Solution:
        """Solve with these weights (the problem is re-weighted, never rebuilt): warm, or cold as GaitSolver does."""
        callback = progress_callback() if progress else None
        try:
            return self.solver.solve(weights, warm=warm, callback=callback, initial=initial)
        finally:
            if callback is not None:
                callback.close()

    def report(self, solution: Solution) -> dict:
        """The evaluation of a solution against this reference."""
        from ioc.simulation.evaluation import evaluate

        return evaluate(solution, self.reference, self.problem.model, self.plan, self.problem.physical.friction_mu,
                        self.problem.limits)


def build_simulation(subject_id: str, trial: str, weights: Weights, dt_s: float = 0.01,
                     max_iterations: int = 1000, nthreads: int = 2, reference: Reference | None = None,
                     contacts: str = DEFAULT_CONTACTS, model_name: str = DEFAULT_MODEL,
                     criteria: tuple[str, ...] = ()) -> Simulation:
    """Reference (cached, or the one given), scaled model (`model_name`: with toes or not; toe tips for a plan
    rolling onto them), phase plan (a named contact plan) and the FDDP problem for one trial (with items for
    the library `criteria`)."""
    from forward.forefoot import forward_model, has_toe_tip
    from forward.gait_solver import GaitSolver
    from ioc.simulation.gait_plan import plan_from_reference
    from ioc.mocap.pipeline import build_reference
    from ioc.mocap.reference import ReferenceOptions, cache_key
    from ioc.mocap.subjects import get_subject
    from ioc.assets import joint_limits

    check_solve_options(dt_s, max_iterations)
    if model_name not in MODELS:
        raise IocError(f"unknown model {model_name!r}: use one of {', '.join(MODELS)}")
    reference = reference or build_reference(subject_id, trial)
    try:
        model = forward_model(reference.model(), model_name, contacts)
    except ValueError as exc:
        raise IocError(str(exc)) from None
    limits = joint_limits(reference.model(), reference.body_mass_kg)
    # The plan is on the model the IK ran on (with its toe tips, if any): lifted onto a variant with toes.
    plan = plan_from_reference(reference, dt_s, limits, contacts, model if has_toe_tip(model) else None)
    if model_name != DEFAULT_MODEL:
        from forward.toes import lift_plan

        plan, limits = lift_plan(model, plan), joint_limits(model, reference.body_mass_kg)
    problem = gait_problem(model, plan, weights, reference.body_mass_kg, limits, criteria)
    solver = GaitSolver(problem, max_iterations=max_iterations, nthreads=nthreads)
    key = cache_key(get_subject(subject_id), trial, ReferenceOptions())
    return Simulation(reference, model, plan, problem, solver, key, model_name)


def check_solve_options(dt_s: float, max_iterations: int) -> None:
    """Refuse a knot length outside (0, 50 ms] or an iteration budget below 1 (Crocoddyl would bend them)."""
    low, high = DT_RANGE_S
    if not low < dt_s <= high:
        raise IocError(f"knot length {dt_s} s is out of range: give one in ({low:g}, {high:g}] s")
    if int(max_iterations) != max_iterations or max_iterations < 1:
        raise IocError(f"iteration budget {max_iterations} is out of range: give an integer >= 1")


def gait_problem(model: pin.Model, plan: PhasePlan, weights: Weights, mass_kg: float,
                 limits: JointLimits | None = None, criteria: tuple[str, ...] = ()) -> GaitProblem:
    """The paper's OCP on a plan with the shipped model data: posture profile, admissible sets (read here unless given),
    physical terms; with items for the library `criteria` too (weighted 0 unless the weights name them)."""
    from forward.gait_problem import GaitProblem
    from ioc.assets import joint_limits, posture_final_factor, posture_profile

    return GaitProblem(model, plan, weights, PhysicalWeights(), posture_final_factor(),
                       posture=posture_profile(model), limits=limits or joint_limits(model, mass_kg),
                       criteria=criteria)


def solution_key(sim: Simulation, weights: Weights, finish: bool = False) -> str:
    """Hash of everything a solution depends on (with `finish`: IPOPT's finish where FDDP stops short)."""
    import crocoddyl

    from forward.forefoot import TOE_TIP_REACH, has_toe_tip
    from forward.ipopt_finish import MAX_IPOPT_ITERATIONS

    problem = sim.problem
    # The admissible sets as the OCP reads them: bounds where the barriers start, the posture profile.
    admissible = [np.asarray(getattr(problem.admissible, f.name)).tolist() for f in fields(problem.admissible)]
    payload = [sim.reference_key, [p.contacts for p in sim.plan.phases], weights.as_dict(), sim.plan.dt_s, asdict(problem.physical),
               problem.posture_final_factor, admissible, sim.solver.max_iterations, sim.solver.th_stop,
               FORWARD_VERSION, crocoddyl.__version__] + (["ipopt finish", MAX_IPOPT_ITERATIONS] if finish else [])
    if sim.model_name != DEFAULT_MODEL:  # the human model's keys stay those of the caches already written
        payload.append(["model", sim.model_name])
    if has_toe_tip(sim.model):  # its plan's contacts are the rolling plan's, on other points
        payload.append(["toe tip reach", TOE_TIP_REACH])
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def simulate(subject_id: str, trial: str, weights: Weights, dt_s: float = 0.01,
             max_iterations: int = 1000, use_cache: bool = True, progress: bool = False,
             nthreads: int = 2, finish: bool = False, contacts: str = DEFAULT_CONTACTS,
             model_name: str = DEFAULT_MODEL, criteria: tuple[str, ...] = ()) -> tuple[Simulation, Solution]:
    """Solve the subject's cycle (a named contact plan and model) from the standard guess; a converged solution is cached."""
    sim = build_simulation(subject_id, trial, weights, dt_s, max_iterations, nthreads, contacts=contacts,
                           model_name=model_name, criteria=criteria)
    return sim, cached_solve(sim, weights, use_cache, progress, finish)


def cached_solve(sim: Simulation, weights: Weights, use_cache: bool = True, progress: bool = False,
                 finish: bool = False) -> Solution:
    """FDDP from the standard guess (with `finish`, then IPOPT where it stops short), or the cached solution; a converged one is cached."""
    path = solution_path(sim, weights, finish)
    cached = read_entry(path, load_solution) if use_cache else None
    if cached is not None:
        cached.cached_at = written_at(path)
        return cached
    solution = sim.solve(weights, progress=progress)
    if finish:
        from forward.ipopt_finish import finish as ipopt_finish

        solution = ipopt_finish(sim.problem, weights, solution)
    if solution.converged:
        write_entry(path, lambda p: save_solution(solution, p))
    return solution


def cached_solves(sim: Simulation, weight_sets: list[Weights], workers: int = 1,
                  finish: bool = False) -> list[Solution]:
    """`cached_solve` of several weight sets, the ones not cached solved side by side on `workers` processes."""
    from forward.solver_pool import SolverPool, SolveTask

    paths = [solution_path(sim, w, finish) for w in weight_sets]
    cached = {i: read_entry(p, load_solution) for i, p in enumerate(paths)}
    missing = [i for i, solution in cached.items() if solution is None]
    with SolverPool(sim.problem, workers, sim.solver.max_iterations, sim.solver.th_stop, sim.solver.warm_th_stop,
                    sim.solver.nthreads) as pool:
        solved = dict(zip(missing, pool.map([SolveTask(weight_sets[i]) for i in missing])))
    if finish:
        from forward.ipopt_finish import finish as ipopt_finish

        solved = {i: ipopt_finish(sim.problem, weight_sets[i], s) for i, s in solved.items()}
    for i, solution in solved.items():
        if solution.converged:
            write_entry(paths[i], lambda p, s=solution: save_solution(s, p))
    return [solved[i] if i in solved else cached[i] for i in range(len(paths))]


def solution_path(sim: Simulation, weights: Weights, finish: bool = False) -> Path:
    """Where the cache keeps the solution of these weights on this simulation."""
    key = solution_key(sim, weights, finish)
    return entry_path("simulation", f"{sim.reference.subject}_{sim.reference.trial}_{key[:20]}.npz")


def simulate_ipopt(subject_id: str, trial: str, weights: Weights, dt_s: float = 0.01,
                   max_iterations: int = 1000, constraints: str = "soft", use_cache: bool = True,
                   start: str = "fddp", contacts: str = DEFAULT_CONTACTS,
                   model_name: str = DEFAULT_MODEL) -> tuple[Simulation, Solution, dict]:
    """The same OCP by CasADi multiple shooting and IPOPT, from an FDDP solution or from FDDP's guess.

    From the guess IPOPT can end in a far worse local optimum than FDDP's (measured on s02), so
    by default FDDP solves first (or its cached solution is read) and IPOPT refines that.
    Returns the simulation, the solution and IPOPT's extras (status, largest constraint
    violation, active inequalities, start); a converged solution is cached with its extras. An
    NLP larger than the machine's memory is refused before anything is built.
    """
    from forward.casadi.memory import NlpTooLarge, check_memory
    from forward.casadi.problem import CasadiGaitProblem
    from ioc.errors import IocError
    from ioc.simulation.gait_plan import plan_from_reference
    from ioc.mocap.pipeline import build_reference

    reference = build_reference(subject_id, trial)
    try:
        check_memory(plan_from_reference(reference, dt_s, contacts=contacts).n_action_models,
                     tuple(name for name, _ in getattr(weights, "library", ())))
    except NlpTooLarge as exc:
        raise IocError(f"{subject_id} {trial}: {exc}") from exc
    if start not in IPOPT_STARTS:
        raise IocError(f"unknown IPOPT start {start!r}: use one of {', '.join(IPOPT_STARTS)}")
    sim = build_simulation(subject_id, trial, weights, dt_s, reference=reference, contacts=contacts,
                           model_name=model_name)
    key = solution_key(sim, weights) + f"ipopt-{constraints}-{max_iterations}-{start}"
    path = entry_path("simulation", f"{subject_id}_{trial}_ipopt_{hashlib.sha256(key.encode()).hexdigest()[:20]}.npz")
    extras_path = path.with_suffix(".json")
    if use_cache:
        cached, cached_extras = read_entry(path, load_solution), read_json(extras_path)
        if cached is not None and cached_extras is not None:
            return sim, cached, cached_extras
    warm = None if start == "guess" else cached_solve(sim, weights, use_cache)
    nlp = CasadiGaitProblem(sim.problem, constraints, max_iterations=max_iterations)
    result = nlp.solve(weights, warm=warm)
    extras = {"backend": "casadi", "constraints": constraints, "ipopt_start": start,
              "ipopt_status": result.status, "constraint_violation_max": result.constraint_violation_max,
              "active_constraints": result.active_constraints}
    if warm is not None:
        extras.update(start_cost=warm.cost, start_converged=warm.converged)
    if result.solution.converged and write_entry(path, lambda p: save_solution(result.solution, p)):
        write_json(extras_path, extras)
    return sim, result.solution, extras


_ARRAYS = ("time_s", "xs", "us", "phase_index")
_HEADER = ("kinds", "contacts", "cost_terms", "converged", "iterations", "stop", "solve_time_s",
           "dynamics_gap_max", "reason", "nq", "finish")


def save_solution(solution: Solution, path: Path) -> None:
    """One .npz (arrays + JSON header), written to a temporary file and renamed."""
    arrays = {k: getattr(solution, k) for k in _ARRAYS}
    arrays.update({f"force:{p}": f for p, f in solution.forces_n.items()})
    write_npz(path, {k: getattr(solution, k) for k in _HEADER}, arrays)


def load_solution(path: Path) -> Solution:
    """Read a solution written by `save_solution`."""
    with np.load(path, allow_pickle=False) as z:
        header = json.loads(str(z["header"]))
        arrays = {k: z[k] for k in _ARRAYS}
        forces = {k.split(":", 1)[1]: z[k] for k in z.files if k.startswith("force:")}
    return Solution(forces_n=forces, **arrays, **header)


def progress_callback():
    """A Crocoddyl callback drawing the FDDP iterations as a tqdm bar on a terminal (None in a log)."""
    import crocoddyl

    bar = terminal_bar(None, "FDDP")
    if bar is None:
        return None

    class FddpProgress(crocoddyl.CallbackAbstract):
        def __call__(self, solver) -> None:
            bar.set_postfix_str(f"cost {solver.cost:.6g}, stop {solver.stop:.3g}", refresh=False)
            bar.update(1)

        def close(self) -> None:
            bar.close()

    return FddpProgress()
