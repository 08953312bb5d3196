"""An OpenSim trial as a `Trial`: markers from a .trc, ground reactions and gait events beside it.

Beside WALK.trc the reader takes, when present:
- WALK.grf.mot: OpenSim's ground-reaction columns, one group per foot or plate:
  `<prefix>ground_force_v{x,y,z}`, `<prefix>ground_force_p{x,y,z}` and optionally
  `<prefix>ground_torque_{x,y,z}` (the free moment at the point), in the .trc's frame, plus the
  optional `<prefix>measured` column of `ioc export` (0 where a load was estimated, not measured);
- WALK.events.csv: columns time_s (the .trc's clock), side (r, l, right, left), kind (strike, off).
The world frame is found from the pelvis markers as for a c3d file, so any lab frame will do.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ioc.errors import DataFileError
from ioc.mocap.c3d import COP_MIN_FORCE_N, ForcePlate, GaitEvent, Trial, visible_markers, world_frame
from ioc.mocap.marker_map import MarkerMap, relabel
from ioc.osim import from_opensim
from ioc.osim.files import read_table, read_trc
from ioc.osim.isolated import call

GRF_SUFFIX = ".grf.mot"
EVENTS_SUFFIX = ".events.csv"
_FORCE_COLUMN = "ground_force_vx"
# Half-size of the floor patch that stands for a plate the file does not describe.
_PATCH_MARGIN_M = 0.3
_SIDES = {"r": "r", "right": "r", "l": "l", "left": "l"}
_KINDS = {"strike": "strike", "foot strike": "strike", "off": "off", "foot off": "off"}


def companion(trc: Path, suffix: str) -> Path:
    """The file beside a .trc that holds its ground reactions or its events."""
    return Path(trc).with_name(Path(trc).stem + suffix)


def read_opensim_trial(path: Path, require_events: bool = True, marker_map: MarkerMap | None = None) -> Trial:
    """Read WALK.trc (and WALK.grf.mot, WALK.events.csv beside it) into a Trial in the world frame."""
    path = Path(path)
    time_s, rate, markers = call(read_trc, path)
    markers_lab = visible_markers(relabel(markers, marker_map, path), path)
    world_from_lab = world_frame(markers_lab, path)
    grf_path, events_path = companion(path, GRF_SUFFIX), companion(path, EVENTS_SUFFIX)
    plates = read_ground_reactions(grf_path, time_s, world_from_lab) if grf_path.is_file() else []
    events = read_events(events_path, time_s[0]) if events_path.is_file() else []
    if require_events and not events:
        raise DataFileError(
            f"{path}: no gait events ({events_path.name} is missing or empty). Give them with "
            "--gait-events EVENTS.csv (columns time_s, side, kind), or detect them from the plates "
            "and markers (--events detect)."
        )
    return Trial(path=path, rate_hz=rate, time_s=time_s - time_s[0], first_frame_time_s=float(time_s[0]),
                 markers={name: xyz @ world_from_lab.T for name, xyz in markers_lab.items()},
                 plates=plates, events=events, world_from_lab=world_from_lab)


def _on_marker_clock(grf_time: np.ndarray, column: np.ndarray, time_s: np.ndarray) -> np.ndarray:
    """A ground-reaction column at the marker frames (linear interpolation, zero outside its span)."""
    return np.interp(time_s, grf_time, column, left=0.0, right=0.0)


def read_ground_reactions(path: Path, time_s: np.ndarray, world_from_lab: np.ndarray) -> list[ForcePlate]:
    """Each force group of an OpenSim ground-reaction file as a plate in the world frame."""
    grf_time, columns, _ = call(read_table, path)
    prefixes = [label[: -len(_FORCE_COLUMN)] for label in columns if label.endswith(_FORCE_COLUMN)]
    if not prefixes:
        raise DataFileError(f"{path}: no ground reaction columns (<prefix>{_FORCE_COLUMN}, ...); its columns "
                            f"are {', '.join(columns)}")
    plates = []
    for prefix in prefixes:
        needed = [f"{prefix}ground_force_{k}{a}" for k in "vp" for a in "xyz"]
        missing = [label for label in needed if label not in columns]
        if missing:
            raise DataFileError(f"{path}: the force {prefix}ground_force_v has no {', '.join(missing)} column")

        def vectors(stem: str) -> np.ndarray:
            labels = [f"{prefix}{stem}{a}" for a in "xyz"]
            if not all(label in columns for label in labels):
                return np.zeros((len(time_s), 3))
            lab = from_opensim(np.stack([_on_marker_clock(grf_time, columns[k], time_s) for k in labels], axis=1))
            return lab @ world_from_lab.T

        force, cop, free = vectors("ground_force_v"), vectors("ground_force_p"), vectors("ground_torque_")
        measured = np.ones(len(time_s), dtype=bool)
        if f"{prefix}measured" in columns:
            measured = _on_marker_clock(grf_time, columns[f"{prefix}measured"], time_s) > 0.5
        loaded = measured & (force[:, 2] > COP_MIN_FORCE_N)
        if not loaded.any():
            continue
        force[~measured] = 0.0
        free[~loaded] = 0.0
        cop[~loaded] = np.nan
        plates.append(ForcePlate(force_n=force, free_moment_nm=free, cop_m=cop, corners_m=_floor_patch(cop)))
    return plates


def _floor_patch(cop: np.ndarray) -> np.ndarray:
    """Corners of a horizontal rectangle around the loaded centres of pressure (the plate's surface)."""
    low, high = np.nanmin(cop[:, :2], axis=0) - _PATCH_MARGIN_M, np.nanmax(cop[:, :2], axis=0) + _PATCH_MARGIN_M
    z = float(np.nanmedian(cop[:, 2]))
    return np.array([[high[0], high[1], z], [low[0], high[1], z], [low[0], low[1], z], [high[0], low[1], z]])


def read_events(path: Path, first_time_s: float) -> list[GaitEvent]:
    """Gait events of an events CSV (time_s on the .trc's clock, side, kind), on the trial clock."""
    events = []
    with Path(path).open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        missing = {"time_s", "side", "kind"} - set(reader.fieldnames or ())
        if missing:
            raise DataFileError(f"{path}: no column {', '.join(sorted(missing))}; an events file has columns "
                                "time_s, side (r or l), kind (strike or off)")
        for line, row in enumerate(reader, start=2):
            side, kind = _SIDES.get(row["side"].strip().lower()), _KINDS.get(row["kind"].strip().lower())
            try:
                time = float(row["time_s"])
            except ValueError:
                time = None
            if side is None or kind is None or time is None:
                raise DataFileError(f"{path}, line {line}: {row['time_s']!r}, {row['side']!r}, {row['kind']!r} is "
                                    "not an event: time_s in seconds, side r or l, kind strike or off")
            events.append(GaitEvent(time - first_time_s, side, kind, source="file"))
    return sorted(events, key=lambda event: event.time_s)
