"""`ioc fit`: a subject's weights from its MoCap (KKT, then bilevel; or single-level), against the paper's weights.

KKT works on the reference reconstructed on the model's dynamics; the bilevel search starts from
the better of the KKT weights and the paper's; the single-level fit from the paper's weights and
gait. The result's weights are re-solved with the full FDDP budget. A converged fit's summary is cached, keyed by
everything it depends on.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from forward.angles import TABLE_I
from forward.model_variants import DEFAULT_MODEL, MODELS
from forward.phase_plan import CONTACT_PLANS, DEFAULT_CONTACTS
from forward.weights import CostWeights, PhaseWeights, Weights, criteria_from_option
from ioc.errors import IocError
from ioc.estimators.names import DEFAULT_OUTER, FIT_METHODS

if TYPE_CHECKING:
    from forward.solution import Solution
    from ioc.estimators.bilevel import BilevelIOC
    from ioc.estimators.kkt import KKTResidualIOC
    from ioc.estimators.reconstruction import Reconstruction
    from ioc.estimators.single_level import SingleLevelIOC
    from ioc.simulation.simulate import Simulation

SAGITTAL_ANGLES = tuple(f"{j}_{s}_{m}" for s in "rl" for j, m in (("hip", "flexion"), ("knee", "flexion"),
                                                                   ("ankle", "dorsiflexion")))
FIT_VERSION = 5
PAPER = "paper"


@dataclass(frozen=True)
class FitOptions:
    """Options of a subject's fit (part of its cache key)."""

    method: str = "both"
    max_solves: int = 20  # bilevel inner solves
    inner_iterations: int = 60  # FDDP iterations per bilevel solve
    final_iterations: int = 1000  # FDDP iterations of each final solve (as `ioc simulate`: s01 needed > 400)
    reconstruction_iterations: int = 200  # FDDP iterations of the MoCap reference's reconstruction
    outer: str = DEFAULT_OUTER  # the bilevel's outer method (ioc.estimators.names.OUTERS)
    warm_start: str = "start"  # the bilevel's solves from the start's solution, or the reconstructed MoCap
    single_level_iterations: int = 25  # SQP iterations of the single-level fit
    single_level_fddp_iterations: int = 20  # FDDP steps on the gait per single-level iteration
    weights_per: str = "cycle"  # one set of weights, or one per contact phase (ioc.estimators.kkt.WEIGHTS_PER)
    ipopt_finish: bool = True  # IPOPT finishes the final solves FDDP stops short of (forward.ipopt_finish)
    contacts: str = DEFAULT_CONTACTS  # the forward problem's contact plan (forward.phase_plan.CONTACT_PLANS)
    model: str = DEFAULT_MODEL  # the subject model's variant (forward.model_variants.MODELS)
    criteria: str = PAPER  # the basis: the paper's six, plus "all" or some of the library's (forward.criteria)

    def __post_init__(self) -> None:
        from ioc.estimators.kkt import check_weights_per

        try:
            criteria_from_option(self.criteria)
        except ValueError as exc:
            raise IocError(str(exc)) from None
        if self.criteria != PAPER and self.method == "single-level":
            raise IocError("the single-level fit searches the paper's six weights: use --method kkt, bilevel or "
                           "both with --criteria")

        if self.method not in FIT_METHODS:
            raise IocError(f"unknown fit method {self.method!r}: use one of {', '.join(FIT_METHODS)}")
        check_weights_per(self.weights_per)
        if self.contacts not in CONTACT_PLANS:
            raise IocError(f"unknown contact plan {self.contacts!r}: use one of {', '.join(CONTACT_PLANS)}")
        if self.model not in MODELS:
            raise IocError(f"unknown model {self.model!r}: use one of {', '.join(MODELS)}")
        if self.weights_per == "phase" and self.method in ("bilevel", "single-level"):
            raise IocError("weights per phase take their phase profile from the KKT fit (the bilevel search moves "
                           "each term's level over it): use --method kkt or both")
        if self.method in ("bilevel", "both"):
            from ioc.estimators.bilevel import check_search_options

            check_search_options(self.outer, self.warm_start)


@dataclass
class SubjectFit:
    """A subject's fitted weights, the gaits they and the paper's weights give, and how they compare."""

    subject: str
    trial: str
    options: FitOptions
    simulation: Simulation
    paper_weights: CostWeights
    weights: Weights  # one set, or PhaseWeights
    fitted: Solution
    paper: Solution
    kkt: KKTResidualIOC | None = None
    bilevel: BilevelIOC | None = None
    reconstruction: Reconstruction | None = None
    final_losses: dict = field(default_factory=dict)  # loss of each final candidate, full FDDP budget
    final_solutions: dict = field(default_factory=dict)  # each final candidate's full solve
    chosen: str = "fitted"  # which candidate the weights are: fitted, start (of the search) or paper
    fit_time_s: float = 0.0
    stage_times_s: dict = field(default_factory=dict)  # wall time of each stage of the fit
    final_solved: tuple[str, ...] = ("fitted",)  # the candidates solved with the full budget here
    test: dict = field(default_factory=dict)
    single_level: SingleLevelIOC | None = None
    proposed: tuple[str, ...] = ()  # the library criteria the KKT fit proposed (forward.criteria)
    kkt_residuals_without: dict = field(default_factory=dict)  # the KKT residual without each library criterion

    def curves(self) -> dict[str, dict[str, np.ndarray]]:
        """Table I angles on the cycle axis of the reference, the paper-weight and the fitted gait."""
        from ioc.simulation.evaluation import reference_angles, simulated_angles

        model = self.simulation.model
        gaits = (("reference", reference_angles(self.simulation.reference)),
                 ("paper", simulated_angles(self.paper, model)), ("fitted", simulated_angles(self.fitted, model)))
        return {gait: {n: a[n] for n in TABLE_I} for gait, a in gaits}

    def convergence(self) -> dict:
        """Whether every final solve converged (the paper's, each candidate's, the test trial's), and why not."""
        solves = {name: solve_status(sol) for name, sol in {"paper": self.paper, **self.final_solutions}.items()}
        solves.update(self.test.get("test_solves", {}))
        failed = [f"{name}: {s['reason']}" for name, s in solves.items() if not s["converged"]]
        return {"converged": not failed, "reason": "; ".join(failed), "solves": solves}

    def summary(self) -> dict:
        """Everything `ioc fit --json` prints."""
        fitted, paper = self.simulation.report(self.fitted), self.simulation.report(self.paper)
        from ioc.provenance import code_version

        out = {
            "subject": self.subject, "trial": self.trial, "method": self.options.method, "code": code_version(),
            "contacts": self.options.contacts, "model": self.options.model, "criteria": self.options.criteria,
            "weights": self.weights.as_dict(), "paper_weights": self.paper_weights.as_dict(),
            **self.convergence(),
            "rmse_deg_fitted": fitted["rmse_deg"], "rmse_deg_paper": paper["rmse_deg"],
            "mean_abs_rom_diff_fitted_deg": fitted["mean_abs_rom_diff_deg"],
            "mean_abs_rom_diff_paper_deg": paper["mean_abs_rom_diff_deg"],
            "table_i": [{"rotation": n, "rom_ref_deg": fitted["rom_ref_deg"][n],
                         "rom_paper_deg": paper["rom_sim_deg"][n], "rom_fitted_deg": fitted["rom_sim_deg"][n]}
                        for n in TABLE_I],
            "physics_fitted": {k: fitted[k] for k in ("min_normal_force_n", "max_friction_cone_violation_n",
                                                       "min_swing_clearance_m", "max_abs_torque_nm_per_kg")},
            "com_error_max_m": {"fitted": fitted["com_error_m"]["max"], "paper": paper["com_error_m"]["max"]},
            "final_losses": self.final_losses, "chosen": self.chosen,
            "kkt_residual": None, "identifiability": None, "n_solves": len(self.final_solved), "final_solved": list(self.final_solved),
            "fit_time_s": self.fit_time_s, "stage_times_s": self.stage_times_s,
            "curves": {gait: {n: a.tolist() for n, a in angles.items() if n in SAGITTAL_ANGLES}
                       for gait, angles in self.curves().items()},
            **self.test,
        }
        if self.kkt is not None:
            out.update(kkt_weights=self.kkt.weights_.as_dict(), kkt_residual=self.kkt.residual_,
                       identifiability=self.kkt.identifiability_, kkt_unidentifiable=self.kkt.unidentifiable_,
                       kkt_at_bound=self.kkt.at_bound_, kkt_fit_time_s=self.kkt.fit_time_s_,
                       kkt_proposed=list(self.proposed), kkt_residuals_without=self.kkt_residuals_without)
        if self.reconstruction is not None:
            r = self.reconstruction
            out["reconstruction"] = {"raw_dynamics_gap": r.raw_dynamics_gap, "dynamics_gap": r.dynamics_gap,
                                     "angle_rmse_deg": r.angle_rmse_deg,
                                     "converged": r.converged, "iterations": r.iterations}
        if self.bilevel is not None:
            # The search's solves plus the final full solves (the paper's was solved before the search,
            # and a start that is the paper's weights is not solved again).
            out.update(n_solves=self.bilevel.n_solves_ + len(self.final_solved), bilevel_start_loss=self.bilevel.start_loss_,
                       bilevel_loss=self.bilevel.loss_, bilevel_unused_guesses=self.bilevel.n_unused_guesses_,
                       bilevel_identifiability=self.bilevel.identifiability_,
                       bilevel_history=[asdict(e) for e in self.bilevel.history_])
        if self.single_level is not None:
            sl = self.single_level
            out.update(single_level_start_loss=sl.start_loss_, single_level_loss=sl.loss_,
                       single_level_identifiability=sl.identifiability_, single_level_iterations=sl.n_iterations_,
                       single_level_fddp_iterations=sum(e.fddp_iterations for e in sl.history_),
                       single_level_history=[asdict(e) for e in sl.history_])
        return out


def solve_status(solution: Solution) -> dict:
    """Whether a final solve converged, in how many iterations, and why not."""
    return {"converged": bool(solution.converged), "iterations": solution.iterations, "reason": solution.reason,
            "finish": solution.finish}


def fit_subject(subject_id: str, trial: str = "normal", options: FitOptions | None = None,
                test_trial: str | None = None, nthreads: int = 2, progress: bool = False,
                workers: int = 1) -> SubjectFit:
    """Fit the six weights to one subject's trial and simulate both weight sets.

    workers: processes for the solves that do not depend on each other (the bilevel's starts,
    first simplex and identifiability solves, the final candidates, the test trial's two gaits);
    the result is the same whatever their number.
    """
    from forward.solver_pool import SolverPool, SolveTask
    from ioc.assets import load_weights
    from ioc.estimators.bilevel import BilevelIOC
    from ioc.estimators.demonstration import from_reference, gait_loss
    from ioc.estimators.kkt import KKTResidualIOC
    from ioc.estimators.reconstruction import reconstruct
    from ioc.simulation.simulate import simulate
    from ioc.study.criteria import kkt_residuals_without, proposed_weights

    options = options or FitOptions()
    if test_trial == trial:
        raise IocError(f"--test-trial {test_trial} is the trial the weights are fitted on; a test trial must be "
                       "one the fit never sees (use the other of normal and fast)")
    started = time.perf_counter()
    # The named weight sets are read once, here: the estimators are given weights, not names.
    paper = load_weights(PAPER)
    library = criteria_from_option(options.criteria)
    # The problem carries the library's items (weighted 0 by the paper's weights: the paper's gait is the same).
    sim, paper_solution = simulate(subject_id, trial, paper, max_iterations=options.final_iterations,
                                   nthreads=nthreads, finish=options.ipopt_finish, contacts=options.contacts,
                                   model_name=options.model, criteria=library)
    stage_times_s = {"paper_solve": time.perf_counter() - started}
    demonstration = from_reference(sim)
    kkt = reconstruction = bilevel = None
    residuals_without: dict[str, float] = {}
    proposed = library  # the library criteria the KKT fit proposes (all without a KKT fit)
    # The paper's weights as the fit's kind of weights, over its basis.
    paper_basis = paper.with_criteria(dict.fromkeys(library, 0.0))
    paper_start = (PhaseWeights.uniform(paper_basis, sim.problem.phase_names()) if options.weights_per == "phase"
                   else paper_basis)
    kkt_fitted, searched = options.method in ("kkt", "both"), options.method in ("bilevel", "both")
    if kkt_fitted or (searched and options.warm_start == "demonstration"):
        reconstruction = reconstruct(demonstration, paper_solution, options.reconstruction_iterations,
                                     nthreads=nthreads)
        stage_times_s["reconstruction"] = reconstruction.solve_time_s
    if kkt_fitted:
        kkt = KKTResidualIOC(start=paper, weights_per=options.weights_per).fit(reconstruction.demonstration)
        weights, proposed = proposed_weights(kkt, library)
        stage_times_s["kkt"] = kkt.fit_time_s_
        if library:
            kkt_started = time.perf_counter()
            residuals_without = kkt_residuals_without(kkt, library)
            stage_times_s["kkt_without"] = time.perf_counter() - kkt_started
    single_level = None
    if options.method == "single-level":
        from ioc.estimators.single_level import SingleLevelIOC

        # From the paper's weights and their converged gait: the gait and the weights then move together.
        single_level = SingleLevelIOC(start=paper, max_iterations=options.single_level_iterations,
                                      inner_iterations=options.single_level_fddp_iterations, nthreads=nthreads,
                                      progress=progress)
        single_level.fit(demonstration, initial=paper_solution)
        weights = single_level.weights_
        stage_times_s["single_level"] = single_level.fit_time_s_
    if searched:
        # From the KKT weights, and from the paper's too (the search keeps the better).
        first, extra = (weights, (paper_start,)) if kkt is not None else (paper_basis, ())
        # Free: the basis but the torque weight (BilevelIOC's default), the whole library with it: an outer
        # iteration costs one solve whatever their number (outer "sensitivity"), and the KKT fit, which
        # proposes where they start, sets most of them apart from 0 on no MoCap gait (s07: none).
        bilevel = BilevelIOC(start=first, extra_starts=extra, max_solves=options.max_solves,
                             max_iterations=options.inner_iterations, outer=options.outer,
                             warm_start=options.warm_start, final_iterations=options.final_iterations,
                             nthreads=nthreads, workers=workers, progress=progress)
        # Solves start from the MoCap reconstructed on the model's dynamics; the loss is against the MoCap.
        bilevel.fit(reconstruction.demonstration if options.warm_start == "demonstration" else demonstration)
        weights = bilevel.weights_
        stage_times_s["bilevel"] = bilevel.fit_time_s_
    # Every candidate is solved as the paper's weights are, from the standard guess with the same
    # budget: a warm start from the search would add its iterations to the fitted gait only.
    to_solve = {"fitted": weights}
    if bilevel is not None and bilevel.start_weights_ not in (weights, paper_start):
        # The search judged solves of options.inner_iterations; with the full budget the ranking
        # can change, so the search's start and the paper's weights are judged the same way and
        # the best is kept: the fit is never worse than where it started, or than the paper.
        to_solve["start"] = bilevel.start_weights_
    # The search solved its result so, beside its identifiability solves.
    solved = {"fitted": bilevel.final_solution_} if bilevel is not None else {}
    final_started = time.perf_counter()
    unsolved = [name for name in to_solve if name not in solved]
    if unsolved:  # no pool (its solver, its workers) for nothing to solve
        with SolverPool(sim.problem, workers, options.final_iterations, nthreads=nthreads) as pool:
            solved.update(zip(unsolved, pool.map([SolveTask(to_solve[name]) for name in unsolved])))
    if options.ipopt_finish:
        from forward.ipopt_finish import finish

        solved = {name: finish(sim.problem, to_solve[name], solution) for name, solution in solved.items()}
    stage_times_s["final_solves"] = time.perf_counter() - final_started
    candidates = {name: (to_solve[name], solved[name]) for name in to_solve}
    if bilevel is not None or single_level is not None:
        candidates["paper"] = (paper_start, paper_solution)
    if bilevel is not None:
        if "start" not in candidates and bilevel.start_weights_ == paper_start:
            candidates["start"] = candidates["paper"]
    losses = {k: gait_loss(solution, demonstration) for k, (_, solution) in candidates.items()}
    chosen = min(losses, key=losses.get)
    weights, fitted = candidates[chosen]
    result = SubjectFit(subject_id, trial, options, sim, paper, weights, fitted, paper_solution, kkt, bilevel,
                        reconstruction, final_losses=losses, chosen=chosen,
                        final_solutions={k: sol for k, (_, sol) in candidates.items()}, final_solved=tuple(to_solve),
                        single_level=single_level, proposed=proposed, kkt_residuals_without=residuals_without)
    if test_trial:
        test_started = time.perf_counter()
        result.test = transfer(subject_id, test_trial, weights, paper, options.final_iterations, nthreads, workers,
                               options.ipopt_finish, options.contacts, options.model, library)
        stage_times_s["test_trial"] = time.perf_counter() - test_started
    result.stage_times_s = stage_times_s
    result.fit_time_s = time.perf_counter() - started
    return result


def transfer(subject_id: str, trial: str, weights: Weights, paper_weights: CostWeights, max_iterations: int,
             nthreads: int, workers: int = 1, finish: bool = False, contacts: str = DEFAULT_CONTACTS,
             model_name: str = DEFAULT_MODEL, criteria: tuple[str, ...] = ()) -> dict:
    """Weights fitted on one trial predicting another (its own plan): RMSE fitted vs paper."""
    from ioc.simulation.simulate import build_simulation, cached_solves

    sim = build_simulation(subject_id, trial, paper_weights, max_iterations=max_iterations, nthreads=nthreads,
                           contacts=contacts, model_name=model_name, criteria=criteria)
    paper, fitted = cached_solves(sim, [paper_weights, weights], workers, finish)
    solves = {"test_fitted": solve_status(fitted), "test_paper": solve_status(paper)}
    return {"test_trial": trial, "rmse_deg_test_fitted": sim.report(fitted)["rmse_deg"],
            "rmse_deg_test_paper": sim.report(paper)["rmse_deg"], "test_converged": bool(fitted.converged),
            "test_solves": solves}


def fit_key(subject_id: str, trial: str, options: FitOptions, test_trial: str | None) -> str:
    """Hash of everything a fit's summary depends on."""
    import crocoddyl

    from ioc.mocap.reference import ReferenceOptions, cache_key
    from ioc.simulation.simulate import FORWARD_VERSION
    from ioc.mocap.subjects import get_subject
    from ioc.assets import weight_sets

    settings = asdict(options)
    # The human model's and the paper basis's fits keep the keys they were cached under.
    if settings["model"] == DEFAULT_MODEL:
        del settings["model"]
    if settings["criteria"] == PAPER:
        del settings["criteria"]
    payload = [cache_key(get_subject(subject_id), trial, ReferenceOptions()), settings, test_trial,
               weight_sets(), FIT_VERSION, FORWARD_VERSION, crocoddyl.__version__]
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def cached_fit_summary(subject_id: str, trial: str = "normal", options: FitOptions | None = None,
                       test_trial: str | None = None, nthreads: int = 1) -> dict:
    """A fit's summary from the cache, or fitted now (and cached when it converged)."""
    from ioc.storage.atomic import json_safe
    from ioc.storage.cache import read_json, write_json

    options = options or FitOptions()
    path = _fit_path(subject_id, trial, options, test_trial)
    cached = read_json(path)
    if cached is not None:
        return cached
    summary = fit_subject(subject_id, trial, options, test_trial, nthreads).summary()
    if summary["converged"]:
        write_json(path, json_safe(summary))
    return summary


def _fit_path(subject_id: str, trial: str, options: FitOptions, test_trial: str | None):
    """The cache entry of a fit."""
    from ioc.storage.cache import entry_path

    return entry_path("fit", f"{subject_id}_{trial}_{fit_key(subject_id, trial, options, test_trial)[:20]}.json")


def cached_fit(subject_id: str, trial: str = "normal", options: FitOptions | None = None) -> dict | None:
    """A fit's summary if the cache holds it (nothing is fitted)."""
    from ioc.storage.cache import read_json

    return read_json(_fit_path(subject_id, trial, options or FitOptions(), None))
