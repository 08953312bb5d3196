"""The subject's Pinocchio model as an OpenSim model: same bodies, joint axes, limits and markers.

Each segment of `forward.human_model` becomes one OpenSim body on a CustomJoint whose rotations
are the segment's chain of Pinocchio revolute joints, in their order (OpenSim's CustomJoint
applies its rotations body-fixed, as the chain does). Coordinates take the names of
`forward.angles` where one exists, with its clinical sign; the free-flyer becomes the pelvis's
six coordinates in OpenSim's Y-up ground.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from forward.angles import angles_deg, joint_angle_map
from forward.human_model import CONTACT_POINTS, SEGMENT_JOINT, segment_of_contact
from forward.toes import toes_segments
from ioc.osim import OPENSIM_FROM_WORLD, from_opensim, require_opensim, to_opensim

ROOT = "root_joint"
# The pelvis rotations, body-fixed in OpenSim's ground: rotation about the vertical, then tilt
# about the left axis, then obliquity about the backward axis reproduce forward.angles' yaw,
# pitch and roll of the base (pelvis_tilt = pitch, obliquity = -roll, rotation = yaw).
PELVIS_ROTATIONS = (("pelvis_rotation", (0.0, 1.0, 0.0)), ("pelvis_tilt", (0.0, 0.0, -1.0)),
                    ("pelvis_obliquity", (-1.0, 0.0, 0.0)))
PELVIS_TRANSLATIONS = ("pelvis_tx", "pelvis_ty", "pelvis_tz")
_STANDARD_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0),
                  "JointModelRZ": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class Coordinate:
    """One OpenSim coordinate of a Pinocchio revolute joint: value = sign * q."""

    name: str
    joint: str
    axis: tuple[float, float, float]  # in the segment's frame, the sign folded in
    sign: float
    range_rad: tuple[float, float]


def joint_axis(model: pin.Model, joint_id: int) -> np.ndarray:
    """The rotation axis of a revolute Pinocchio joint, in its own frame."""
    joint = model.joints[joint_id]
    kind = joint.shortname()
    if kind in _STANDARD_AXES:
        return np.array(_STANDARD_AXES[kind])
    if kind == "JointModelRevoluteUnaligned":
        return np.array(joint.extract().axis, float)
    raise ValueError(f"joint {model.names[joint_id]!r} is a {kind}, not a revolute joint")


def segment_chains(model: pin.Model) -> dict[str, tuple[str, list[str]]]:
    """Per segment except the pelvis (and with the toes of a model that has them): (parent segment, its chain of joints, root to tip)."""
    segments = {**SEGMENT_JOINT, **toes_segments(model)}
    owner = {model.getJointId(j): segment for segment, j in segments.items()}
    chains = {}
    for segment, last in segments.items():
        if last == ROOT:
            continue
        chain = [model.getJointId(last)]
        while model.parents[chain[0]] not in owner:
            chain.insert(0, model.parents[chain[0]])
        for jid in chain[1:]:
            if not model.jointPlacements[jid].isIdentity():
                raise ValueError(f"joint {model.names[jid]!r} is offset from its parent inside segment {segment!r}")
        for jid in chain[:-1]:
            if model.inertias[jid].mass != 0.0:
                raise ValueError(f"joint {model.names[jid]!r} carries mass inside segment {segment!r}")
        chains[segment] = (owner[model.parents[chain[0]]], [model.names[j] for j in chain])
    return chains


def coordinates(model: pin.Model, chain: list[str]) -> list[Coordinate]:
    """The OpenSim coordinates of one segment's joint chain."""
    named = {joint: (name, sign) for name, (joint, sign) in joint_angle_map().items()}
    out = []
    for joint in chain:
        jid = model.getJointId(joint)
        name, sign = named.get(joint, (joint, 1.0))
        low, high = model.lowerPositionLimit[model.idx_qs[jid]], model.upperPositionLimit[model.idx_qs[jid]]
        bounds = (low, high) if sign > 0 else (-high, -low)
        axis = tuple(float(a) for a in sign * joint_axis(model, jid))
        out.append(Coordinate(name, joint, axis, sign, (float(bounds[0]), float(bounds[1]))))
    return out


def joint_coordinates(model: pin.Model) -> list[Coordinate]:
    """The coordinates of every segment's joint chain (all but the pelvis's six), in the model's order."""
    return [c for _, chain in segment_chains(model).values() for c in coordinates(model, chain)]


def coordinate_names(model: pin.Model) -> list[str]:
    """Every coordinate of the exported model, in the model's order (pelvis first)."""
    return [name for name, _ in PELVIS_ROTATIONS] + list(PELVIS_TRANSLATIONS) + [c.name for c in joint_coordinates(model)]


def coordinate_values(model: pin.Model, q: np.ndarray) -> dict[str, np.ndarray]:
    """OpenSim coordinate values of configurations q (T, nq): radians and metres."""
    q = np.atleast_2d(q)
    angles = angles_deg(model, q)
    out = {name: np.radians(angles[name]) for name, _ in PELVIS_ROTATIONS}
    out.update(zip(PELVIS_TRANSLATIONS, to_opensim(q[:, :3]).T))
    for c in joint_coordinates(model):
        out[c.name] = c.sign * q[:, model.idx_qs[model.getJointId(c.joint)]]
    return out


def configurations(model: pin.Model, values: dict[str, np.ndarray]) -> np.ndarray:
    """Configurations q (T, nq) of OpenSim coordinate values (radians, metres): `coordinate_values`' inverse."""
    frames = len(next(iter(values.values())))
    q = np.tile(pin.neutral(model), (frames, 1))
    q[:, :3] = from_opensim(np.stack([values[name] for name in PELVIS_TRANSLATIONS], axis=1))
    for t in range(frames):
        rotation = _sequence([axis for _, axis in PELVIS_ROTATIONS], [values[name][t] for name, _ in PELVIS_ROTATIONS])
        world = OPENSIM_FROM_WORLD.T @ rotation @ OPENSIM_FROM_WORLD
        q[t, 3:7] = pin.Quaternion(world).coeffs()
    for c in joint_coordinates(model):
        q[:, model.idx_qs[model.getJointId(c.joint)]] = c.sign * values[c.name]
    return q


def _sequence(axes, angles) -> np.ndarray:
    """The rotation of body-fixed turns about the given axes."""
    out = np.eye(3)
    for axis, angle in zip(axes, angles):
        out = out @ Rotation.from_rotvec(np.asarray(axis) * angle).as_matrix()
    return out


def _xyz_euler(rotation: np.ndarray) -> tuple[float, float, float]:
    """OpenSim's frame orientation: body-fixed X-Y-Z angles of a rotation matrix."""
    return tuple(float(a) for a in Rotation.from_matrix(rotation).as_euler("XYZ"))


def _independent_axes(used: list[np.ndarray]) -> list[np.ndarray]:
    """Axes completing the used rotation axes to three independent ones (for the unused slots)."""
    basis = list(used)
    for candidate in np.eye(3):
        if len(basis) == 3:
            break
        if np.linalg.matrix_rank(np.array(basis + [candidate]), tol=1e-6) == len(basis) + 1:
            basis.append(candidate)
    return basis[len(used):]


def _spatial_transform(osim, rotations: list[tuple[str, np.ndarray]], translations: list[str] | None):
    """A CustomJoint's transform: the given coordinates on their axes, the other slots constant zero."""
    transform = osim.SpatialTransform()
    used = [np.asarray(axis, float) for _, axis in rotations]
    axes = used + _independent_axes(used)
    for i in range(6):
        axis = transform.updTransformAxis(i)
        names = [n for n, _ in rotations] if i < 3 else translations
        k = i if i < 3 else i - 3
        if names is not None and k < len(names):
            axis.setCoordinateNames(osim.ArrayStr(names[k], 1))
            axis.set_function(osim.LinearFunction(1.0, 0.0))
        else:
            axis.set_function(osim.Constant(0.0))
        axis.setAxis(osim.Vec3(*(axes[k] if i < 3 else np.eye(3)[k])))
    return transform


def _body(osim, name: str, inertia: pin.Inertia):
    """An OpenSim body with a Pinocchio inertia (mass, centre of mass, inertia about it)."""
    i = inertia.inertia
    return osim.Body(name, float(inertia.mass), osim.Vec3(*inertia.lever),
                     osim.Inertia(i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]))


def _set_ranges(model, ranges: dict[str, tuple[float, float]], unclamped: tuple[str, ...]) -> None:
    """Coordinate ranges, clamped (but the given) so that OpenSim's IK keeps them as ours does."""
    model.finalizeFromProperties()
    for name, (low, high) in ranges.items():
        coordinate = model.updCoordinateSet().get(name)
        coordinate.setRangeMin(low)
        coordinate.setRangeMax(high)
        coordinate.setDefaultValue(min(max(0.0, low), high))
        coordinate.setDefaultClamped(name not in unclamped)


def _joint_name(first_joint: str) -> str:
    """'right_hip_Z' -> 'right_hip': the Pinocchio joint stem without its axis."""
    return first_joint.rsplit("_", 1)[0]


def build_osim_model(model: pin.Model, markers: dict[str, dict], name: str):
    """The OpenSim model (`opensim.Model`) of a subject's pin.Model and its calibrated markers."""
    osim = require_opensim()
    out = osim.Model()
    out.setName(name)
    out.setGravity(osim.Vec3(*to_opensim(model.gravity.linear)))
    bodies = {"pelvis": _body(osim, "pelvis", model.inertias[model.getJointId(ROOT)])}
    out.addBody(bodies["pelvis"])
    rotations = [(n, np.array(axis)) for n, axis in PELVIS_ROTATIONS]
    ground_joint = osim.CustomJoint(
        "ground_pelvis", out.getGround(), osim.Vec3(0.0), osim.Vec3(0.0), bodies["pelvis"], osim.Vec3(0.0),
        osim.Vec3(*_xyz_euler(OPENSIM_FROM_WORLD.T)), _spatial_transform(osim, rotations, list(PELVIS_TRANSLATIONS)),
    )
    out.addJoint(ground_joint)
    ranges = {name: (-np.pi, np.pi) for name, _ in PELVIS_ROTATIONS}
    ranges.update({name: (-100.0, 100.0) for name in PELVIS_TRANSLATIONS})
    for segment, (parent, chain) in segment_chains(model).items():
        coords = coordinates(model, chain)
        bodies[segment] = _body(osim, segment, model.inertias[model.getJointId(chain[-1])])
        out.addBody(bodies[segment])
        placement = model.jointPlacements[model.getJointId(chain[0])]
        joint = osim.CustomJoint(
            _joint_name(chain[0]), bodies[parent], osim.Vec3(*placement.translation),
            osim.Vec3(*_xyz_euler(placement.rotation)), bodies[segment], osim.Vec3(0.0), osim.Vec3(0.0),
            _spatial_transform(osim, [(c.name, np.array(c.axis)) for c in coords], None),
        )
        ranges.update({c.name: c.range_rad for c in coords})
        out.addJoint(joint)
    for marker, spec in markers.items():
        out.addMarker(osim.Marker(marker, bodies[spec["segment"]], osim.Vec3(*spec["position_m"])))
    for point in CONTACT_POINTS:
        fid = model.getFrameId(point)
        if fid < len(model.frames):
            frame = osim.PhysicalOffsetFrame(point, bodies[segment_of_contact(point)],
                                             osim.Transform(osim.Vec3(*model.frames[fid].placement.translation)))
            bodies[segment_of_contact(point)].addComponent(frame)
    for segment in toes_segments(model):  # the toes' pad, where a toe contact acts
        fid = model.getFrameId(segment)
        frame = osim.PhysicalOffsetFrame(f"{segment}_pad", bodies[segment],
                                         osim.Transform(osim.Vec3(*model.frames[fid].placement.translation)))
        bodies[segment].addComponent(frame)
    _set_ranges(out, ranges, unclamped=(*(name for name, _ in PELVIS_ROTATIONS), *PELVIS_TRANSLATIONS))
    out.finalizeConnections()
    return out


def attach_meshes(out, model: pin.Model, meshes: list, geometry_dir) -> None:
    """Each segment's meshes (`forward.human_visuals`) written as STL into geometry_dir and attached to its body.

    OpenSim finds a mesh file in the Geometry folder beside the model. A segment without a mesh
    (the toes of a model that has them: the foot's mesh covers them) gets a small sphere.
    """
    from pathlib import Path

    from forward.human_visuals import write_stl

    osim = require_opensim()
    geometry_dir = Path(geometry_dir)
    geometry_dir.mkdir(exist_ok=True)
    bodies = out.updBodySet()
    # Attaching loads the mesh, which an unsaved model looks for in no folder of its own: OpenSim
    # warns of every file, which the saved model.osim finds beside it.
    level = osim.Logger.getLevel()
    osim.Logger.setLevelString("error")
    try:
        for mesh in meshes:
            write_stl(geometry_dir / f"{mesh.name}.stl", mesh)
            bodies.get(mesh.segment).attachGeometry(osim.Mesh(f"{mesh.name}.stl"))
        for segment in sorted(set(segment_chains(model)) - {m.segment for m in meshes}):  # a toes segment
            bodies.get(segment).attachGeometry(osim.Sphere(0.012))
    finally:
        osim.Logger.setLevel(level)
