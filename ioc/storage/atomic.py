"""Atomic outputs: a directory of results or a cache file appears whole or not at all; JSON-safe values."""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from ioc.provenance import RUN_FILE, run_record


def write_directory(out_dir: Path, fill: Callable[[Path], None], run_file: bool = True) -> list[Path]:
    """Let fill write files into a staging directory, then move them all into out_dir.

    Under a command (`ioc.provenance.start_run`) and with `run_file`, the folder gets run.json too:
    the command, its options, what it resolved, the code's version and commit, the time.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise NotADirectoryError(f"{out_dir} exists and is not a directory")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    # Built next to out_dir (same file system) so that the final moves are renames.
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", suffix=".partial", dir=out_dir.parent))
    try:
        os.chmod(staging, 0o777 & ~current_umask())  # mkdtemp's 0700 would become out_dir's mode
        fill(staging)
        record = run_record() if run_file else None
        if record is not None:
            (staging / RUN_FILE).write_text(json.dumps(json_safe(record), indent=2) + "\n")
        names = sorted(p.name for p in staging.iterdir())
        if out_dir.exists():
            for name in names:
                if (out_dir / name).is_dir() and not (out_dir / name).is_symlink():
                    shutil.rmtree(out_dir / name)  # a folder cannot be renamed onto a non-empty one
                os.replace(staging / name, out_dir / name)
        else:
            staging.rename(out_dir)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return [out_dir / name for name in names]


def write_file(path: Path, fill: Callable[[Path], None]) -> None:
    """Let fill write a temporary file beside path, then rename it onto path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~current_umask())  # mkstemp's 0600 would become the file's mode
        fill(Path(tmp))
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def current_umask() -> int:
    """The process's umask (read by setting it, then restoring it at once)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def check_output_dir(out_dir: Path) -> None:
    """Refuse, before any work, an output folder that cannot be made or written: a file, under a file, read-only."""
    from ioc.errors import IocError

    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise IocError(f"--out {out_dir}: it is an existing file, not a folder; give a folder (new or existing)")
    existing = out_dir
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise IocError(f"--out {out_dir}: {existing} is a file, so no folder can be made under it; give another path")
    # The staging folder is made beside out_dir and its files are then moved into out_dir.
    for folder in (out_dir, out_dir.parent) if out_dir.is_dir() else (existing,):
        problem = unwritable(folder)
        if problem:
            raise IocError(f"--out {out_dir}: {problem}; give a folder you can write to")


def unwritable(folder: Path) -> str | None:
    """Why no file can be made in folder, or None: a real probe (permission bits say nothing for root or a read-only mount)."""
    try:
        tempfile.TemporaryFile(dir=folder).close()
    except OSError as exc:
        return f"{folder} cannot be written ({exc.strerror or exc})"
    return None


def write_npz(path: Path, header: dict, arrays: dict) -> None:
    """One compressed .npz of arrays plus a JSON header, written atomically (no pickles inside)."""
    import json

    import numpy as np

    def fill(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, header=np.array(json.dumps(header)), **arrays)

    write_file(path, fill)


def json_safe(obj: object) -> object:
    """JSON-safe copy: numpy scalars to floats, NaN and inf kept as strings JSON can carry."""
    # No numpy value exists before numpy is imported, so a command that never loaded it need not.
    np = sys.modules.get("numpy")
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if np is not None:
        if isinstance(obj, np.integer):
            return int(obj)
        if isinstance(obj, np.bool_):
            return bool(obj)
        if isinstance(obj, np.floating):
            obj = float(obj)
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else str(obj)
    return obj
