"""Which code produced a result: the package's version and, in a source checkout, its git commit."""

from __future__ import annotations

import subprocess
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
