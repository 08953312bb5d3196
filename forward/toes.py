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
    (`lift_state` maps the human model's). The foot keeps its frames; the toes segment takes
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
        new.referenceConfigurations[item.key()] = lift_configuration(model, new, item.data())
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


def _blocks(model: pin.Model, new: pin.Model, index: str, size: str) -> list[tuple[slice, slice]]:
    """(new, old) slices of every joint of `model` in `new`'s vector (idx_qs/nqs or idx_vs/nvs)."""
    out = []
    for j in range(1, model.njoints):
        k = new.getJointId(model.names[j])
        i, n, ni = getattr(model, index)[j], getattr(model, size)[j], getattr(new, index)[k]
        out.append((slice(ni, ni + n), slice(i, i + n)))
    return out


def lift_configuration(model: pin.Model, new: pin.Model, q: np.ndarray) -> np.ndarray:
    """The human model's configuration on the toes model, toes at zero."""
    out = pin.neutral(new)
    for a, b in _blocks(model, new, "idx_qs", "nqs"):
        out[a] = np.asarray(q)[b]
    return out


def lift_tangent(model: pin.Model, new: pin.Model, v: np.ndarray) -> np.ndarray:
    """A vector of the human model's velocity space (v, a, tau) on the toes model, zero on the toes."""
    out = np.zeros(new.nv)
    for a, b in _blocks(model, new, "idx_vs", "nvs"):
        out[a] = np.asarray(v)[b]
    return out


def lift_state(model: pin.Model, new: pin.Model, x: np.ndarray) -> np.ndarray:
    """The human model's state (q, v) on the toes model, toes at rest at zero."""
    return np.concatenate([lift_configuration(model, new, x[: model.nq]), lift_tangent(model, new, x[model.nq:])])


def lift_plan(model: pin.Model, new: pin.Model, plan: PhasePlan) -> PhasePlan:
    """A phase plan of the human model on the toes model: its initial state and postures, toes at zero."""
    phases = tuple(replace(p, q_end=lift_configuration(model, new, p.q_end)) for p in plan.phases)
    return PhasePlan(lift_state(model, new, plan.x0), plan.dt_s, phases)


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

    def calcDiff(self, data: crocoddyl.ActuationDataAbstract, x: np.ndarray, u: np.ndarray) -> None:
        """d tau / d x (the spring and damper) and d tau / d u (the selection)."""
        data.dtau_du[:, :] = self._selection
        data.dtau_dx[self._toe_v, self._toe_v] = -MTP_STIFFNESS_NM_PER_RAD
        data.dtau_dx[self._toe_v, self._nv + self._toe_v] = -MTP_DAMPING_NM_S_PER_RAD

    def commands(self, data: crocoddyl.ActuationDataAbstract, x: np.ndarray, tau: np.ndarray) -> None:
        """The controls nearest a joint torque (the toes' entries are not controlled)."""
        u = np.array(tau[6:], dtype=float)
        u[self._toe_v - 6] = 0.0
        data.u[:] = u

    def torqueTransform(self, data: crocoddyl.ActuationDataAbstract, x: np.ndarray, u: np.ndarray) -> None:
        """The selection's pseudo-inverse, S^T."""
        data.Mtau[:, :] = self._selection.T


def actuation_of(state: crocoddyl.StateMultibody) -> crocoddyl.ActuationModelAbstract:
    """The model's actuation: a floating base, with passive toes if it has them."""
    if has_toes(state.pinocchio):
        return PassiveToesActuation(state)
    return crocoddyl.ActuationModelFloatingBase(state)
