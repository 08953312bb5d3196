"""The toe joint (`--model human-toes`): each foot split at the metatarsal heads, a passive hinge between.

PredSim's metatarsophalangeal joint (Falisse et al. 2022): a pin about the foot's lateral axis
through the metatarsal heads (the calibrated toe point), passive, with stiffness 25 N·m/rad and
damping 2 N·m·s/rad. The stance foot's toe contacts act on the toes segment (`<side>_toes`, on its
pad ahead of the metatarsal heads), so that the heel and the metatarsal heads rise over the toes.
The human model has no toes; the IK holds the toe angle at zero (the marker set does not see it).
"""

from __future__ import annotations

from dataclasses import replace

import crocoddyl
import numpy as np
import pinocchio as pin

from forward.model_variants import MODELS
from forward.phase_plan import PhasePlan

MTP_STIFFNESS_NM_PER_RAD = 25.0
MTP_DAMPING_NM_S_PER_RAD = 2.0
# OpenSim gait2392's toes segment: 0.2166 kg of a 1.4666 kg foot.
TOES_MASS_FRACTION = 0.148
# The toes' pad, where their contact acts, ahead of the metatarsal heads as a fraction of the
# heel-to-metatarsal length (half the toes' length: 0.24 of it on the 1.80 m model's foot mesh).
TOE_PAD_FRACTION = 0.24
# The toes' own inertia about the hinge is ~2e-4 kg m^2: their damping (2 N m s/rad) would then
# act over 1e-4 s, and the explicit 10 ms knots diverge (measured: FDDP's cost to 6e213). A rotor
# inertia of 0.04 kg m^2 brings damping's time to 20 ms; the stance leg it rides on carries ~70 kg m^2.
MTP_ARMATURE_KG_M2 = 0.04
# Range of the toes about the metatarsal heads (rad): toes down 34 deg to up 69 deg.
MTP_RANGE_RAD = (-0.6, 1.2)


def mtp_joint(side: str) -> str:
    """The toe joint's name on one side."""
    return f"{side}_mtp_Z"


def toes_segments(model: pin.Model) -> dict[str, str]:
    """The toes segments and the joint that carries each (as forward.human_model.SEGMENT_JOINT), if any."""
    return {f"{model.names[j].split('_')[0]}_toes": model.names[j] for j in toe_joints(model)}


def toe_joints(model: pin.Model) -> list[int]:
    """The model's toe joints (empty for the human model)."""
    return [j for j in range(1, model.njoints) if model.names[j].endswith("_mtp_Z")]


def has_toes(model: pin.Model) -> bool:
    """True for a model built by `with_toes`."""
    return bool(toe_joints(model))


def with_toes(model: pin.Model) -> pin.Model:
    """The model rebuilt with a toes segment and a toe joint after each foot (heel and toe frames needed).

    Pinocchio's algorithms need each subtree's velocities contiguous, so the joints are added in
    their order with the toe joint right after its ankle: q and v gain one entry per side there
    (`lift_state` maps the human model's: its vectors are this one's without the toes). The foot keeps its frames; the toes segment takes
    TOES_MASS_FRACTION of its mass, the total mass and centre of mass are unchanged.
    """
    new = pin.Model()
    new.name, new.gravity = model.name, model.gravity
    joints, toes = {0: 0}, {}
    for j in range(1, model.njoints):
        iq, nq, iv, nv, name = model.idx_qs[j], model.nqs[j], model.idx_vs[j], model.nvs[j], model.names[j]
        side = name.split("_")[0]
        inertia = model.inertias[j]
        if name == f"{side}_ankle_X":
            inertia, toes[side] = _split_foot(model, side, j)
        jid = new.addJoint(joints[model.parents[j]], model.joints[j], model.jointPlacements[j], name,
                           model.effortLimit[iv: iv + nv], model.velocityLimit[iv: iv + nv],
                           model.lowerPositionLimit[iq: iq + nq], model.upperPositionLimit[iq: iq + nq])
        joints[j] = jid
        new.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        if side in toes and name == f"{side}_ankle_X":
            hinge, toes_inertia, pad = toes[side]
            tid = new.addJoint(jid, pin.JointModelRZ(), hinge, mtp_joint(side), np.array([1.0]), np.array([20.0]),
                               np.array([MTP_RANGE_RAD[0]]), np.array([MTP_RANGE_RAD[1]]))
            new.appendBodyToJoint(tid, toes_inertia, pin.SE3.Identity())
            toes[side] = (tid, pad)
    frames = {0: 0}
    for k in range(1, len(model.frames)):
        f = model.frames[k]
        frames[k] = new.addFrame(pin.Frame(f.name, joints[f.parentJoint], frames[f.parentFrame], f.placement, f.type,
                                           f.inertia), False)
    new.armature = np.zeros(new.nv)
    for side, (tid, pad) in toes.items():
        new.armature[new.idx_vs[tid]] = MTP_ARMATURE_KG_M2
        joint_frame = new.addFrame(pin.Frame(mtp_joint(side), tid, new.getFrameId(f"{side}_ankle_X"), pin.SE3.Identity(),
                                             pin.FrameType.JOINT), False)
        new.addFrame(pin.Frame(f"{side}_toes", tid, joint_frame, pad, pin.FrameType.OP_FRAME), False)
    for item in model.referenceConfigurations:
        new.referenceConfigurations[item.key()] = lift_configuration(new, item.data())
    return new


def _split_foot(model: pin.Model, side: str, joint: int) -> tuple[pin.Inertia, tuple[pin.SE3, pin.Inertia, pin.SE3]]:
    """The foot's inertia without its toes, and the toes' hinge placement, inertia and pad frame (foot joint's axes)."""
    toe = model.frames[model.getFrameId(f"{side}_toe")]
    heel = model.frames[model.getFrameId(f"{side}_heel")]
    if toe.parentJoint != joint or heel.parentJoint != joint:
        raise ValueError(f"the {side} heel and toe frames must ride on {model.names[joint]}")
    # The foot frame's axes (Y-up): x forward, y up, z to the right; the hinge turns about z.
    metatarsal = toe.placement.translation.copy()
    length = float(np.linalg.norm(metatarsal - heel.placement.translation))
    foot = model.inertias[joint]
    mass = TOES_MASS_FRACTION * foot.mass
    # The toes as a box from the metatarsal heads to their tip (0.43 of heel-to-metatarsal long).
    size = np.array([0.43, 0.1, 0.47]) * length
    centre = np.array([0.5 * size[0], 0.5 * size[1], 0.0])
    toes_inertia = pin.Inertia(mass, centre, pin.Inertia.FromBox(mass, *size).inertia)
    rest = foot.mass - mass
    lever = (foot.mass * foot.lever - mass * (metatarsal + centre)) / rest
    foot_inertia = pin.Inertia(rest, lever, foot.inertia * rest / foot.mass)
    pad = pin.SE3(toe.placement.rotation.copy(), np.array([TOE_PAD_FRACTION * length, 0.0, 0.0]))
    return foot_inertia, (pin.SE3(np.eye(3), metatarsal), toes_inertia, pad)


def _kept(new: pin.Model, index: str, size: str) -> np.ndarray:
    """The entries of `new`'s vector (idx_qs/nqs or idx_vs/nvs) that are not a toe's: in order, the human model's."""
    toes = {getattr(new, index)[j] for j in toe_joints(new)}
    return np.array([i for i in range(getattr(new, size)) if i not in toes], dtype=int)


def lift_configuration(new: pin.Model, q: np.ndarray) -> np.ndarray:
    """Configurations of the human model (nq,) or (T, nq) on the toes model `new`, toes at zero.

    `with_toes` keeps the human model's joints in their order, so its vector is the toes model's
    without the toes' entries.
    """
    q = np.asarray(q, dtype=float)
    out = np.tile(pin.neutral(new), q.shape[:-1] + (1,))
    out[..., _kept(new, "idx_qs", "nq")] = q
    return out


def lift_tangent(new: pin.Model, v: np.ndarray) -> np.ndarray:
    """Vectors of the human model's velocity space (v, a, tau), (nv,) or (T, nv), on the toes model, zero on the toes."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (new.nv,))
    out[..., _kept(new, "idx_vs", "nv")] = v
    return out


def lift_state(new: pin.Model, x: np.ndarray) -> np.ndarray:
    """The human model's state (q, v) on the toes model, toes at rest at zero."""
    nq = new.nq - len(toe_joints(new))
    return np.concatenate([lift_configuration(new, x[:nq]), lift_tangent(new, x[nq:])])


def lift_plan(new: pin.Model, plan: PhasePlan) -> PhasePlan:
    """A phase plan of the human model on the toes model: its initial state and postures, toes at zero."""
    phases = tuple(replace(p, q_end=lift_configuration(new, p.q_end)) for p in plan.phases)
    return PhasePlan(lift_state(new, plan.x0), plan.dt_s, phases)


def model_variant(model: pin.Model, name: str) -> pin.Model:
    """The subject's human model as the variant `name` (forward.model_variants.MODELS)."""
    if name not in MODELS:
        raise ValueError(f"unknown model {name!r}: use one of {', '.join(MODELS)}")
    return with_toes(model) if name == "human-toes" else model


def toe_torques_nm(model: pin.Model, xs: np.ndarray) -> dict[int, np.ndarray]:
    """Per toe joint, its passive torque at each state of xs (K, nq + nv)."""
    xs = np.asarray(xs)
    return {j: passive_torque_nm(xs[:, model.idx_qs[j]], xs[:, model.nq + model.idx_vs[j]]) for j in toe_joints(model)}


def passive_torque_nm(q_rad: np.ndarray, v_rad_s: np.ndarray) -> np.ndarray:
    """The toe joint's torque at angle q and speed v: its spring and damper."""
    return -MTP_STIFFNESS_NM_PER_RAD * np.asarray(q_rad) - MTP_DAMPING_NM_S_PER_RAD * np.asarray(v_rad_s)


class PassiveToesActuation(crocoddyl.ActuationModelAbstract):
    """A floating base and passive toes: tau = S u on the other joints, the spring-damper on the toes.

    u keeps one entry per joint (nv - 6), so that every cost and bound reads as on the human model;
    a toe's entry drives nothing, and the torque term keeps it at zero.
    """

    def __init__(self, state: crocoddyl.StateMultibody) -> None:
        model = state.pinocchio
        super().__init__(state, state.nv - 6)
        self._nq, self._nv = model.nq, model.nv
        self._toe_q = np.array([model.idx_qs[j] for j in toe_joints(model)], dtype=int)
        self._toe_v = np.array([model.idx_vs[j] for j in toe_joints(model)], dtype=int)
        self._selection = np.vstack([np.zeros((6, self.nu)), np.eye(self.nu)])
        self._selection[self._toe_v] = 0.0

    def calc(self, data: crocoddyl.ActuationDataAbstract, x: np.ndarray, u: np.ndarray) -> None:
        """tau(x, u)."""
        tau = self._selection @ u
        tau[self._toe_v] = passive_torque_nm(x[self._toe_q], x[self._nq + self._toe_v])
        data.tau[:] = tau

    def createData(self) -> crocoddyl.ActuationDataAbstract:
        """The data, with the derivatives already in: constant (the selection, the spring and damper)."""
        data = crocoddyl.ActuationDataAbstract(self)
        data.dtau_du[:, :] = self._selection
        data.dtau_dx[self._toe_v, self._toe_v] = -MTP_STIFFNESS_NM_PER_RAD
        data.dtau_dx[self._toe_v, self._nv + self._toe_v] = -MTP_DAMPING_NM_S_PER_RAD
        data.Mtau[:, :] = self._selection.T
        return data

    def calcDiff(self, data: crocoddyl.ActuationDataAbstract, x: np.ndarray, u: np.ndarray) -> None:
        """Nothing to do: `createData` wrote the constant derivatives."""

    def commands(self, data: crocoddyl.ActuationDataAbstract, x: np.ndarray, tau: np.ndarray) -> None:
        """The controls nearest a joint torque (the toes' entries are not controlled)."""
        u = np.array(tau[6:], dtype=float)
        u[self._toe_v - 6] = 0.0
        data.u[:] = u

    def torqueTransform(self, data: crocoddyl.ActuationDataAbstract, x: np.ndarray, u: np.ndarray) -> None:
        """Nothing to do: `createData` wrote the selection's pseudo-inverse S^T."""


def actuation_of(state: crocoddyl.StateMultibody) -> crocoddyl.ActuationModelAbstract:
    """The model's actuation: a floating base, with passive toes if it has them."""
    if has_toes(state.pinocchio):
        return PassiveToesActuation(state)
    return crocoddyl.ActuationModelFloatingBase(state)
