"""`ioc export --format opensim`: a reference (and a simulated gait) as files OpenSim opens and runs.

The folder holds model.osim (its bodies' meshes in Geometry/), markers.trc and static.trc, ik.mot, grf.mot + external_loads.xml,
id.sto, events.csv, subject.json, and ik_setup.xml / id_setup.xml that run OpenSim's own IK and
ID on them; for a solved gait, the SIMULATION_FILES too. These writers use OpenSim's API, so they
run in the OpenSim helper process: `ioc.osim.isolated.call(write_export, ...)`.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from forward.human_model import segment_of_contact
from forward.phase_plan import DEFAULT_CONTACTS
from ioc.mocap.reference import Reference
from ioc.osim import to_opensim
from ioc.osim.files import write_table, write_trc
from ioc.osim.model import (PELVIS_TRANSLATIONS, attach_meshes, build_osim_model, coordinate_names, coordinate_values,
                             joint_coordinates)
from ioc.osim.tools import ground_force_prefix, write_external_loads, write_id_setup, write_ik_setup

GEOMETRY_DIR = "Geometry"  # the bodies' meshes (STL, metres, scaled to the subject), where OpenSim looks for them
FILES = ("model.osim", GEOMETRY_DIR, "markers.trc", "static.trc", "ik.mot", "grf.mot", "external_loads.xml", "id.sto",
         "events.csv", "subject.json", "ik_setup.xml", "id_setup.xml")
FEET = ("right", "left")


def reference_markers(ref: Reference) -> dict[str, np.ndarray]:
    """The trial's markers that our IK tracked (world, metres), as recorded: the frames it left out are NaN.

    Unfiltered, so that `ioc reference --trc` on them runs the same pipeline as on the c3d (our IK
    tracks them after a 6 Hz low-pass, which OpenSim's IK users apply or not as they choose).
    """
    from ioc.mocap.trial_files import read_trial
    from ioc.mocap.subjects import get_subject

    subject = get_subject(ref.subject)
    trial = read_trial(subject.trial_path(ref.trial), require_events=False, marker_map=subject.marker_map)
    out = {}
    for k, name in enumerate(ref.marker_names):
        xyz = trial.markers[name].copy()
        xyz[ref.excluded_markers[:, k]] = np.nan
        out[name] = xyz
    return out


def static_trial(ref: Reference):
    """The static trial (`ioc.mocap.c3d.Trial`, world frame) as the calibration read it."""
    from ioc.mocap.trial_files import read_trial
    from ioc.mocap.subjects import get_subject

    subject = get_subject(ref.subject)
    return read_trial(subject.trial_path("static"), require_events=False, marker_map=subject.marker_map)


def motion_columns(model, q: np.ndarray) -> dict[str, np.ndarray]:
    """ik.mot's columns: every coordinate, rotations in degrees, translations in metres."""
    values = coordinate_values(model, q)
    return {name: v if name in PELVIS_TRANSLATIONS else np.degrees(v) for name, v in values.items()}


def ground_reaction_columns(grf: dict[str, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """grf.mot's columns per foot: force, point of application, free moment (ground frame) and measured."""
    out = {}
    for side in FEET:
        load = grf[side]
        loaded = np.isfinite(load["cop_m"]).all(axis=1)
        force = np.where(loaded[:, None], load["force_n"], 0.0)
        cop = np.where(loaded[:, None], load["cop_m"], 0.0)
        moment = np.where(loaded[:, None], load["free_moment_nm"], 0.0)
        prefix = ground_force_prefix(side)
        for k, axis in enumerate("xyz"):
            out[f"{prefix}ground_force_v{axis}"] = to_opensim(force)[:, k]
        for k, axis in enumerate("xyz"):
            out[f"{prefix}ground_force_p{axis}"] = to_opensim(cop)[:, k]
        for k, axis in enumerate("xyz"):
            out[f"{prefix}ground_torque_{axis}"] = to_opensim(moment)[:, k]
        out[f"{prefix}measured"] = np.asarray(load["measured"], float)
    return out


def joint_moment_columns(model, tau: np.ndarray) -> dict[str, np.ndarray]:
    """id.sto's columns: each joint coordinate's generalised force, OpenSim's `<coordinate>_moment`."""
    return {f"{c.name}_moment": c.sign * tau[:, model.idx_vs[model.getJointId(c.joint)]]
            for c in joint_coordinates(model)}


def _write_events(path: Path, events: list[dict]) -> None:
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=("time_s", "side", "kind", "source"))
        writer.writeheader()
        for event in events:
            writer.writerow({k: event[k] for k in writer.fieldnames})


def _write_subject(path: Path, ref: Reference) -> None:
    """subject.json: who the files are of, and what `ioc reference --trc` needs to read them back."""
    from ioc.mocap.subjects import get_subject

    subject = get_subject(ref.subject)
    sex = {"M": "m", "W": "f"}[subject.sex]
    payload = {"subject": subject.id, "trial": ref.trial, "source": ref.source, "height_m": subject.height_m,
               "mass_kg": subject.mass_kg, "sex": sex,
               "read_back": f"ioc reference --trc markers.trc --grf grf.mot --gait-events events.csv --static "
                            f"static.trc --height {subject.height_m:g} --mass {subject.mass_kg:g} --sex {sex}"}
    path.write_text(json.dumps(payload, indent=2) + "\n")


def write_export(ref: Reference, folder: Path, units: str = "mm", solution=None, model_name: str = "human",
                 contacts: str = DEFAULT_CONTACTS) -> None:
    """The export of a reference (and of a solved gait on `model_name` and `contacts`) into folder; run it through `ioc.osim.isolated.call`."""
    from forward.forefoot import forward_model

    model = forward_model(ref.model(), model_name, contacts)
    write_reference_files(ref, folder, units, model)
    if solution is not None:
        write_simulation_files(model, solution, float(ref.cycle["start_s"]), folder)


def write_reference_files(ref: Reference, folder: Path, units: str = "mm", model=None) -> None:
    """Every file of FILES for one reference, into folder (on `model`, the subject's by default; its toes held at zero)."""
    from forward.toes import has_toes, lift_configuration, lift_tangent, toe_joints
    from ioc.mocap.scaling import SubjectModel

    sm = SubjectModel.from_dict(ref.subject_model)
    model = model or ref.model()
    q, tau = ref.q, ref.tau
    if has_toes(model):  # the toes: unobserved by the markers, held at zero like our IK holds them
        q, tau = lift_configuration(model, ref.q), lift_tangent(model, ref.tau)
    from forward.human_visuals import segment_meshes

    osim_model = build_osim_model(model, sm.markers, f"{ref.subject}_{ref.trial}")
    attach_meshes(osim_model, model, segment_meshes(sm.parameters), folder / GEOMETRY_DIR)
    osim_model.printToXML(str(folder / "model.osim"))
    write_trc(folder / "markers.trc", ref.time_s, ref.rate_hz, reference_markers(ref), units)
    static = static_trial(ref)
    write_trc(folder / "static.trc", static.time_s, static.rate_hz, static.markers, units)
    write_table(folder / "ik.mot", ref.time_s, motion_columns(model, q), "ik", in_degrees=True)
    write_table(folder / "grf.mot", ref.time_s, ground_reaction_columns(ref.grf), "ground_reactions")
    write_table(folder / "id.sto", ref.time_s, joint_moment_columns(model, tau), "inverse_dynamics",
                in_degrees=False)
    _write_events(folder / "events.csv", ref.cycle.get("events", []))
    _write_subject(folder / "subject.json", ref)
    write_external_loads(folder / "external_loads.xml", "grf.mot",
                         {side: segment_of_contact(f"{side}_heel") for side in FEET})
    span = (float(ref.time_s[0]), float(ref.time_s[-1]))
    held = tuple(n for n in coordinate_names(model) if n in sm.locked_joints + tuple(model.names[j] for j in toe_joints(model)))
    write_ik_setup(folder / "ik_setup.xml", "model.osim", "markers.trc", "opensim_ik.mot", span,
                   {n: sm.markers[n]["weight"] for n in ref.marker_names}, held)
    write_id_setup(folder / "id_setup.xml", "model.osim", "ik.mot", "external_loads.xml", "opensim_id.sto", span)



SIMULATION_FILES = ("simulation.mot", "simulation_grf.mot", "simulation_external_loads.xml", "simulation_torques.sto")


def write_simulation_files(model, solution, start_s: float, folder: Path) -> None:
    """A simulated cycle beside the reference: its motion, contact forces (and their loads file), torques.

    The knots' times are shifted to the reference cycle's start, so that in OpenSim's GUI the
    simulated gait plays over the person's markers. Impulse knots share their time with the next
    knot and are left out.
    """
    from forward.phase_plan import FOOT_POINTS
    from forward.toes import toe_torques_nm, toes_segments

    keep = ~solution.mask("impulse")
    time_s = solution.time_s[keep] + start_s
    write_table(folder / "simulation.mot", time_s, motion_columns(model, solution.q()[keep]), "simulation",
                in_degrees=True)
    paths = solution.point_paths_m(model, contacts=True)  # a toe's force acts on the toes' pad of a model with toes
    bodies = {p: segment_of_contact(p) for p in FOOT_POINTS}
    bodies.update({f"{segment.split('_')[0]}_toe": segment for segment in toes_segments(model)})
    running = solution.mask("running")  # the knots whose contact forces the solver computed
    columns = {}
    for point in FOOT_POINTS:
        force, where = to_opensim(solution.forces_n[point][running]), to_opensim(paths[point][running])
        for stem, values in ((f"{point}_ground_force_v", force), (f"{point}_ground_force_p", where),
                             (f"{point}_ground_torque_", np.zeros_like(force))):
            columns.update({f"{stem}{axis}": values[:, k] for k, axis in enumerate("xyz")})
    write_table(folder / "simulation_grf.mot", solution.time_s[running] + start_s, columns, "simulated_contact_forces")
    write_external_loads(folder / "simulation_external_loads.xml", "simulation_grf.mot", bodies)
    tau = np.zeros((len(solution.us), model.nv))
    tau[:, 6:] = np.nan_to_num(solution.us)
    for j, passive in toe_torques_nm(model, solution.xs[: len(tau)]).items():  # the spring's and the damper's
        tau[:, model.idx_vs[j]] = passive
    moments = joint_moment_columns(model, tau)
    write_table(folder / "simulation_torques.sto", solution.time_s[running] + start_s,
                {name: v[running] for name, v in moments.items()}, "simulated_torques", in_degrees=False)
