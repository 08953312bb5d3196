"""The 18 participants of Schreiber & Moissenet (2019) and their trial files."""

from __future__ import annotations

import csv
import difflib
import os
import re
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from ioc.errors import DataFileError, IocError, UnknownSubjectError, UnknownTrialError
from ioc.paths import data_dir

TRIALS = ("static", "normal", "fast")
WALKING_TRIALS = TRIALS[1:]
# A study names more walking trials: a `<name>_trial` column of participants.csv, or rows of a
# long trials.csv beside it (subject, trial, file).
TRIALS_FILE = "trials.csv"
TRIAL_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
_RESERVED = ("static", "both", "all")
COHORTS = ("paper9", "extra", "all")

_RESTORE_HINT = "restore data/ from the repository (git checkout -- data) or set IOC_DATA_DIR"


# Set by `--data DIR` (and by `--c3d`, to a one-trial study it writes): a study folder in place
# of the shipped dataset, inherited by the worker processes.
STUDY_ENV = "IOC_STUDY_DIR"
MARKER_MAP_FILE = "marker_map.json"


def dataset_dir() -> Path:
    """Return the study folder: $IOC_STUDY_DIR (`--data`), else the shipped Schreiber 2019 dataset."""
    study = os.environ.get(STUDY_ENV)
    return Path(study) if study else data_dir() / "schreiber2019"


def _missing_hint() -> str:
    if os.environ.get(STUDY_ENV):
        return f"check the file names in {dataset_dir() / 'participants.csv'}"
    return _RESTORE_HINT


@dataclass(frozen=True)
class Subject:
    """One participant: anthropometrics from participants.csv and the chosen trial files."""

    id: str
    source_id: str
    sex: str  # 'M' or 'W', as in the dataset
    age_y: int | None
    height_m: float
    mass_kg: float
    bmi: float
    leg_length_right_m: float | None
    leg_length_left_m: float | None
    cohort: str
    static_trial: str
    normal_trial: str
    fast_trial: str  # '' when the study has no fast trial of this subject
    marker_map: dict[str, str] | None = None  # the study's marker_map.json (None: labels as in the set)
    named_trials: tuple[tuple[str, str], ...] = ()  # (name, file) of the study's other walking trials

    @property
    def gender(self) -> str:
        """Return 'm' or 'f', the convention of example-robot-data's HumanLoader."""
        return "f" if self.sex == "W" else "m"

    @property
    def walking_trials(self) -> tuple[str, ...]:
        """The walking trials this subject has: normal, fast (when its file is given), then the named ones."""
        return tuple(t for t in WALKING_TRIALS if getattr(self, f"{t}_trial")) + tuple(n for n, _ in self.named_trials)

    def trial_file(self, trial: str) -> str:
        """Return the c3d file name of a trial ('static', 'normal', 'fast' or one the study names)."""
        named = dict(self.named_trials)
        if trial in TRIALS and (getattr(self, f"{trial}_trial") or trial not in named):
            return getattr(self, f"{trial}_trial")
        if trial in named:  # a trials.csv may give the normal and fast walks a participants.csv leaves empty
            return named[trial]
        close = difflib.get_close_matches(trial, self.walking_trials, n=1)
        raise UnknownTrialError(
            f"subject {self.id} has no trial {trial!r}: {f'did you mean {close[0]}? ' if close else ''}its walking "
            f"trials are {', '.join(self.walking_trials) or 'none'} (a study names more in participants.csv, "
            f"as <name>_trial columns, or in a {TRIALS_FILE} beside it)"
        )

    def trial_path(self, trial: str) -> Path:
        """Return the path of a trial's c3d file (in c3d/<source_id>/, else beside participants.csv), checking that it exists."""
        name = self.trial_file(trial)
        if not name:
            raise UnknownTrialError(
                f"subject {self.id} has no {trial} trial: its {trial}_trial in "
                f"{dataset_dir() / 'participants.csv'} is empty"
            )
        candidates = (dataset_dir() / "c3d" / self.source_id / name, dataset_dir() / name)
        for path in candidates:
            if path.is_file():
                return path
        raise DataFileError(
            f"subject {self.id}: {trial} trial file {name} is missing (looked for "
            f"{' and '.join(str(p) for p in candidates)}); {_missing_hint()}"
        )


# Adult ranges wide enough for any participant: a value outside is a unit or typing error (cm, g).
HEIGHT_RANGE_M = (1.0, 2.5)
MASS_RANGE_KG = (25.0, 250.0)
LEG_LENGTH_RANGE_M = (0.4, 1.4)


SEX_SPELLINGS = "M, W, m, f, male, female (or man, woman)"
_SEXES = {"m": "M", "male": "M", "man": "M", "w": "W", "f": "W", "female": "W", "woman": "W"}


def normalised_sex(text: str) -> str | None:
    """'M' or 'W' (the dataset's convention, which the outputs keep) for any usual spelling, else None."""
    return _SEXES.get(text.strip().lower())


def _check_ranges(subject: Subject) -> Subject:
    for field, (low, high), unit in (("height_m", HEIGHT_RANGE_M, "m"), ("mass_kg", MASS_RANGE_KG, "kg"),
                                     ("leg_length_right_m", LEG_LENGTH_RANGE_M, "m"),
                                     ("leg_length_left_m", LEG_LENGTH_RANGE_M, "m")):
        value = getattr(subject, field)
        if value is not None and not low <= value <= high:
            raise ValueError(f"subject {subject.id}: {field} {value:g} is outside [{low:g}, {high:g}] {unit}")
    return subject


def _optional(text: str, kind: type) -> int | float | None:
    """A column a study may leave empty (age, leg lengths)."""
    return kind(text) if text.strip() else None


def _parse_row(row: dict[str, str], marker_map: dict[str, str] | None) -> Subject:
    height_m, mass_kg = float(row["height_m"]), float(row["mass_kg"])
    sex = normalised_sex(row["sex"])
    if sex is None:
        raise ValueError(f"subject {row['subject']}: sex {row['sex']!r} is none of {SEX_SPELLINGS}")
    return _check_ranges(Subject(
        id=row["subject"],
        source_id=row["source_id"],
        sex=sex,
        age_y=_optional(row["age_y"], int),
        height_m=height_m,
        mass_kg=mass_kg,
        bmi=float(row["bmi"]) if row["bmi"].strip() else mass_kg / height_m**2,
        leg_length_right_m=_optional(row["leg_length_right_m"], float),
        leg_length_left_m=_optional(row["leg_length_left_m"], float),
        cohort=row["cohort"],
        static_trial=row["static_trial"],
        normal_trial=row["normal_trial"],
        fast_trial=row["fast_trial"],
        marker_map=marker_map,
        named_trials=tuple((column[: -len("_trial")], file.strip()) for column, file in row.items()
                           if column.endswith("_trial") and column[: -len("_trial")] not in TRIALS
                           and file and file.strip()),
    ))


def _check_trial_name(name: str, where: str) -> str:
    """A named trial's name, refused when it could not name outputs and cache entries or is reserved."""
    if not TRIAL_NAME.fullmatch(name) or name in _RESERVED:
        raise ValueError(f"{where}: trial name {name!r} must be up to 64 letters, digits, '_', '.' or '-', "
                         f"starting with a letter or digit, and none of {', '.join(_RESERVED)}")
    return name


def _with_trials_file(subjects: tuple[Subject, ...], path: Path) -> tuple[Subject, ...]:
    """The subjects with the walking trials a long trials.csv (subject, trial, file) adds to them."""
    from dataclasses import replace

    by_id = {s.id: s for s in subjects}
    added: dict[str, list[tuple[str, str]]] = {s.id: list(s.named_trials) for s in subjects}
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        if not {"subject", "trial", "file"} <= set(reader.fieldnames or ()):
            raise ValueError(f"{path} needs the columns subject, trial, file (it has {', '.join(reader.fieldnames or ())})")
        for line, row in enumerate(reader, start=2):
            where = f"{path} line {line}"
            if row["subject"] not in by_id:
                raise ValueError(f"{where}: subject {row['subject']!r} is not in participants.csv")
            name = _check_trial_name(row["trial"].strip(), where)
            if name in by_id[row["subject"]].walking_trials or name in dict(added[row["subject"]]):
                raise ValueError(f"{where}: subject {row['subject']} already has a trial {name!r}")
            added[row["subject"]].append((name, row["file"].strip()))
    return tuple(replace(s, named_trials=tuple(added[s.id])) for s in subjects)


@cache
def _load(csv_path: Path) -> tuple[Subject, ...]:
    from ioc.mocap.marker_map import read_marker_map

    map_path = csv_path.parent / MARKER_MAP_FILE
    marker_map = read_marker_map(map_path) if map_path.is_file() else None
    try:
        with csv_path.open(newline="", encoding="utf-8") as f:
            subjects = tuple(_parse_row(row, marker_map) for row in csv.DictReader(f))
        for subject in subjects:
            for name, _ in subject.named_trials:
                _check_trial_name(name, f"subject {subject.id}: column {name}_trial")
        trials = csv_path.parent / TRIALS_FILE
        return _with_trials_file(subjects, trials) if trials.is_file() else subjects
    except FileNotFoundError:
        raise DataFileError(f"participants table {csv_path} is missing; {_missing_hint()}") from None
    except KeyError as exc:
        raise DataFileError(f"participants table {csv_path} is malformed: it has no column {exc}") from None
    except ValueError as exc:
        raise DataFileError(f"participants table {csv_path} is malformed: {exc}") from None


def load_subjects() -> list[Subject]:
    """Return all subjects of participants.csv, in file order (s01..s18)."""
    # Keyed on the path so that changing IOC_DATA_DIR (e.g. in tests) takes effect.
    return list(_load(dataset_dir() / "participants.csv"))


def _id_range(subjects: list[Subject]) -> str:
    ids = [s.id for s in subjects]
    return f"{ids[0]}..{ids[-1]}" if ids else "none"


def _numbered(subject_id: str) -> tuple[str, int] | None:
    """('s', 7) for 's7', 'S07' or 's007': a letter prefix and a number, however typed."""
    match = re.fullmatch(r"([A-Za-z]+)0*(\d+)", subject_id.strip())
    return (match.group(1).lower(), int(match.group(2))) if match else None


def get_subject(subject_id: str) -> Subject:
    """Return the subject with this id: 's07', or as typed ('s7', 'S07'); an unknown one names the closest."""
    subjects = load_subjects()
    typed = subject_id.strip()
    for match in (lambda s: s.id == typed, lambda s: s.id.lower() == typed.lower(),
                  lambda s: _numbered(s.id) is not None and _numbered(s.id) == _numbered(typed)):
        found = [s for s in subjects if match(s)]
        if len(found) == 1:
            return found[0]
    close = difflib.get_close_matches(typed.lower(), [s.id.lower() for s in subjects], n=1)
    hint = f"did you mean {next(s.id for s in subjects if s.id.lower() == close[0])}? " if close else ""
    raise UnknownSubjectError(
        f"unknown subject {subject_id!r}: {hint}known subjects are {_id_range(subjects)} "
        "(see `ioc subjects`)"
    )


def cohort(name: str) -> list[Subject]:
    """Return the subjects of a cohort: 'all', or those whose cohort column is name ('paper9': s01..s09, 'extra': s10..s18)."""
    subjects = load_subjects()
    names = ["all", *dict.fromkeys(s.cohort for s in subjects if s.cohort)]
    if name not in names:
        raise IocError(f"unknown cohort {name!r}: the cohorts of {dataset_dir() / 'participants.csv'} are "
                       f"{', '.join(names)}")
    return subjects if name == "all" else [s for s in subjects if s.cohort == name]
