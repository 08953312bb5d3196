"""Command-line interface: `ioc <command> ...`.

Heavy libraries (numpy, pinocchio, crocoddyl, ...) are imported inside the command
functions so that `ioc --help` and `ioc subjects` start instantly.  To add a command,
write `_add_<name>(subparsers)` registering a subparser with `set_defaults(func=...)`
and append it to `_COMMANDS`.  Machine output goes to stdout, human text to stderr.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from collections.abc import Callable, Sequence

from ioc.cli_fit import add_fit, add_validate
from ioc.errors import IocError
from ioc.subjects import COHORTS, Subject, cohort, get_subject


def _print_json(obj: object) -> None:
    """Machine output: one indented JSON document on stdout."""
    json.dump(obj, sys.stdout, indent=2)
    sys.stdout.write("\n")


def _format_table(subjects: list[Subject]) -> str:
    header = ("id", "sex", "age", "height m", "mass kg", "cohort", "normal trial", "fast trial")
    rows = [
        (
            s.id,
            s.sex,
            str(s.age_y),
            f"{s.height_m:.2f}",
            f"{s.mass_kg:.1f}",
            s.cohort,
            s.normal_trial,
            s.fast_trial,
        )
        for s in subjects
    ]
    widths = [max(len(row[i]) for row in (header, *rows)) for i in range(len(header))]
    # Numbers are right-aligned so that the decimals line up.
    numeric = {2, 3, 4}
    lines = [
        "  ".join(
            cell.rjust(w) if i in numeric else cell.ljust(w)
            for i, (cell, w) in enumerate(zip(row, widths))
        ).rstrip()
        for row in (header, *rows)
    ]
    return "\n".join(lines)


def _cmd_subjects(args: argparse.Namespace) -> int:
    if args.subjects and args.cohort:
        raise IocError("give subject ids or --cohort, not both")
    if args.subjects:
        subjects = [get_subject(subject_id) for subject_id in args.subjects]
    else:
        subjects = cohort(args.cohort or "all")
    if args.json:
        _print_json([dataclasses.asdict(s) for s in subjects])
    else:
        print(_format_table(subjects))
    return 0


def _add_subjects(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "subjects",
        help="list the subjects of the dataset",
        description="List the subjects (Schreiber & Moissenet 2019) with their trial files.",
    )
    p.add_argument("subjects", nargs="*", metavar="SUBJECT", help="subject ids (default: all)")
    p.add_argument(
        "--cohort", choices=COHORTS, help="list one cohort (paper9: s01..s09, extra: s10..s18)"
    )
    p.add_argument("--json", action="store_true", help="print a JSON list to stdout")
    p.set_defaults(func=_cmd_subjects)


def _print_reference_summary(summary: dict) -> None:
    """Human-readable digest of a reference summary."""
    lines = [
        f"{summary['subject']} {summary['trial']} ({summary['source']}): {summary['frames']} frames, "
        f"cycle of {summary['cycle_frames']} frames starting on the {summary['first_side']} foot",
        f"  marker RMS median {summary['marker_rms_mm']['median']:.1f} mm, max {summary['marker_rms_mm']['max']:.1f} mm;"
        f" largest marker error {summary['marker_max_mm']:.1f} mm ({summary['worst_marker']});"
        f" IK {summary['ik_ms_per_frame']:.1f} ms/frame",
        f"  stance fraction r {summary['stance_fraction']['r']:.3f} l {summary['stance_fraction']['l']:.3f}"
        f" (events: r {summary['events_stance_fraction']['r']:.3f} l {summary['events_stance_fraction']['l']:.3f})",
        f"  pelvis residual force RMS {summary['residual_force_rms_n']:.1f} N"
        f" ({100 * summary['residual_force_rms_n'] / summary['body_weight_n']:.1f} % of body weight),"
        f" moment RMS {summary['residual_moment_rms_nm']:.1f} N·m;"
        f" peak lower-limb torque {summary['peak_lower_limb_torque_nm_per_kg']:.2f} N·m/kg",
        "  phases:",
    ]
    for p in summary["phases"]:
        contacts = ", ".join(f"{k} {v}" for k, v in p["contacts"].items())
        lines.append(f"    {p['name']:<18} {p['start_s']:6.3f} -> {p['end_s']:6.3f} s  {contacts}")
    lines.append("  range of motion over the cycle (deg):")
    for name, rom in summary["rom_deg"].items():
        lines.append(f"    {name:<22} {rom:6.1f}")
    print("\n".join(lines))


def _cmd_reference(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ioc.reference import build_reference

    print(f"building the reference of {args.subject} ({args.trial} trial)...", file=sys.stderr)
    ref = build_reference(args.subject, args.trial, use_cache=not args.no_cache)
    summary = ref.summary()
    if args.out:
        from ioc.reference_outputs import write_reference_outputs

        written = write_reference_outputs(ref, Path(args.out))
        print(f"wrote {len(written)} files to {args.out}", file=sys.stderr)
    if args.json:
        _print_json(summary)
    else:
        _print_reference_summary(summary)
    return 0


def _add_reference(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "reference",
        help="reconstruct a subject's walking trial on its scaled model",
        description="Scale the model on the static trial, run the IK, detect the 8 contact "
        "phases of one gait cycle and the inverse dynamics (cached).",
    )
    p.add_argument("--subject", required=True, help="subject id, e.g. s07")
    p.add_argument("--trial", default="normal", choices=("normal", "fast"))
    p.add_argument("--out", help="directory for CSV tables and PNG figures")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--no-cache", action="store_true", help="recompute even if cached")
    p.set_defaults(func=_cmd_reference)


def _print_simulation(report: dict) -> None:
    """Human-readable digest of `ioc simulate`."""
    status = "converged" if report["converged"] else f"NOT converged ({report['reason']})"
    lines = [
        f"{report['subject']} {report['trial']}, weights {report['weights_name']}: {status}",
        f"  {report['iterations']} {'IPOPT' if 'ipopt_status' in report else 'FDDP'} iterations in "
        f"{report['solve_time_s']:.1f} s, stop {report['stop']:.2g}, max dynamics gap {report['dynamics_gap_max']:.1e}"
        + (f", IPOPT {report['ipopt_status']}, constraint violation {report['constraint_violation_max']:.1e}"
           if "ipopt_status" in report else ""),
        f"  RMSE of the 12 Table I rotations {report['rmse_deg']:.1f} deg, "
        f"mean |ROM difference| {report['mean_abs_rom_diff_deg']:.1f} deg",
        f"  min normal force {report['min_normal_force_n']:.1f} N, friction cone violation "
        f"{report['max_friction_cone_violation_n']:.2f} N, min swing clearance "
        f"{1000 * report['min_swing_clearance_m']:.1f} mm, max torque {report['max_abs_torque_nm_per_kg']:.2f} N·m/kg",
        f"  CoM error at phase ends max {100 * report['com_error_m']['max']:.1f} cm; stride "
        f"{report['stride_length_m']['sim']:.3f} m (reference {report['stride_length_m']['ref']:.3f} m)",
        f"  contacts slide at most {report['max_contact_slide_mm']:.1f} mm "
        f"({report['max_contact_floor_slide_mm']:.1f} mm along the floor) and turn "
        f"{report['max_contact_rotation_deg']:.2f} deg; largest velocity / limit {report['max_velocity_limit_ratio']:.2f}, "
        f"torque / limit {report['max_torque_limit_ratio']:.2f}; largest one-knot angle change "
        f"{report['max_angle_jump_deg']:.1f} deg",
        f"  {'rotation':<22} {'sim':>6} {'ref':>6} {'diff':>6}  (ROM, deg)",
    ]
    for name, rom in report["rom_sim_deg"].items():
        lines.append(f"  {name:<22} {rom:6.1f} {report['rom_ref_deg'][name]:6.1f} "
                     f"{report['rom_diff_deg'][name]:+6.1f}")
    lines.append("  cost terms: " + ", ".join(f"{k} {v:.3g}" for k, v in report["cost_terms"].items()))
    print("\n".join(lines))


def _cmd_simulate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ioc.simulate import simulate
    from ioc.weights import load_weights

    weights = load_weights(args.weights)
    print(f"simulating {args.subject} ({args.trial} trial) with weights {args.weights} "
          f"({args.backend})...", file=sys.stderr)
    extras = {}
    if args.backend == "casadi":
        from ioc.simulate import simulate_ipopt

        sim, solution, extras = simulate_ipopt(args.subject, args.trial, weights, args.dt,
                                               args.max_iterations or 1000, args.constraints,
                                               use_cache=not args.no_cache,
                                               start=args.ipopt_start)
    else:
        sim, solution = simulate(args.subject, args.trial, weights, args.dt, args.max_iterations or 1000,
                                 use_cache=not args.no_cache, progress=not args.json)
    if not args.json and sys.stderr.isatty():
        print(file=sys.stderr)
    report = {"subject": args.subject, "trial": args.trial, "weights_name": args.weights,
              "weights": weights.as_dict(), "dt_s": args.dt,
              **sim.report(solution), **extras}
    if args.out and solution.converged:
        from ioc.simulate_outputs import write_simulation_outputs

        written = write_simulation_outputs(sim, solution, report, Path(args.out))
        print(f"wrote {len(written)} files to {args.out}", file=sys.stderr)
    elif args.out:
        print(f"not writing {args.out}: the solve did not converge", file=sys.stderr)
    if args.json:
        _print_json(report)
    else:
        _print_simulation(report)
    return 0 if solution.converged else 3


def _add_simulate(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "simulate",
        help="generate a subject's gait cycle from weighted costs (FDDP or IPOPT)",
        description="Solve the paper's 8-phase gait OCP on the subject's scaled model (Crocoddyl "
        "FDDP, or CasADi multiple shooting with IPOPT) and compare it with the MoCap reference. "
        "Exit status 3 if the solver does not converge.",
    )
    p.add_argument("--subject", required=True, help="subject id, e.g. s02")
    p.add_argument("--trial", default="normal", choices=("normal", "fast"))
    p.add_argument("--weights", default="paper",
                   help="paper | paper-e6 (models/cost_weights.json) or a JSON file")
    p.add_argument("--dt", type=float, default=0.01, help="knot length in seconds (default 0.01)")
    p.add_argument("--max-iterations", type=int,
                   help="iteration budget (default 1000)")
    p.add_argument("--backend", default="fddp", choices=("fddp", "casadi"),
                   help="Crocoddyl FDDP (default) or CasADi multiple shooting with IPOPT")
    p.add_argument("--constraints", default="soft", choices=("soft", "hard"),
                   help="casadi backend: penalties as FDDP (soft) or cones, limits, floor and "
                        "clearance as inequalities (hard)")
    p.add_argument("--ipopt-start", default="fddp", choices=("fddp", "guess"),
                   help="casadi backend: start IPOPT from FDDP's solution (default) or from FDDP's cold "
                        "guess (slower, and it can end in a worse local optimum)")
    p.add_argument("--out", help="directory for CSV tables and PNG figures")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--no-cache", action="store_true", help="solve even if a solution is cached")
    p.set_defaults(func=_cmd_simulate)


def _cmd_report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ioc.report import markdown_table, run_cohort, subject_row, table_i, table_i_metrics, write_report
    from ioc.weights import load_weights

    weights = load_weights(args.weights)
    subjects = [get_subject(s).id for s in args.subjects] if args.subjects else [s.id for s in cohort(args.cohort)]
    print(f"simulating {len(subjects)} subjects ({args.trial} trials) with weights "
          f"{args.weights} on {args.workers} processes...", file=sys.stderr)
    reports = run_cohort(subjects, args.trial, weights, args.dt, args.max_iterations, args.workers)
    table = table_i(reports)
    group = " ".join(subjects) if args.subjects else args.cohort
    title = f"Table I, {group} {args.trial} trials, weights {args.weights}"
    if args.out:
        written = write_report(reports, table, Path(args.out), title)
        print(f"wrote {len(written)} files to {args.out}", file=sys.stderr)
    converged = [r["subject"] for r in reports if r["converged"]]
    summary = {
        "cohort": group, "trial": args.trial, "weights_name": args.weights, "weights": weights.as_dict(),
        "table": table.to_dict(orient="records"),
        **table_i_metrics(table),
        "converged": converged,
        "subjects": [subject_row(r) for r in reports],
    }
    if args.json:
        _print_json(summary)
    else:
        print(f"# {title}\n\n" + markdown_table(table))
        print(f"Table I difference (the paper's |mean sim - mean ref|) {summary['table_i_difference_deg']:.1f} deg; "
              f"mean over subjects of |ROM sim - ROM ref| {summary['mean_abs_rom_diff_deg']:.1f} deg; "
              f"converged {len(converged)}/{len(reports)}")
    return 0 if len(converged) == len(reports) else 3


def _add_report(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "report",
        help="reproduce Table I over a cohort (simulated vs reference ROM, t-test, Shapiro-Wilk)",
        description="Simulate every subject of a cohort in parallel and tabulate the ROM of the 12 "
        "Table I rotations: mean ± SD, paired Student t-test and Shapiro-Wilk of the differences.",
    )
    p.add_argument("--cohort", default="paper9", choices=COHORTS)
    p.add_argument("--subjects", nargs="+", metavar="SUBJECT", help="these subjects instead of a cohort")
    p.add_argument("--trial", default="normal", choices=("normal", "fast"))
    p.add_argument("--weights", default="paper", help="weight set or JSON file (as for simulate)")
    p.add_argument("--dt", type=float, default=0.01, help="knot length in seconds")
    p.add_argument("--max-iterations", type=int, default=1000, help="FDDP iteration budget per subject")
    p.add_argument("--workers", type=int, default=2, help="parallel processes (one thread each)")
    p.add_argument("--out", help="directory for table_i.csv/.md, subjects.csv and the figure")
    p.add_argument("--json", action="store_true", help="print the table as JSON")
    p.set_defaults(func=_cmd_report)


def _cmd_bench(args: argparse.Namespace) -> int:
    from ioc.bench import run_bench

    rows = run_bench(args.subject, args.weights, solver=not args.no_solver, fit_subject_id=args.fit,
                     casadi=args.casadi)
    if args.json:
        _print_json(rows)
    else:
        width = max(len(r["what"]) for r in rows)
        print(f"{'what':<{width}}  {'value':>10}  unit")
        for r in rows:
            # Small values (violations, gaps) would print as 0.000.
            value = f"{r['value']:>10.3f}" if r["value"] == 0 or abs(r["value"]) >= 0.01 else f"{r['value']:>10.2e}"
            print(f"{r['what']:<{width}}  {value}  {r['unit']}")
    return 0


def _add_bench(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("bench", help="time the pipeline's steps and print a table")
    p.add_argument("--subject", default="s02", help="subject whose normal trial is timed")
    p.add_argument("--weights", default="paper", help="weight set of the timed FDDP solves")
    p.add_argument("--no-solver", action="store_true", help="time the reference pipeline only")
    p.add_argument("--casadi", action="store_true",
                   help="also time IPOPT next to FDDP on the same knots (dt 20 ms, several minutes)")
    p.add_argument("--fit", metavar="SUBJECT", help="also time `ioc fit --subject SUBJECT` (about ten minutes)")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.set_defaults(func=_cmd_bench)


_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_subjects, _add_reference, _add_simulate, _add_report, add_fit, add_validate, _add_bench,
]


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ioc",
        description="Whole-body gait optimal control (Crocoddyl) and inverse optimal control.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="<command>", required=True)
    for add in _COMMANDS:
        add(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the `ioc` command line and return its exit status."""
    args = _build_parser().parse_args(argv)
    try:
        return args.func(args)
    except IocError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # Output piped into e.g. `head`: silence the flush at interpreter exit, as the
        # Python docs recommend for SIGPIPE.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
