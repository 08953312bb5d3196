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
from forward.model_variants import DEFAULT_MODEL
from forward.weights import CostWeights, Weights, criteria_from_option
from ioc.errors import IocError
from ioc.estimators.names import HESSIANS, PHASE_SEARCHES
from ioc.study.fit_options import PAPER, FitOptions
from ioc.study.fit_stages import solve_status

if TYPE_CHECKING:
    from forward.solution import Solution
    from ioc.estimators.bilevel import BilevelIOC
    from ioc.estimators.kkt import KKTResidualIOC
    from ioc.estimators.reconstruction import Reconstruction
    from ioc.estimators.single_level import SingleLevelIOC
    from ioc.simulation.simulate import Simulation

FIT_VERSION = 6  # 6: the bilevel search under its ceiling (ioc.estimators.search_space)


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
    selected: tuple[str, ...] = ()  # the library criteria the chosen weights keep

    def curves(self) -> dict[str, dict[str, np.ndarray]]:
        """The pelvis's and Table I's angles on the cycle axis of the reference, the paper-weight and the fitted gait."""
        from ioc.simulation.evaluation import CURVE_ANGLES, reference_angles, simulated_angles

        model = self.simulation.model
        gaits = (("reference", reference_angles(self.simulation.reference)),
                 ("paper", simulated_angles(self.paper, model)), ("fitted", simulated_angles(self.fitted, model)))
        return {gait: {n: a[n] for n in CURVE_ANGLES} for gait, a in gaits}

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
            "curves": {gait: {n: a.tolist() for n, a in angles.items()} for gait, angles in self.curves().items()},
            "phases": self.simulation.plan.phase_spans_pct(),
            **self.test,
        }
        if self.kkt is not None:
            out.update(kkt_weights=self.kkt.weights_.as_dict(), kkt_residual=self.kkt.residual_,
                       identifiability=self.kkt.identifiability_, kkt_unidentifiable=self.kkt.unidentifiable_,
                       kkt_at_bound=self.kkt.at_bound_, kkt_fit_time_s=self.kkt.fit_time_s_,
                       kkt_proposed=list(self.proposed), kkt_residuals_without=self.kkt_residuals_without,
                       kkt_selected=list(self.selected))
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


def fit_subject(subject_id: str, trial: str = "normal", options: FitOptions | None = None,
                test_trial: str | None = None, nthreads: int = 2, progress: bool = False,
                workers: int = 1) -> SubjectFit:
    """Fit the weights to one subject's trial and simulate both weight sets (the stages of ioc.study.fit_stages).

    workers: processes for the solves that do not depend on each other (the bilevel's starts,
    first simplex and identifiability solves, the final candidates, the test trial's two gaits);
    the result is the same whatever their number.
    """
    from ioc.assets import load_weights
    from ioc.study.fit_stages import FitState, run_stages

    options = options or FitOptions()
    if test_trial == trial:
        raise IocError(f"--test-trial {test_trial} is the trial the weights are fitted on; a test trial must be "
                       "one the fit never sees (use the other of normal and fast)")
    started = time.perf_counter()
    state = run_stages(FitState(subject_id, trial, options, load_weights(PAPER), criteria_from_option(options.criteria),
                                test_trial, nthreads, workers, progress))
    weights, fitted = state.candidates[state.chosen]
    result = SubjectFit(subject_id, trial, options, state.simulation, state.paper, weights, fitted,
                        state.paper_solution, state.kkt, state.bilevel, state.reconstruction,
                        final_losses=state.losses, chosen=state.chosen,
                        final_solutions={k: sol for k, (_, sol) in state.candidates.items()},
                        final_solved=tuple(state.to_solve), single_level=state.single_level,
                        proposed=state.proposed, kkt_residuals_without=state.kkt_residuals_without,
                        selected=state.selected,
                        test=state.test, stage_times_s=state.stage_times_s)
    result.fit_time_s = time.perf_counter() - started
    return result


def fit_key(subject_id: str, trial: str, options: FitOptions, test_trial: str | None) -> str:
    """Hash of everything a fit's summary depends on."""
    import crocoddyl

    from ioc.mocap.reference import ReferenceOptions, cache_key
    from ioc.simulation.simulate import FORWARD_VERSION
    from ioc.mocap.subjects import get_subject
    from ioc.assets import weight_sets

    settings = asdict(options)
    # The human model's, the paper basis's and the default search's fits keep the keys they were cached under.
    if settings["model"] == DEFAULT_MODEL:
        del settings["model"]
    if settings["criteria"] == PAPER:
        del settings["criteria"]
    for name, default in (("sensitivity_hessian", HESSIANS[0]), ("phase_search", PHASE_SEARCHES[0])):
        if settings[name] == default:
            del settings[name]
    payload = [cache_key(get_subject(subject_id), trial, ReferenceOptions()), settings, test_trial,
               weight_sets(), FIT_VERSION, FORWARD_VERSION, crocoddyl.__version__]
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def cached_fit_summary(subject_id: str, trial: str = "normal", options: FitOptions | None = None,
                       test_trial: str | None = None, nthreads: int = 1) -> dict:
    """A fit's summary from the cache, or fitted now (and cached when it converged)."""
    from ioc.storage.atomic import json_safe
    from ioc.storage.cache import read_json, write_json, written_at

    options = options or FitOptions()
    path = _fit_path(subject_id, trial, options, test_trial)
    cached = read_json(path)
    if cached is not None:
        return {**cached, "cached_at": written_at(path)}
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
