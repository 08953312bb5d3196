"""Where the toolkit finds its data and models, where it caches results, where its docs live."""

from __future__ import annotations

import os
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
_SOURCE_ROOT = _PACKAGE.parent


def _shipped(name: str) -> Path:
    """A folder shipped with the toolkit: at the top of a source checkout, inside the package once installed."""
    if (_SOURCE_ROOT / "pyproject.toml").is_file() and (_SOURCE_ROOT / name).is_dir():
        return _SOURCE_ROOT / name
    # A wheel carries data/ and models/ as the package data ioc/_data and ioc/_models.
    return _PACKAGE / f"_{name}"


def data_dir() -> Path:
    """Return the data directory ($IOC_DATA_DIR, else the shipped data/)."""
    override = os.environ.get("IOC_DATA_DIR")
    return Path(override).expanduser() if override else _shipped("data")


def cache_dir() -> Path:
    """Return the cache directory ($IOC_CACHE_DIR, else ~/.cache/gait-ioc), created when it can be."""
    override = os.environ.get("IOC_CACHE_DIR")
    path = Path(override).expanduser() if override else Path.home() / ".cache" / "gait-ioc"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        pass  # an unusable cache costs recomputation, not the result: ioc.storage.cache warns when it writes
    return path


def models_dir() -> Path:
    """Return the shipped models/ directory (weight sets, joint limits, posture profile, marker set)."""
    return _shipped("models")


def results_page() -> Path:
    """The results page of the documentation (written by `ioc dev results`)."""
    return _PACKAGE / "docs" / "results.md"
