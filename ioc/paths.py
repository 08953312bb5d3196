"""Where the toolkit finds its data and models and where it caches results."""

from __future__ import annotations

import os
from pathlib import Path

# The repository root: data/ and models/ live next to the ioc package (editable install).
_REPO_ROOT = Path(__file__).resolve().parents[1]


def data_dir() -> Path:
    """Return the data directory ($IOC_DATA_DIR, else the repository's data/)."""
    override = os.environ.get("IOC_DATA_DIR")
    return Path(override).expanduser() if override else _REPO_ROOT / "data"


def cache_dir() -> Path:
    """Return the cache directory ($IOC_CACHE_DIR, else ~/.cache/gait-ioc), creating it."""
    override = os.environ.get("IOC_CACHE_DIR")
    path = Path(override).expanduser() if override else Path.home() / ".cache" / "gait-ioc"
    path.mkdir(parents=True, exist_ok=True)
    return path


def models_dir() -> Path:
    """Return the repository's models/ directory."""
    return _REPO_ROOT / "models"
