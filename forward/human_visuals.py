"""The human model's shipped meshes on a subject's model: rebased z-up and scaled per segment as its joints are.

example-robot-data's HumanLoader places 23 STL meshes on 18 segments (scaled to height by the
loader). `segment_meshes` expresses each in its segment's joint frame of `build_human_model`'s
model, with the segment's per-axis scale applied to the vertices, so a viewer or an OpenSim body
carries them with a rigid placement and no scale.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from forward.human_model import SEGMENT_JOINT, ModelParameters

_SEGMENT_OF_JOINT = {joint: segment for segment, joint in SEGMENT_JOINT.items()}


@dataclass(frozen=True)
class SegmentMesh:
    """One mesh of a segment: vertices in the segment's joint frame (metres, scaled) and triangles."""

    name: str  # HumanLoader's geometry name, e.g. "right_foot_0"
    segment: str  # forward.human_model.SEGMENT_JOINT's key, e.g. "right_foot"
    joint: str  # the joint whose frame carries it, e.g. "right_ankle_X"
    vertices_m: np.ndarray  # (N, 3)
    faces: np.ndarray  # (M, 3) vertex indices


def segment_meshes(params: ModelParameters) -> list[SegmentMesh]:
    """Every shipped mesh of the subject's model, in its segment's frame and scaled as the segment is."""
    from example_robot_data.robots_loader import HumanLoader

    robot = HumanLoader(height=params.height_m, weight=params.mass_kg, gender=params.gender).robot
    root_rotation = robot.model.jointPlacements[robot.model.getJointId("root_joint")].rotation
    meshes = []
    for geometry in robot.visual_model.geometryObjects:
        joint = robot.model.names[geometry.parentJoint]
        segment = _SEGMENT_OF_JOINT[joint]
        shape = geometry.geometry  # coal's BVH, the loader's meshScale already applied
        vertices = np.array(shape.vertices(), dtype=float)
        faces = np.array([[t[0], t[1], t[2]] for t in (shape.tri_indices(i) for i in range(shape.num_tris))],
                         dtype=np.int64)
        vertices = vertices @ geometry.placement.rotation.T + geometry.placement.translation
        if joint == "root_joint":  # rebase_z_up moved the root's Y-up rotation into the pelvis body
            vertices = vertices @ root_rotation.T
        scale = np.asarray(params.segment_scales.get(segment, (1.0, 1.0, 1.0)), dtype=float)
        meshes.append(SegmentMesh(geometry.name, segment, joint, vertices * scale, faces))
    for side in ("right", "left"):  # the loader ships no clavicle mesh: a bone to the shoulder
        segment, child = f"{side}_clavicle", f"{side}_shoulder_Z"
        scale = np.asarray(params.segment_scales.get(segment, (1.0, 1.0, 1.0)), dtype=float)
        placement = robot.model.jointPlacements[robot.model.getJointId(child)].translation
        tip = np.asarray(params.joint_translations_m.get(child, scale * placement), dtype=float)
        meshes.append(bone_mesh(f"{segment}_bone", segment, SEGMENT_JOINT[segment], tip))
    return meshes


def bone_mesh(name: str, segment: str, joint: str, tip_m: np.ndarray, radius_m: float = 0.012,
              sides: int = 16) -> SegmentMesh:
    """A closed cylinder from the segment's origin to `tip_m` (its frame), for a segment without a mesh."""
    tip = np.asarray(tip_m, dtype=float)
    axis = tip / np.linalg.norm(tip)
    u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    w = np.cross(axis, u)
    angles = 2 * np.pi * np.arange(sides) / sides
    ring = radius_m * (np.outer(np.cos(angles), u) + np.outer(np.sin(angles), w))
    vertices = np.vstack([ring, ring + tip, [np.zeros(3), tip]])
    k = np.arange(sides)
    k1 = (k + 1) % sides
    bottom, top = 2 * sides, 2 * sides + 1
    faces = np.vstack([np.c_[k, k1, k1 + sides], np.c_[k, k1 + sides, k + sides],  # the side, outward
                       np.c_[np.full(sides, bottom), k1, k], np.c_[np.full(sides, top), k + sides, k1 + sides]])
    return SegmentMesh(name, segment, joint, vertices, faces)


def mesh_placements(model: pin.Model, data: pin.Data, meshes: list[SegmentMesh]) -> list[np.ndarray]:
    """Each mesh's 4x4 world placement after `pin.forwardKinematics` on (model, data)."""
    return [data.oMi[model.getJointId(m.joint)].homogeneous for m in meshes]


def write_stl(path: Path, mesh: SegmentMesh) -> None:
    """The mesh as a binary STL (facet normals from the right-handed vertex order), via a temporary file."""
    triangles = mesh.vertices_m[mesh.faces].astype(np.float32)  # (M, 3, 3)
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    lengths = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.divide(normals, lengths, out=np.zeros_like(normals), where=lengths > 0)
    records = np.zeros(len(triangles), dtype=[("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attr", "<u2")])
    records["normal"], records["vertices"] = normals, triangles
    tmp = Path(path).with_suffix(".tmp")
    with open(tmp, "wb") as f:
        f.write(f"{mesh.name} (gait-ioc, metres)".encode().ljust(80, b" "))
        f.write(struct.pack("<I", len(triangles)))
        f.write(records.tobytes())
    tmp.replace(path)
