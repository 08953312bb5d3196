"""Contacts of the foot with the ground: the sole frames, which frame a contact acts on, states at rest.

A 6D contact on the heel point holds the whole foot flat through a frame at the sole's centre
(between heel and toe), so that the wrench cone can bound the centre of pressure to the sole.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def with_sole_frames(model: pin.Model) -> pin.Model:
    """A copy of the model with a `<side>_sole` frame midway between each foot's heel and toe.

    A 6D contact fixes the whole foot wherever its frame is; placing it at the sole's centre lets
    the wrench cone bound the centre of pressure to the sole, which a box centred on the heel
    point could not.
    """
    model = pin.Model(model)
    for side in ("right", "left"):
        if model.existFrame(f"{side}_sole"):
            continue
        heel, toe = model.frames[model.getFrameId(f"{side}_heel")], model.frames[model.getFrameId(f"{side}_toe")]
        placement = pin.SE3(heel.placement.rotation, 0.5 * (heel.placement.translation + toe.placement.translation))
        model.addFrame(pin.Frame(f"{side}_sole", heel.parentJoint, heel.parentFrame, placement,
                                 pin.FrameType.OP_FRAME))
    return model


def contact_frame_name(point: str, kind: str) -> str:
    """The frame a contact acts on: a flat foot's sole centre (6D on the heel point), else the point."""
    side, part = point.split("_")
    return f"{side}_sole" if kind == "6D" and part == "heel" else point


def at_rest(model: pin.Model, x: np.ndarray, contacts: dict[str, str]) -> np.ndarray:
    """The state with its velocity changed least (in the mass metric) so that the contacts do not move.

    A MoCap state at a phase's start has its stance foot moving by a few cm/s; the contact
    dynamics would carry that velocity on and the foot would slide through its contact.
    """
    model = with_sole_frames(model)
    data = model.createData()
    q, v = np.asarray(x[: model.nq], dtype=float), np.asarray(x[model.nq:], dtype=float)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    rows = [pin.getFrameJacobian(model, data, model.getFrameId(contact_frame_name(p, k)), pin.LOCAL_WORLD_ALIGNED)
            [: 6 if k == "6D" else 3] for p, k in contacts.items()]
    if not rows:
        return np.asarray(x, dtype=float).copy()
    J = np.vstack(rows)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    # The impulse that stops the contacts: v+ = v - M^-1 J^T (J M^-1 J^T)^-1 J v.
    Minv_Jt = np.linalg.solve(M, J.T)
    v_rest = v - Minv_Jt @ np.linalg.lstsq(J @ Minv_Jt, J @ v, rcond=None)[0]
    return np.concatenate([q, v_rest])


def flatten_foot(model: pin.Model, q: np.ndarray, side: str, rotation: np.ndarray, iterations: int = 20) -> np.ndarray:
    """The configuration with the foot's ankle angles set so that its frame takes `rotation` (as near as they can).

    Only the two ankle joints move (Gauss-Newton on the rotation error), so the leg and the rest
    of the body keep their pose and the foot turns about its ankle.
    """
    q = np.array(q, dtype=float)
    data = model.createData()
    frame = model.getFrameId(f"{side}_heel")
    joints = [model.getJointId(f"{side}_ankle_{axis}") for axis in "ZX"]
    columns = [model.idx_vs[j] for j in joints]
    rows = [model.idx_qs[j] for j in joints]
    for _ in range(iterations):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        error = pin.log3(np.asarray(rotation).T @ data.oMf[frame].rotation)
        if np.linalg.norm(error) < 1e-10:
            break
        # The LOCAL angular Jacobian maps joint rates to the rate of R_target^T R at zero error.
        J = pin.getFrameJacobian(model, data, frame, pin.LOCAL)[3:, columns]
        step = np.linalg.lstsq(J, -error, rcond=None)[0]
        q[rows] = np.clip(q[rows] + step, model.lowerPositionLimit[rows], model.upperPositionLimit[rows])
    return q
