"""`ioc fit --trial A,B`: one set of weights fitted to several walking trials of a subject at once.

Each trial is solved with the paper's weights and reconstructed on the model's dynamics as in a
one-trial fit (ioc.study.fit_stages); the KKT fit then reads the stationarity conditions of all
of them as one system (ioc.estimators.stationarity.stacked): one set of weights, each trial its
own costates, a residual over all. The fitted weights are solved on every trial and, with
--test-trial, on one the fit never saw. The bilevel and single-level searches fit one trial's gait.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from forward.weights import criteria_from_option
from ioc.errors import IocError
from ioc.study.fit_options import PAPER, FitOptions


def check_trials(trials: Sequence[str], options: FitOptions, test_trial: str | None) -> None:
    """Refuse what a fit over several trials cannot do, before any work."""
    if len(set(trials)) != len(trials):
        raise IocError(f"--trial {','.join(trials)} names a trial twice")
    if test_trial in trials:
        raise IocError(f"--test-trial {test_trial} is one of the trials fitted; a test trial must be one the fit "
                       "never sees")
    if options.method != "kkt":
        raise IocError(f"--trial {','.join(trials)}: a fit over several trials is a KKT fit (--method kkt); the "
                       f"{options.method} search fits one trial's gait")
    if options.weights_per != "cycle":
        raise IocError("--weights-per phase fits one trial's phases: a fit over several trials has one set of "
                       "weights for the cycle")


def fit_trials(subject_id: str, trials: Sequence[str], options: FitOptions, test_trial: str | None = None,
               nthreads: int = 2, progress: bool = False, workers: int = 1) -> dict:
    """Fit one set of weights to several trials (KKT over all), solve it on each and on the test trial: the summary."""
    from ioc.assets import load_weights
    from ioc.estimators.kkt import KKTResidualIOC
    from ioc.estimators.stationarity import stacked, stationarity
    from ioc.progress import reported
    from ioc.simulation.simulate import cached_solves
    from ioc.study.fit_stages import STAGES, FitState, run_stages, solve_status

    check_trials(trials, options, test_trial)
    started = time.perf_counter()
    paper, library = load_weights(PAPER), criteria_from_option(options.criteria)
    first_stages = tuple(s for s in STAGES if s.name in ("paper_solve", "reconstruction"))
    states = [run_stages(FitState(subject_id, trial, options, paper, library, None, nthreads, workers, progress),
                         first_stages) for trial in trials]
    with reported(f"{subject_id}: KKT fit over {len(trials)} trials", enabled=progress):
        conditions = [stationarity(s.reconstruction.demonstration.problem, s.reconstruction.demonstration.xs,
                                   s.reconstruction.demonstration.us) for s in states]
        kkt = KKTResidualIOC(start=paper).fit_stationarity(
            stacked(conditions), f"{subject_id} {', '.join(trials)} reconstructions")
    per_trial, solves = {}, {}
    with reported(f"{subject_id}: the fitted weights on each trial", enabled=progress):
        for state, alone in zip(states, conditions):
            (fitted,) = cached_solves(state.simulation, [kkt.weights_], workers, options.ipopt_finish)
            per_trial[state.trial] = {"rmse_deg_fitted": state.simulation.report(fitted)["rmse_deg"],
                                      "rmse_deg_paper": state.simulation.report(state.paper_solution)["rmse_deg"],
                                      "kkt_residual_alone": KKTResidualIOC(start=paper).fit_stationarity(alone).residual_}
            solves[state.trial] = solve_status(fitted)
    summary = {
        "subject": states[0].simulation.reference.subject, "trials": list(trials), "method": "kkt",
        "weights": kkt.weights_.as_dict(), "paper_weights": paper.as_dict(), "kkt_residual": kkt.residual_,
        "kkt_unidentifiable": kkt.unidentifiable_, "per_trial": per_trial,
        "rmse_deg_fitted": float(np.mean([t["rmse_deg_fitted"] for t in per_trial.values()])),
        "rmse_deg_paper": float(np.mean([t["rmse_deg_paper"] for t in per_trial.values()])),
        "solves": solves, "converged": all(s["converged"] for s in solves.values()),
    }
    if test_trial:
        from ioc.simulation.simulate import build_simulation

        with reported(f"{subject_id}: predicting the held-out {test_trial} trial", enabled=progress):
            sim = build_simulation(subject_id, test_trial, paper, max_iterations=options.final_iterations,
                                   nthreads=nthreads, contacts=options.contacts, model_name=options.model,
                                   criteria=library)
            test_paper, test_fitted = cached_solves(sim, [paper, kkt.weights_], workers, options.ipopt_finish)
        summary.update(test_trial=test_trial, rmse_deg_test_fitted=sim.report(test_fitted)["rmse_deg"],
                       rmse_deg_test_paper=sim.report(test_paper)["rmse_deg"],
                       test_solves={"test_fitted": solve_status(test_fitted), "test_paper": solve_status(test_paper)})
        summary["converged"] = summary["converged"] and bool(test_fitted.converged)
    summary["fit_time_s"] = time.perf_counter() - started
    return summary


def print_trials_fit(summary: dict) -> None:
    """The summary of a fit over several trials, for a terminal."""
    lines = [f"{summary['subject']}: one set of weights fitted to the {', '.join(summary['trials'])} trials (KKT over "
             f"all, relative residual {summary['kkt_residual']:.3g})",
             f"  {'weight':<21} {'paper':>10} {'fitted':>10}"]
    lines += [f"  {name:<21} {summary['paper_weights'].get(name, 0.0):10.3g} {value:10.3g}"
              for name, value in summary["weights"].items()]
    lines.append("  RMSE of the 12 Table I rotations (deg):")
    for trial, t in summary["per_trial"].items():
        lines.append(f"    {trial:<16} fitted {t['rmse_deg_fitted']:5.1f}, paper {t['rmse_deg_paper']:5.1f} "
                     f"(KKT residual of this trial alone {t['kkt_residual_alone']:.3g})")
    if "test_trial" in summary:
        lines.append(f"    {summary['test_trial']:<16} fitted {summary['rmse_deg_test_fitted']:5.1f}, paper "
                     f"{summary['rmse_deg_test_paper']:5.1f} (held out: never seen by the fit)")
    lines.append(f"  {summary['fit_time_s']:.0f} s")
    print("\n".join(lines))
