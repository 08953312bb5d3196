"""`ioc fit`: a subject's (or a cohort's) cost weights from its MoCap."""

from __future__ import annotations

import argparse
import json
import sys

from forward.weights import COST_NAMES, LIBRARY_NAMES
from ioc.cli.common import (add_cluster_arguments, add_command, add_contacts_argument, add_figure_format_argument,
                            add_model_argument, count, print_json, write_out)
from ioc.cli.study_data import TRIAL_HELP, add_own_trial_arguments, trial_name, trial_names
from ioc.mocap.subjects import cohort, get_subject
from ioc.provenance import note_run
from ioc.estimators.names import DEFAULT_OUTER, FIT_METHODS, HESSIANS, OUTERS, PHASE_SEARCHES, WEIGHTS_PER


def _options(args: argparse.Namespace):
    from ioc.study.fit_options import FitOptions

    return FitOptions(method=args.method, max_solves=args.max_solves, inner_iterations=args.inner_iterations,
                      final_iterations=args.max_iterations, weights_per=args.weights_per,
                      ipopt_finish=args.ipopt_finish, contacts=args.contacts, model=args.model,
                      criteria=args.criteria, outer=args.outer, sensitivity_hessian=args.sensitivity_hessian,
                      phase_search=args.phase_search)


def _print_fit(summary: dict) -> None:
    """Human-readable digest of one subject's fit."""
    status = "converged" if summary["converged"] else f"NOT converged ({summary['reason']})"
    finished = [name for name, solve in summary.get("solves", {}).items() if solve.get("finish")]
    if finished:
        status += f" ({', '.join(finished)}: FDDP stopped short, IPOPT finished)"
    kkt = (summary.get("identifiability") or {}).get("weights", {})
    search = summary.get("bilevel_identifiability") or summary.get("single_level_identifiability") or {}
    kkt_weights = summary.get("kkt_weights") or {}
    model = f", model {summary['model']}" if summary.get("model", "human") != "human" else ""
    if summary.get("criteria", "paper") != "paper":
        model += f", criteria {summary['criteria']} (KKT proposed: {', '.join(summary.get('kkt_proposed', [])) or 'none'})"
    lines = [f"{summary['subject']} {summary['trial']}, method {summary['method']}, contacts "
             f"{summary['contacts']}{model}: final solves {status}"]
    if all(isinstance(v, dict) for v in summary["weights"].values()):
        lines += _phase_weight_lines(summary)
    else:
        searched = "single-level" if summary.get("single_level_identifiability") else "bilevel"
        lines.append(f"  {'weight':<21} {'paper':>10} {'KKT':>10} {'fitted':>10}  identifiable (KKT, {searched})")
        for name in summary["weights"]:
            flags = [_verdict(d[name]) if name in d else "-" for d in (kkt, search)]
            k = f"{kkt_weights[name]:10.3g}" if name in kkt_weights else f"{'-':>10}"
            paper = summary["paper_weights"].get(name, 0.0)
            lines.append(f"  {name:<21} {paper:10.3g} {k} {summary['weights'][name]:10.3g}  {', '.join(flags)}")
    if summary.get("chosen") and summary["chosen"] != "fitted":
        lines.append(f"  after the full solves the search's {summary['chosen']} weights did best: they are the result")
    lines.append(f"  RMSE of the 12 Table I rotations: fitted {summary['rmse_deg_fitted']:.1f} deg, "
                 f"paper {summary['rmse_deg_paper']:.1f} deg")
    lines.append(f"  mean |ROM difference|: fitted {summary['mean_abs_rom_diff_fitted_deg']:.1f} deg, "
                 f"paper {summary['mean_abs_rom_diff_paper_deg']:.1f} deg")
    if summary.get("single_level_iterations"):
        lines.append(f"  single-level: {summary['single_level_iterations']} iterations "
                     f"({summary['single_level_fddp_iterations']} FDDP iterations), RMSE "
                     f"{summary['single_level_start_loss']:.2f} -> {summary['single_level_loss']:.2f} deg")
    if summary.get("kkt_residual") is not None:
        lines.append(f"  KKT relative residual {summary['kkt_residual']:.3g}; weights at their bound: "
                     f"{', '.join(summary['kkt_at_bound']) or 'none'}")
    without = summary.get("kkt_residuals_without") or {}
    if "selected" in without:
        lines.append(f"  KKT relative residual with the six and the selected criteria "
                     f"({', '.join(summary['kkt_selected']) or 'none'}) {without['selected']:.3g}; "
                     f"the six alone {without['library']:.3g}")
    if "test_trial" in summary:
        lines.append(f"  {summary['test_trial']} trial (never seen by the fit): RMSE fitted "
                     f"{summary['rmse_deg_test_fitted']:.1f} deg, paper {summary['rmse_deg_test_paper']:.1f} deg")
    lines.append(f"  {'rotation':<22} {'ref':>6} {'paper':>6} {'fitted':>6}  (ROM, deg)")
    for row in summary["table_i"]:
        lines.append(f"  {row['rotation']:<22} {row['rom_ref_deg']:6.1f} {row['rom_paper_deg']:6.1f} "
                     f"{row['rom_fitted_deg']:6.1f}")
    lines.append(f"  {summary['n_solves']} forward solves, {summary['fit_time_s']:.0f} s")
    print("\n".join(lines))


def _fit_trials(args: argparse.Namespace, options) -> int:
    """`ioc fit --subject S --trial A,B`: one set of weights over several trials, scored on each (and --test-trial)."""
    from ioc.study.trials_fit import check_trials, fit_trials, print_trials_fit

    if not args.subject:
        raise IocError(f"--trial {args.trial}: several trials are fitted for one subject (--subject or --c3d)")
    trials = args.trial.split(",")
    check_trials(trials, options, args.test_trial)
    subject = get_subject(args.subject)
    for trial in [*trials, *([args.test_trial] if args.test_trial else [])]:
        subject.trial_file(trial)  # an unknown trial is refused before any work
    quiet = args.json or args.quiet
    if not quiet:
        print(f"fitting {subject.id} to the {', '.join(trials)} trials, method kkt...", file=sys.stderr)
    summary = fit_trials(subject.id, trials, options, args.test_trial, progress=not quiet, workers=args.workers)
    note_run(weights=summary["weights"], paper_weights=summary["paper_weights"])
    print_json(summary) if args.json else print_trials_fit(summary)
    if args.out and summary["converged"]:
        from ioc.outputs.fit import write_trials_fit_outputs

        write_out(args.out, lambda out: write_trials_fit_outputs(summary, out))
    elif args.out:
        print(f"not writing {args.out}: a final solve did not converge", file=sys.stderr)
    return 0 if summary["converged"] else 3


def _verdict(entry: dict) -> str:
    """yes, or no with its cause (inactive, flat, uncertain)."""
    return "yes" if entry["identifiable"] else f"no ({entry['cause']})"


def _phase_weight_lines(summary: dict) -> list[str]:
    """The fitted weights per phase (rows) and term (columns); * marks a weight the KKT fit did not identify."""
    kkt = (summary.get("identifiability") or {}).get("weights", {})
    names = list(next(iter(summary["weights"].values())))
    short = [n.split("_", 1)[0] if n in COST_NAMES else n[:10] for n in names]
    lines = ["  weights per phase (* not identified by the KKT fit there):",
             f"  {'phase':<18}" + "".join(f"{s:>11}" for s in short),
             f"  {'paper':<18}" + "".join(f"{summary['paper_weights'].get(n, 0.0):10.3g} " for n in names)]
    for phase, values in summary["weights"].items():
        marks = ["*" if not kkt.get(f"{phase}/{n}", {}).get("identifiable", True) else " " for n in names]
        lines.append(f"  {phase:<18}" + "".join(f"{values[n]:10.3g}{m}" for n, m in zip(names, marks)))
    return lines


def fit_cohort(subjects: list[str], trial: str, options, test_trial: str | None, workers: int,
               scheduler: str | None) -> list[dict]:
    """Every subject's fit summary (cached fits are read), one Dask task each; says which have none and why."""
    from dataclasses import asdict

    from ioc.study.parallel import map_subjects

    where = scheduler or f"{workers} local processes"
    basis = f", criteria {options.criteria}" if options.criteria != "paper" else ""
    print(f"fitting {len(subjects)} subjects ({trial} trials{basis}) on {where}...", file=sys.stderr)
    def killed(task: tuple[str, ...], why: str) -> dict:
        return {"subject": task[0], "trial": trial, "converged": False,
                "error": f"{why}: ioc fit --subject {task[0]} with the same options"}

    summaries = map_subjects(_fit_one, subjects, workers, scheduler, on_killed=killed, trial=trial,
                             options=asdict(options), test_trial=test_trial)
    cached = [f"{s['subject']} ({s['cached_at']})" for s in summaries if s.get("cached_at")]
    if cached:
        print(f"read from the cache, fitted earlier: {', '.join(cached)}", file=sys.stderr)
    for s in summaries:
        if not s["converged"]:
            print(f"{s['subject']}: {s.get('error') or s['reason']}", file=sys.stderr)
    return summaries


def _fit_one(subject_id: str, trial: str, options: dict, test_trial: str | None) -> dict:
    """One subject's fit summary (worker process, one thread; cached), or why it has none."""
    from ioc.errors import IocError
    from ioc.study.fit import FitOptions, cached_fit_summary

    try:
        return cached_fit_summary(subject_id, trial, FitOptions(**options), test_trial, nthreads=1)
    except IocError as exc:  # bad data of one subject: reported in the table, the others go on
        return {"subject": subject_id, "trial": trial, "converged": False, "error": str(exc)}


def _cmd_fit(args: argparse.Namespace) -> int:
    options = _options(args)
    if "," in args.trial:
        return _fit_trials(args, options)
    if args.subject:
        from ioc.study.fit import fit_subject

        subject = get_subject(args.subject).id
        quiet = args.json or args.quiet
        if not quiet:
            print(f"fitting {subject} ({args.trial} trial), method {args.method}...", file=sys.stderr)
        fit = fit_subject(subject, args.trial, options, args.test_trial, progress=not quiet, workers=args.workers)
        summary = fit.summary()
        note_run(weights=summary["weights"], paper_weights=summary["paper_weights"])
        print_json(summary) if args.json else _print_fit(summary)
        if args.out and summary["converged"]:
            from ioc.outputs.fit import write_fit_outputs

            write_out(args.out, lambda out: write_fit_outputs(fit, summary, out, args.figure_format))
        elif args.out:
            print(f"not writing {args.out}: a final solve did not converge ({summary['reason']})", file=sys.stderr)
        return 0 if summary["converged"] else 3
    from ioc.outputs.cohort import write_cohort
    from ioc.study.cohort_fit import cohort_table

    subjects = [s.id for s in cohort(args.cohort)]
    summaries = fit_cohort(subjects, args.trial, options, args.test_trial, args.workers, args.scheduler)
    table, stats = cohort_table(summaries)
    unconverged = [s["subject"] for s in summaries if not s["converged"]]
    if args.json:
        print_json({"cohort": args.cohort, "trial": args.trial, "method": args.method, **stats,
                     "subjects": table.to_dict(orient="records"), "fits": summaries})
    else:
        print(table.drop(columns="reason").to_string(index=False, float_format=lambda v: f"{v:.3g}"))
        print(json.dumps(stats, indent=2, default=float))
    if args.out and not unconverged:
        write_out(args.out, lambda out: write_cohort(summaries, table, {"cohort": args.cohort, **stats}, out,
                                                         args.figure_format))
    elif args.out:
        print(f"not writing {args.out}: no converged fit for {', '.join(unconverged)}",
              file=sys.stderr)
    return 0 if not unconverged else 3


def add_fit(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc fit`."""
    p = add_command(
        subparsers, "fit", "fit the six cost weights to a subject's MoCap (KKT, bilevel or both)",
        "Find the weights a1..a6 that best explain a subject's gait: the KKT-residual QP on the "
        "reference reconstructed on the model's dynamics, then a bilevel search around FDDP; compare "
        "the fitted and the paper's weights against the reference. Exit status 3 if the fitted "
        "weights' forward solve does not converge (then --out writes nothing).",
        ("ioc fit --subject s07 --out results/s07-fit",
         "ioc fit --subject s07 --test-trial fast",
         "ioc fit --subject s07 --method single-level",
         "ioc fit --subject s07 --method kkt --weights-per phase --test-trial fast",
         "ioc fit --cohort paper9 --workers 2 --out results/paper9-fit"),
    )
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--subject", help="subject id, e.g. s07")
    who.add_argument("--cohort", metavar="COHORT", help="fit every subject of a cohort, in parallel (paper9, extra, all; with --data, all or a cohort of its participants.csv)")
    add_own_trial_arguments(p, who)
    p.add_argument("--trial", default="normal", type=trial_names, metavar="NAME[,NAME...]",
                   help=f"the trial fitted: {TRIAL_HELP}; several (A,B), one set of weights fitted to all "
                        "(--method kkt)")
    p.add_argument("--method", default="both", choices=FIT_METHODS,
                   help="KKT-residual QP, bilevel search, the search started from the KKT weights, or "
                        "single-level IOC (weights and gait as one problem)")
    p.add_argument("--test-trial", type=trial_name, metavar="NAME", help="predict this trial with the fitted weights")
    p.add_argument("--weights-per", default="cycle", choices=WEIGHTS_PER,
                   help="one set of six weights for the cycle, or one per contact phase (KKT per phase; "
                        "the bilevel search then moves each term's level over the KKT's phase profile)")
    p.add_argument("--criteria", default="paper", metavar="paper|all|NAME,...",
                   help="the costs fitted: the paper's six, or the six and all (or the named) candidates of the "
                        f"library ({', '.join(LIBRARY_NAMES)}); the KKT fit proposes which the search refines")
    p.add_argument("--outer", default=DEFAULT_OUTER, choices=OUTERS,
                   help="the bilevel search's outer loop: Gauss-Newton with the Jacobian from the solver's "
                        "Riccati sensitivities (one solve an iteration), Gauss-Newton by finite differences, "
                        "or Nelder-Mead")
    p.add_argument("--sensitivity-hessian", default=HESSIANS[0], choices=HESSIANS,
                   help="the Hessian of the sensitivities the search's Jacobian comes from: FDDP's Gauss-Newton "
                        "one (one calcDiff), or the Lagrangian's exact one (2 x state size calcDiffs a knot)")
    p.add_argument("--phase-search", default=PHASE_SEARCHES[0], choices=PHASE_SEARCHES,
                   help="with --weights-per phase: the search moves each term's level over the KKT's phase profile, "
                        "or every phase's weight of every term on its own (--outer sensitivity)")
    add_contacts_argument(p)
    add_model_argument(p)
    p.add_argument("--max-solves", type=count(), default=20, help="bilevel budget of forward solves")
    p.add_argument("--inner-iterations", type=count(), default=60, help="FDDP iterations per bilevel solve")
    p.add_argument("--max-iterations", type=count(), default=1000,
                   help="FDDP iterations of the final solves with the fitted and the paper's weights")
    p.add_argument("--no-ipopt-finish", dest="ipopt_finish", action="store_false",
                   help="report a final solve whose FDDP stops short as it is, instead of solving on from "
                        "there with IPOPT (the same OCP on the CasADi backend; about 2 min a solve, several "
                        "GB of memory)")
    p.add_argument("--workers", type=count(), default=2,
                   help="processes: one subject each with --cohort, else the fit's independent solves")
    add_cluster_arguments(p, workers=False)
    p.add_argument("--out", help="directory for weights.json, tables and figures")
    add_figure_format_argument(p)
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--quiet", action="store_true", help="print the result only, no progress (one subject)")
    p.set_defaults(func=_cmd_fit)


