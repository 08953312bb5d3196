"""OpenSim as the judge of an export: its model, its IK and its ID against ours, and the .trc round trip.

`ioc dev opensim-check` prints these numbers; tests/test_opensim.py holds them to their bars. The
checks that run OpenSim go through `ioc.osim.isolated.call` (OpenSim lives in its own process).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin

from forward.human_model import SEGMENT_JOINT
from ioc.mocap.reference import Reference
from ioc.osim import require_opensim, to_opensim
from ioc.osim.files import read_table
from ioc.osim.model import PELVIS_TRANSLATIONS
from ioc.osim.tools import run_tool

LOWER_LIMB = ("pelvis_", "hip_", "knee_", "ankle_")
_FRAMES = 10


def motion(folder: Path, name: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A .mot's times and coordinates, in radians and metres."""
    time_s, columns, degrees = read_table(folder / name)
    scale = np.pi / 180.0 if degrees else 1.0
    return time_s, {n: v if n in PELVIS_TRANSLATIONS else scale * v for n, v in columns.items()}


def _pose(opensim_model, state, values: dict[str, np.ndarray], t: int) -> None:
    """Set every coordinate to its value at frame t and realize the positions."""
    coordinate_set = opensim_model.getCoordinateSet()
    for name, v in values.items():
        coordinate_set.get(name).setValue(state, float(v[t]), False)
    opensim_model.realizePosition(state)


def _vec(v) -> np.ndarray:
    return np.array([v.get(0), v.get(1), v.get(2)])


def _rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def model_agreement(folder: Path, ref: Reference) -> dict:
    """model.osim against the pin.Model: masses, centres of mass and markers at 10 frames of ik.mot."""
    from ioc.mocap.scaling import SubjectModel

    osim = require_opensim()
    model = ref.model()
    data = model.createData()
    markers = SubjectModel.from_dict(ref.subject_model).markers
    opensim_model = osim.Model(str(folder / "model.osim"))
    state = opensim_model.initSystem()
    bodies = opensim_model.getBodySet()
    _, values = motion(folder, "ik.mot")
    out = {"total_mass_error_kg": abs(opensim_model.getTotalMass(state) - sum(i.mass for i in model.inertias)),
           "bodies": bodies.getSize(), "body_mass_error_kg": 0.0, "local_centre_error_m": 0.0,
           "centre_error_m": 0.0, "marker_error_m": 0.0}
    for t in np.linspace(0, len(ref.q) - 1, _FRAMES).astype(int):
        _pose(opensim_model, state, values, t)
        pin.forwardKinematics(model, data, ref.q[t])
        for segment, joint in SEGMENT_JOINT.items():
            body, jid = bodies.get(segment), model.getJointId(joint)
            inertia = model.inertias[jid]
            out["body_mass_error_kg"] = max(out["body_mass_error_kg"], abs(body.getMass() - inertia.mass))
            local = float(np.linalg.norm(_vec(body.getMassCenter()) - inertia.lever))
            out["local_centre_error_m"] = max(out["local_centre_error_m"], local)
            world = np.linalg.norm(to_opensim(data.oMi[jid].act(inertia.lever))
                                   - _vec(body.findStationLocationInGround(state, body.getMassCenter())))
            out["centre_error_m"] = max(out["centre_error_m"], float(world))
        for name, spec in markers.items():
            ours = data.oMi[model.getJointId(SEGMENT_JOINT[spec["segment"]])].act(np.array(spec["position_m"]))
            theirs = _vec(opensim_model.getMarkerSet().get(name).getLocationInGround(state))
            out["marker_error_m"] = max(out["marker_error_m"], float(np.linalg.norm(to_opensim(ours) - theirs)))
    return out


def ik_agreement(folder: Path, ref: Reference) -> dict:
    """OpenSim's InverseKinematicsTool (ik_setup.xml) against our ik.mot and our marker errors."""
    run_tool(folder / "ik_setup.xml")
    (_, ours), (_, theirs) = motion(folder, "ik.mot"), motion(folder, "opensim_ik.mot")
    rms_deg = {n: float(np.degrees(_rms(ours[n], theirs[n]))) for n in ours if n not in PELVIS_TRANSLATIONS}
    lower = {n: v for n, v in rms_deg.items() if n.startswith(LOWER_LIMB)}
    _, errors, _ = read_table(folder / "ik_ik_marker_errors.sto")
    our_rms_m = np.sqrt(np.nanmean(ref.marker_errors_m**2, axis=1))
    return {"rms_deg": rms_deg, "lower_limb_max_rms_deg": max(lower.values()), "lower_limb_coordinates": len(lower),
            "worst_lower_limb": max(lower, key=lower.get), "median_rms_deg": float(np.median(list(rms_deg.values()))),
            "marker_rms_difference_m": float(np.max(np.abs(errors["marker_error_RMS"] - our_rms_m)))}


def id_agreement(folder: Path, ref: Reference) -> dict:
    """OpenSim's InverseDynamicsTool (id_setup.xml) against our id.sto: RMS difference per lower-limb moment's range."""
    run_tool(folder / "id_setup.xml")
    _, ours, _ = read_table(folder / "id.sto")
    _, theirs, _ = read_table(folder / "opensim_id.sto")
    cycle = ref.cycle_mask()
    lower = [n for n in ours if n.startswith(LOWER_LIMB[1:])]
    ranges = {n: float(np.ptp(ours[n][cycle])) for n in lower}
    percent = {n: 100.0 * _rms(ours[n][cycle], theirs[n][cycle]) / ranges[n] for n in lower}
    return {"percent_of_range": percent, "max_percent": max(percent.values()), "worst": max(percent, key=percent.get),
            "moments": len(lower), "largest_range_nm_per_kg": max(ranges.values()) / ref.body_mass_kg}


def read_back_command(folder: Path) -> list[str]:
    """`ioc reference` on the exported .trc, ground reactions, events and static trial (subject.json's)."""
    subject = json.loads((folder / "subject.json").read_text())
    return ["reference", "--trc", str(folder / "markers.trc"), "--grf", str(folder / "grf.mot"),
            "--gait-events", str(folder / "events.csv"), "--static", str(folder / "static.trc"),
            "--height", str(subject["height_m"]), "--mass", str(subject["mass_kg"]), "--sex", subject["sex"]]


def round_trip(c3d_summary: dict, trc_summary: dict) -> dict:
    """The reference read back from the OpenSim files against the c3d's: ROM, marker RMS, residuals."""
    rom = {n: abs(c3d_summary["rom_deg"][n] - trc_summary["rom_deg"][n]) for n in c3d_summary["rom_deg"]}
    return {"max_rom_difference_deg": max(rom.values()),
            "marker_rms_median_difference_mm": abs(c3d_summary["marker_rms_mm"]["median"]
                                                   - trc_summary["marker_rms_mm"]["median"]),
            "residual_force_rms_n": (c3d_summary["residual_force_rms_n"], trc_summary["residual_force_rms_n"])}


def simulation_agreement(folder: Path) -> dict:
    """simulation.mot played on model.osim: its heel and toe frames against the contact points of simulation_grf.mot."""
    from forward.phase_plan import FOOT_POINTS

    osim = require_opensim()
    opensim_model = osim.Model(str(folder / "model.osim"))
    state = opensim_model.initSystem()
    motion_time, values = motion(folder, "simulation.mot")
    load_time, loads, _ = read_table(folder / "simulation_grf.mot")
    knot = {round(t, 9): k for k, t in enumerate(motion_time)}
    bodies = opensim_model.getBodySet()
    # A toe's contact acts on the toes' pad where the model has toes (forward.toes).
    frames = {p: opensim_model.getComponent(f"/bodyset/{side}_toes/{side}_toes_pad" if p.endswith("_toe")
                                            and bodies.contains(f"{side}_toes") else f"/bodyset/{side}_foot/{p}")
              for p in FOOT_POINTS for side in [p.split("_")[0]]}
    gap_m, knots = 0.0, len(load_time)
    for t, time in enumerate(load_time):
        _pose(opensim_model, state, values, knot[round(time, 9)])
        for point, frame in frames.items():
            where = np.array([loads[f"{point}_ground_force_p{a}"][t] for a in "xyz"])
            gap_m = max(gap_m, float(np.linalg.norm(_vec(frame.getPositionInGround(state)) - where)))
    vertical = np.stack([loads[f"{p}_ground_force_vy"] for p in FOOT_POINTS])
    return {"knots": knots, "contact_point_gap_m": gap_m, "min_vertical_force_n": float(vertical.min()),
            "peak_total_vertical_force_n": float(vertical.sum(axis=0).max()), "bodies": bodies.getSize(),
            "coordinates": [opensim_model.getCoordinateSet().get(i).getName()
                            for i in range(opensim_model.getNumCoordinates())]}


def geometry_files(folder: Path) -> dict[str, list[str]]:
    """Per body of model.osim, as OpenSim reads it: its attached geometry (a mesh by its file, else its kind)."""
    osim = require_opensim()
    opensim_model = osim.Model(str(folder / "model.osim"))
    opensim_model.initSystem()
    bodies = opensim_model.getBodySet()
    out = {}
    for i in range(bodies.getSize()):
        body = bodies.get(i)
        geometry = [body.get_attached_geometry(k) for k in range(body.getPropertyByName("attached_geometry").size())]
        out[body.getName()] = [osim.Mesh.safeDownCast(g).get_mesh_file() if osim.Mesh.safeDownCast(g)
                               else g.getConcreteClassName() for g in geometry]
    return out
