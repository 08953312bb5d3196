"""The reference pipeline, from a subject's c3d files to a cached `Reference`."""

from __future__ import annotations

import time
from dataclasses import asdict, replace

import numpy as np
import pinocchio as pin

from forward.angles import angles_deg
from forward.human_model import CONTACT_POINTS
from ioc.storage.cache import entry_path, read_entry, write_entry, written_at
from ioc.errors import DataFileError, IocError, UnknownTrialError
from ioc.mocap.filtering import (
    butter_zero_lag,
    configuration_derivatives,
    filter_configurations,
    filter_plate,
)
from ioc.mocap.c3d import Trial, pelvis_markers
from ioc.mocap.trial_files import read_trial
from ioc.mocap.events import detect_events
from ioc.mocap.ik import MarkerIK, rigidity_outliers
from ioc.mocap.inverse_dynamics import assign_plates, inverse_dynamics, plate_delay_s
from ioc.mocap.phases import detect_cycle
from ioc.mocap.reference import Reference, ReferenceOptions, cache_key, load_reference, save_reference
from ioc.mocap.held import held_motion
from ioc.mocap.marker_map import LOWER_BODY_LANDMARKS, TRACKING_ONLY, held_joints
from ioc.mocap.scaling import SubjectModel, calibrate
from ioc.mocap.subjects import Subject, get_subject

# A standing subject sways a centimetre or two; a static trial beyond these is walking or moving.
STANDING_TRAVEL_M = 0.05
STANDING_MOTION_M = 0.10

# Markers that ride on a segment they do not belong to (scapula on the thorax) cannot anchor the
# rigidity check of their segment mates.
_ANCHOR_MIN_WEIGHT = 0.5


def calibrate_subject(subject: Subject) -> tuple[SubjectModel, Trial]:
    """Scale and calibrate the subject's model on its static trial."""
    path = subject.trial_path("static")
    static = read_trial(path, require_events=False, marker_map=subject.marker_map)
    _check_mapped(subject, static)
    _check_standing(subject, static)
    markers = {k: np.nanmean(v, axis=0) for k, v in static.markers.items()}
    sm = calibrate(subject.id, subject.height_m, subject.mass_kg, subject.gender, markers,
                   f"{subject.id} static trial {path.name}")
    return sm, static


def _check_mapped(subject: Subject, static: Trial) -> None:
    """Refuse a marker map whose labels the static trial lacks: those markers could not be calibrated.

    A label may be missing when another alternative of its need is there (a sacral marker for the
    two PSIS, one metatarsal head for another) or when it names a wand or cluster marker, which
    only helps the IK: a shipped map names them all, a lab's files carry some.
    """
    if subject.marker_map is None:
        return
    present = set(static.markers)
    spare = {m for _, (needs, _) in LOWER_BODY_LANDMARKS.items() for need in needs
             if any(set(alternative) <= present for alternative in need) for alternative in need for m in alternative}
    missing = {name: label for name, label in subject.marker_map.items()
               if name not in present and name not in spare and name not in TRACKING_ONLY}
    if missing:
        raise DataFileError(
            f"subject {subject.id}: the marker map's labels "
            f"{', '.join(f'{label!r} ({name})' for name, label in missing.items())} are not in the "
            f"static trial {static.path}. Correct the labels in the map, or leave those markers out of it."
        )


def _check_standing(subject: Subject, static: Trial) -> None:
    """Refuse a static trial in which the subject walks or moves: the calibration averages its frames."""
    travel = static.pelvis_travel_m()
    excursions = {name: float(np.nanmax(np.linalg.norm(xyz - np.nanmedian(xyz, axis=0), axis=1)))
                  for name, xyz in static.markers.items()}
    moving = max(excursions, key=excursions.get)
    if travel > STANDING_TRAVEL_M or excursions[moving] > STANDING_MOTION_M:
        what = (f"its pelvis travels {100 * travel:.0f} cm (more than {100 * STANDING_TRAVEL_M:.0f} cm)"
                if travel > STANDING_TRAVEL_M else
                f"marker {moving!r} moves {100 * excursions[moving]:.0f} cm from its median position (more "
                f"than {100 * STANDING_MOTION_M:.0f} cm)")
        raise DataFileError(
            f"subject {subject.id}: the static trial {static.path} is not a standing trial: {what} "
            f"over its {len(static.time_s)} frames. The calibration averages each marker over the "
            "static trial; give a trial of the subject standing still as its static_trial."
        )


def _initial_pose(model: pin.Model, sm: SubjectModel, static: Trial, trial: Trial) -> np.ndarray:
    """The static pose moved and turned onto the pelvis of the trial's first frame."""
    q = np.array(sm.static_q)
    names = pelvis_markers(trial.markers)
    first = np.nanmean([trial.markers[m][0] for m in names], axis=0)
    standing = np.nanmean([static.markers[m][0] for m in names], axis=0)
    if not np.isfinite(first).all():
        raise IocError(f"{trial.path.name}: the pelvis markers are missing in the first frame")
    q[:3] += first - standing
    return q


def gait_events(trial: Trial, events: str) -> Trial:
    """The trial with the gait events its options ask for: marked, detected, or marked if any."""
    if events == "detect" or (events == "auto" and not trial.events):
        return replace(trial, events=detect_events(trial))
    return trial


def track_markers(sm: SubjectModel, model: pin.Model, static: Trial, trial: Trial,
                  options: ReferenceOptions) -> dict:
    """Filtered markers, rigidity gating and the IK over the whole trial."""
    names = [n for n in sm.markers if n in trial.markers]
    absent = [n for n in sm.markers if n not in trial.markers]
    raw = np.stack([trial.markers[n] for n in names], axis=1)
    filtered = butter_zero_lag(raw, trial.rate_hz, options.cutoff_hz)
    static_m = np.stack([np.nanmean(static.markers[n], axis=0) for n in names])
    segments = [sm.markers[n]["segment"] for n in names]
    anchors = np.array([sm.markers[n]["weight"] >= _ANCHOR_MIN_WEIGHT for n in names])
    excluded = rigidity_outliers(filtered, static_m, segments, options.rigidity_tolerance_m, anchors)
    targets = filtered.copy()
    targets[excluded] = np.nan
    points = sm.point_targets(model, names)
    q0 = _initial_pose(model, sm, static, trial)
    first = MarkerIK(model, points, sm.locked_joints, max_iterations=200, tol=1e-9)
    q0, _, _ = first.solve_frame(q0, targets[0])
    ik = MarkerIK(model, points, sm.locked_joints, tol=options.ik_tolerance_rad,
                  max_iterations=options.ik_max_iterations)
    start = time.perf_counter()
    result = ik.solve_trial(q0, targets)
    ms = (time.perf_counter() - start) * 1e3 / len(targets)
    return {"names": names, "absent": absent, "q": result.q, "errors": result.errors_m,
            "excluded": excluded | result.outliers, "ms_per_frame": ms}


def contact_point_paths(model: pin.Model, q: np.ndarray) -> dict[str, np.ndarray]:
    """World trajectories of the heel and toe contact points."""
    data = model.createData()
    ids = {n: model.getFrameId(n) for n in CONTACT_POINTS}
    out = {n: np.empty((len(q), 3)) for n in CONTACT_POINTS}
    for t, qt in enumerate(q):
        pin.framesForwardKinematics(model, data, qt)
        for n, fid in ids.items():
            out[n][t] = data.oMf[fid].translation
    return out


def stance_masks(time_s: np.ndarray, events) -> dict[str, np.ndarray]:
    """Per foot, the frames between a strike and the next off (before a first off: in stance)."""
    out = {}
    for side, key in (("right", "r"), ("left", "l")):
        mine = [e for e in events if e.side == key]
        mask = np.zeros(len(time_s), dtype=bool)
        state = bool(mine) and mine[0].kind == "off"
        last = time_s[0] - 1.0
        for e in mine:
            sel = (time_s >= last) & (time_s < e.time_s)
            mask[sel] = state
            state, last = e.kind == "strike", e.time_s
        mask[time_s >= last] = state
        out[side] = mask
    return out


def phase_targets(model: pin.Model, time_s: np.ndarray, q: np.ndarray, phases: list) -> list[dict]:
    """Each phase as plain data with its end state: CoM, contact-point placements, posture."""
    data = model.createData()
    out = []
    for phase in phases:
        p = asdict(phase)
        t = int(np.argmin(np.abs(time_s - phase.end_s)))
        pin.framesForwardKinematics(model, data, q[t])
        p["com_m"] = pin.centerOfMass(model, data, q[t]).tolist()
        p["placements"] = {n: data.oMf[model.getFrameId(n)].homogeneous.tolist() for n in CONTACT_POINTS}
        p["q_end"] = q[t].tolist()
        p["end_frame"] = t
        out.append(p)
    return out


def compute_reference(subject: Subject, trial_name: str, options: ReferenceOptions,
                      progress: bool = False) -> Reference:
    """Run the whole pipeline for one subject and walking trial."""
    # The walking trial is read first so that a damaged file is refused before the calibration.
    path = subject.trial_path(trial_name)
    trial = read_trial(path, require_events=options.events == "c3d", marker_map=subject.marker_map)
    trial = gait_events(trial, options.events)
    sm, static = calibrate_subject(subject)
    model = sm.build()
    tracked = track_markers(sm, model, static, trial, options)
    q = tracked["q"]
    if sm.held_segments:
        strikes = {side: [e.time_s for e in trial.events if e.side == side and e.kind == "strike"] for side in "rl"}
        q = held_motion(model, q, trial.time_s, strikes, held_joints(sm.held_segments))
    q = filter_configurations(model, q, trial.rate_hz, options.cutoff_hz)
    v, a = configuration_derivatives(model, q, trial.rate_hz)
    points = contact_point_paths(model, q)
    cycle = detect_cycle(trial.time_s, trial.events, points, trial.plates,
                         f"{subject.id} {trial_name} trial {path.name}", cycle=options.cycle)
    contact = stance_masks(trial.time_s, trial.events)
    # Forces filtered as the kinematics are, else impact peaks the smoothed motion lacks show as
    # residuals (Kristianslund et al. 2012).
    plates = [filter_plate(plate, trial.rate_hz, options.cutoff_hz) for plate in trial.plates]
    delay_s = plate_delay_s(model, q, v, a, plates, contact, trial.rate_hz) if options.sync_plates else 0.0
    if delay_s:
        plates = [filter_plate(plate, trial.rate_hz, options.cutoff_hz, delay_s) for plate in trial.plates]
    loads = assign_plates(model, q, plates, contact)
    dyn = inverse_dynamics(model, q, v, a, loads, contact)
    cycle_dict = asdict(cycle)
    cycle_dict["phases"] = phase_targets(model, trial.time_s, q, cycle.phases)
    cycle_dict["events"] = [asdict(event) for event in trial.events]
    grf = {side: {"force_n": ld.force_n, "cop_m": ld.cop_m, "free_moment_nm": ld.free_moment_nm,
                  "measured": ld.measured} for side, ld in dyn.loads.items()}
    return Reference(
        subject=subject.id, trial=trial_name, source=path.name, rate_hz=trial.rate_hz,
        body_mass_kg=subject.mass_kg, time_s=trial.time_s, q=q, v=v, a=a,
        marker_names=tracked["names"], marker_errors_m=tracked["errors"],
        excluded_markers=tracked["excluded"], angles_deg=angles_deg(model, q),
        contact_points_m=points, grf=grf, tau=dyn.tau, residual_force_n=dyn.residual_force_n,
        residual_moment_nm=dyn.residual_moment_nm, all_measured=dyn.all_measured,
        cycle=cycle_dict, subject_model=asdict(sm), ik_ms_per_frame=tracked["ms_per_frame"],
        absent_markers=tracked["absent"], plate_delay_s=delay_s,
    )


def build_reference(subject_id: str, trial: str = "normal", options: ReferenceOptions | None = None,
                    use_cache: bool = True, progress: bool = False) -> Reference:
    """The subject's reference for a trial, read from the cache when the inputs are unchanged."""
    options = options or ReferenceOptions()
    subject = get_subject(subject_id)
    if trial == "static":
        raise UnknownTrialError(f"the static trial is no walking trial: use one of {', '.join(subject.walking_trials)}")
    subject.trial_file(trial)  # an unknown name is refused here, naming the subject's trials
    key = cache_key(subject, trial, options)
    path = entry_path("reference", f"{subject.id}_{trial}_{key[:20]}.npz")
    cached = read_entry(path, load_reference) if use_cache else None
    if cached is not None:
        cached.cached_at = written_at(path)
        return cached
    ref = compute_reference(subject, trial, options, progress=progress)
    write_entry(path, lambda p: save_reference(ref, p))
    return ref
