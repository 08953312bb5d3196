"""CasADi SX kinematics and dynamics of a pinocchio Model, built from the model's fields.

The Pinocchio wheel has no `pinocchio.casadi`, so the algorithms the optimisation needs are written
here with Pinocchio's conventions: motions and forces are [linear; angular] in the joint's local
frame; a free-flyer's q is [xyz, quaternion x y z w] and its velocity is local.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from forward.toes import passive_torque_nm, toe_joints

SE3 = tuple[ca.SX, ca.SX]  # (R 3x3, p 3x1)
Motion = tuple[ca.SX, ca.SX]  # (linear, angular)

_REVOLUTE_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0),
                  "JointModelRZ": (0.0, 0.0, 1.0)}
# Below these squared sizes the exact exp/log formulas lose digits (and divide by zero at 0),
# so a Taylor series is used instead; both branches are finite so derivatives stay finite.
_SMALL_ANGLE2 = 1e-4
_SMALL_SIN2 = 2.5e-5


@dataclass(frozen=True)
class _Joint:
    """What the recursions need of one joint (numeric placement and axis)."""

    free: bool
    parent: int
    idx_q: int
    idx_v: int
    R0: np.ndarray
    p0: np.ndarray
    axis: np.ndarray | None


def _add(*xs: Motion) -> Motion:
    """Sum of motions (or of forces)."""
    return sum(x[0] for x in xs), sum(x[1] for x in xs)


def _compose(a: SE3, b: SE3) -> SE3:
    """a * b."""
    return ca.mtimes(a[0], b[0]), a[1] + ca.mtimes(a[0], b[1])


def _act(m: SE3, x: Motion) -> Motion:
    """m.act(x) of a motion."""
    w = ca.mtimes(m[0], x[1])
    return ca.mtimes(m[0], x[0]) + ca.cross(m[1], w), w


def _act_inv(m: SE3, x: Motion) -> Motion:
    """m.actInv(x) of a motion."""
    rt = m[0].T
    return ca.mtimes(rt, x[0] - ca.cross(m[1], x[1])), ca.mtimes(rt, x[1])


def _act_force(m: SE3, f: Motion) -> Motion:
    """m.act(f) of a force [force; torque]."""
    lin = ca.mtimes(m[0], f[0])
    return lin, ca.mtimes(m[0], f[1]) + ca.cross(m[1], lin)


def _cross(x: Motion, y: Motion) -> Motion:
    """Motion cross product x ^ y."""
    return ca.cross(x[1], y[0]) + ca.cross(x[0], y[1]), ca.cross(x[1], y[1])


def _cross_force(x: Motion, f: Motion) -> Motion:
    """Motion-force cross product x ^* f."""
    return ca.cross(x[1], f[0]), ca.cross(x[1], f[1]) + ca.cross(x[0], f[0])


def _guarded(x2: ca.SX, small: float, series: ca.SX, exact) -> ca.SX:
    """series(x2) if x2 < small else exact(x2), with exact never fed the singular values."""
    is_small = x2 < small
    # Feeding the unused branch a harmless value keeps its NaN/inf out of the derivatives.
    return ca.if_else(is_small, series, exact(ca.if_else(is_small, 1.0, x2)))


def _quat_to_rot(qt: ca.SX) -> ca.SX:
    """Rotation matrix of a quaternion [x y z w] (Eigen's formula, as Pinocchio uses)."""
    x, y, z, w = qt[0], qt[1], qt[2], qt[3]
    tx, ty, tz = 2 * x, 2 * y, 2 * z
    return ca.vertcat(
        ca.horzcat(1 - (ty * y + tz * z), tx * y - tz * w, tx * z + ty * w),
        ca.horzcat(tx * y + tz * w, 1 - (tx * x + tz * z), ty * z - tx * w),
        ca.horzcat(tx * z - ty * w, ty * z + tx * w, 1 - (tx * x + ty * y)))


def _quat_mul(a: ca.SX, b: ca.SX) -> ca.SX:
    """Hamilton product a * b of quaternions [x y z w]."""
    va, vb = a[0:3], b[0:3]
    return ca.vertcat(a[3] * vb + b[3] * va + ca.cross(va, vb), a[3] * b[3] - ca.dot(va, vb))


def _exp6(dv: ca.SX) -> tuple[ca.SX, ca.SX]:
    """SE3 exponential of a local twist [v; w]: (unit quaternion of exp3(w), translation V(w) v)."""
    v, w = dv[0:3], dv[3:6]
    t2 = ca.dot(w, w)
    half_sinc = _guarded(t2, _SMALL_ANGLE2, 0.5 - t2 / 48 + t2**2 / 3840,
                         lambda s: ca.sin(ca.sqrt(s) / 2) / ca.sqrt(s))
    b = _guarded(t2, _SMALL_ANGLE2, 0.5 - t2 / 24 + t2**2 / 720, lambda s: (1 - ca.cos(ca.sqrt(s))) / s)
    c = _guarded(t2, _SMALL_ANGLE2, 1 / 6 - t2 / 120 + t2**2 / 5040,
                 lambda s: (ca.sqrt(s) - ca.sin(ca.sqrt(s))) / (s * ca.sqrt(s)))
    wxv = ca.cross(w, v)
    p = v + b * wxv + c * ca.cross(w, wxv)
    half_cos = _guarded(t2, _SMALL_ANGLE2, 1 - t2 / 8 + t2**2 / 384, lambda s: ca.cos(ca.sqrt(s) / 2))
    return ca.vertcat(half_sinc * w, half_cos), p


def _log6(dq: ca.SX, p: ca.SX) -> ca.SX:
    """SE3 log [v; w] of the relative quaternion dq [x y z w] and relative translation p."""
    # Pinocchio's log3 returns an angle in [0, pi]: pick the quaternion with w >= 0.
    dq = ca.if_else(dq[3] < 0, -dq, dq)
    vec, s = dq[0:3], dq[3]
    n2 = ca.dot(vec, vec)
    r2 = n2 / ca.if_else(n2 < _SMALL_SIN2, s**2, 1.0)  # only the series uses r2; s may be 0 at pi
    coef = _guarded(n2, _SMALL_SIN2, 2 / s * (1 - r2 / 3 + r2**2 / 5),
                    lambda m: 2 * ca.atan2(ca.sqrt(m), s) / ca.sqrt(m))
    w = coef * vec
    t2 = ca.dot(w, w)
    d = _guarded(t2, _SMALL_ANGLE2, 1 / 12 + t2 / 720 + t2**2 / 30240,
                 lambda m: (1 - ca.sqrt(m) / 2 / ca.tan(ca.sqrt(m) / 2)) / m)
    wxp = ca.cross(w, p)
    return ca.vertcat(p - 0.5 * wxp + d * ca.cross(w, wxp), w)


def log3(r: ca.SX) -> ca.SX:
    """SO3 log of a rotation matrix (angle below pi), as pin.log3."""
    vee = 0.5 * ca.vertcat(r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1])  # sin(theta) axis
    s2 = ca.dot(vee, vee)
    c = 0.5 * (r[0, 0] + r[1, 1] + r[2, 2] - 1.0)
    coef = _guarded(s2, _SMALL_SIN2, 1 + s2 / 6 + 3 * s2**2 / 40, lambda m: ca.atan2(ca.sqrt(m), c) / ca.sqrt(m))
    return coef * vee


class SymbolicModel:
    """CasADi SX kinematics and dynamics of a pinocchio Model (free-flyer + revolute joints)."""

    def __init__(self, model: pin.Model) -> None:
        """Read the joints, inertias and frames of `model` (which is kept as `self.model`)."""
        self.model = model
        self.nq: int = model.nq
        self.nv: int = model.nv
        self._joints: list[_Joint | None] = [None]
        for i in range(1, model.njoints):
            kind = model.joints[i].shortname()
            if kind == "JointModelFreeFlyer":
                axis = None
            elif kind in _REVOLUTE_AXES:
                axis = np.array(_REVOLUTE_AXES[kind])
            elif kind == "JointModelRevoluteUnaligned":
                axis = np.array(model.joints[i].extract().axis, dtype=float).ravel()
            else:
                raise ValueError(f"joint {model.names[i]!r} is a {kind}: SymbolicModel handles only "
                                 "JointModelFreeFlyer, JointModelRX/RY/RZ and JointModelRevoluteUnaligned")
            pl = model.jointPlacements[i]
            self._joints.append(_Joint(axis is None, model.parents[i], model.idx_qs[i], model.idx_vs[i],
                                       np.array(pl.rotation), np.array(pl.translation), axis))
        self._inertias = [(float(I.mass), np.array(I.lever), np.array(I.inertia)) for I in model.inertias]
        self._gravity = np.array(model.gravity.linear)
        self._armature = np.array(model.armature, dtype=float)
        self._toes = [(model.idx_qs[j], model.idx_vs[j]) for j in toe_joints(model)]

    def joint_torques(self, q: ca.SX, v: ca.SX, u: ca.SX) -> ca.SX:
        """nv x 1 generalized torques of the controls u (nv - 6): none on the base, the passive torque on the toes."""
        tau = [ca.SX(0)] * 6 + ca.vertsplit(u)
        for iq, iv in self._toes:
            tau[iv] = passive_torque_nm(q[iq], v[iv])
        return ca.vertcat(*tau)

    def _local_placement(self, j: _Joint, q: ca.SX) -> SE3:
        """Placement of the joint in its parent's frame: jointPlacement * M_J(q)."""
        if j.free:
            qj = q[j.idx_q:j.idx_q + 7]
            rj, pj = _quat_to_rot(qj[3:7]), qj[0:3]
            return ca.mtimes(ca.DM(j.R0), rj), ca.DM(j.p0) + ca.mtimes(ca.DM(j.R0), pj)
        c, s = ca.cos(q[j.idx_q]), ca.sin(q[j.idx_q])
        u = j.axis
        # Rodrigues as uu^T + (I - uu^T) c + [u]x s with numeric coefficients, so that for an
        # aligned axis the zero coefficients vanish from the SX graph.
        kx = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
        uu = np.outer(u, u)
        rj = ca.SX(3, 3)
        for r in range(3):
            for k in range(3):
                rj[r, k] = uu[r, k] + (float(r == k) - uu[r, k]) * c + kx[r, k] * s
        return ca.mtimes(ca.DM(j.R0), rj), ca.DM(j.p0)

    def _joint_motion(self, j: _Joint, x: ca.SX) -> Motion:
        """S_j x: the joint's spatial motion for its velocity/acceleration coordinates x."""
        if j.free:
            return x[j.idx_v:j.idx_v + 3], x[j.idx_v + 3:j.idx_v + 6]
        return ca.DM.zeros(3, 1), ca.DM(j.axis) * x[j.idx_v]

    def _subspace(self, j: _Joint) -> list[Motion]:
        """The columns of the motion subspace S_j, as numeric motions."""
        cols = np.eye(6) if j.free else np.concatenate([np.zeros(3), j.axis])[:, None]
        return [(ca.DM(c[0:3]), ca.DM(c[3:6])) for c in cols.T]

    def _chain(self, jid: int) -> list[int]:
        """Joints from the root down to `jid` (empty for the universe)."""
        out = []
        while jid > 0:
            out.append(jid)
            jid = self._joints[jid].parent
        return out[::-1]

    def _joint_kinematics(self, q: ca.SX, v: ca.SX | None, a: ca.SX | None, jid: int
                          ) -> tuple[SE3, Motion | None, Motion | None]:
        """World placement and local spatial velocity/acceleration (no gravity) of joint `jid`."""
        zero = ca.DM.zeros(3, 1)
        m: SE3 = (ca.DM.eye(3), zero)
        vel: Motion | None = (zero, zero) if v is not None else None
        acc: Motion | None = (zero, zero) if a is not None else None
        for i in self._chain(jid):
            j = self._joints[i]
            li = self._local_placement(j, q)
            m = _compose(m, li)
            if vel is not None:
                vel, acc = self._propagate(j, li, vel, acc, v, a)
        return m, vel, acc

    def _propagate(self, j: _Joint, li: SE3, vel: Motion, acc: Motion | None, v: ca.SX, a: ca.SX | None
                   ) -> tuple[Motion, Motion | None]:
        """Velocity and acceleration of joint j from its parent's (both in local frames)."""
        vj = self._joint_motion(j, v)
        vel_i = _add(_act_inv(li, vel), vj)
        if acc is None:
            return vel_i, None
        return vel_i, _add(_act_inv(li, acc), self._joint_motion(j, a), _cross(vel_i, vj))

    def integrate(self, q: ca.SX, dv: ca.SX) -> ca.SX:
        """q (+) dv, as pin.integrate(model, q, dv)."""
        out = [q[k] for k in range(self.nq)]
        for j in self._joints[1:]:
            if not j.free:
                out[j.idx_q] = q[j.idx_q] + dv[j.idx_v]
                continue
            qj, tj = q[j.idx_q:j.idx_q + 7], dv[j.idx_v:j.idx_v + 6]
            dquat, dp = _exp6(tj)
            p1 = qj[0:3] + ca.mtimes(_quat_to_rot(qj[3:7]), dp)
            quat = _quat_mul(qj[3:7], dquat)
            # Pinocchio keeps the result in q's hemisphere and applies a first-order normalisation.
            quat = ca.if_else(ca.dot(quat, qj[3:7]) < 0, -quat, quat)
            quat = quat * (3 - ca.dot(quat, quat)) / 2
            out[j.idx_q:j.idx_q + 7] = ca.vertsplit(ca.vertcat(p1, quat))
        return ca.vertcat(*out)

    def difference(self, q0: ca.SX, q1: ca.SX) -> ca.SX:
        """The tangent vector dv with q1 = q0 (+) dv, as pin.difference(model, q0, q1)."""
        out = [None] * self.nv
        for j in self._joints[1:]:
            if not j.free:
                out[j.idx_v] = q1[j.idx_q] - q0[j.idx_q]
                continue
            a, b = q0[j.idx_q:j.idx_q + 7], q1[j.idx_q:j.idx_q + 7]
            conj0 = ca.vertcat(-a[3:6], a[6])
            p = ca.mtimes(_quat_to_rot(a[3:7]).T, b[0:3] - a[0:3])
            out[j.idx_v:j.idx_v + 6] = ca.vertsplit(_log6(_quat_mul(conj0, b[3:7]), p))
        return ca.vertcat(*out)

    def frame_placement(self, q: ca.SX, frame_id: int) -> tuple[ca.SX, ca.SX]:
        """World placement (R 3x3, p 3x1) of a frame, as data.oMf[frame_id]."""
        fr = self.model.frames[frame_id]
        m, _, _ = self._joint_kinematics(q, None, None, fr.parentJoint)
        r, p = _compose(m, _frame_se3(fr))
        return ca.SX(r), ca.SX(p)

    def frame_velocity(self, q: ca.SX, v: ca.SX, frame_id: int, reference: str = "local_world_aligned"
                       ) -> ca.SX:
        """6x1 [linear; angular] frame velocity in `reference` ("local" or "local_world_aligned")."""
        _check_reference(reference)
        fr = self.model.frames[frame_id]
        m, vel, _ = self._joint_kinematics(q, v, None, fr.parentJoint)
        f = _frame_se3(fr)
        vf = _act_inv(f, vel)
        if reference == "local_world_aligned":
            r = ca.mtimes(m[0], f[0])
            vf = (ca.mtimes(r, vf[0]), ca.mtimes(r, vf[1]))
        return ca.SX(ca.vertcat(*vf))

    def frame_classical_acceleration(self, q: ca.SX, v: ca.SX, a: ca.SX, frame_id: int) -> ca.SX:
        """3x1 classical linear acceleration of the frame's origin in LOCAL_WORLD_ALIGNED."""
        fr = self.model.frames[frame_id]
        m, vel, acc = self._joint_kinematics(q, v, a, fr.parentJoint)
        f = _frame_se3(fr)
        vf, af = _act_inv(f, vel), _act_inv(f, acc)
        return ca.SX(ca.mtimes(ca.mtimes(m[0], f[0]), af[0] + ca.cross(vf[1], vf[0])))

    def frame_jacobian(self, q: ca.SX, frame_id: int, reference: str = "local_world_aligned") -> ca.SX:
        """6 x nv frame Jacobian in `reference`, as pin.computeFrameJacobian."""
        _check_reference(reference)
        fr = self.model.frames[frame_id]
        jac = ca.SX(6, self.nv)
        m: SE3 = (ca.DM.eye(3), ca.DM.zeros(3, 1))
        placements = []
        for i in self._chain(fr.parentJoint):
            m = _compose(m, self._local_placement(self._joints[i], q))
            placements.append((self._joints[i], m))
        of = _compose(m, _frame_se3(fr))
        for j, om in placements:
            for k, s in enumerate(self._subspace(j)):
                lin, ang = _act(om, s)
                # World-frame column -> velocity of the frame origin, axes of the world.
                lin = lin + ca.cross(ang, of[1])
                if reference == "local":
                    lin, ang = ca.mtimes(of[0].T, lin), ca.mtimes(of[0].T, ang)
                jac[0:3, j.idx_v + k] = lin
                jac[3:6, j.idx_v + k] = ang
        return jac

    def com(self, q: ca.SX) -> ca.SX:
        """3x1 centre of mass of the whole model in the world frame."""
        placements: list[SE3] = [(ca.DM.eye(3), ca.DM.zeros(3, 1))]
        total, acc = 0.0, ca.SX.zeros(3, 1)
        for i, j in enumerate(self._joints[1:], start=1):
            placements.append(_compose(placements[j.parent], self._local_placement(j, q)))
            mass, lever, _ = self._inertias[i]
            r, p = placements[i]
            acc = acc + mass * (p + ca.mtimes(r, ca.DM(lever)))
            total += mass
        return acc / total

    def centroidal_momentum(self, q: ca.SX, v: ca.SX) -> ca.SX:
        """6x1 centroidal momentum (linear; angular about the CoM), world-aligned axes, as pin.computeCentroidalMomentum."""
        zero = ca.DM.zeros(3, 1)
        placements: list[SE3] = [(ca.DM.eye(3), zero)]
        vel: list[Motion] = [(zero, zero)]
        total: Motion = (ca.SX.zeros(3, 1), ca.SX.zeros(3, 1))
        for i, j in enumerate(self._joints[1:], start=1):
            li = self._local_placement(j, q)
            placements.append(_compose(placements[j.parent], li))
            vel.append(self._propagate(j, li, vel[j.parent], None, v, None)[0])
            total = _add(total, _act_force(placements[i], _inertia_times(self._inertias[i], vel[i])))
        linear, about_origin = total
        return ca.vertcat(linear, about_origin - ca.cross(self.com(q), linear))

    def rnea(self, q: ca.SX, v: ca.SX, a: ca.SX) -> ca.SX:
        """nv x 1 joint torques of inverse dynamics, as pin.rnea (gravity from model.gravity)."""
        n = len(self._joints)
        zero = ca.DM.zeros(3, 1)
        vel: list[Motion] = [(zero, zero)] * n
        acc: list[Motion] = [(zero, ca.DM.zeros(3, 1))] * n
        # The base accelerates upward against gravity instead of adding gravity to every body.
        acc[0] = (ca.DM(-self._gravity), zero)
        local: list[SE3 | None] = [None] * n
        force: list[Motion | None] = [None] * n
        for i, j in enumerate(self._joints[1:], start=1):
            li = local[i] = self._local_placement(j, q)
            vel[i], acc[i] = self._propagate(j, li, vel[j.parent], acc[j.parent], v, a)
            inertia = self._inertias[i]
            force[i] = _add(_inertia_times(inertia, acc[i]), _cross_force(vel[i], _inertia_times(inertia, vel[i])))
        tau: list[ca.SX | None] = [None] * self.nv
        for i in range(n - 1, 0, -1):
            j = self._joints[i]
            f = force[i]
            if j.free:
                tau[j.idx_v:j.idx_v + 6] = ca.vertsplit(ca.vertcat(*f))
            else:
                tau[j.idx_v] = ca.dot(ca.DM(j.axis), f[1])
            if j.parent > 0:
                force[j.parent] = _add(force[j.parent], _act_force(local[i], f))
        for k in np.flatnonzero(self._armature):  # rotor inertia, as pin.rnea adds it
            tau[k] = tau[k] + self._armature[k] * a[k]
        return ca.vertcat(*tau)


def _inertia_times(inertia: tuple[float, np.ndarray, np.ndarray], x: Motion) -> Motion:
    """Spatial inertia (mass, com lever, rotational inertia at the com) times a motion."""
    mass, c, rot = inertia[0], ca.DM(inertia[1]), ca.DM(inertia[2])
    lin = mass * (x[0] - ca.cross(c, x[1]))
    return lin, ca.mtimes(rot, x[1]) + ca.cross(c, lin)


def _frame_se3(fr: pin.Frame) -> SE3:
    """Numeric placement of a frame in its parent joint."""
    return ca.DM(np.array(fr.placement.rotation)), ca.DM(np.array(fr.placement.translation))


def _check_reference(reference: str) -> None:
    """Reject a reference frame name other than "local" / "local_world_aligned"."""
    if reference not in ("local", "local_world_aligned"):
        raise ValueError(f"reference must be 'local' or 'local_world_aligned', not {reference!r}")
