"""The data commands: `ioc subjects` and `ioc reference`."""

from __future__ import annotations

import argparse
import dataclasses
import sys

from ioc.cli.common import (add_cluster_arguments, add_command, add_contacts_argument, add_figure_format_argument,
                            print_json, write_out)
from ioc.cli.study_data import TRIAL_HELP, add_data_argument, add_own_trial_arguments, trial_name
from ioc.errors import IocError
from ioc.mocap import EVENT_SOURCES
from ioc.mocap.subjects import WALKING_TRIALS, Subject, cohort, get_subject


def _format_table(subjects: list[Subject]) -> str:
    named = any(s.named_trials for s in subjects)
    header = ("id", "sex", "age", "height m", "mass kg", "cohort", "normal trial", "fast trial",
              *(("other trials",) if named else ()))
    rows = [
        (
            s.id,
            s.sex,
            "" if s.age_y is None else str(s.age_y),
            f"{s.height_m:.2f}",
            f"{s.mass_kg:.1f}",
            s.cohort,
            s.normal_trial,
            s.fast_trial,
            *((", ".join(name for name, _ in s.named_trials),) if named else ()),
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
        print_json([dataclasses.asdict(s) for s in subjects])
    else:
        print(_format_table(subjects))
    return 0


def add_subjects(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc subjects`."""
    p = add_command(
        subparsers, "subjects", "list the subjects of the dataset",
        "List the subjects (Schreiber & Moissenet 2019) with their trial files.",
        ("ioc subjects --cohort paper9", "ioc subjects s07 s12 --json"),
    )
    p.add_argument("subjects", nargs="*", metavar="SUBJECT", help="subject ids (default: all)")
    p.add_argument(
        "--cohort", metavar="COHORT", help="list one cohort (paper9: s01..s09, extra: s10..s18; with --data, a "
                                           "cohort of its participants.csv)"
    )
    p.add_argument("--json", action="store_true", help="print a JSON list to stdout")
    add_data_argument(p)
    p.set_defaults(func=_cmd_subjects)


def _event_sources(events: list[dict]) -> str:
    """How many events came from where, e.g. '7 marked in the c3d' or '3 from the plates, 8 from the markers'."""
    words = {"c3d": "marked in the c3d", "file": "from the events file", "plate": "from the plates", "kinematics": "from the markers"}
    counts = {source: sum(e["source"] == source for e in events) for source in words}
    return ", ".join(f"{n} {words[source]}" for source, n in counts.items() if n) or "none"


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
        f"  gait events: {_event_sources(summary['events'])}",
        *([f"  held (no marker sees them, moved by the cohort's mean pattern): "
           f"{', '.join(g.replace('_', ' ') for g in summary['held_segments'])}"] if summary["held_segments"] else []),
        f"  pelvis residual force RMS {summary['residual_force_rms_n']:.1f} N"
        f" ({100 * summary['residual_force_rms_n'] / summary['body_weight_n']:.1f} % of body weight),"
        f" moment RMS {summary['residual_moment_rms_nm']:.1f} N·m;"
        f" peak lower-limb torque {summary['peak_lower_limb_torque_nm_per_kg']:.2f} N·m/kg",
        f"  phases (contact plan {summary['contacts']}):",
    ]
    for p in summary["phases"]:
        contacts = ", ".join(f"{k} {v}" for k, v in p["contacts"].items())
        lines.append(f"    {p['name']:<18} {p['start_s']:6.3f} -> {p['end_s']:6.3f} s  {contacts}")
    lines.append("  range of motion over the cycle (deg):")
    for name, rom in summary["rom_deg"].items():
        lines.append(f"    {name:<22} {rom:6.1f}")
    print("\n".join(lines))


def _cmd_reference(args: argparse.Namespace) -> int:
    trials = WALKING_TRIALS if args.trial == "both" else (args.trial,)
    if args.cohort:
        return _reference_cohort(args, trials)
    if len(trials) > 1:
        raise IocError("--trial both needs --cohort; for one subject give --trial normal or fast")
    from ioc.mocap.pipeline import build_reference
    from ioc.mocap.reference import ReferenceOptions

    get_subject(args.subject).trial_file(args.trial)  # an unknown trial is refused before any work
    if args.cycle == "all":
        return _reference_cycles(args)
    print(f"building the reference of {args.subject} ({args.trial} trial)...", file=sys.stderr)
    ref = build_reference(args.subject, args.trial, ReferenceOptions(events=args.events, cycle=int(args.cycle) - 1),
                          use_cache=not args.no_cache)
    summary = with_contact_plan(ref.summary(), args.contacts)
    if ref.cached_at:
        print(f"read from the cache, built {ref.cached_at}", file=sys.stderr)
    if args.json:
        print_json(summary)
    else:
        _print_reference_summary(summary)
    if args.out:
        from ioc.outputs.reference import write_reference_outputs

        write_out(args.out, lambda out: write_reference_outputs(ref, out, args.contacts, args.figure_format))
    return 0


def _reference_cycles(args: argparse.Namespace) -> int:
    """`ioc reference --cycle all`: a reference per complete cycle the trial's events bound, and the ROM's mean ± SD."""
    from ioc.mocap.c3d import GaitEvent
    from ioc.mocap.phases import cycle_windows
    from ioc.mocap.pipeline import build_reference
    from ioc.mocap.reference import ReferenceOptions
    from ioc.outputs.cycles import write_cycle_outputs
    from ioc.study.cycles import cycles_summary

    first = build_reference(args.subject, args.trial, ReferenceOptions(events=args.events), use_cache=not args.no_cache)
    events = [GaitEvent(**e) for e in first.cycle["events"]]
    refs = [first] + [build_reference(args.subject, args.trial, ReferenceOptions(events=args.events, cycle=k),
                                      use_cache=not args.no_cache) for k in range(1, len(cycle_windows(events)))]
    print(f"{first.subject} {args.trial}: {len(refs)} complete cycle{'s' if len(refs) > 1 else ''} in its events",
          file=sys.stderr)
    summary = cycles_summary([with_contact_plan(r.summary(), args.contacts) for r in refs])
    if args.json:
        print_json(summary)
    else:
        for k, c in enumerate(summary["cycles"], start=1):
            print(f"cycle {k}: {c['phases'][0]['start_s']:.3f} -> {c['phases'][-1]['end_s']:.3f} s, starting on the "
                  f"{c['first_side']} foot, marker RMS median {c['marker_rms_mm']['median']:.1f} mm")
        print(f"range of motion over the cycle{'s (deg, mean ± SD)' if len(refs) > 1 else ' (deg)'}:")
        for name, mean in summary["rom_deg_mean"].items():
            sd = summary["rom_deg_sd"][name]
            print(f"    {name:<22} {mean:6.1f}" + (f" ± {sd:.1f}" if sd is not None else ""))
    if args.out:
        write_out(args.out, lambda out: write_cycle_outputs(refs, out, args.contacts, args.figure_format))
    return 0


def with_contact_plan(summary: dict, plan_name: str) -> dict:
    """A reference summary whose phases carry the contacts of the forward problem's contact plan."""
    from forward.phase_plan import contacts_of_phase

    phases = [{**p, "contacts": contacts_of_phase(plan_name, p["name"])} for p in summary["phases"]]
    return {**summary, "contacts": plan_name, "phases": phases}


def _reference_cohort(args: argparse.Namespace, trials: tuple[str, ...]) -> int:
    """`ioc reference --cohort`: every subject x trial as a Dask task; failed trials listed with their reason."""
    from ioc.study.parallel import map_tasks
    from ioc.study.references import reference_summary

    if args.out:
        raise IocError("--out writes one trial's tables and figures: give --subject, or leave out --out")
    tasks = [(s.id, trial) for s in cohort(args.cohort) for trial in trials]
    print(f"building {len(tasks)} references ({args.cohort}, {' and '.join(trials)})...", file=sys.stderr)
    summaries = map_tasks(reference_summary, tasks, args.workers, args.scheduler, use_cache=not args.no_cache,
                          events=args.events)
    failed = [s for s in summaries if "error" in s]
    if args.json:
        print_json(summaries)
    else:
        for s in summaries:
            if "error" in s:
                print(f"{s['subject']} {s['trial']}: {s['error']}")
            else:
                print(f"{s['subject']} {s['trial']}: {s['cycle_frames']} frames in the cycle, marker RMS median "
                      f"{s['marker_rms_mm']['median']:.1f} mm")
        print(f"{len(summaries) - len(failed)}/{len(summaries)} references built")
    return 2 if failed else 0


def add_reference(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc reference`."""
    p = add_command(
        subparsers, "reference", "reconstruct a subject's walking trial on its scaled model",
        "Scale the model on the static trial, run the IK, detect the 8 contact phases of one gait "
        "cycle and the inverse dynamics (cached).",
        ("ioc reference --subject s07 --out results/s07-reference",
         "ioc reference --cohort all --trial both --workers 2",
         "ioc reference --cohort all --trial both --scheduler tcp://10.0.0.5:8786"),
    )
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--subject", help="subject id, e.g. s07")
    who.add_argument("--cohort", metavar="COHORT", help="every subject of a cohort, as Dask tasks (paper9, extra, all; with --data, all or a cohort of its participants.csv)")
    add_own_trial_arguments(p, who)
    p.add_argument("--trial", default="normal", type=lambda t: t if t == "both" else trial_name(t), metavar="NAME",
                   help=f"{TRIAL_HELP} (both: normal and fast, with --cohort)")
    p.add_argument("--out", help="directory for CSV tables and figures (one subject)")
    add_figure_format_argument(p)
    p.add_argument("--json", action="store_true", help="print the summary as JSON (with --cohort, a list)")
    p.add_argument("--events", default="auto", choices=EVENT_SOURCES,
                   help="gait events: the c3d's marked ones, detected from the plates and markers, or auto "
                        "(the c3d's if it has any, else detected)")
    p.add_argument("--cycle", default="1", type=cycle_choice, metavar="N|all",
                   help="which complete gait cycle of the trial (1: the first the events bound), or all: each, "
                        "with the ROM's mean ± SD")
    p.add_argument("--no-cache", action="store_true", help="recompute even if cached")
    add_contacts_argument(p)
    add_cluster_arguments(p)
    p.set_defaults(func=_cmd_reference)


def cycle_choice(text: str) -> str:
    """--cycle's value: a cycle number from 1, or all."""
    if text == "all" or (text.isdigit() and int(text) >= 1):
        return text
    raise argparse.ArgumentTypeError(f"{text!r}: give a cycle number (1, 2, ...) or all")
