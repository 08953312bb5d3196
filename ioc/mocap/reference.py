"""The human reference of one subject's trial: from its c3d files to the scaled model's motion.

read -> scale and calibrate (static trial) -> filter markers -> IK -> filter angles -> gait cycle
and the paper's 8 phases -> phase-end targets -> inverse dynamics. The result is cached on disk,
keyed by the input files' hashes and the options, so a rerun gives identical numbers.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ioc.mocap import EVENT_SOURCES
from ioc.storage.atomic import write_npz
from ioc.mocap.subjects import Subject

# Bump when the pipeline's numbers or the files it accepts change, so stale cache entries are not read.
PIPELINE_VERSION = 5


@dataclass(frozen=True)
class ReferenceOptions:
    """Options of the reference pipeline (part of the cache key)."""

    cutoff_hz: float = 6.0
    rigidity_tolerance_m: float = 0.03
    ik_tolerance_rad: float = 1e-5
    ik_max_iterations: int = 20
    sync_plates: bool = True  # estimate and undo the plates' lag behind the markers
    # 'c3d': the file's marked events; 'detect': found from plates and markers (ioc.mocap.events);
    # 'auto': the file's when it has them, else detected.
    events: str = "auto"
    cycle: int = 0  # which complete cycle the events bound (0: the first; ioc.mocap.phases.cycle_windows)

    def __post_init__(self) -> None:
        if self.events not in EVENT_SOURCES:
            raise ValueError(f"events={self.events!r}: use one of {', '.join(EVENT_SOURCES)}")


@dataclass
class Reference:
    """A subject's trial reconstructed on its scaled model (whole trial; the cycle is in `cycle`)."""

    subject: str
    trial: str
    source: str
    rate_hz: float
    body_mass_kg: float
    time_s: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    marker_names: list[str]
    marker_errors_m: np.ndarray
    excluded_markers: np.ndarray
    angles_deg: dict[str, np.ndarray]
    contact_points_m: dict[str, np.ndarray]
    grf: dict[str, dict[str, np.ndarray]]
    tau: np.ndarray
    residual_force_n: np.ndarray
    residual_moment_nm: np.ndarray
    all_measured: np.ndarray
    cycle: dict
    subject_model: dict
    ik_ms_per_frame: float
    absent_markers: list[str] = field(default_factory=list)
    plate_delay_s: float = 0.0  # how long the force plates lagged the markers (undone)
    # Read from the cache: when it was written there (UTC); empty: built now. Not saved, not compared.
    cached_at: str = field(default="", compare=False)
    # Building the model loads the URDF (~1 s): summaries, tables and figures share one.
    _model: object = field(default=None, init=False, repr=False, compare=False)

    @property
    def phases(self) -> list[dict]:
        """The 8 phases of the cycle (name, start_s, end_s, contacts, phase-end targets)."""
        return self.cycle["phases"]

    @property
    def held_segments(self) -> list[str]:
        """The upper-body groups no marker observed ('trunk', 'right_arm', 'left_arm'): given the cohort's motion."""
        return list(self.subject_model.get("held_segments", []))

    def held_joints(self) -> tuple[str, ...]:
        """The model joints of the held segments."""
        from ioc.mocap.marker_map import held_joints

        return held_joints(self.held_segments)

    def held_angles(self) -> list[str]:
        """The named angles of the held joints (their columns carry `_held`)."""
        from forward.angles import joint_angle_map

        held = self.held_joints()
        return [name for name, (joint, _) in joint_angle_map().items() if joint in held]

    def cycle_mask(self) -> np.ndarray:
        """Frames inside the gait cycle."""
        return (self.time_s >= self.cycle["start_s"] - 1e-9) & (self.time_s <= self.cycle["end_s"] + 1e-9)

    def cycle_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """Indices of the frames inside the cycle and their % of it (first 0, last 100)."""
        idx = np.flatnonzero(self.cycle_mask())
        t = self.time_s[idx]
        return idx, 100.0 * (t - t[0]) / (t[-1] - t[0])

    def model(self):
        """The subject's pin.Model, built once from the saved parameters."""
        if self._model is None:
            from ioc.mocap.scaling import SubjectModel

            self._model = SubjectModel.from_dict(self.subject_model).build()
        return self._model

    def summary(self) -> dict:
        """The JSON summary printed by `ioc reference --json`."""
        from forward.angles import TABLE_I

        frame_rms = np.sqrt(np.nanmean(self.marker_errors_m**2, axis=1)) * 1e3
        worst = int(np.argmax(np.max(np.nan_to_num(self.marker_errors_m, nan=-1.0), axis=0)))
        cyc = self.cycle_mask()
        meas = cyc & self.all_measured
        weight = self.body_mass_kg * 9.81
        tau_kg = self.tau[cyc, 6:] / self.body_mass_kg
        lower = lower_limb_columns(self.model())
        return {
            "subject": self.subject,
            "trial": self.trial,
            "source": self.source,
            "frames": len(self.time_s),
            "cycle_frames": int(cyc.sum()),
            "first_side": self.cycle["first_side"],
            "marker_rms_mm": {"median": float(np.median(frame_rms)), "max": float(np.max(frame_rms))},
            "marker_max_mm": float(np.nanmax(self.marker_errors_m) * 1e3),
            "worst_marker": self.marker_names[worst],
            "excluded_marker_frames": int(self.excluded_markers.sum()),
            "absent_markers": self.absent_markers,
            # Segments no marker observed, moved by the cohort's mean pattern (ioc.mocap.held), and their angles.
            "held_segments": self.held_segments,
            "held_angles": self.held_angles(),
            "phases": [
                {"name": p["name"], "start_s": p["start_s"], "end_s": p["end_s"], "contacts": p["contacts"]}
                for p in self.phases
            ],
            "events": self.cycle.get("events", []),  # time_s, side, kind, source (c3d, file, plate, kinematics)
            "stance_fraction": self.cycle["stance_fraction"],
            "events_stance_fraction": self.cycle["events_stance_fraction"],
            "rom_deg": {n: float(np.ptp(self.angles_deg[n][cyc])) for n in TABLE_I},
            "residual_force_rms_n": _rms(self.residual_force_n[meas]),
            "residual_moment_rms_nm": _rms(self.residual_moment_nm[meas]),
            "residual_frames": int(meas.sum()),
            "plate_delay_ms": 1e3 * self.plate_delay_s,
            "body_weight_n": weight,
            "peak_torque_nm_per_kg": float(np.max(np.abs(tau_kg))),
            "peak_lower_limb_torque_nm_per_kg": float(np.max(np.abs(tau_kg[:, lower]))),
            "ik_ms_per_frame": self.ik_ms_per_frame,
        }


def lower_limb_columns(model) -> list[int]:
    """Columns of the actuated torques (tau[6:]) that belong to hips, knees and ankles."""
    cols = []
    for jid in range(2, model.njoints):
        if any(k in model.names[jid] for k in ("hip", "knee", "ankle")):
            cols.append(model.idx_vs[jid] - 6)
    return cols


def _rms(x: np.ndarray) -> float:
    """RMS of the norms of the rows of x (NaN if x is empty)."""
    return float(np.sqrt(np.mean(np.sum(x**2, axis=1)))) if len(x) else float("nan")


def cache_key(subject: Subject, trial: str, options: ReferenceOptions) -> str:
    """Hash of everything the reference depends on: input files, subject row, options, version."""
    h = hashlib.sha256()
    from ioc.mocap.trial_files import trial_files

    for path in trial_files(subject.trial_path("static")) + trial_files(subject.trial_path(trial)):
        h.update(hashlib.sha256(Path(path).read_bytes()).digest())
    row, settings = asdict(subject), asdict(options)
    # A subject without named trials, and the first cycle, keep the keys their references had.
    if not row["named_trials"]:
        del row["named_trials"]
    if settings["cycle"] == 0:
        del settings["cycle"]
    h.update(json.dumps([row, trial, settings, PIPELINE_VERSION], sort_keys=True).encode())
    return h.hexdigest()


_ARRAYS = ("time_s", "q", "v", "a", "marker_errors_m", "excluded_markers", "tau",
           "residual_force_n", "residual_moment_nm", "all_measured")


def save_reference(ref: Reference, path: Path) -> None:
    """Write a reference as one .npz (arrays + a JSON header), via a temporary file and rename."""
    arrays = {k: getattr(ref, k) for k in _ARRAYS}
    arrays.update({f"angle:{k}": v for k, v in ref.angles_deg.items()})
    arrays.update({f"point:{k}": v for k, v in ref.contact_points_m.items()})
    for side, load in ref.grf.items():
        arrays.update({f"grf:{side}:{k}": v for k, v in load.items()})
    header = {k: getattr(ref, k) for k in ("subject", "trial", "source", "rate_hz", "body_mass_kg",
                                           "marker_names", "cycle", "subject_model",
                                           "ik_ms_per_frame", "absent_markers", "plate_delay_s")}
    write_npz(path, header, arrays)


def load_reference(path: Path) -> Reference:
    """Read a reference written by `save_reference`."""
    with np.load(path, allow_pickle=False) as z:
        header = json.loads(str(z["header"]))
        kw = {k: z[k] for k in _ARRAYS}
        angles = {k.split(":", 1)[1]: z[k] for k in z.files if k.startswith("angle:")}
        points = {k.split(":", 1)[1]: z[k] for k in z.files if k.startswith("point:")}
        grf: dict[str, dict[str, np.ndarray]] = {}
        for k in z.files:
            if k.startswith("grf:"):
                _, side, name = k.split(":")
                grf.setdefault(side, {})[name] = z[k]
    return Reference(angles_deg=angles, contact_points_m=points, grf=grf, **header, **kw)
