"""Marker maps: which label of a lab's c3d files carries each marker of this toolkit's set.

A map is a JSON object from the toolkit's marker names (models/marker_set.json) to the files'
labels, e.g. {"R_IAS": "RASI", "R_FCC": "RHEE"}. Markers the map leaves out are unused; a map
that leaves a lower-body segment without a landmark the calibration reads is refused before any
work; one that leaves the trunk or an arm without theirs holds those segments (`held_groups`).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from functools import lru_cache
from pathlib import Path

from ioc.errors import DataFileError
from ioc.paths import models_dir

MarkerMap = dict[str, str]  # toolkit marker -> file label

# What the scaling and the static pose (ioc.mocap.scaling) read of the lower body, per segment
# and why: each need is met by any one of its alternatives, and a marker set or map that meets
# none of them cannot calibrate the model. The medial twins (FME, TAM) and the other metatarsal
# heads are used when present and estimated when not (ioc.mocap.landmarks.estimated_landmarks);
# the other markers only help the IK.
Need = tuple[tuple[str, ...], ...]  # alternatives, each a tuple of markers that must all be there
LOWER_BODY_LANDMARKS: dict[str, tuple[tuple[Need, ...], str]] = {
    "pelvis": (((("R_IAS", "L_IAS"),), (("R_IPS", "L_IPS"), ("SACR",))),
               "the pelvic frame and the hip centres"),
    **{
        f"{side}_{segment}": (tuple(tuple(tuple(f"{s}_{m}" for m in alternative) for alternative in need)
                                    for need in needs), why)
        for side, s in (("right", "R"), ("left", "L"))
        for segment, needs, why in (
            ("thigh", ((("FLE",),),), "the knee centre"),
            ("shank", ((("FAL",),),), "the ankle centre"),
            ("foot", ((("FCC",),), (("FM2",), ("FM5",), ("FM1",))),
             "the heel and toe contact points, the foot's direction and the gait events"),
        )
    },
}
# Wands and cluster markers: no landmark, only tracked (calibrated where the static trial shows them).
TRACKING_ONLY = frozenset(f"{s}_{m}" for s in "RL" for m in ("THI", "TIB", "TH1", "TH2", "TH3", "TH4",
                                                           "SK1", "SK2", "SK3", "SK4"))
# The upper body's groups: each is observed when the static trial shows all its landmarks and
# otherwise held at the cohort's posture (models/held_posture.json), its joints out of the IK.
# An arm hangs from the thorax, so a held trunk holds both arms.
UPPER_BODY_GROUPS: dict[str, tuple[tuple[str, ...], tuple[str, ...], str]] = {
    "trunk": (("CV7", "SJN", "SXS", "TV10"),
              ("middle_lumbar_Z", "middle_lumbar_X", "middle_thoracic_Z", "middle_thoracic_X", "middle_thoracic_Y"),
              "the thorax axes and the cervical joint"),
    **{
        f"{side}_arm": ((f"{s}_SAE", f"{s}_HLE", f"{s}_RSP", f"{s}_UHE", f"{s}_HM2"),
                        (f"{side}_clavicle_joint_X", f"{side}_shoulder_Z", f"{side}_shoulder_X", f"{side}_shoulder_Y",
                         f"{side}_elbow_Z", f"{side}_elbow_Y", f"{side}_wrist_Z", f"{side}_wrist_X"),
                        "the shoulder, elbow and wrist centres and the forearm's and hand's axes")
        for side, s in (("right", "R"), ("left", "L"))
    },
}


def held_groups(markers: Iterable[str]) -> tuple[str, ...]:
    """The upper-body groups the markers leave unobserved (see UPPER_BODY_GROUPS), in its order."""
    present = set(markers)
    held = [g for g, (needed, _, _) in UPPER_BODY_GROUPS.items() if not set(needed) <= present]
    if "trunk" in held:
        held = list(UPPER_BODY_GROUPS)
    return tuple(held)


def upper_body_group(segment: str) -> str | None:
    """The upper-body group a segment belongs to (None for the pelvis and the legs)."""
    if segment in ("abdomen", "thorax", "head"):
        return "trunk"
    side, _, part = segment.partition("_")
    return f"{side}_arm" if part in ("clavicle", "upperarm", "forearm", "hand") else None


def held_joints(groups: Iterable[str]) -> tuple[str, ...]:
    """The model joints of those upper-body groups."""
    return tuple(j for g in groups for j in UPPER_BODY_GROUPS[g][1])


def unmet_needs(markers: Iterable[str]) -> list[tuple[str, Need, str]]:
    """Each lower-body need no alternative of which the markers meet: (segment, need, why)."""
    present = set(markers)
    return [(segment, need, why) for segment, (needs, why) in LOWER_BODY_LANDMARKS.items() for need in needs
            if not any(set(alternative) <= present for alternative in need)]


def sacral(markers: Iterable[str]) -> bool:
    """Whether the pelvis is read by its sacral marker: SACR there and not both PSIS (which it stands for)."""
    present = set(markers)
    return "SACR" in present and not {"R_IPS", "L_IPS"} <= present


def said(need: Need) -> str:
    """A need in words: 'R_IPS and L_IPS, or SACR'."""
    return ", or ".join(" and ".join(alternative) for alternative in need)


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
    """Refuse a map that leaves a lower-body segment without the landmarks the calibration reads."""
    for segment, need, why in unmet_needs(mapping)[:1]:
        given = [m for m, spec in marker_set().items() if spec["segment"] == segment and m in mapping]
        raise DataFileError(
            f"{source} leaves segment {segment!r} without {said(need)}: the calibration needs "
            f"{said(need)} on it for {why}, and the map gives it {', '.join(given) or 'no marker'}. "
            "Map these markers to your labels (ioc/docs/own-data.md lists what each segment needs)."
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
