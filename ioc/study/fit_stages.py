"""`ioc fit` as a sequence of named stages, each reading and writing named fields of one FitState.

paper_solve -> reconstruction -> proposal -> single_level -> search -> final_solves -> choice ->
selection -> transfer. A stage runs when its `runs` test on the options holds; its wall time goes to the
summary's stage_times_s under its name. A new estimator or basis is one more Stage in STAGES.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from forward.weights import CostWeights, PhaseWeights, Weights

if TYPE_CHECKING:
    from forward.solution import Solution
    from ioc.estimators.bilevel import BilevelIOC
    from ioc.estimators.demonstration import Demonstration
    from ioc.estimators.kkt import KKTResidualIOC
    from ioc.estimators.reconstruction import Reconstruction
    from ioc.estimators.single_level import SingleLevelIOC
    from ioc.simulation.simulate import Simulation
    from ioc.study.fit_options import FitOptions


@dataclass
class FitState:
    """What the stages of one subject's fit read and write."""

    subject: str
    trial: str
    options: FitOptions
    paper: CostWeights  # the paper's weights, read once: the estimators are given weights, not names
    library: tuple[str, ...]  # the library criteria of the basis (forward.criteria)
    test_trial: str | None = None
    nthreads: int = 2
    workers: int = 1
    progress: bool = False
    simulation: Simulation | None = None
    paper_solution: Solution | None = None
    demonstration: Demonstration | None = None  # the MoCap on the problem's knots
    paper_start: Weights | None = None  # the paper's weights over the fit's basis, per phase if the fit is
    reconstruction: Reconstruction | None = None
    kkt: KKTResidualIOC | None = None
    proposed: tuple[str, ...] = ()  # the library criteria the KKT fit proposes (all without a KKT fit)
    kkt_residuals_without: dict = field(default_factory=dict)  # and "selected": the six with `selected` alone
    selected: tuple[str, ...] = ()  # the library criteria the chosen weights keep (ioc.study.criteria.selected)
    single_level: SingleLevelIOC | None = None
    bilevel: BilevelIOC | None = None
    weights: Weights | None = None  # the latest stage's weights
    to_solve: dict = field(default_factory=dict)  # candidate name -> weights, solved with the full budget
    candidates: dict = field(default_factory=dict)  # candidate name -> (weights, full solve)
    losses: dict = field(default_factory=dict)  # candidate name -> loss against the MoCap
    chosen: str = "fitted"
    test: dict = field(default_factory=dict)
    stage_times_s: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Stage:
    """One step of the fit: the FitState fields it needs set, those it sets, when it runs."""

    name: str
    run: Callable[[FitState], None]
    reads: tuple[str, ...]
    writes: tuple[str, ...]
    runs: Callable[[FitState], bool] = lambda state: True


def _kkt_fitted(state: FitState) -> bool:
    return state.options.method in ("kkt", "both")


def _searched(state: FitState) -> bool:
    return state.options.method in ("bilevel", "both")


def solve_status(solution: Solution) -> dict:
    """Whether a final solve converged, in how many iterations, and why not."""
    return {"converged": bool(solution.converged), "iterations": solution.iterations, "reason": solution.reason,
            "finish": solution.finish}


def paper_solve(state: FitState) -> None:
    """The problem (with the library's items, weighted 0 by the paper's weights) and the paper's gait."""
    from ioc.estimators.demonstration import from_reference
    from ioc.simulation.simulate import simulate

    o = state.options
    state.simulation, state.paper_solution = simulate(
        state.subject, state.trial, state.paper, max_iterations=o.final_iterations, nthreads=state.nthreads,
        finish=o.ipopt_finish, contacts=o.contacts, model_name=o.model, criteria=state.library)
    state.demonstration = from_reference(state.simulation)
    basis = state.paper.with_criteria(dict.fromkeys(state.library, 0.0))
    state.paper_start = (PhaseWeights.uniform(basis, state.simulation.problem.phase_names())
                         if o.weights_per == "phase" else basis)
    state.proposed = state.library


def reconstruction(state: FitState) -> None:
    """The MoCap reconstructed on the model's dynamics: what the KKT fit reads and searches may start from."""
    from ioc.estimators.reconstruction import reconstruct

    state.reconstruction = reconstruct(state.demonstration, state.paper_solution,
                                       state.options.reconstruction_iterations, nthreads=state.nthreads)


def proposal(state: FitState) -> None:
    """The KKT fit over the basis: its weights, the library criteria it proposes, its residual without each."""
    from ioc.estimators.kkt import KKTResidualIOC
    from ioc.study.criteria import kkt_residuals_without, proposed_weights

    state.kkt = KKTResidualIOC(start=state.paper, weights_per=state.options.weights_per).fit(
        state.reconstruction.demonstration)
    state.weights, state.proposed = proposed_weights(state.kkt, state.library)
    if state.library:
        state.kkt_residuals_without = kkt_residuals_without(state.kkt, state.library)


def single_level(state: FitState) -> None:
    """From the paper's weights and their converged gait: the gait and the weights move together."""
    from ioc.estimators.single_level import SingleLevelIOC

    o = state.options
    state.single_level = SingleLevelIOC(start=state.paper, max_iterations=o.single_level_iterations,
                                        inner_iterations=o.single_level_fddp_iterations, nthreads=state.nthreads,
                                        progress=state.progress)
    state.single_level.fit(state.demonstration, initial=state.paper_solution)
    state.weights = state.single_level.weights_


def search(state: FitState) -> None:
    """The bilevel search from the KKT weights, and from the paper's too (it keeps the better)."""
    from ioc.estimators.bilevel import BilevelIOC

    o = state.options
    kkt = state.kkt is not None
    first, extra = (state.weights, (state.paper_start,)) if kkt else (state.paper_start, ())
    # Free: the basis but the torque weight (BilevelIOC's default), the whole library with it: an outer
    # iteration costs one solve whatever their number (outer "sensitivity"), and the KKT fit, which
    # proposes where they start, sets most of them apart from 0 on no MoCap gait (s07: none).
    # The result's full solve waits for the final solves' pool, beside the start's, unless the search
    # solves its identifiability (outers other than "sensitivity"), where it runs beside those.
    final = None if o.outer == "sensitivity" else o.final_iterations
    state.bilevel = BilevelIOC(start=first, extra_starts=extra, max_solves=o.max_solves,
                               max_iterations=o.inner_iterations, outer=o.outer, warm_start=o.warm_start,
                               final_iterations=final, nthreads=state.nthreads,
                               workers=state.workers, progress=state.progress,
                               sensitivity_hessian=o.sensitivity_hessian, phase_search=o.phase_search)
    # Solves start from the MoCap reconstructed on the model's dynamics; the loss is against the MoCap.
    state.bilevel.fit(state.reconstruction.demonstration if o.warm_start == "demonstration"
                      else state.demonstration)
    state.weights = state.bilevel.weights_


def final_solves(state: FitState) -> None:
    """Every candidate solved as the paper's weights are, from the standard guess with the same budget.

    A warm start from the search would add its iterations to the fitted gait only. The search judged
    solves of options.inner_iterations; with the full budget the ranking can change, so the search's
    start and the paper's weights are judged the same way: the fit is never worse than where it
    started, or than the paper.
    """
    from forward.solver_pool import SolverPool, SolveTask

    bilevel = state.bilevel
    state.to_solve = {"fitted": state.weights}
    if bilevel is not None and bilevel.start_weights_ not in (state.weights, state.paper_start):
        state.to_solve["start"] = bilevel.start_weights_
    # Solved beside the search's identifiability solves when it had some; else here, beside the start.
    solved = {"fitted": bilevel.final_solution_} if bilevel is not None and bilevel.final_solution_ is not None else {}
    unsolved = [name for name in state.to_solve if name not in solved]
    if unsolved:  # no pool (its solver, its workers) for nothing to solve
        with SolverPool(state.simulation.problem, state.workers, state.options.final_iterations,
                        nthreads=state.nthreads) as pool:
            solved.update(zip(unsolved, pool.map([SolveTask(state.to_solve[name]) for name in unsolved])))
    if state.options.ipopt_finish:
        from forward.ipopt_finish import finish

        solved = {name: finish(state.simulation.problem, state.to_solve[name], solution)
                  for name, solution in solved.items()}
    state.candidates = {name: (state.to_solve[name], solved[name]) for name in state.to_solve}


def choice(state: FitState) -> None:
    """The candidate with the lowest loss against the MoCap: the fitted weights, the search's start or the paper's."""
    from ioc.estimators.demonstration import gait_loss

    if state.bilevel is not None or state.single_level is not None:
        state.candidates["paper"] = (state.paper_start, state.paper_solution)
    if state.bilevel is not None and "start" not in state.candidates and state.bilevel.start_weights_ == state.paper_start:
        state.candidates["start"] = state.candidates["paper"]
    state.losses = {k: gait_loss(solution, state.demonstration) for k, (_, solution) in state.candidates.items()}
    state.chosen = min(state.losses, key=state.losses.get)
    state.weights = state.candidates[state.chosen][0]


def selection(state: FitState) -> None:
    """The library criteria the chosen weights keep, and the KKT fit's residual with the six and those alone."""
    from ioc.study.criteria import kept_criteria, kkt_residual_dropping

    state.selected = kept_criteria(state.weights, state.library)
    dropped = tuple(n for n in state.library if n not in state.selected)
    state.kkt_residuals_without["selected"] = kkt_residual_dropping(state.kkt, dropped)


def transfer(state: FitState) -> None:
    """The chosen weights predicting the held-out trial (its own plan): RMSE fitted vs paper."""
    from ioc.simulation.simulate import build_simulation, cached_solves
    o = state.options
    sim = build_simulation(state.subject, state.test_trial, state.paper, max_iterations=o.final_iterations,
                           nthreads=state.nthreads, contacts=o.contacts, model_name=o.model, criteria=state.library)
    paper, fitted = cached_solves(sim, [state.paper, state.weights], state.workers, o.ipopt_finish)
    solves = {"test_fitted": solve_status(fitted), "test_paper": solve_status(paper)}
    state.test = {"test_trial": state.test_trial, "rmse_deg_test_fitted": sim.report(fitted)["rmse_deg"],
                  "rmse_deg_test_paper": sim.report(paper)["rmse_deg"], "test_converged": bool(fitted.converged),
                  "test_solves": solves}


STAGES = (
    Stage("paper_solve", paper_solve, (), ("simulation", "paper_solution", "demonstration", "paper_start")),
    Stage("reconstruction", reconstruction, ("demonstration", "paper_solution"), ("reconstruction",),
          lambda s: _kkt_fitted(s) or (_searched(s) and s.options.warm_start == "demonstration")),
    Stage("proposal", proposal, ("reconstruction",), ("kkt", "weights", "proposed", "kkt_residuals_without"),
          _kkt_fitted),
    Stage("single_level", single_level, ("demonstration", "paper_solution"), ("single_level", "weights"),
          lambda s: s.options.method == "single-level"),
    Stage("search", search, ("demonstration", "paper_start"), ("bilevel", "weights"), _searched),
    Stage("final_solves", final_solves, ("weights", "simulation"), ("to_solve", "candidates")),
    Stage("choice", choice, ("candidates", "demonstration"), ("losses", "chosen", "weights")),
    Stage("selection", selection, ("kkt", "weights"), ("selected", "kkt_residuals_without"),
          lambda s: s.kkt is not None and bool(s.library)),
    Stage("transfer", transfer, ("weights",), ("test",), lambda s: bool(s.test_trial)),
)


# What each stage is called in the fit's progress lines.
STAGE_LABELS = {
    "paper_solve": "solving the gait with the paper's weights",
    "reconstruction": "reconstructing the reference's dynamics",
    "proposal": "KKT fit",
    "single_level": "single-level search",
    "search": "bilevel search",
    "final_solves": "final solves with the full iteration budget",
    "choice": "choosing among the candidates",
    "selection": "KKT residual with the selected criteria",
    "transfer": "predicting the held-out trial",
}


def _search_status(state: FitState) -> str:
    """The bilevel search's solves so far and its best loss (read while it runs)."""
    history = list(state.bilevel.history_) if state.bilevel is not None else []
    if not history:
        return ""
    return f"{len(history)}/{state.options.max_solves} solves, loss {min(e.loss for e in history):.2f} deg"


def run_stages(state: FitState, stages: tuple[Stage, ...] = STAGES) -> FitState:
    """Run each stage whose test holds, in order, timing each; a stage whose inputs no stage wrote is refused.

    With `state.progress`, each stage prints a line as it starts and, when stderr is not a
    terminal (a log file), one at least every 30 s while it runs.
    """
    from ioc.progress import on_terminal, reported

    beat = not on_terminal()
    for stage in stages:
        if not stage.runs(state):
            continue
        missing = [name for name in stage.reads if getattr(state, name) in (None, {})]
        if missing:
            raise RuntimeError(f"fit stage {stage.name!r} reads {', '.join(missing)}, which no stage before it wrote")
        started = time.perf_counter()
        status = (lambda: _search_status(state)) if stage.name == "search" else None
        with reported(f"{state.subject}: {STAGE_LABELS.get(stage.name, stage.name)}", status,
                      enabled=state.progress, heartbeat=beat):
            stage.run(state)
        state.stage_times_s[stage.name] = time.perf_counter() - started
    return state
