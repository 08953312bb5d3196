"""What every command shares: JSON on stdout, a help layout with defaults and an example."""

from __future__ import annotations

import argparse
import json
import sys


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
    from ioc.atomic import json_safe

    json.dump(json_safe(obj), sys.stdout, indent=2)
    sys.stdout.write("\n")
