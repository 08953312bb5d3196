"""Which code produced a result: the package's version and, in a source checkout, its git commit."""

from __future__ import annotations

import shlex
import subprocess
from collections.abc import Sequence
from contextvars import ContextVar, Token
from datetime import datetime, timezone
from pathlib import Path


def package_version() -> str | None:
    """The installed gait-ioc's version, or None for a source tree that was never installed."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("gait-ioc")
    except PackageNotFoundError:
        return None


def code_version() -> str:
    """'gait-ioc 0.1.0, commit 1a2b3c4' (with '-dirty' for uncommitted changes), or the version alone."""
    installed = package_version()
    release = f"gait-ioc {installed}" if installed else "gait-ioc (not installed)"
    root = Path(__file__).resolve().parents[1]
    if not (root / ".git").exists():  # an installed copy: the version is all there is
        return release
    try:
        commit = subprocess.run(["git", "-C", str(root), "describe", "--always", "--dirty"], capture_output=True,
                                text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return release
    return f"{release}, commit {commit}"


RUN_FILE = "run.json"  # beside every command's --out files: what wrote them
_RUN: ContextVar[dict | None] = ContextVar("ioc_run", default=None)


def start_run(argv: Sequence[str], options: dict) -> Token:
    """Record the command being run (its words and parsed options) for the run.json its outputs carry."""
    safe = {k: v for k, v in options.items() if isinstance(v, (str, int, float, bool, list, tuple, type(None)))}
    return _RUN.set({"command": shlex.join(["ioc", *argv]), "options": safe,
                     "started": datetime.now(timezone.utc).isoformat(timespec="seconds")})


def end_run(token: Token) -> None:
    """Forget the command recorded by `start_run` (a call of main() from Python leaves no record behind)."""
    _RUN.reset(token)


def note_run(**fields) -> None:
    """Add what a command resolved (its weights, say) to the current run's record; no-op outside a command."""
    record = _RUN.get()
    if record is not None:
        record.update(fields)


def run_record() -> dict | None:
    """The current command's record with the code that ran and the time of writing, or None outside a command."""
    record = _RUN.get()
    if record is None:
        return None
    return {**record, "version": package_version(), "code": code_version(),
            "written": datetime.now(timezone.utc).isoformat(timespec="seconds")}
