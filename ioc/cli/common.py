"""What every command shares: JSON on stdout, a help layout with defaults and an example."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path

from ioc.errors import IocError
from ioc.simulation import DT_RANGE_S


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions and epilogs as written; every option that has a default shows it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        # None and False mean "not given": printing them would read as a value.
        if (action.option_strings and action.default not in (None, False, argparse.SUPPRESS)
                and "%(default)" not in text):
            text += " (default: %(default)s)"
        return text


def add_command(subparsers: argparse._SubParsersAction, name: str, help: str, description: str,
                examples: tuple[str, ...]) -> argparse.ArgumentParser:
    """A subcommand with its one-line help, its description and its examples under the options."""
    epilog = "example" + ("s" if len(examples) > 1 else "") + ":\n" + "\n".join(f"  {e}" for e in examples)
    return subparsers.add_parser(name, help=help, description=description, epilog=epilog,
                                 formatter_class=HelpFormatter)


def print_json(obj: object) -> None:
    """Machine output: one indented JSON document on stdout (NaN and inf as strings)."""
    from ioc.storage.atomic import json_safe

    json.dump(json_safe(obj), sys.stdout, indent=2)
    sys.stdout.write("\n")


def count(minimum: int = 1, maximum: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer in [minimum, maximum], or a message saying the allowed range."""
    allowed = f"an integer >= {minimum}" if maximum is None else f"an integer in [{minimum}, {maximum}]"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer: give {allowed}") from None
        if value < minimum or (maximum is not None and value > maximum):
            raise argparse.ArgumentTypeError(f"{value} is out of range: give {allowed}")
        return value

    return parse


def interval(low: float, high: float, unit: str = "") -> Callable[[str], float]:
    """An argparse type: a number in (low, high], or a message saying the allowed range."""
    allowed = f"a number in ({low:g}, {high:g}]{' ' + unit if unit else ''}"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number: give {allowed}") from None
        if not (math.isfinite(value) and low < value <= high):
            raise argparse.ArgumentTypeError(f"{text} is out of range: give {allowed}")
        return value

    return parse


knot_length_s = interval(*DT_RANGE_S, unit="s")  # the --dt type


def write_out(out: str, write: Callable[[Path], list[Path]]) -> None:
    """Write --out once the result is printed: an output error then costs the files, never the result."""
    try:
        written = write(Path(out))
    except OSError as exc:
        raise IocError(f"could not write --out {out} ({exc.strerror or exc}): nothing was written there; "
                       "the result is printed above") from None
    print(f"wrote {len(written)} files to {out}", file=sys.stderr)


CONTACT_HELP = ("the stance foot's contact plan: rolling (heel, flat sole, then from heel off a point at the "
                "metatarsal heads the foot pivots on), rolling-tip (the same, pivoting on the toe tip) or paper "
                "(held flat on the toe point until the other heel strikes)")


def add_figure_format_argument(p: argparse.ArgumentParser) -> None:
    """--figure-format: the format of the figures --out writes (ioc.outputs.figures)."""
    from ioc.outputs.figures import DEFAULT_FIGURE_FORMAT, FIGURE_FORMATS

    p.add_argument("--figure-format", default=DEFAULT_FIGURE_FORMAT, choices=FIGURE_FORMATS,
                   help="the figures' format with --out: png (200 dpi) or svg and pdf (vector, text kept as text)")


def add_contacts_argument(p: argparse.ArgumentParser) -> None:
    """--contacts: the forward problem's contact plan (forward.phase_plan.CONTACT_PLANS)."""
    from forward.phase_plan import CONTACT_PLANS, DEFAULT_CONTACTS

    p.add_argument("--contacts", default=DEFAULT_CONTACTS, choices=tuple(CONTACT_PLANS), help=CONTACT_HELP)


def add_model_argument(p: argparse.ArgumentParser) -> None:
    """--model: the subject model's variant (forward.model_variants.MODELS)."""
    from forward.model_variants import DEFAULT_MODEL, MODELS

    p.add_argument("--model", default=DEFAULT_MODEL, choices=MODELS,
                   help="human (one rigid body per foot) or human-toes (a passive toe joint at the metatarsal "
                        "heads; the toe contacts act on the toes)")


def add_cluster_arguments(p: argparse.ArgumentParser, workers: bool = True) -> None:
    """--workers (unless the command has its own) and --scheduler: where a batch command's Dask tasks run."""
    from forward.threads import cores

    if workers:
        p.add_argument("--workers", type=count(), default=cores(),
                       help="local Dask worker processes, one thread each (without --scheduler)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: $DASK_SCHEDULER_ADDRESS, "
                        "else a local cluster of --workers processes)")

