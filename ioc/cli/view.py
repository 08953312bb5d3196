"""`ioc view`: a gait cycle in 3D, as one HTML file that opens offline in a browser."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ioc.cli.common import add_command, add_contacts_argument, add_model_argument, count, knot_length_s
from ioc.cli.study_data import add_subject_arguments


def cmd_view(args: argparse.Namespace) -> int:
    """Run `ioc view`."""
    import time

    from forward.forefoot import forward_model
    from ioc.mocap.pipeline import build_reference
    from ioc.outputs.viewer import write_gait_view

    out = Path(args.out or f"{args.subject}_{args.trial}.html")
    _check_page_path(out)
    started = time.perf_counter()
    if args.reference_only:
        print(f"viewing {args.subject} ({args.trial} trial): the reference only...", file=sys.stderr)
        ref = build_reference(args.subject, args.trial, progress=True)
        model, solution, title = forward_model(ref.model(), args.model, args.contacts), None, ""
    else:
        from ioc.assets import load_weights
        from ioc.simulation.simulate import simulate

        print(f"viewing {args.subject} ({args.trial} trial) with weights {args.weights}...", file=sys.stderr)
        sim, solution = simulate(args.subject, args.trial, load_weights(args.weights), args.dt, args.max_iterations,
                                 progress=True, contacts=args.contacts, model_name=args.model)
        ref, model = sim.reference, sim.model
        if solution.cached_at:
            print(f"  the gait read from the cache, solved {solution.cached_at} ({solution.iterations} FDDP "
                  f"iterations in {solution.solve_time_s:.1f} s)", file=sys.stderr)
        state = "" if solution.converged else ", not converged"
        title = f"{args.subject} {args.trial}: reference and simulated ({args.weights} weights{state})"
    write_gait_view(out, ref, model, solution, title)
    size_mb = out.stat().st_size / 1e6
    print(f"wrote {out} ({size_mb:.1f} MB, {time.perf_counter() - started:.1f} s): open it in a browser; "
          f"{out.name}#t=0.5 opens 0.5 s into the cycle", file=sys.stderr)
    return 0


def _check_page_path(out: Path) -> None:
    """Refuse, before any work, a page path that is a folder or in a folder that cannot be written."""
    from ioc.errors import IocError
    from ioc.storage.atomic import unwritable

    if out.is_dir():
        raise IocError(f"--out {out}: it is a folder; give the HTML file's path, e.g. {out / 'gait.html'}")
    if not out.parent.resolve().is_dir():
        raise IocError(f"--out {out}: no folder {out.parent}; make it first or give another path")
    problem = unwritable(out.parent.resolve())
    if problem:
        raise IocError(f"--out {out}: {problem}; give a path you can write to")


def add_view(subparsers: argparse._SubParsersAction) -> None:
    """Register `ioc view`."""
    p = add_command(
        subparsers, "view", "watch a gait cycle in 3D: the person's and the simulated gait, in one HTML file",
        "Write one self-contained HTML file (no server, nothing loaded from the network) showing the "
        "subject's scaled model with the human model's meshes on the reference's IK and on the simulated "
        "gait (side by side or overlaid), the recorded markers, the plates' and the simulated contact "
        "forces as arrows, and a timeline coloured by phase with play/pause, speed and side/front/top "
        "cameras. FILE.html#t=0.42 opens paused 0.42 s into the cycle. The solve is cached as for "
        "ioc simulate.",
        ("ioc view --subject s07 --out s07.html",
         "ioc view --subject s02 --weights results/s02-fit/weights.json",
         "ioc view --subject s02 --reference-only"),
    )
    add_subject_arguments(p)
    p.add_argument("--weights", default="paper",
                   help="paper | paper-e6 or a JSON file of weights (as for ioc simulate)")
    p.add_argument("--reference-only", action="store_true", help="show the person's gait alone (no solve)")
    p.add_argument("--dt", type=knot_length_s, default=0.01, help="knot length in seconds")
    add_contacts_argument(p)
    add_model_argument(p)
    p.add_argument("--max-iterations", type=count(), default=1000, help="iteration budget of the solver")
    p.add_argument("--out", metavar="FILE.html", help="where to write the page (default: SUBJECT_TRIAL.html)")
    p.set_defaults(func=cmd_view, out_is_file=True)
