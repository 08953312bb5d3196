"""The cache's entries: read back or recomputed when damaged, written when the cache can take them.

A cache entry is an optimisation: one that does not load (cut short by a kill or a full disk,
edited by hand) is named in a warning, removed and recomputed, and a cache that cannot be
written costs the next run its time, never this run its result.
"""

from __future__ import annotations

import json
import sys
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from ioc.storage.atomic import unwritable, write_file
from ioc.paths import cache_dir

T = TypeVar("T")

# A write interrupted by a kill leaves its temporary file; one this old belongs to no running write.
STALE_PARTIAL_S = 3600.0
# What a damaged entry raises while it loads: a cut zip, a cut or edited JSON or npz header, a
# header missing a field or carrying an unknown one.
LOAD_ERRORS = (OSError, EOFError, ValueError, KeyError, TypeError, zipfile.BadZipFile, json.JSONDecodeError)


def written_at(path: Path) -> str:
    """When a cache entry was written, in UTC to the minute ('2026-12-24 21:03 UTC')."""
    return time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime(path.stat().st_mtime))


def entry_path(kind: str, name: str) -> Path:
    """Where the cache keeps an entry of one kind (reference, simulation, fit, synthetic)."""
    return cache_dir() / kind / name


def read_entry(path: Path, load: Callable[[Path], T]) -> T | None:
    """The entry at path loaded, or None when there is none or it does not load (then it is removed)."""
    if not path.exists():
        return None
    try:
        return load(path)
    except LOAD_ERRORS as exc:
        warn(f"the cache entry {path} does not load ({type(exc).__name__}: {exc}); removing it and "
             "computing it again")
        try:
            path.unlink()
        except OSError:
            pass
        return None


def write_entry(path: Path, write: Callable[[Path], None]) -> bool:
    """write(path), an atomic writer such as save_solution; on a write error warn and return False."""
    try:
        remove_stale_partials(path.parent)
        write(path)
    except OSError as exc:
        warn(f"cannot write the cache entry {path} ({exc.strerror or exc}); the result is not cached: "
             "set IOC_CACHE_DIR to a writable folder")
        return False
    return True


def read_json(path: Path) -> dict | None:
    """A JSON entry, or None (see read_entry)."""
    return read_entry(path, lambda p: json.loads(p.read_text(encoding="utf-8")))


def write_json(path: Path, obj: object) -> bool:
    """Write a JSON entry (see write_entry)."""
    return write_entry(path, lambda p: write_file(p, lambda tmp: tmp.write_text(json.dumps(obj), encoding="utf-8")))


def remove_stale_partials(folder: Path, age_s: float = STALE_PARTIAL_S) -> None:
    """Remove the temporary files of writes that ended without renaming them, older than age_s."""
    if not folder.is_dir():
        return
    now = time.time()
    for partial in folder.glob(".*.partial"):
        try:
            if partial.is_file() and now - partial.stat().st_mtime > age_s:
                partial.unlink()
        except OSError:
            pass  # removed by another run meanwhile, or not ours to remove


def cache_problem() -> str | None:
    """Why the cache folder cannot be written, or None when it can."""
    folder = cache_dir()
    if not folder.is_dir():
        return f"{folder} is not a folder and cannot be made one"
    return unwritable(folder)


def warn(message: str) -> None:
    """A warning on stderr, where the commands' human output goes."""
    print(f"warning: {message}", file=sys.stderr)
