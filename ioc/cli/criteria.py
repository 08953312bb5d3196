"""`ioc criteria`: which of the library's candidate criteria a cohort's fits keep, cross-validated."""

from __future__ import annotations

import argparse
import sys

from ioc.cli.common import (add_cluster_arguments, add_command, add_figure_format_argument, count, print_json,
                            write_out)
from ioc.mocap.subjects import cohort, get_subject


def _cmd_criteria(args: argparse.Namespace) -> int:
    from ioc.cli.fit import fit_cohort
    from ioc.provenance import code_version
    from ioc.study.criteria import assessed_criteria, criteria_table, loso_prediction, loso_tasks
    from ioc.study.fit_options import FitOptions
    from ioc.study.parallel import map_tasks

    subjects = [get_subject(s).id for s in args.subjects] if args.subjects else [s.id for s in cohort(args.cohort)]
    summaries = fit_cohort(subjects, "normal", FitOptions(criteria="all"), "fast", args.workers, args.scheduler)
    failed = {s["subject"]: s.get("error") or s["reason"] for s in summaries if not s["converged"]}
    fits = [s for s in summaries if s["converged"]]
    if len(fits) < 3:
        print("fewer than 3 subjects fitted: no cross-validation", file=sys.stderr)
        return 3
    assessed = assessed_criteria(fits)
    tasks = loso_tasks(fits, assessed)
    print(f"leave one subject out: {len(tasks)} forward solves (the others' weights, and without "
          f"{', '.join(assessed[:3]) or 'no criterion'} in turn)...", file=sys.stderr)
    # A task's third part is its weights as JSON: the bar names the subject and the variant.
    loso = map_tasks(loso_prediction, tasks, args.workers, args.scheduler, label=lambda task: " ".join(task[:2]))
    table, stats = criteria_table(fits, loso, assessed)
    stats.update(cohort=" ".join(subjects) if args.subjects else args.cohort, failed=failed, code=code_version())
    if args.json:
        print_json({**stats, "criteria": table.to_dict(orient="records"), "loso": loso})
    else:
        from ioc.outputs.criteria import criteria_markdown

        print(criteria_markdown(table, stats))
    if args.out:
        from ioc.outputs.criteria import write_criteria

        write_out(args.out, lambda out: write_criteria(table, stats, loso, fits, out, args.figure_format))
    return 0 if not failed else 3


def add_criteria(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc criteria`."""
    p = add_command(
        subparsers, "criteria", "which of the library's candidate costs a cohort's fits keep, cross-validated",
        "Fit every subject of a cohort with the paper's six costs and the library's candidates "
        "(`ioc fit --criteria all --test-trial fast`, cached fits are read), then tabulate per criterion: on how many subjects "
        "the fit keeps it, its median weight and quartiles, the KKT residual with and without it, and the "
        "leave-one-subject-out angle RMSE (the other subjects' geometric mean weights predict each one) "
        "without it; the fast trials, never seen by the fits, score the speed transfer. Exit status 3 if "
        "a subject's fit does not converge.",
        ("ioc criteria --cohort all --out results/criteria",
         "ioc criteria --cohort paper9 --json"),
    )
    who = p.add_mutually_exclusive_group()
    who.add_argument("--cohort", default="all", help="the subjects (paper9, extra, all)")
    who.add_argument("--subjects", nargs="+", metavar="SUBJECT", help="these subjects instead of a cohort")
    p.add_argument("--workers", type=count(), default=2, help="local processes, one subject or solve each")
    add_cluster_arguments(p, workers=False)
    p.add_argument("--out", help="directory for criteria.csv/.md/.json, loso.csv and the criteria figure")
    add_figure_format_argument(p)
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=_cmd_criteria)
