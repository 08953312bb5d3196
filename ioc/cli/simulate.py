"""The forward commands: `ioc simulate` (one subject) and `ioc report` (Table I over a cohort)."""

from __future__ import annotations

import argparse
import sys

from ioc.cli.common import (add_cluster_arguments, add_command, add_contacts_argument, add_figure_format_argument,
                            add_model_argument, count, knot_length_s, print_json, write_out)
from ioc.cli.study_data import TRIAL_HELP, add_data_argument, add_subject_arguments, trial_name
from ioc.mocap.subjects import cohort, get_subject
from ioc.provenance import note_run


def _print_simulation(report: dict) -> None:
    """Human-readable digest of `ioc simulate`."""
    status = "converged" if report["converged"] else f"NOT converged ({report['reason']})"
    # A cached solve's iterations and time are those of the run that cached it, and say so.
    when = f"read from the cache, solved {report['cached_at']}: " if report.get("cached_at") else ""
    lines = [
        f"{report['subject']} {report['trial']}, weights {report['weights_name']}, contacts {report['contacts']}, "
        f"model {report['model']}: {status}",
        f"  {when}{report['iterations']} {'IPOPT' if 'ipopt_status' in report else 'FDDP'} iterations in "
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
        "  stance against the person (right / left): heel off "
        + " / ".join(f"{s['heel_off_error_pct']:+.1f}" for s in report["stance"].values()) + " % of the cycle, "
        "stance knee minimum " + " / ".join(f"{s['stance_knee_min_diff_deg']:+.1f}" for s in report["stance"].values())
        + " deg, ankle at toe off " + " / ".join(f"{s['toe_off_ankle_diff_deg']:+.1f}" for s in report["stance"].values())
        + " deg",
        "  contact plan " + report["contacts"] + ": " + "; ".join(
            f"{p['name']} " + ", ".join(f"{k} {v}" for k, v in p["contacts"].items()) for p in report["contact_plan"]),
        *(f"  {side} toe joint: {t['min_angle_deg']:+.1f} to {t['max_angle_deg']:+.1f} deg (toes up +), passive torque "
          f"up to {t['max_abs_passive_torque_nm']:.1f} N·m" for side, t in report["toes"].items()),
        f"  {'rotation':<22} {'sim':>6} {'ref':>6} {'diff':>6}  (ROM, deg)",
    ]
    for name, rom in report["rom_sim_deg"].items():
        lines.append(f"  {name:<22} {rom:6.1f} {report['rom_ref_deg'][name]:6.1f} "
                     f"{report['rom_diff_deg'][name]:+6.1f}")
    lines.append("  cost terms: " + ", ".join(f"{k} {v:.3g}" for k, v in report["cost_terms"].items()))
    print("\n".join(lines))


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run `ioc simulate` (and `ioc dev simulate`)."""
    from ioc.assets import load_weights
    from ioc.simulation.simulate import simulate
    from ioc.simulation.gait_plan import contact_plan

    weights = load_weights(args.weights)
    note_run(weights=weights.as_dict())
    print(f"simulating {args.subject} ({args.trial} trial) with weights {args.weights} "
          f"({args.backend}, contacts {args.contacts}, model {args.model})...", file=sys.stderr)
    extras = {}
    if args.backend == "casadi":
        from ioc.simulation.simulate import simulate_ipopt

        sim, solution, extras = simulate_ipopt(args.subject, args.trial, weights, args.dt,
                                               args.max_iterations, args.constraints,
                                               use_cache=not args.no_cache,
                                               start=args.ipopt_start, contacts=args.contacts, model_name=args.model)
    else:
        sim, solution = simulate(args.subject, args.trial, weights, args.dt, args.max_iterations,
                                 use_cache=not args.no_cache, progress=not args.json, contacts=args.contacts,
                                 model_name=args.model)
    report = {"subject": args.subject, "trial": args.trial, "weights_name": args.weights, "backend": args.backend,
              "weights": weights.as_dict(), "dt_s": args.dt, "contacts": args.contacts,
              "model": args.model, "contact_plan": contact_plan(sim.plan), **sim.report(solution), **extras}
    if args.json:
        print_json(report)
    else:
        _print_simulation(report)
    if args.out and solution.converged:
        from ioc.outputs.simulation import write_simulation_outputs

        write_out(args.out, lambda out: write_simulation_outputs(sim, solution, report, out,
                                                                             args.figure_format))
    elif args.out:
        print(f"not writing {args.out}: the solve did not converge", file=sys.stderr)
    return 0 if solution.converged else 3


def add_simulate(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc simulate`."""
    p = add_command(
        subparsers, "simulate", "generate a subject's gait cycle from weighted costs (FDDP or IPOPT)",
        "Solve the paper's 8-phase gait OCP on the subject's scaled model (Crocoddyl FDDP, or CasADi "
        "multiple shooting with IPOPT started from FDDP's solution) and compare it with the MoCap "
        "reference. Exit status 3 if the solver does not converge (then --out writes nothing).",
        ("ioc simulate --subject s02 --out results/s02-paper",
         "ioc simulate --subject s02 --weights results/s02-fit/weights.json",
         "ioc simulate --subject s02 --backend casadi --dt 0.02"),
    )
    add_simulate_arguments(p)
    p.set_defaults(func=cmd_simulate, ipopt_start="fddp")


def add_simulate_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `ioc simulate` (shared with `ioc dev simulate`)."""
    add_subject_arguments(p, example="s02")
    p.add_argument("--weights", default="paper",
                   help="paper | paper-e6 (models/cost_weights.json) or a JSON file of a1_com ... a6_posture "
                        "(or of one set per phase, as ioc fit --weights-per phase writes)")
    p.add_argument("--dt", type=knot_length_s, default=0.01, help="knot length in seconds")
    add_contacts_argument(p)
    add_model_argument(p)
    p.add_argument("--max-iterations", type=count(), default=1000, help="iteration budget of the solver")
    p.add_argument("--backend", default="fddp", choices=("fddp", "casadi"),
                   help="Crocoddyl FDDP, or CasADi multiple shooting with IPOPT")
    p.add_argument("--constraints", default="soft", choices=("soft", "hard"),
                   help="casadi backend: penalties as FDDP (soft) or cones, limits, floor and "
                        "clearance as inequalities (hard)")
    p.add_argument("--out", help="directory for CSV tables, figures and the 3D view")
    add_figure_format_argument(p)
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--no-cache", action="store_true", help="solve even if a solution is cached")


def _cmd_report(args: argparse.Namespace) -> int:
    from ioc.assets import load_weights
    from ioc.outputs.table_i import markdown_table, write_report
    from ioc.provenance import code_version
    from ioc.study.table_i import run_cohort, subject_row, table_i, table_i_metrics
    from forward.phase_plan import CONTACT_PLANS

    weights = load_weights(args.weights)
    note_run(weights=weights.as_dict())
    subjects = [get_subject(s).id for s in args.subjects] if args.subjects else [s.id for s in cohort(args.cohort)]
    print(f"simulating {len(subjects)} subjects ({args.trial} trials) with weights "
          f"{args.weights} on {args.workers} processes...", file=sys.stderr)
    reports = run_cohort(subjects, args.trial, weights, args.dt, args.max_iterations, args.workers,
                         args.scheduler, args.contacts, args.model)
    table = table_i(reports)
    group = " ".join(subjects) if args.subjects else args.cohort
    title = f"Table I, {group} {args.trial} trials, weights {args.weights}, contacts {args.contacts}"
    if args.model != "human":
        title += f", model {args.model}"
    converged = [r["subject"] for r in reports if r["converged"]]
    summary = {
        "title": title, "code": code_version(), "cohort": group, "trial": args.trial, "weights_name": args.weights,
        "weights": weights.as_dict(), "dt_s": args.dt, "max_iterations": args.max_iterations,
        "contacts": args.contacts, "contact_plan": CONTACT_PLANS[args.contacts], "model": args.model,
        "table": table.to_dict(orient="records"),
        **table_i_metrics(table),
        "converged": converged,
        "subjects": [subject_row(r) for r in reports],
    }
    if args.json:
        print_json(summary)
    else:
        print(f"# {title}\n\n" + markdown_table(table))
        print(f"Table I difference (the paper's |mean sim - mean ref|) {summary['table_i_difference_deg']:.1f} deg; "
              f"mean over subjects of |ROM sim - ROM ref| {summary['mean_abs_rom_diff_deg']:.1f} deg; "
              f"converged {len(converged)}/{len(reports)}")
    if args.out:
        write_out(args.out, lambda out: write_report(reports, table, summary, out, args.figure_format))
    return 0 if len(converged) == len(reports) else 3


def add_report(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc report`."""
    p = add_command(
        subparsers, "report", "reproduce Table I over a cohort (simulated vs reference ROM, t-test, Shapiro-Wilk)",
        "Simulate every subject of a cohort in parallel and tabulate the ROM of the 12 Table I "
        "rotations: mean ± SD, paired Student t-test and Shapiro-Wilk of the differences, and every "
        "subject's physical checks. Exit status 3 if a subject's solve does not converge.",
        ("ioc report --cohort paper9 --out results/paper9", "ioc report --subjects s02 s07 --trial fast"),
    )
    p.add_argument("--cohort", default="paper9", metavar="COHORT", help="the subjects to simulate (paper9, extra, all; with --data, all or a cohort of its participants.csv)")
    p.add_argument("--subjects", nargs="+", metavar="SUBJECT", help="these subjects instead of a cohort")
    p.add_argument("--trial", default="normal", type=trial_name, metavar="NAME", help=TRIAL_HELP)
    p.add_argument("--weights", default="paper", help="weight set or JSON file (as for simulate)")
    p.add_argument("--dt", type=knot_length_s, default=0.01, help="knot length in seconds")
    p.add_argument("--max-iterations", type=count(), default=1000, help="FDDP iteration budget per subject")
    add_contacts_argument(p)
    add_model_argument(p)
    add_cluster_arguments(p)
    p.add_argument("--out", help="directory for table_i.csv/.md, subjects.csv, report.json and the figure")
    add_figure_format_argument(p)
    p.add_argument("--json", action="store_true", help="print the table as JSON")
    add_data_argument(p)
    p.set_defaults(func=_cmd_report)
