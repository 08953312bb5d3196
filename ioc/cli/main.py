"""The `ioc` command line: the parser of every command group and the exit statuses.

Heavy libraries (numpy, pinocchio, crocoddyl, ...) are imported inside the command functions, so
that `ioc --help` and `ioc subjects` start at once. A command group is a module of this package
with `add_<command>(subparsers)` functions. Machine output goes to stdout, human text to stderr.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Sequence

from forward.threads import OPENMP_ONE_THREAD
from ioc.cli.common import HelpFormatter
from ioc.cli.criteria import add_criteria
from ioc.cli.data import add_reference, add_subjects
from ioc.cli.dev import add_dev
from ioc.cli.export import add_export
from ioc.cli.fit import add_fit
from ioc.cli.simulate import add_report, add_simulate
from ioc.cli.view import add_view
from ioc.cli.study_data import select_data
from ioc.errors import IocError
from ioc.mocap.subjects import STUDY_ENV
from ioc.provenance import end_run, package_version, start_run

EPILOG = """\
exit status:
  0    done
  2    bad input: an unknown subject or weight set, an unreadable c3d or weights file, an
       invalid option (the message says which and what to do); nothing is written
  3    a solve did not converge: it is reported, but neither cached nor written to --out
  130  interrupted (Ctrl-C or SIGTERM): nothing partial is left

environment:
  IOC_DATA_DIR   the MoCap data root (participants.csv and the c3d folders);
                 default: the data shipped with the package
  IOC_STUDY_DIR  a study folder, as --data DIR
  IOC_CACHE_DIR  cached references, solutions and fits, keyed by their inputs;
                 default: ~/.cache/gait-ioc
  DASK_SCHEDULER_ADDRESS
                 the Dask scheduler of the batch commands (as --scheduler);
                 default: a local cluster of --workers processes
  OMP_NUM_THREADS
                 OpenMP's default team; default here: 1 (the solvers set their
                 own thread count, fewer on a busy machine)

examples:
  ioc fit --subject s07                  fit the six weights to s07's normal walking
  ioc simulate --subject s02 --out r/    the paper's gait for s02, tables and figures
  ioc report --cohort paper9             Table I over the paper's nine subjects
  ioc export --subject s07 --out s07/    s07's model, trial and moments as OpenSim files
"""


def build_parser() -> argparse.ArgumentParser:
    """The parser of `ioc` and all its commands."""
    parser = _Parser(
        prog="ioc", formatter_class=HelpFormatter, epilog=EPILOG,
        description="Whole-body gait optimal control (Crocoddyl, CasADi) and inverse optimal control: "
        "which weighted costs explain a person's walking.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {package_version() or 'unknown (not installed)'}")
    subparsers = parser.add_subparsers(dest="command", metavar="<command>", required=True)
    for add in (add_subjects, add_reference, add_simulate, add_report, add_view, add_fit, add_criteria, add_export,
                add_dev):
        add(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the `ioc` command line and return its exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    _Parser.typed = tuple(argv)
    args, unknown = parser.parse_known_args(argv)
    if unknown:
        _refuse_unknown(parser, argv, unknown)
    run = start_run(argv, {k: v for k, v in vars(args).items() if k != "func"})
    for name, value in OPENMP_ONE_THREAD.items():  # before any command loads the solvers
        os.environ.setdefault(name, value)
    previous_sigterm = signal.signal(signal.SIGTERM, _interrupt)
    # --data and --c3d select the study through the environment (so workers inherit it): a call
    # of main() from Python leaves it as it found it.
    previous_study = os.environ.get(STUDY_ENV)
    try:
        _check_locations(args)
        return args.func(args)
    except IocError as exc:
        from ioc.mocap.own_trial import as_typed

        print(f"error: {as_typed(str(exc))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # Output piped into e.g. `head`: silence the flush at interpreter exit, as the
        # Python docs recommend for SIGPIPE.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    finally:
        end_run(run)
        signal.signal(signal.SIGTERM, previous_sigterm)
        if previous_study is None:
            os.environ.pop(STUDY_ENV, None)
        else:
            os.environ[STUDY_ENV] = previous_study


class _Parser(argparse.ArgumentParser):
    """argparse whose errors name, for each option typed that it does not know, its closest known one."""

    typed: tuple[str, ...] = ()  # the command line being parsed (main sets it)

    def error(self, message: str):
        """Exit 2 with this (sub)command's usage, the message, and a hint per misspelt option."""
        import difflib

        known = [s for action in self._actions for s in action.option_strings]
        hints = []
        for word in self.typed:
            name = word.split("=")[0]
            if name.startswith("--") and not any(k.startswith(name) for k in known):
                close = difflib.get_close_matches(name, known, n=1)
                hints += [f"{name}: did you mean {close[0]}?"] if close else []
        super().error("; ".join([message, *hints]))


def _refuse_unknown(parser: argparse.ArgumentParser, argv: list[str], unknown: list[str]) -> None:
    """Exit 2 with the usage of the deepest subcommand typed (ioc dev simulate), naming the unknown words."""
    command = parser
    for word in argv:
        choices = next((a.choices for a in command._actions if isinstance(a, argparse._SubParsersAction)), None)
        if choices and word in choices:
            command = choices[word]
    command.error(f"unrecognized arguments: {' '.join(unknown)}")


def _interrupt(signum: int, frame: object) -> None:
    """SIGTERM ends a command as Ctrl-C does: solves stop, workers are stopped, nothing partial stays."""
    raise KeyboardInterrupt


def _check_locations(args: argparse.Namespace) -> None:
    """Before any work: refuse an --out that cannot be written, warn when the cache cannot be, select the data."""
    if getattr(args, "out", None) and not getattr(args, "out_is_file", False):
        from ioc.storage.atomic import check_output_dir

        check_output_dir(args.out)
    if args.command != "subjects":
        from ioc.storage.cache import cache_problem, warn

        problem = cache_problem()
        if problem:
            warn(f"the cache folder {problem}: results are computed and printed but not cached "
                 "(set IOC_CACHE_DIR to a writable folder)")
    select_data(args)
    _canonical_subjects(args)


def _canonical_subjects(args: argparse.Namespace) -> None:
    """--subject s7 or S07 read as s07, the id every output and cache entry then carries."""
    from ioc.mocap.subjects import get_subject

    for name in ("subject", "subjects"):
        given = getattr(args, name, None)
        if isinstance(given, str):
            setattr(args, name, get_subject(given).id)
        elif isinstance(given, list):
            setattr(args, name, [get_subject(s).id for s in given])


if __name__ == "__main__":
    sys.exit(main())
