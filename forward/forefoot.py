"""A rigid foot that rolls onto its toe tip (`--contacts rolling-tip`): its forefoot point moved ahead.

A rigid foot pivoting on its metatarsal heads, heel up, would put its toes through the floor; a
person's toes stay on it and bend. At the person's toe off the metatarsal point is 2.1-6.8 cm
above the floor (36 toe offs of the 18 normal trials) and the sole meets the floor at 1.34 times
the heel-to-metatarsal length from the heel (median; quartiles 1.27-1.36), under the hallux.
On the rigid foot the toe point's 3D contacts then act there: the toe frames are moved to that
tip, the metatarsal point is kept as `<side>_metatarsals`.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

TOE_TIP_REACH = 1.34  # the tip's distance from the heel point over the heel-to-metatarsal length


def has_toe_tip(model: pin.Model) -> bool:
    """True for a model built by `with_toe_tip`."""
    return model.existFrame("right_metatarsals")


def with_toe_tip(model: pin.Model, reach: float = TOE_TIP_REACH) -> pin.Model:
    """A copy whose `<side>_toe` frames lie `reach` times the heel-to-toe length from the heel, on the sole."""
    out = pin.Model(model)
    for side in ("right", "left"):
        heel = out.frames[out.getFrameId(f"{side}_heel")].placement.translation
        fid = out.getFrameId(f"{side}_toe")
        toe = out.frames[fid]
        metatarsals = pin.Frame(f"{side}_metatarsals", toe.parentJoint, toe.parentFrame, toe.placement.copy(),
                                pin.FrameType.OP_FRAME)
        placement = toe.placement.copy()
        placement.translation = heel + reach * (toe.placement.translation - heel)
        toe.placement = placement
        out.frames[fid] = toe
        out.addFrame(metatarsals)
    return out


def toe_tip_on_floor(model: pin.Model, q: np.ndarray, side: str, level_m: float, iterations: int = 30) -> np.ndarray:
    """The configuration with the foot's ankle flexed so that its toe tip stands at `level_m`.

    A person's foot before toe off has its heel up and its toes bent flat on the floor: on the
    rigid foot the same pose puts the tip centimetres under the floor, where a contact starting
    there would hold it.
    """
    q = np.array(q, dtype=float)
    data = model.createData()
    frame = model.getFrameId(f"{side}_toe")
    joint = model.getJointId(f"{side}_ankle_Z")
    row, column = model.idx_qs[joint], model.idx_vs[joint]
    for _ in range(iterations):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        error = data.oMf[frame].translation[2] - level_m
        if abs(error) < 1e-9:
            break
        rate = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[2, column]
        q[row] = np.clip(q[row] - error / rate, model.lowerPositionLimit[row], model.upperPositionLimit[row])
    return q


def forward_model(model: pin.Model, model_name: str, contacts: str) -> pin.Model:
    """The model a forward problem solves on: the variant `model_name`, with toe tips if the contact plan rolls onto them."""
    from forward.model_variants import DEFAULT_MODEL
    from forward.phase_plan import TOE_TIP_PLANS
    from forward.toes import model_variant

    if contacts not in TOE_TIP_PLANS:
        return model_variant(model, model_name)
    if model_name != DEFAULT_MODEL:
        raise ValueError(f"contact plan {contacts!r} rolls a rigid foot onto its toe tip: use it with --model "
                         f"{DEFAULT_MODEL} (on {model_name!r} the toe contacts act on the toes)")
    return with_toe_tip(model)
