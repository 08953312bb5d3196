"""Read c3d motion capture trials (markers, force plates, gait events) into a z-up world frame.

World frame: right-handed, z up, x along the walking direction (the pelvis travel, or for a
static trial the direction the pelvis faces), y = z × x, origin kept at the lab origin so the
floor stays at z = 0. Everything is in SI units (m, N, N·m, s).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import ezc3d
import numpy as np

from ioc.errors import DataFileError
from ioc.mocap.c3d_check import check_c3d, damaged
from ioc.mocap.marker_map import MarkerMap, relabel, sacral

PELVIS_MARKERS = ("L_IAS", "R_IAS", "L_IPS", "R_IPS")
# A sacral marker stands for the two PSIS (Plug-in Gait's SACR, at their midpoint).
SACRAL_PELVIS = ("L_IAS", "R_IAS", "SACR")

# Below this vertical force the COP (moment / force) is dominated by noise, so it is left NaN.
COP_MIN_FORCE_N = 10.0

# Pelvis travel below which a trial counts as static and x is taken from the pelvis facing.
STATIC_TRAVEL_M = 0.2

_LENGTH_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}

# No capture volume reaches 100 m from the lab origin: a marker beyond it is noise in the data.
_MAX_COORDINATE_M = 100.0

# The pelvis sets the world frame; missing in more than half of a trial's frames, it cannot.
_MIN_PELVIS_VISIBLE = 0.5

# Vicon stores model outputs (angles, powers...) as POINTs: they are not markers.
_MODEL_OUTPUT_GROUPS = ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS")


@dataclass(frozen=True)
class GaitEvent:
    """A foot strike or foot off: time on the trial clock, side 'r'|'l', kind 'strike'|'off'."""

    time_s: float
    side: str
    kind: str
    source: str = "c3d"  # 'c3d' (marked in the c3d), 'file' (an events file), 'plate' or 'kinematics' (detected)


@dataclass
class ForcePlate:
    """One force plate at the marker rate, in the world frame, as the ground acts on the body."""

    force_n: np.ndarray  # (T, 3)
    free_moment_nm: np.ndarray  # (T, 3), about the COP, along the plate normal (vertical)
    cop_m: np.ndarray  # (T, 3), NaN where the plate is unloaded
    corners_m: np.ndarray  # (4, 3)


@dataclass
class Trial:
    """A c3d trial: markers, force plates and gait events in the world frame."""

    path: Path
    rate_hz: float
    time_s: np.ndarray  # (T,), 0.0 at the first frame
    first_frame_time_s: float  # time of frame 0 on the c3d's own clock
    markers: dict[str, np.ndarray]  # name -> (T, 3) in metres, NaN where missing
    plates: list[ForcePlate]
    events: list[GaitEvent]  # sorted, on the same clock as time_s
    world_from_lab: np.ndarray  # (3, 3) rotation: world = world_from_lab @ lab

    def pelvis_travel_m(self) -> float:
        """The largest distance of the pelvis centre from where it is in the first frame it is seen."""
        centre = np.mean(list(_pelvis(self.markers, self.path).values()), axis=0)
        return float(np.linalg.norm(centre - centre[0], axis=1).max())

    def marker(self, name: str) -> np.ndarray:
        """Return the (T, 3) trajectory of one marker, or raise DataFileError if it is absent."""
        try:
            return self.markers[name]
        except KeyError:
            raise DataFileError(
                f"{self.path}: no marker {name!r} in this trial; it has {len(self.markers)} "
                f"markers: {', '.join(sorted(self.markers))}. Use a trial that has it or a "
                "marker set without it."
            ) from None


def read_trial(path: Path, require_events: bool = True, marker_map: MarkerMap | None = None) -> Trial:
    """Read a c3d file into a Trial in the world frame (see the module docstring), markers by the map's names."""
    path = Path(path)
    c3d = _open(path)
    params = c3d["parameters"]
    rate = float(params["POINT"]["RATE"]["value"][0])
    markers_lab = relabel(_read_markers(c3d, path), marker_map, path)
    markers_lab = visible_markers(markers_lab, path)
    n_frames = c3d["data"]["points"].shape[2]
    wrenches_lab = _read_plates(c3d, path, n_frames)

    world_from_lab = world_frame(markers_lab, path)
    markers = {name: xyz @ world_from_lab.T for name, xyz in markers_lab.items()}
    plates = [_plate_in_world(*wrench, world_from_lab) for wrench in wrenches_lab]

    first_frame_time_s = _first_frame(c3d) / rate
    events = _read_events(params, first_frame_time_s)
    if require_events and not events:
        raise DataFileError(
            f"{path}: no foot strike / foot off events (the c3d EVENT group is missing or holds "
            "no 'Foot Strike'/'Foot Off' event with a Left/Right context). Mark the gait "
            "events in the capture software and re-export, or detect them from the plates and "
            "markers (--events detect)."
        )
    return Trial(
        path=path,
        rate_hz=rate,
        time_s=np.arange(n_frames) / rate,
        first_frame_time_s=first_frame_time_s,
        markers=markers,
        plates=plates,
        events=events,
        world_from_lab=world_from_lab,
    )


def world_frame(markers_lab: dict[str, np.ndarray], path: Path) -> np.ndarray:
    """The rotation world_from_lab: x along the walking direction, z up (from the pelvis markers)."""
    up = _up_from_pelvis(markers_lab, path)
    forward = _walking_direction(markers_lab, up, path)
    world_from_lab = np.vstack([forward, np.cross(up, forward), up])
    pelvis_z = np.nanmean(np.stack([markers_lab[m] @ world_from_lab[2] for m in pelvis_markers(markers_lab)]))
    if pelvis_z <= 0.0:
        raise DataFileError(
            f"{path}: the pelvis markers are below the floor (mean height {pelvis_z:.2f} m) in "
            "the frame they define; check that their L_/R_ labels are not swapped."
        )
    return world_from_lab


def _open(path: Path) -> ezc3d.c3d:
    """Parse the file with ezc3d, turning every failure into a DataFileError."""
    if not path.is_file():
        raise DataFileError(f"{path}: no such c3d file; check the path or restore the data folder.")
    # ezc3d hangs on some damaged files and silently stops at a truncation: check them first.
    check_c3d(path)
    try:
        return ezc3d.c3d(str(path), extract_forceplat_data=True)
    except (RuntimeError, OSError, ValueError) as error:
        raise DataFileError(
            f"{path}: ezc3d cannot parse it ({error}); the file is damaged or is not a c3d file. "
            "Re-export it from the capture software or replace it with an intact copy."
        ) from error


def _length_scale(params: Mapping, path: Path) -> float:
    """Metres per unit of the POINT data."""
    units = params["POINT"].get("UNITS", {}).get("value", [])
    unit = units[0].strip().lower() if units else ""
    if unit not in _LENGTH_UNITS:
        raise DataFileError(
            f"{path}: unsupported or missing POINT:UNITS {unit!r} (expected mm, cm or m); "
            "re-export the file with metric marker units."
        )
    return _LENGTH_UNITS[unit]


def _read_markers(c3d: ezc3d.c3d, path: Path) -> dict[str, np.ndarray]:
    """Marker trajectories (T, 3) in lab metres, NaN where the c3d flags them invalid."""
    params = c3d["parameters"]
    point = params["POINT"]
    labels = list(point["LABELS"]["value"])
    extra = 2
    while f"LABELS{extra}" in point:  # more than 255 points spill into LABELS2, LABELS3...
        labels += point[f"LABELS{extra}"]["value"]
        extra += 1
    model_outputs = {
        label.strip()
        for group in _MODEL_OUTPUT_GROUPS
        for label in point.get(group, {}).get("value", [])
    }
    xyz = c3d["data"]["points"][:3] * _length_scale(params, path)  # (3, N, T)
    residuals = c3d["data"]["meta_points"]["residuals"][0]  # (N, T)
    # Negative residuals and exact zeros are how c3d writers mark a gap.
    missing = (residuals < 0) | np.all(xyz == 0.0, axis=0)
    markers: dict[str, np.ndarray] = {}
    for index, raw_label in enumerate(labels[: xyz.shape[1]]):
        if not raw_label.strip() or raw_label.strip() in model_outputs:
            continue
        name = raw_label.split(":")[-1].strip()  # drop "subject:" prefixes
        if name in markers:
            raise DataFileError(
                f"{path}: marker {name!r} appears twice (several subjects or duplicated labels); "
                "keep one subject per file."
            )
        trajectory = xyz[:, index, :].T.copy()
        _check_plausible(trajectory, missing[index], name, path)
        trajectory[missing[index]] = np.nan
        markers[name] = trajectory
    return markers


def _check_plausible(trajectory: np.ndarray, missing: np.ndarray, name: str, path: Path) -> None:
    """Refuse a marker that is not finite, or beyond any capture volume, in a frame not missing."""
    # ezc3d's own NaNs only fill the frames that the file flags missing.
    bad = ~missing & ~(np.abs(trajectory) <= _MAX_COORDINATE_M).all(axis=1)
    if bad.any():
        frame = int(np.argmax(bad))
        x, y, z = trajectory[frame]
        raise damaged(
            path,
            f"marker {name!r} is beyond any capture volume in {int(bad.sum())} of its {len(bad)} "
            f"frames, first in frame {frame + 1} at ({x:.3g}, {y:.3g}, {z:.3g}) m",
        )


def pelvis_markers(markers: Mapping[str, object]) -> tuple[str, ...]:
    """The pelvis markers a trial is read by: both ASIS and both PSIS, else both ASIS and the sacral marker."""
    if sacral(markers):
        return SACRAL_PELVIS
    return PELVIS_MARKERS


def visible_markers(markers: dict[str, np.ndarray], path: Path) -> dict[str, np.ndarray]:
    """The markers seen in at least one frame (one never seen, e.g. fallen off, counts as absent); a pelvis mostly unseen is refused."""
    for name in pelvis_markers(markers):
        xyz = markers.get(name)
        missing = 0 if xyz is None else int(np.isnan(xyz).any(axis=1).sum())
        if missing > (1.0 - _MIN_PELVIS_VISIBLE) * (0 if xyz is None else len(xyz)):
            raise damaged(
                path,
                f"pelvis marker {name!r} is missing in {missing} of its {len(xyz)} frames, too "
                "many to find the vertical and the walking direction",
            )
    return {name: xyz for name, xyz in markers.items() if not np.isnan(xyz).any(axis=1).all()}


def _read_plates(
    c3d: ezc3d.c3d, path: Path, n_frames: int
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per plate, in the lab frame: force (T, 3), moment about its centre (T, 3), corners (4, 3)."""
    plates = c3d["data"].get("platform", [])
    if not plates:
        return []
    length = _length_scale(c3d["parameters"], path)
    analog_rate = float(c3d["parameters"]["ANALOG"]["RATE"]["value"][0])
    ratio = round(analog_rate / float(c3d["parameters"]["POINT"]["RATE"]["value"][0]))
    wrenches = []
    for number, plate in enumerate(plates, start=1):
        if plate["unit_force"].strip() != "N" or plate["force"].shape[1] != n_frames * ratio:
            raise DataFileError(
                f"{path}: force plate {number} has force unit {plate['unit_force']!r} and "
                f"{plate['force'].shape[1]} samples for {n_frames} frames at {ratio} samples per "
                "frame; expected newtons and a whole number of samples per frame. Re-export it."
            )
        force = _to_marker_rate(plate["force"].T, ratio)
        # ezc3d expresses the moment about the plate's centre (the mean of its corners), in
        # force units times POINT units.
        moment = _to_marker_rate(plate["moment"].T, ratio) * length
        wrenches.append((force, moment, plate["corners"].T * length))
    return wrenches


def _to_marker_rate(signal: np.ndarray, ratio: int) -> np.ndarray:
    """Average analog samples (T*ratio, k) over one marker period centred on each frame."""
    # A box average has no negative lobe: unloaded samples stay exactly zero (no ringing) and the
    # COP of averaged force and moment is a force-weighted mean of instantaneous COPs.
    half = ratio // 2
    kernel = np.ones(2 * half + 1)
    if ratio % 2 == 0:
        kernel[[0, -1]] = 0.5
    kernel /= kernel.sum()
    padded = np.pad(signal, ((half, half), (0, 0)), mode="edge")
    averaged = [np.convolve(column, kernel, mode="valid") for column in padded.T]
    return np.stack(averaged, axis=1)[::ratio]


def _plate_in_world(
    force: np.ndarray, moment: np.ndarray, corners: np.ndarray, world_from_lab: np.ndarray
) -> ForcePlate:
    """Rotate a plate's wrench into the world frame and reduce it to COP + free moment."""
    force = force @ world_from_lab.T
    moment = moment @ world_from_lab.T
    corners = corners @ world_from_lab.T
    centre = corners.mean(axis=0)
    normal = np.cross(corners[0] - corners[1], corners[0] - corners[3])
    normal = normal * np.sign(normal[2]) / np.linalg.norm(normal)
    normal_force = force @ normal
    if normal_force.sum() < 0.0:
        # This plate reports the action of the body on the plate: flip the whole wrench.
        force, moment, normal_force = -force, -moment, -normal_force
    loaded = normal_force > COP_MIN_FORCE_N
    # On the plate surface r·n = 0, so M = r × F + T n gives n × M = (F·n) r.
    offset = np.full_like(force, np.nan)
    offset[loaded] = np.cross(normal, moment[loaded]) / normal_force[loaded, None]
    free = np.zeros_like(force)
    torque = (moment[loaded] - np.cross(offset[loaded], force[loaded])) @ normal
    free[loaded] = torque[:, None] * normal
    return ForcePlate(force_n=force, free_moment_nm=free, cop_m=centre + offset, corners_m=corners)


def _pelvis(markers: dict[str, np.ndarray], path: Path) -> dict[str, np.ndarray]:
    """The pelvis markers (name -> (T', 3)) at the frames where all of them are visible."""
    names = pelvis_markers(markers)
    absent = [name for name in names if name not in markers]
    if absent:
        raise DataFileError(
            f"{path}: pelvis markers {', '.join(absent)} are absent; the walking direction and "
            f"the vertical are found from {', '.join(PELVIS_MARKERS)} (or SACR for the two PSIS). "
            "Label them in the file."
        )
    pelvis = np.stack([markers[name] for name in names])
    visible = ~np.isnan(pelvis).any(axis=(0, 2))
    if not visible.any():
        raise DataFileError(
            f"{path}: the pelvis markers {', '.join(names)} are never visible in "
            "the same frame, so the walking direction cannot be found. Fill their gaps first."
        )
    return {name: xyz[visible] for name, xyz in zip(names, pelvis)}


def _pelvis_axes(pelvis: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Mean right and forward directions of the pelvis (lab frame, not normalised)."""
    if "SACR" in pelvis:
        right = pelvis["R_IAS"] - pelvis["L_IAS"]
        forward = pelvis["L_IAS"] + pelvis["R_IAS"] - 2.0 * pelvis["SACR"]
    else:  # summed in this order, the frame of every trial read before SACR was accepted, to the last bit
        right = pelvis["R_IAS"] + pelvis["R_IPS"] - pelvis["L_IAS"] - pelvis["L_IPS"]
        forward = pelvis["L_IAS"] + pelvis["R_IAS"] - pelvis["L_IPS"] - pelvis["R_IPS"]
    return right.mean(axis=0), forward.mean(axis=0)


def _up_from_pelvis(markers: dict[str, np.ndarray], path: Path) -> np.ndarray:
    """The lab axis (signed unit vector) closest to the pelvis's superior direction."""
    # The ASIS/PSIS plane is within ~20° of horizontal in standing and walking, so its normal
    # (right × forward) snaps to the vertical lab axis, with its sign, without needing plates.
    right, forward = _pelvis_axes(_pelvis(markers, path))
    superior = np.cross(right, forward)
    axis = int(np.argmax(np.abs(superior)))
    up = np.zeros(3)
    up[axis] = np.sign(superior[axis])
    return up


def _walking_direction(markers: dict[str, np.ndarray], up: np.ndarray, path: Path) -> np.ndarray:
    """Unit horizontal direction of the pelvis travel, or of the pelvis facing if it stays put."""
    pelvis = _pelvis(markers, path)
    centre = np.mean(list(pelvis.values()), axis=0)
    direction = centre[-1] - centre[0]
    direction -= (direction @ up) * up
    if np.linalg.norm(direction) < STATIC_TRAVEL_M:
        direction = _pelvis_axes(pelvis)[1]
        direction -= (direction @ up) * up
    return direction / np.linalg.norm(direction)


def _first_frame(c3d: ezc3d.c3d) -> int:
    """Index of the first frame on the c3d clock (0 = the capture's first frame)."""
    start = c3d["parameters"].get("TRIAL", {}).get("ACTUAL_START_FIELD", {}).get("value", [])
    if len(start) == 2:
        # Two 16-bit words (low, high): the header's own field overflows past 65535 frames.
        return (int(start[0]) & 0xFFFF) + ((int(start[1]) & 0xFFFF) << 16) - 1
    return int(c3d["header"]["points"]["first_frame"])


def _read_events(params: Mapping, first_frame_time_s: float) -> list[GaitEvent]:
    """Foot strike and foot off events on the trial clock, sorted by time."""
    group = params.get("EVENT", {})
    if "LABELS" not in group or "TIMES" not in group:
        return []
    labels = group["LABELS"]["value"]
    used = int(np.ravel(group.get("USED", {}).get("value", [len(labels)]))[0])
    contexts = group.get("CONTEXTS", {}).get("value", [""] * len(labels))
    times = np.asarray(group["TIMES"]["value"], dtype=float)  # (2, n): minutes, seconds
    events = []
    for label, context, minutes, seconds in list(zip(labels, contexts, times[0], times[1]))[:used]:
        kind = "strike" if "strike" in label.lower() else "off" if "off" in label.lower() else None
        side = context.strip().lower()[:1]
        if kind is None or side not in ("l", "r"):
            continue  # not a gait event (e.g. 'General' events)
        events.append(GaitEvent(float(60.0 * minutes + seconds - first_frame_time_s), side, kind))
    return sorted(events, key=lambda event: event.time_s)
