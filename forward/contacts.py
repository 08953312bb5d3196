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


def contact_frame_name(model: pin.Model, point: str, kind: str) -> str:
    """The frame a contact acts on: a flat foot's sole centre (6D on the heel point), the toes' pad
    (a toe point's contact, on a model with toes: forward.toes), else the point."""
    side, part = point.split("_")
    if kind == "6D" and part == "heel":
        return f"{side}_sole"
    if part == "toe" and model.existFrame(f"{side}_toes"):
        return f"{side}_toes"
    return point


# How much the pelvis's velocity may change, against a joint's admissible speed, when a MoCap state
# is brought to rest on its contacts: linear (m/s) and angular (rad/s).
PELVIS_SPEED_SCALE = (0.3, 1.0)


def at_rest(model: pin.Model, x: np.ndarray, contacts: dict[str, str], joint_speed_rad_s: np.ndarray) -> np.ndarray:
    """The state whose velocity changes least, each DoF against its admissible speed, so that the contacts do not move.

    A MoCap state at a phase's start has its stance foot moving by a few cm/s; the contact
    dynamics would carry that velocity on and the foot would slide through its contact. The
    change is measured per DoF against its speed scale (`joint_speed_rad_s` for the joints,
    PELVIS_SPEED_SCALE for the pelvis): the least change of the bare velocity vector stopped the
    body instead of the foot (s02 then never converged), the least change of the joints alone
    sent a straight knee's ankle to 3.4 times its limit (s03), and the least change in the mass
    metric, an impulse, put it into the light foot (s01 fast: 2.3 times the ankle's limit).
    """
    model = with_sole_frames(model)
    data = model.createData()
    q, v = np.asarray(x[: model.nq], dtype=float), np.asarray(x[model.nq:], dtype=float)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    rows = [pin.getFrameJacobian(model, data, model.getFrameId(contact_frame_name(model, p, k)), pin.LOCAL_WORLD_ALIGNED)
            [: 6 if k == "6D" else 3] for p, k in contacts.items()]
    if not rows:
        return np.asarray(x, dtype=float).copy()
    J = np.vstack(rows)
    linear, angular = PELVIS_SPEED_SCALE
    scale2 = np.concatenate([[linear] * 3, [angular] * 3, np.asarray(joint_speed_rad_s, dtype=float)]) ** 2
    # min sum((dv_i / scale_i)^2) subject to J (v + dv) = 0.
    dv = -(scale2[:, None] * J.T) @ np.linalg.solve((J * scale2) @ J.T, J @ v)
    return np.concatenate([q, v + dv])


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
