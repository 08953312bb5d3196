"""The 18 participants of Schreiber & Moissenet (2019) and their trial files."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from ioc.errors import DataFileError, IocError, UnknownSubjectError, UnknownTrialError
from ioc.paths import data_dir

TRIALS = ("static", "normal", "fast")
WALKING_TRIALS = TRIALS[1:]
COHORTS = ("paper9", "extra", "all")

_RESTORE_HINT = "restore data/ from the repository (git checkout -- data) or set IOC_DATA_DIR"


def dataset_dir() -> Path:
    """Return the folder of the Schreiber 2019 dataset inside the data directory."""
    return data_dir() / "schreiber2019"


@dataclass(frozen=True)
class Subject:
    """One participant: anthropometrics from participants.csv and the chosen trial files."""

    id: str
    source_id: str
    sex: str  # 'M' or 'W', as in the dataset
    age_y: int
    height_m: float
    mass_kg: float
    bmi: float
    leg_length_right_m: float
    leg_length_left_m: float
    cohort: str
    static_trial: str
    normal_trial: str
    fast_trial: str

    @property
    def gender(self) -> str:
        """Return 'm' or 'f', the convention of example-robot-data's HumanLoader."""
        return "f" if self.sex == "W" else "m"

    def trial_file(self, trial: str) -> str:
        """Return the c3d file name of a trial ('static', 'normal' or 'fast')."""
        if trial not in TRIALS:
            raise UnknownTrialError(
                f"unknown trial {trial!r}: valid trials are {', '.join(TRIALS)}"
            )
        return getattr(self, f"{trial}_trial")

    def trial_path(self, trial: str) -> Path:
        """Return the path of a trial's c3d file, checking that it exists."""
        path = dataset_dir() / "c3d" / self.source_id / self.trial_file(trial)
        if not path.is_file():
            raise DataFileError(
                f"subject {self.id}: {trial} trial file {path} is missing; {_RESTORE_HINT}"
            )
        return path


# Adult ranges wide enough for any participant: a value outside is a unit or typing error (cm, g).
HEIGHT_RANGE_M = (1.0, 2.5)
MASS_RANGE_KG = (25.0, 250.0)
LEG_LENGTH_RANGE_M = (0.4, 1.4)


def _check_ranges(subject: Subject) -> Subject:
    for field, (low, high), unit in (("height_m", HEIGHT_RANGE_M, "m"), ("mass_kg", MASS_RANGE_KG, "kg"),
                                     ("leg_length_right_m", LEG_LENGTH_RANGE_M, "m"),
                                     ("leg_length_left_m", LEG_LENGTH_RANGE_M, "m")):
        value = getattr(subject, field)
        if not low <= value <= high:
            raise ValueError(f"subject {subject.id}: {field} {value:g} is outside [{low:g}, {high:g}] {unit}")
    return subject


def _parse_row(row: dict[str, str]) -> Subject:
    return _check_ranges(Subject(
        id=row["subject"],
        source_id=row["source_id"],
        sex=row["sex"],
        age_y=int(row["age_y"]),
        height_m=float(row["height_m"]),
        mass_kg=float(row["mass_kg"]),
        bmi=float(row["bmi"]),
        leg_length_right_m=float(row["leg_length_right_m"]),
        leg_length_left_m=float(row["leg_length_left_m"]),
        cohort=row["cohort"],
        static_trial=row["static_trial"],
        normal_trial=row["normal_trial"],
        fast_trial=row["fast_trial"],
    ))


@cache
def _load(csv_path: Path) -> tuple[Subject, ...]:
    try:
        with csv_path.open(newline="", encoding="utf-8") as f:
            return tuple(_parse_row(row) for row in csv.DictReader(f))
    except FileNotFoundError:
        raise DataFileError(f"participants table {csv_path} is missing; {_RESTORE_HINT}") from None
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


def get_subject(subject_id: str) -> Subject:
    """Return the subject with this id (e.g. 's07')."""
    subjects = load_subjects()
    for subject in subjects:
        if subject.id == subject_id:
            return subject
    raise UnknownSubjectError(
        f"unknown subject {subject_id!r}: known subjects are {_id_range(subjects)} "
        "(see `ioc subjects`)"
    )


def cohort(name: str) -> list[Subject]:
    """Return the subjects of a cohort: 'paper9' (s01..s09), 'extra' (s10..s18) or 'all'."""
    if name not in COHORTS:
        raise IocError(f"unknown cohort {name!r}: valid cohorts are {', '.join(COHORTS)}")
    subjects = load_subjects()
    return subjects if name == "all" else [s for s in subjects if s.cohort == name]
