"""`ioc dev validate-synthetic`: the three estimators on a gait whose weights are known.

The paper's weights (or another shipped set), each multiplied by a log-uniform factor in
[0.3, 3] (fixed seed), generate a forward gait on the subject's problem; that gait is then the
demonstration. The KKT fit starts from the unscaled set; the bilevel and single-level searches
start, as `ioc fit`'s bilevel does, from the KKT fit's weights (the bilevel from the unscaled set
too, keeping the better), or with `search_start="base"` from the unscaled set alone, which tests
the searches on their own. The torque weight is the normaliser, so its factor is drawn but fixed
at the truth for every fit.

FDDP alone leaves a full cycle short of its optimum (it stalls near stop 1e-3), and the KKT
conditions hold only as well as the solve converged; so by default IPOPT (the same OCP in CasADi,
exact Hessian) polishes FDDP's gait to a true stationary point before the fits see it.

The bilevel search runs by default as the gait allows here: its solves start from the
demonstration (an optimum of the problem, so a solve at the true weights stays on it) and a
Gauss-Newton outer step fits the angle residuals. `ioc fit` keeps Nelder-Mead from the start's
cold solution, because a MoCap demonstration is no optimum: searched from its reconstruction, s07's
fitted weights gave a cold-solved gait 12.3 degrees from the MoCap against 7.4.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from forward.weights import COST_NAMES, CostWeights

FACTOR_RANGE = (0.3, 3.0)
# The KKT conditions hold only as well as the solves converged: cold and warm alike.
TH_STOP = 1e-9
# FDDP iterations per bilevel solve from the demonstration. At `ioc fit`'s 60, s02 seed 1's search
# stopped 48-980 % off, its loss 0.12 deg where converged solves at those weights are 0.30 deg
# away: truncated solves hide the loss's rise. At 200 it recovered every weight within 0.1 %.
INNER_ITERATIONS = 200
# Where the bilevel and single-level searches start: the KKT fit's weights (`ioc fit`'s pipeline)
# or the unscaled base set. From the base set alone, s07 seed 0's bilevel stopped 82-86 % off.
SEARCH_STARTS = ("kkt", "base")
# Part of a cached case's key: bump it when what validate_synthetic computes changes.
SYNTHETIC_VERSION = 1


def true_weights(seed: int = 0, base: str = "paper") -> CostWeights:
    """A weight set's weights (default the paper's) times log-uniform factors in FACTOR_RANGE."""
    from ioc.assets import load_weights

    rng = np.random.default_rng(seed)
    low, high = np.log(FACTOR_RANGE)
    factors = np.exp(rng.uniform(low, high, len(COST_NAMES)))
    return load_weights(base).scaled(dict(zip(COST_NAMES, factors)))


def validate_synthetic(subject_id: str = "s02", seed: int = 0, base: str = "paper", max_solves: int = 60,
                       max_iterations: int = 1000, progress: bool = False, polish: bool = True,
                       polish_iterations: int = 500, outer: str = "least-squares",
                       warm_start: str = "demonstration", inner_iterations: int | None = None,
                       workers: int = 2, search_start: str = "kkt") -> dict:
    """Simulate with known weights (FDDP, then IPOPT's polish), fit KKT, bilevel and single-level, compare with the truth."""
    from ioc.assets import load_weights
    from ioc.estimators.bilevel import BilevelIOC
    from ioc.estimators.demonstration import from_solution
    from ioc.estimators.kkt import FitError, KKTResidualIOC
    from ioc.estimators.single_level import SingleLevelIOC
    from ioc.simulation.simulate import build_simulation

    truth = true_weights(seed, base)
    start = load_weights(base)
    start = start.scaled({"a5_torque": truth.a5_torque / start.a5_torque})
    if search_start not in SEARCH_STARTS:
        raise FitError(f"unknown search start {search_start!r}: use one of {', '.join(SEARCH_STARTS)}")
    inner_iterations = INNER_ITERATIONS if inner_iterations is None else inner_iterations
    search = {"max_solves": max_solves, "max_iterations": inner_iterations, "th_stop": TH_STOP,
              "warm_th_stop": TH_STOP, "outer": outer, "warm_start": warm_start, "workers": workers,
              "progress": progress}
    BilevelIOC(start=start, extra_starts=(start,) if search_start == "kkt" else (),
               **search).check_options()  # before minutes of forward solves
    sim = build_simulation(subject_id, "normal", truth, max_iterations=max_iterations)
    sim.solver.th_stop = sim.solver.warm_th_stop = TH_STOP
    solution = sim.solve()
    polished = {}
    if polish:
        from forward.casadi.problem import CasadiGaitProblem

        result = CasadiGaitProblem(sim.problem, "soft", max_iterations=polish_iterations).solve(truth, warm=solution)
        ipopt = result.solution
        # An unfinished IPOPT iterate may break the dynamics; then FDDP's gait stays the demonstration.
        used = ipopt.dynamics_gap_max < 1e-6 and ipopt.cost < solution.cost
        polished = {"ipopt_status": result.status, "iterations": ipopt.iterations, "used": used,
                    "solve_time_s": ipopt.solve_time_s, "cost_fddp": solution.cost, "cost": ipopt.cost,
                    "dynamics_gap_max": ipopt.dynamics_gap_max}
        solution = ipopt if used else solution
    demonstration = from_solution(sim, solution, f"{subject_id} synthetic gait (seed {seed})")
    kkt = KKTResidualIOC(start=start).fit(demonstration)
    first, extra = (kkt.weights_, (start,)) if search_start == "kkt" else (start, ())
    bilevel = BilevelIOC(start=first, extra_starts=extra, **search).fit(demonstration)
    # From the demonstration's own trajectory, as the bilevel's solves start.
    single_level = SingleLevelIOC(start=first, th_stop=TH_STOP, progress=progress).fit(demonstration)
    rows = {}
    reports = {"kkt": (kkt.weights_, kkt.identifiability_["weights"]), "bilevel": (bilevel.weights_, bilevel.identifiability_),
               "single_level": (single_level.weights_, single_level.identifiability_)}
    for name in COST_NAMES:
        true = truth.as_dict()[name]
        rows[name] = {"true": true}
        for method, (weights, identifiability) in reports.items():
            value = weights.as_dict()[name]
            rows[name].update({method: value, f"{method}_relative_error": abs(value - true) / true,
                               f"{method}_identifiable": identifiability.get(name, {}).get("identifiable", True),
                               f"{method}_cause": identifiability.get(name, {}).get("cause")})
    return {"subject": subject_id, "seed": seed, "base": base, "converged": bool(solution.converged),
            "reason": solution.reason, "polish": polished,
            "iterations": solution.iterations, "weights": rows, "kkt_residual": kkt.residual_,
            "kkt_fit_time_s": kkt.fit_time_s_, "bilevel_loss": bilevel.loss_, "n_solves": bilevel.n_solves_,
            "search_start": search_start, "bilevel_start_loss": bilevel.start_loss_,
            "bilevel_outer": outer, "bilevel_warm_start": warm_start, "bilevel_inner_iterations": inner_iterations,
            "bilevel_fit_time_s": bilevel.fit_time_s_, "single_level_start_loss": single_level.start_loss_,
            "single_level_loss": single_level.loss_,
            "single_level_iterations": single_level.n_iterations_, "single_level_fit_time_s": single_level.fit_time_s_}


def validation_path(subject_id: str, seed: int, options: dict) -> Path:
    """Where a case's report is cached: keyed by the subject's reference, the seed, the options and the code's versions."""
    import hashlib
    import json

    import crocoddyl

    from ioc.assets import weight_sets
    from ioc.mocap.reference import ReferenceOptions, cache_key
    from ioc.mocap.subjects import get_subject
    from ioc.storage.cache import entry_path
    from ioc.simulation.simulate import FORWARD_VERSION
    from ioc.study.fit import FIT_VERSION

    payload = [cache_key(get_subject(subject_id), "normal", ReferenceOptions()), seed, options, weight_sets(),
               SYNTHETIC_VERSION, FIT_VERSION, FORWARD_VERSION, crocoddyl.__version__]
    key = hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:20]
    return entry_path("synthetic", f"{subject_id}_seed{seed}_{key}.json")


def cached_validation(subject_id: str, seed: int, use_cache: bool = True, progress: bool = False, **options) -> dict:
    """validate_synthetic's report from the cache, or computed now (and cached when its gait converged).

    options: validate_synthetic's other keyword arguments (progress changes no number).
    """
    from ioc.storage.atomic import json_safe
    from ioc.storage.cache import read_json, write_json

    path = validation_path(subject_id, seed, options)
    cached = read_json(path) if use_cache else None
    if cached is not None:
        return cached
    from ioc.provenance import code_version

    report = {**json_safe(validate_synthetic(subject_id, seed=seed, progress=progress, **options)),
              "code": code_version()}
    if use_cache and report["converged"]:
        write_json(path, report)
    return report
