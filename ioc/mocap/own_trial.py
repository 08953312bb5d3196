"""A lab's own trial as a one-subject study: its c3d files, anthropometrics and marker map.

`ioc reference|simulate|fit --c3d WALK.c3d --static STATIC.c3d ...` writes such a study into the
cache, named by the hash of everything in it (so the same files give the same study, wherever
they are) and then runs as `--data STUDY --subject NAME` would.
"""

from __future__ import annotations

import atexit
import csv
import hashlib
import re
import shutil
import tempfile
from pathlib import Path

from ioc.errors import DataFileError, IocError
from ioc.mocap.marker_map import read_marker_map
from ioc.mocap.subjects import HEIGHT_RANGE_M, MARKER_MAP_FILE, MASS_RANGE_KG
from ioc.storage.atomic import write_directory
from ioc.storage.cache import entry_path

# Each copy in a study folder -> the path its user typed: messages name the file the user knows.
_TYPED: dict[str, str] = {}
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
_COLUMNS = ("subject", "source_id", "sex", "age_y", "height_m", "mass_kg", "bmi", "leg_length_right_m",
            "leg_length_left_m", "cohort", "static_trial", "normal_trial", "fast_trial")


def check_anthropometrics(height_m: float, mass_kg: float) -> None:
    """Refuse a height or mass outside the human range (a unit slip such as cm or g)."""
    for what, value, (low, high), unit in (("--height", height_m, HEIGHT_RANGE_M, "m"),
                                           ("--mass", mass_kg, MASS_RANGE_KG, "kg")):
        if not low <= value <= high:
            raise IocError(f"{what} {value:g} is outside the human range [{low:g}, {high:g}] {unit}: "
                           f"give it in {unit}")


def trial_name(walk: Path, name: str | None) -> str:
    """The subject id of an own trial: --trial-name, else the walking file's name without .c3d."""
    chosen = name or Path(walk).stem
    if not _NAME.fullmatch(chosen):
        raise IocError(f"trial name {chosen!r}: use up to 64 letters, digits, '_', '.' or '-', starting "
                       "with a letter or digit (it names the cache entries and the outputs)")
    return chosen


def write_trial_study(walk: Path, static: Path, height_m: float, mass_kg: float, sex: str,
                      marker_map: Path | None, name: str, companions: dict[str, Path] | None = None) -> Path:
    """The study folder of one own trial, written to the cache unless the same one is there.

    companions: for a .trc trial, its ground reactions ('grf') and gait events ('events') files,
    stored beside it under the names `ioc.mocap.opensim_trial` reads.
    """
    check_anthropometrics(height_m, mass_kg)
    companions = companions or {}
    option = "--trc" if Path(walk).suffix.lower() == ".trc" else "--c3d"
    named = {"grf": "--grf", "events": "--gait-events"}
    for what, path in ((option, walk), ("--static", static), *((named[k], p) for k, p in companions.items())):
        if not Path(path).is_file():
            raise DataFileError(f"{what} {path}: no such file")
    # The copies keep the files' names, which the outputs quote.
    walk_name, static_name = Path(walk).name, Path(static).name
    if static_name == walk_name:
        static_name = f"static_{static_name}"
    files = {walk_name: Path(walk), static_name: Path(static)}
    if companions:
        from ioc.mocap.opensim_trial import EVENTS_SUFFIX, GRF_SUFFIX, companion

        suffixes = {"grf": GRF_SUFFIX, "events": EVENTS_SUFFIX}
        files.update({companion(Path(walk_name), suffixes[k]).name: Path(p) for k, p in companions.items()})
    if marker_map is not None:
        read_marker_map(marker_map)  # refused before anything is written
        files[MARKER_MAP_FILE] = Path(marker_map)
    row = {"subject": name, "source_id": name, "sex": {"m": "M", "f": "W"}[sex], "age_y": "",
           "height_m": f"{height_m:g}", "mass_kg": f"{mass_kg:g}", "bmi": "", "leg_length_right_m": "",
           "leg_length_left_m": "", "cohort": "own", "static_trial": static_name, "normal_trial": walk_name,
           "fast_trial": ""}
    digest = hashlib.sha256(repr(sorted(row.items())).encode())
    for target, path in sorted(files.items()):
        digest.update(target.encode() + hashlib.sha256(path.read_bytes()).digest())
    study = entry_path("studies", f"{name}_{digest.hexdigest()[:20]}")
    if (study / "participants.csv").is_file():
        return _remember(study, files)

    def fill(staging: Path) -> None:
        for target, path in files.items():
            shutil.copyfile(path, staging / target)
        with (staging / "participants.csv").open("w", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, fieldnames=_COLUMNS)
            writer.writeheader()
            writer.writerow(row)

    try:
        write_directory(study, fill, run_file=False)
    except OSError:
        # An unwritable cache costs the reuse of this folder, not the run (the CLI has warned).
        study = Path(tempfile.mkdtemp(prefix=f"ioc-study-{name}-")) / "study"
        atexit.register(shutil.rmtree, study.parent, True)
        write_directory(study, fill, run_file=False)
    return _remember(study, files)


def _remember(study: Path, files: dict[str, Path]) -> Path:
    """Note which typed path each of the study's copies is (for `as_typed`); the study folder."""
    for target, typed in files.items():
        for copy in {str(study / target), str((study / target).resolve())}:
            _TYPED[copy] = str(typed)
    return study


def as_typed(message: str) -> str:
    """A message with every own trial's copy in the cache named by the path its user typed."""
    for copy in sorted(_TYPED, key=len, reverse=True):
        message = message.replace(copy, _TYPED[copy])
    return message
