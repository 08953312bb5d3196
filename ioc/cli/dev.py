"""`ioc dev`: the research commands (benchmarks, the synthetic check, solver switches, the results page, the notebook)."""

from __future__ import annotations

import argparse
import sys

from ioc.cli.common import add_cluster_arguments, add_command, count, print_json, write_out
from ioc.cli.simulate import add_simulate_arguments, cmd_simulate
from ioc.cli.study_data import TRIAL_HELP, add_data_argument, trial_name
from ioc.mocap.subjects import WALKING_TRIALS, get_subject


def add_dev(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc dev` and its commands."""
    p = add_command(
        subparsers, "dev", "research commands: benchmarks, the synthetic check, solver switches, results page",
        "Commands for developing and measuring the toolkit rather than using it.",
        ("ioc dev bench", "ioc dev results --report results/paper9 --fit results/s07-fit",
         "ioc dev notebook --subjects s02,s07"),
    )
    dev = p.add_subparsers(dest="dev_command", metavar="<command>", required=True)
    for add in (_add_bench, _add_events, _add_opensim_check, _add_validate, _add_simulate, _add_results,
                _add_notebook, _add_held_posture):
        add(dev)


def _add_simulate(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc dev simulate`: `ioc simulate` with the solver's research switches."""
    p = add_command(
        subparsers, "simulate", "`ioc simulate` with research switches (where IPOPT starts)",
        "The same command as `ioc simulate`, with switches that serve experiments: IPOPT from FDDP's "
        "cold guess instead of FDDP's solution (slower, and it can end in a worse local optimum).",
        ("ioc dev simulate --subject s02 --backend casadi --dt 0.02 --ipopt-start guess",),
    )
    add_simulate_arguments(p)
    p.add_argument("--ipopt-start", default="fddp", choices=("fddp", "guess"),
                   help="casadi backend: start IPOPT from FDDP's solution or from FDDP's cold guess")
    p.set_defaults(func=cmd_simulate)


def _cmd_results(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ioc.outputs.results_page import write_results_page

    path = write_results_page([Path(d) for d in args.report], [Path(d) for d in args.fit],
                              Path(args.bench) if args.bench else None, Path(args.out),
                              [Path(d) for d in args.criteria])
    print(f"wrote {path}", file=sys.stderr)
    return 0


def _add_results(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc dev results`."""
    from ioc.paths import results_page

    p = add_command(
        subparsers, "results", "write the results page from measured runs",
        "Render the results page from what `ioc report --out`, `ioc fit --out` and `ioc dev bench "
        "--json` wrote, with the version and commit that produced them, so that the page's numbers "
        "cannot drift from the code.",
        ("ioc report --cohort paper9 --out runs/paper9 && ioc fit --subject s07 --out runs/s07 && "
         "ioc dev results --report runs/paper9 --fit runs/s07",),
    )
    p.add_argument("--report", nargs="+", default=[], metavar="DIR", help="directories written by `ioc report --out`")
    p.add_argument("--fit", nargs="+", default=[], metavar="DIR", help="directories written by `ioc fit --out`")
    p.add_argument("--criteria", nargs="+", default=[], metavar="DIR", help="directories written by `ioc criteria --out`")
    p.add_argument("--bench", metavar="FILE", help="the JSON that `ioc dev bench --json` printed")
    p.add_argument("--out", default=str(results_page()), help="the page to write")
    p.set_defaults(func=_cmd_results, out_is_file=True)


def _cmd_notebook(args: argparse.Namespace) -> int:
    import json

    from ioc.errors import IocError
    from ioc.mocap.subjects import cohort
    from ioc.study.notebook import NotebookFailed, regenerate

    subjects = args.subjects or [s.id for s in cohort(args.cohort)]  # main read the ids as typed (s7 -> s07)
    try:
        options = json.loads(args.options)
    except json.JSONDecodeError as exc:
        raise IocError(f"--options {args.options!r} is not JSON ({exc.msg}): give an object such as "
                       '\'{"max_solves": 4}\'') from None
    if not isinstance(options, dict):
        raise IocError(f"--options {args.options!r}: give a JSON object of ioc.FitOptions fields")
    try:
        done = regenerate(args.out, subjects, options, args.variants.split(","),
                          cohort=None if args.subjects else args.cohort)
    except NotebookFailed as exc:
        print(f"error: {exc}; {args.out} was left as it was", file=sys.stderr)
        return 1
    print(f"wrote {done['out']}: {done['bytes'] / 1e6:.2f} MB, {done['images']} figures, executed in "
          f"{done['seconds'] / 60:.1f} min", file=sys.stderr)
    return 0


def _add_notebook(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc dev notebook`."""
    from ioc.study.notebook import VARIANTS, source_notebook

    p = add_command(
        subparsers, "notebook", "execute the learned-vs-hand-tuned notebook and write it with its outputs",
        "Execute notebooks/learned_vs_hand_tuned.ipynb in a fresh kernel (nbclient; pip install -e \".[test]\") "
        "on the subjects, fit options and estimators given, and write it with its outputs and figures; its "
        "first cell then says which run produced them (the command, the date, the code, the configuration). "
        "Fits come from the cache and are run when missing, one process: all 18 subjects four ways take hours.",
        ("ioc dev notebook --subjects s02,s07",
         "ioc dev notebook --cohort paper9 --variants kkt,kkt-phase --options '{\"method\": \"kkt\"}' "
         "--out /tmp/notebook.ipynb"),
    )
    who = p.add_mutually_exclusive_group()
    # A list at parse time, so that every command's subject ids are read as typed (s7 -> s07) the same way.
    who.add_argument("--subjects", metavar="IDS", type=lambda text: [s for s in text.split(",") if s],
                     help="comma-separated subject ids, e.g. s02,s07 (instead of --cohort)")
    who.add_argument("--cohort", default="all", help="the subjects fitted: a cohort of participants.csv (paper9, all)")
    p.add_argument("--variants", default=",".join(VARIANTS),
                   help="comma-separated estimators compared: KKT, KKT + bilevel, single-level, KKT per phase")
    p.add_argument("--options", default="{}", metavar="JSON",
                   help="ioc.FitOptions fields over `ioc fit`'s defaults, as a JSON object, e.g. a smaller budget")
    p.add_argument("--out", default=str(source_notebook()), help="the executed notebook written")
    p.set_defaults(func=_cmd_notebook, out_is_file=True)


def _cmd_bench(args: argparse.Namespace) -> int:
    from ioc.study.bench import run_bench

    rows = run_bench(args.subject, args.weights, solver=not args.no_solver, fit_subject_id=args.fit,
                     casadi=args.casadi, cohort=args.cohort)
    if args.json:
        from ioc.provenance import code_version

        print_json({"code": code_version(), "rows": rows})
    else:
        width = max(len(r["what"]) for r in rows)
        print(f"{'what':<{width}}  {'value':>10}  unit")
        for r in rows:
            # Small values (violations, gaps) would print as 0.000.
            value = f"{r['value']:>10.3f}" if r["value"] == 0 or abs(r["value"]) >= 0.01 else f"{r['value']:>10.2e}"
            print(f"{r['what']:<{width}}  {value}  {r['unit']}")
    return 0


def _add_bench(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc dev bench`."""
    p = add_command(
        subparsers, "bench", "time the pipeline's steps and print a table",
        "Time the reference pipeline, a cold and a warm FDDP solve and the KKT assembly on one "
        "subject, next to an anchor measured in the same run (Crocoddyl's Talos biped cycle), so that "
        "ratios compare across machines. Time nothing else on the machine meanwhile.",
        ("ioc dev bench", "ioc dev bench --casadi --json > bench.json"),
    )
    p.add_argument("--subject", default="s02", help="subject whose normal trial is timed")
    p.add_argument("--weights", default="paper", help="weight set of the timed FDDP solves")
    p.add_argument("--no-solver", action="store_true", help="time the reference pipeline only")
    p.add_argument("--casadi", action="store_true",
                   help="also time IPOPT next to FDDP on the same knots (dt 20 ms, several minutes)")
    p.add_argument("--fit", metavar="SUBJECT", help="also time `ioc fit --subject SUBJECT` (about ten minutes)")
    p.add_argument("--cohort", action="store_true",
                   help="also time Dask: its cost per task against a reference task, and 4 references on 1 vs 2 "
                        "local workers (about 2 minutes)")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.set_defaults(func=_cmd_bench)


def _cmd_events(args: argparse.Namespace) -> int:
    from ioc.mocap.subjects import cohort
    from ioc.study.event_check import error_summary, event_errors

    trials = WALKING_TRIALS if args.trial == "both" else (args.trial,)
    errors = event_errors(cohort(args.cohort), trials)
    summary = error_summary(errors)
    if args.json:
        print_json(summary.to_dict(orient="records"))
    else:
        print(summary.to_string(index=False, float_format=lambda x: f"{x:.1f}"))
    if args.out:
        from ioc.storage.atomic import write_directory

        def fill(staging):
            errors.to_csv(staging / "event_errors.csv", index=False, float_format="%.4f")
            summary.to_csv(staging / "event_summary.csv", index=False, float_format="%.2f")

        write_out(args.out, lambda out: write_directory(out, fill))
    return 0


def _cmd_held_posture(args: argparse.Namespace) -> int:
    from ioc.mocap.subjects import cohort
    from ioc.paths import models_dir
    from ioc.study.held_posture import held_posture_table, write_held_posture

    table = held_posture_table([s.id for s in cohort(args.cohort)])
    out = args.out or models_dir() / "held_posture.json"
    write_held_posture(table, out)
    print(f"the held posture of {len(table['joints_rad'])} upper-body joints over {len(table['subjects'])} "
          f"subjects -> {out}")
    return 0


def _add_held_posture(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc dev held-posture`."""
    p = add_command(
        subparsers, "held-posture", "the posture an unobserved trunk or arm is held at, from the cohort",
        "Average each upper-body joint's angle over the gait cycles of the cohort's normal walks and write "
        "the table a lower-body marker set's unobserved trunk and arms are held at (models/held_posture.json).",
        ("ioc dev held-posture", "ioc dev held-posture --out held.json"),
    )
    p.add_argument("--cohort", default="all", metavar="COHORT", help="the subjects averaged")
    p.add_argument("--out", help="the JSON file written (default: the shipped models/held_posture.json)")
    add_data_argument(p)
    p.set_defaults(func=_cmd_held_posture)


def _add_events(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc dev events`."""
    p = add_command(
        subparsers, "events", "detected gait events against the c3d's marked ones",
        "Detect each trial's foot strikes and foot offs from its force plates and markers, as the "
        "reference does for a c3d without events (--events detect), and compare each with the event "
        "marked in the c3d: error in ms by kind and source (plate or kinematics).",
        ("ioc dev events", "ioc dev events --cohort paper9 --trial normal --out results/events"),
    )
    p.add_argument("--cohort", default="all", metavar="COHORT", help="the subjects whose trials are checked")
    p.add_argument("--trial", default="both", choices=(*WALKING_TRIALS, "both"), help="walking trials checked")
    p.add_argument("--out", help="directory for event_errors.csv (one row per marked event) and event_summary.csv")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_data_argument(p)
    p.set_defaults(func=_cmd_events)


def _cmd_opensim_check(args: argparse.Namespace) -> int:
    import json
    import subprocess
    import tempfile
    from pathlib import Path

    from ioc.mocap.pipeline import build_reference
    from ioc.osim.isolated import call, check_available
    from ioc.outputs.opensim import write_export
    from ioc.storage.atomic import write_directory
    from ioc.study import opensim_check as check

    check_available()
    rows = []
    with tempfile.TemporaryDirectory(prefix="ioc-opensim-check-") as scratch:
        for subject in args.subjects:
            print(f"{subject}: exporting, then OpenSim's IK and ID on the files...", file=sys.stderr)
            ref = build_reference(get_subject(subject).id, args.trial)
            folder = Path(args.out) / subject if args.out else Path(scratch) / subject
            write_directory(folder, lambda staging: call(write_export, ref, staging))
            model, ik, dyn = (call(f, folder, ref)
                              for f in (check.model_agreement, check.ik_agreement, check.id_agreement))
            read_back = subprocess.run([sys.executable, "-m", "ioc", *check.read_back_command(folder), "--json"],
                                       capture_output=True, text=True, check=True)
            trip = check.round_trip(ref.summary(), json.loads(read_back.stdout))
            rows.append({"subject": subject, "model": model, "ik": {k: v for k, v in ik.items() if k != "rms_deg"},
                         "id": {k: v for k, v in dyn.items() if k != "percent_of_range"}, "round_trip": trip})
    if args.json:
        print_json(rows)
        return 0
    for r in rows:
        m, ik, dyn, trip = r["model"], r["ik"], r["id"], r["round_trip"]
        print(f"{r['subject']}: mass error {m['total_mass_error_kg']:.1e} kg (bodies {m['body_mass_error_kg']:.1e} kg), "
              f"centres of mass {m['centre_error_m']:.1e} m, markers {1e3 * m['marker_error_m']:.1e} mm\n"
              f"  IK: lower-limb max RMS {ik['lower_limb_max_rms_deg']:.2f} deg ({ik['worst_lower_limb']}), "
              f"median {ik['median_rms_deg']:.2f} deg, marker RMS within {1e3 * ik['marker_rms_difference_m']:.2f} mm\n"
              f"  ID: worst {dyn['max_percent']:.2f} % of its range ({dyn['worst']})\n"
              f"  .trc/.mot read back: ROM within {trip['max_rom_difference_deg']:.1e} deg")
    return 0


def _add_opensim_check(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc dev opensim-check`."""
    p = add_command(
        subparsers, "opensim-check", "OpenSim as the judge of ioc export: its model, IK, ID and the read-back",
        "Export each subject's reference as OpenSim files, then compare with ours: the model's masses, "
        "centres of mass and markers; OpenSim's InverseKinematicsTool and InverseDynamicsTool run on the "
        "files; and `ioc reference --trc` on them against the c3d's reference. Needs gait-ioc[opensim].",
        ("ioc dev opensim-check", "ioc dev opensim-check --subjects s07 --out results/opensim"),
    )
    p.add_argument("--subjects", nargs="+", default=["s07", "s13"], metavar="SUBJECT", help="subjects checked")
    p.add_argument("--trial", default="normal", type=trial_name, metavar="NAME", help=TRIAL_HELP)
    p.add_argument("--out", help="keep each subject's files and OpenSim's results in DIR/<subject>")
    p.add_argument("--json", action="store_true", help="print the numbers as JSON")
    p.set_defaults(func=_cmd_opensim_check)


def _cmd_validate(args: argparse.Namespace) -> int:
    import time

    from ioc.study.synthetic import cached_validation

    subjects = [get_subject(s).id for s in dict.fromkeys(args.subject)]  # an unknown id: exit 2 before any solve
    cases = [(subject, seed) for subject in subjects for seed in dict.fromkeys(args.seed)]
    options = {"base": args.weights, "max_solves": args.max_solves, "polish": not args.no_polish, "outer": args.outer,
               "warm_start": args.warm_start, "inner_iterations": args.inner_iterations, "workers": args.workers,
               "search_start": args.search_start}
    if len(cases) > 1:
        from ioc.study.parallel import map_tasks

        # One Dask task per case, each solving on one process (a task's process cannot start workers).
        print(f"{len(cases)} cases on {args.scheduler or f'{args.workers} local processes'}...", file=sys.stderr)
        reports = map_tasks(cached_validation, cases, args.workers, args.scheduler, use_cache=not args.no_cache,
                            **{**options, "workers": 1})
    else:
        started = time.perf_counter()
        subject, seed = cases[0]
        print(f"{subject} seed {seed}...", file=sys.stderr, flush=True)
        reports = [cached_validation(subject, seed, use_cache=not args.no_cache, progress=not args.json, **options)]
        print(f"{subject} seed {seed}: {time.perf_counter() - started:.0f} s", file=sys.stderr)
    if not args.json:
        for report in reports:
            _print_case(report)
    if len(reports) > 1 and not args.json:
        from ioc.outputs.synthetic import case_rows, text_table

        print(text_table(case_rows(reports)))
    if args.json:
        print_json(reports[0] if len(reports) == 1 else reports)
    if args.out:
        from ioc.outputs.synthetic import write_synthetic_outputs

        write_out(args.out, lambda out: write_synthetic_outputs(reports, out))
    return 0 if all(r["converged"] for r in reports) else 3


def _print_case(report: dict) -> None:
    """One case: how its gait was solved, then true vs fitted weights per estimator."""
    status = "converged" if report["converged"] else f"NOT converged: {report['reason']}"
    polish = report["polish"]
    how = (f"FDDP then IPOPT ({polish['ipopt_status']}, {polish['iterations']} iterations, cost "
           f"{polish['cost_fddp']:.6g} -> {polish['cost']:.6g})" if polish else "FDDP")
    print(f"{report['subject']}: synthetic gait with known weights ({report['base']} x factors, seed "
          f"{report['seed']}; solved by {how}: {status}); searches from the "
          + ("KKT fit's weights" if report["search_start"] == "kkt" else f"unscaled {report['base']} weights"))
    from ioc.outputs.synthetic import LABELS, METHODS

    print(f"  {'weight':<16} {'true':>10}" + "".join(f" {LABELS[m]:>12} {'err %':>7}" for m in METHODS)
          + "  identifiable (" + ", ".join(LABELS[m] for m in METHODS) + ")")
    for name, row in report["weights"].items():
        print(f"  {name:<16} {row['true']:10.4g}"
              + "".join(f" {row[m]:12.4g} {100 * row[f'{m}_relative_error']:7.1f}" for m in METHODS)
              + "  " + ", ".join("yes" if row[f"{m}_identifiable"] else f"no ({row[f'{m}_cause']})" for m in METHODS))


def _add_validate(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc dev validate-synthetic`."""
    p = add_command(
        subparsers, "validate-synthetic", "recover known weights from a simulated gait (the three estimators)",
        "Simulate with the paper's weights each multiplied by a random factor in [0.3, 3] (fixed "
        "seed), fit the KKT, bilevel and single-level estimators to that gait, print true vs recovered weights.",
        ("ioc dev validate-synthetic --subject s02 --seed 0",
         "ioc dev validate-synthetic --subject s02 s07 s13 --seed 0 1 2 3 4 --out results/synthetic"),
    )
    p.add_argument("--subject", nargs="+", default=["s02"],
                   help="subjects whose problems generate the gaits (one case per subject and seed)")
    p.add_argument("--seed", nargs="+", type=count(0), default=[0], help="seeds of the weights' random factors")
    p.add_argument("--weights", default="paper", choices=("paper", "paper-e6"),
                   help="the weight set the true weights are drawn around")
    p.add_argument("--max-solves", type=count(), default=60, help="bilevel budget of forward solves")
    p.add_argument("--inner-iterations", type=count(),
                   help="FDDP iterations per bilevel solve (default 200: `ioc fit`'s 60 hide the loss's rise here)")
    p.add_argument("--workers", type=count(), default=2,
                   help="processes: one case each (Dask tasks) for several cases, else the bilevel's independent solves")
    add_cluster_arguments(p, workers=False)
    # No argparse choices: the lists live with the estimator, whose import would slow every command.
    p.add_argument("--outer", default="least-squares",
                   help="the bilevel's outer method, least-squares or nelder-mead (`ioc fit`'s)")
    p.add_argument("--warm-start", default="demonstration",
                   help="what the bilevel's solves start from: the demonstration or the start's cold "
                        "solution (start, `ioc fit`'s)")
    p.add_argument("--search-start", default="kkt", choices=("kkt", "base"),
                   help="where the bilevel and single-level searches start: the KKT fit's weights (as in "
                        "`ioc fit`) or the unscaled weight set alone (the searches on their own)")
    p.add_argument("--no-polish", action="store_true",
                   help="fit FDDP's gait as it is, without IPOPT's polish to a stationary point")
    p.add_argument("--no-cache", action="store_true",
                   help="recompute every case (by default a converged case's report is cached by its inputs)")
    p.add_argument("--out", help="directory for synthetic_cases.csv, synthetic_weights.csv, synthetic.json and "
                                 "the recovery figure")
    p.add_argument("--json", action="store_true", help="print the report as JSON (a list for several cases)")
    p.set_defaults(func=_cmd_validate)
