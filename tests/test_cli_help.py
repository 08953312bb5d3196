"""The command line's conventions: a version, defaults, examples and exit statuses in --help."""

from __future__ import annotations

import argparse
import subprocess
import sys

from ioc.cli.main import build_parser


def _commands(parser: argparse.ArgumentParser, prefix: str = "ioc"):
    """Every (name, parser) of the command tree, the root included."""
    yield prefix, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _commands(sub, f"{prefix} {name}")


def test_ioc_version_prints_the_installed_version() -> None:
    from importlib.metadata import version

    res = subprocess.run([sys.executable, "-m", "ioc", "--version"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and res.stdout.strip() == f"ioc {version('gait-ioc')}"


def test_every_option_with_a_default_shows_it_and_every_command_an_example(monkeypatch) -> None:
    monkeypatch.setenv("COLUMNS", "1000")  # no line breaks inside a help text
    for name, parser in _commands(build_parser()):
        text = " ".join(parser.format_help().split())
        assert "example" in text, name
        for action in parser._actions:
            if action.option_strings and action.default not in (None, False, argparse.SUPPRESS):
                shown = " ".join(f"{action.help} (default: {action.default})".split())
                assert shown in text, f"{name} {action.option_strings[0]}"


def test_the_top_help_lists_the_exit_statuses_and_the_environment() -> None:
    text = build_parser().format_help()
    for status in ("0 ", "2 ", "3 ", "130 "):
        assert f"\n  {status}" in text, status
    assert "IOC_DATA_DIR" in text and "IOC_CACHE_DIR" in text


def test_research_switches_live_under_dev() -> None:
    top = build_parser()
    simulate = dict(_commands(top))["ioc simulate"]
    assert "--ipopt-start" not in simulate.format_help()
    assert "--ipopt-start" in dict(_commands(top))["ioc dev simulate"].format_help()
    assert {"bench", "validate-synthetic", "results"} <= {n.split()[-1] for n, _ in _commands(top) if "dev " in n}
