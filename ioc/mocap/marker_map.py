"""Marker maps: which label of a lab's c3d files carries each marker of this toolkit's set.

A map is a JSON object from the toolkit's marker names (models/marker_set.json) to the files'
labels, e.g. {"R_IAS": "RASI", "R_FCC": "RHEE"}. Markers the map leaves out are unused; a map
that leaves a segment without a landmark the calibration reads is refused before any work.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

from ioc.errors import DataFileError
from ioc.paths import models_dir

MarkerMap = dict[str, str]  # toolkit marker -> file label

# What the scaling and the static pose (ioc.mocap.scaling) read, per segment and why: a marker
# set or map without one of these cannot calibrate the model. The medial twins (FME, TAM, HME)
# and the fifth metatarsal and metacarpal heads are used when present and estimated when not
# (scaling.estimated_landmarks); the other markers only help the IK.
STATIC_LANDMARKS: dict[str, tuple[tuple[str, ...], str]] = {
    "pelvis": (("R_IAS", "L_IAS", "R_IPS", "L_IPS"), "the pelvic frame and the hip centres"),
    "thorax": (("CV7", "SJN", "SXS", "TV10"), "the thorax axes and the cervical joint"),
    **{
        f"{side}_{segment}": (tuple(f"{s}_{m}" for m in markers), why)
        for side, s in (("right", "R"), ("left", "L"))
        for segment, markers, why in (
            ("thigh", ("FLE",), "the knee centre"),
            ("shank", ("FAL",), "the ankle centre"),
            ("foot", ("FCC", "FM2"), "the heel and toe contact points, the foot's direction and the gait events"),
            ("clavicle", ("SAE",), "the shoulder centre"),
            ("upperarm", ("HLE",), "the elbow centre"),
            ("forearm", ("RSP", "UHE"), "the wrist centre and the forearm's axis"),
            ("hand", ("HM2",), "the hand's axis"),
        )
    },
}


@lru_cache(maxsize=1)
def marker_set() -> dict[str, dict]:
    """The marker set: marker -> {segment, weight} (models/marker_set.json)."""
    return json.loads((models_dir() / "marker_set.json").read_text())["markers"]


def marker_map_path(given: str) -> Path:
    """A marker map file: the path given, or the shipped map of that name (e.g. 'plug_in_gait')."""
    path = Path(given).expanduser()
    shipped = models_dir() / "marker_maps" / f"{given}.json"
    if not path.is_file() and shipped.is_file():
        return shipped
    if not path.is_file():
        names = sorted(p.stem for p in (models_dir() / "marker_maps").glob("*.json"))
        raise DataFileError(f"marker map {given}: no such file, nor a shipped map (shipped: {', '.join(names)})")
    return path


def read_marker_map(path: Path) -> MarkerMap:
    """Read and check a marker map file: a JSON object of distinct labels for known markers."""
    path = Path(path)
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DataFileError(f"marker map {path}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataFileError(f"marker map {path} is not a readable JSON file: {exc}") from None
    if not isinstance(raw, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in raw.items()):
        raise DataFileError(
            f"marker map {path} must be one JSON object from this toolkit's marker names to the "
            'c3d labels, e.g. {"R_IAS": "RASI", "L_IAS": "LASI"}'
        )
    known = marker_set()
    unknown = sorted(set(raw) - set(known))
    if unknown:
        raise DataFileError(
            f"marker map {path}: {', '.join(map(repr, unknown))} {'is' if len(unknown) == 1 else 'are'} "
            f"not a marker of this toolkit's set; its names are {', '.join(sorted(known))} "
            "(models/marker_set.json). Map each of them to your file's label."
        )
    labels: dict[str, str] = {}
    for name, label in raw.items():
        if label in labels:
            raise DataFileError(
                f"marker map {path}: the label {label!r} is given to both {labels[label]!r} and "
                f"{name!r}; each c3d label carries one marker"
            )
        labels[label] = name
    check_coverage(raw, f"marker map {path}")
    return raw


def check_coverage(mapping: MarkerMap, source: str) -> None:
    """Refuse a map that leaves a segment without the landmarks the calibration reads."""
    for segment, (needed, why) in STATIC_LANDMARKS.items():
        missing = [m for m in needed if m not in mapping]
        if missing:
            given = [m for m, spec in marker_set().items() if spec["segment"] == segment and m in mapping]
            raise DataFileError(
                f"{source} leaves segment {segment!r} without {', '.join(missing)}: the calibration "
                f"needs {', '.join(needed)} on it for {why}, and the map gives it "
                f"{', '.join(given) or 'no marker'}. Map these markers to your labels."
            )


def relabel(markers: dict[str, object], mapping: MarkerMap | None, path: Path) -> dict[str, object]:
    """A trial's markers by the toolkit's names: the mapped labels only (all of them without a map)."""
    if mapping is None:
        return markers
    found = {name: markers[label] for name, label in mapping.items() if label in markers}
    if not found:
        raise DataFileError(
            f"{path}: none of the marker map's labels is in this file (its labels are "
            f"{', '.join(sorted(markers)) or 'none'}); the map does not belong to this marker set."
        )
    return found
