"""Which data a command reads: the shipped dataset, a study folder (--data) or one own trial (--c3d)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ioc.errors import IocError

_OWN_TRIAL = ("static", "height", "mass", "sex")
_OPENSIM_TRIAL = ("grf", "gait_events")


def add_data_argument(p: argparse.ArgumentParser) -> None:
    """--data DIR: a study folder with its participants.csv instead of the shipped dataset."""
    p.add_argument("--data", metavar="DIR",
                   help="a study folder: participants.csv (the shipped one's columns), its c3d files (beside it or "
                        "in c3d/<source_id>/) and an optional marker_map.json (default: the shipped dataset)")


def _sex(text: str) -> str:
    """--sex as m or f, from any usual spelling (M/W as participants.csv writes it, male, female)."""
    from ioc.mocap.subjects import SEX_SPELLINGS, normalised_sex

    sex = normalised_sex(text)
    if sex is None:
        raise argparse.ArgumentTypeError(f"{text!r} is not a sex: give {SEX_SPELLINGS}")
    return {"M": "m", "W": "f"}[sex]


TRIAL_HELP = "walking trial: normal, fast, or one the study's participants.csv or trials.csv names"


def trial_name(text: str) -> str:
    """--trial's value: a trial name (which trials a subject has is checked once it is known)."""
    from ioc.mocap.subjects import TRIAL_NAME

    if not TRIAL_NAME.fullmatch(text):
        raise argparse.ArgumentTypeError(f"{text!r} is no trial name: normal, fast, or a name of letters, digits, "
                                         "'_', '.' and '-'")
    return text


def trial_names(text: str) -> str:
    """--trial's value where several trials may be given: NAME or NAME,NAME,..."""
    for name in text.split(","):
        trial_name(name)
    return text


def add_subject_arguments(p: argparse.ArgumentParser, example: str = "s07") -> None:
    """One trial: --subject or an own trial (--c3d/--trc and what it needs), and --trial NAME."""
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--subject", help=f"subject id, e.g. {example}")
    add_own_trial_arguments(p, who)
    p.add_argument("--trial", default="normal", type=trial_name, metavar="NAME", help=TRIAL_HELP)


def add_own_trial_arguments(p: argparse.ArgumentParser, who: argparse._MutuallyExclusiveGroup) -> None:
    """--c3d (beside --subject in `who`) and the options that describe an own trial."""
    who.add_argument("--c3d", metavar="WALK.c3d", help="your own walking trial instead of a subject (with --static, "
                                                       "--height, --mass, --sex)")
    who.add_argument("--trc", metavar="WALK.trc", help="your own walking trial as OpenSim markers (with --static, "
                                                       "--height, --mass, --sex; and --grf, --gait-events)")
    own = p.add_argument_group("your own trial (with --c3d or --trc)")
    own.add_argument("--static", metavar="STATIC", help="the subject standing still (.c3d or .trc), for the scaling")
    own.add_argument("--height", type=float, metavar="M", help="the subject's height in metres")
    own.add_argument("--mass", type=float, metavar="KG", help="the subject's mass in kilograms")
    own.add_argument("--sex", type=_sex, metavar="m|f",
                     help="the subject's sex, which selects the model's mass distribution: m or f (also M, W, male, "
                          "female)")
    own.add_argument("--marker-map", metavar="MAP",
                     help="a JSON file mapping this toolkit's marker names to your files' labels, or a shipped map: "
                          "plug_in_gait, schreiber2019 (default: your labels are the toolkit's)")
    own.add_argument("--trial-name", metavar="NAME",
                     help="the name the trial goes by in outputs and the cache (default: the trial file's name)")
    own.add_argument("--grf", metavar="GRF.mot", help="with --trc: the ground reactions (OpenSim's ground_force_v/p, "
                                                      "ground_torque_ columns, one group per foot or plate)")
    own.add_argument("--gait-events", metavar="EVENTS.csv",
                     help="with --trc: the gait events (columns time_s, side r|l, kind strike|off; default: "
                          "detected from the plates and markers)")
    add_data_argument(p)


def select_data(args: argparse.Namespace) -> None:
    """Before any work: point the toolkit at --data, or turn --c3d/--trc into a one-trial study and its subject."""
    from ioc.mocap.subjects import STUDY_ENV

    if getattr(args, "data", None):
        os.environ[STUDY_ENV] = str(_study_folder(Path(args.data).expanduser().resolve()))
    walk = getattr(args, "c3d", None) or getattr(args, "trc", None)
    opensim_given = [f"--{name.replace('_', '-')}" for name in _OPENSIM_TRIAL if getattr(args, name, None)]
    if opensim_given and not getattr(args, "trc", None):
        raise IocError(f"{', '.join(opensim_given)} come with an OpenSim trial: give it with --trc WALK.trc")
    if not walk:
        given = [f"--{name.replace('_', '-')}" for name in (*_OWN_TRIAL, "marker_map", "trial_name")
                 if getattr(args, name, None) is not None]
        if given:
            raise IocError(f"{', '.join(given)} describe an own trial: give it with --c3d WALK.c3d or --trc WALK.trc")
        return
    option = "--c3d" if getattr(args, "c3d", None) else "--trc"
    missing = [f"--{name}" for name in _OWN_TRIAL if getattr(args, name) is None]
    if missing:
        raise IocError(f"{option} needs {', '.join(missing)} too: the static trial scales the model, "
                       "height, mass and sex set its segments' masses")
    if args.data:
        raise IocError(f"give {option} or --data, not both: {option} is a study of its own")
    if getattr(args, "trial", "normal") != "normal":
        raise IocError(f"{option} is the trial itself: leave out --trial")
    from ioc.mocap.marker_map import marker_map_path
    from ioc.mocap.own_trial import trial_name, write_trial_study

    args.subject = trial_name(Path(walk), args.trial_name)
    companions = {"grf": getattr(args, "grf", None), "events": getattr(args, "gait_events", None)}
    study = write_trial_study(Path(walk), Path(args.static), args.height, args.mass, args.sex,
                              marker_map_path(args.marker_map) if args.marker_map else None, args.subject,
                              {kind: Path(path) for kind, path in companions.items() if path})
    os.environ[STUDY_ENV] = str(study)
    print(f"own trial {walk} as subject {args.subject} (study folder {study})", file=sys.stderr)


def _study_folder(folder: Path) -> Path:
    """The folder holding participants.csv: DIR itself, or the shipped layout's DIR/schreiber2019."""
    for candidate in (folder, folder / "schreiber2019"):
        if (candidate / "participants.csv").is_file():
            return candidate
    raise IocError(f"--data {folder}: no participants.csv in it; a study folder holds participants.csv "
                   "(columns as in the shipped data/schreiber2019/participants.csv) and its c3d files")
