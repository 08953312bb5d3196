"""`ioc export`: a subject's reference, and a simulated or fitted gait, as files for other tools."""

from __future__ import annotations

import argparse
import sys
import time

from ioc.cli.common import add_command, add_contacts_argument, add_model_argument, knot_length_s
from ioc.cli.study_data import add_subject_arguments
from ioc.errors import IocError
from ioc.mocap import EVENT_SOURCES

EXPORTS = ("reference", "simulation", "fit")


def _gait_weights(args: argparse.Namespace):
    """The weights of the exported gait: --weights for a simulation, the cached fit's for a fit."""
    from ioc.assets import load_weights, weights_from_dict

    if args.what == "simulation":
        return load_weights(args.weights)
    from ioc.study.fit import FitOptions, cached_fit

    summary = cached_fit(args.subject, args.trial, FitOptions(contacts=args.contacts, model=args.model))
    if summary is None:
        raise IocError(f"no fit of {args.subject} ({args.trial} trial, contacts {args.contacts}, model {args.model}) in "
                       f"the cache: run `ioc fit --subject {args.subject} --contacts {args.contacts} --model "
                       f"{args.model}` first, or export a gait at given weights with --what simulation --weights FILE")
    return weights_from_dict(summary["weights"], f"the fit of {args.subject}")


def _cmd_export(args: argparse.Namespace) -> int:
    from ioc.mocap.pipeline import build_reference
    from ioc.mocap.reference import ReferenceOptions
    from ioc.osim.isolated import call, check_available
    from ioc.outputs.opensim import write_export
    from ioc.storage.atomic import write_directory

    check_available()
    start = time.perf_counter()
    options = ReferenceOptions(events=args.events)
    weights = None if args.what == "reference" else _gait_weights(args)
    ref = build_reference(args.subject, args.trial, options)  # errors in the data show here, before any file
    solution = None
    if weights is not None:
        from ioc.provenance import note_run
        from ioc.simulation.simulate import simulate

        note_run(weights=weights.as_dict())
        at = f"weights {args.weights}" if args.what == "simulation" else "its fitted weights"
        print(f"solving {args.subject}'s gait at {at}...", file=sys.stderr)
        _, solution = simulate(args.subject, args.trial, weights, args.dt, progress=sys.stderr.isatty(),
                               contacts=args.contacts, model_name=args.model)
        if not solution.converged:
            print(f"not writing {args.out}: the solve did not converge ({solution.reason})", file=sys.stderr)
            return 3
    written = write_directory(args.out, lambda folder: call(write_export, ref, folder, args.units, solution,
                                                                      args.model, args.contacts))
    print(f"wrote {len(written)} files to {args.out} in {time.perf_counter() - start:.1f} s "
          f"(OpenSim: run ik_setup.xml or id_setup.xml from that folder, or open model.osim)", file=sys.stderr)
    return 0


def add_export(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc export`."""
    p = add_command(
        subparsers, "export", "write a subject's model, trial and gait as OpenSim files",
        "Write the subject's scaled model (model.osim), the markers our IK tracked (markers.trc) and the "
        "static trial (static.trc), our IK angles (ik.mot), the ground reactions (grf.mot with "
        "external_loads.xml), our joint moments (id.sto), the gait events (events.csv) and setups of "
        "OpenSim's IK and ID tools on them (ik_setup.xml, id_setup.xml). With --what simulation or fit, "
        "the simulated gait too (simulation.mot, its contact forces and torques). Needs OpenSim's "
        "Python package: pip install \"gait-ioc[opensim]\".",
        ("ioc export --subject s07 --out s07-opensim",
         "ioc export --subject s07 --what simulation --weights paper --out s07-paper-gait",
         "ioc export --subject s07 --what fit --out s07-fitted-gait"),
    )
    add_subject_arguments(p)
    p.add_argument("--what", default="reference", choices=EXPORTS,
                   help="the reference only, or also the gait simulated at --weights, or at the subject's "
                        "cached fit (run ioc fit first)")
    p.add_argument("--format", default="opensim", choices=("opensim",), help="the files' format")
    p.add_argument("--weights", default="paper", help="--what simulation: the weight set or JSON file")
    p.add_argument("--dt", type=knot_length_s, default=0.01, help="knot length of a simulated gait, seconds")
    add_contacts_argument(p)
    add_model_argument(p)
    p.add_argument("--units", default="mm", choices=("mm", "m"), help="length unit of the .trc files")
    p.add_argument("--events", default="auto", choices=EVENT_SOURCES,
                   help="gait events: the file's when it has them (auto), only the file's, or detected")
    p.add_argument("--out", required=True, help="the folder to write (created; same-named files are replaced)")
    p.set_defaults(func=_cmd_export)
