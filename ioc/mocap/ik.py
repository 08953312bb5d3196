"""Marker-based inverse kinematics: weighted damped Gauss-Newton with joint limits, per frame.

Each frame solves  min_q  sum_i w_i |p_i(q) - m_i|^2  over the configuration q of the model,
with the box limits of the joints enforced by an active set (a clamped joint leaves the step),
warm-started from the previous frame. Directions (a segment axis that must point along a
measured vector) can be added as targets, which the static calibration uses.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin


@dataclass
class PointTargets:
    """Points fixed in segments (`local_m` in the frame of `joint_ids`) to place on targets."""

    names: list[str]
    joint_ids: np.ndarray
    local_m: np.ndarray
    weights: np.ndarray

    def __post_init__(self) -> None:
        self.joint_ids = np.asarray(self.joint_ids, dtype=int)
        self.local_m = np.asarray(self.local_m, dtype=float).reshape(-1, 3)
        self.weights = np.asarray(self.weights, dtype=float)
        # Group by joint once: the Jacobian of a joint serves all of its points.
        self._groups = [(int(j), np.flatnonzero(self.joint_ids == j)) for j in np.unique(self.joint_ids)]


@dataclass
class AxisTargets:
    """Unit axes fixed in segments (`local_axes` in the frame of `joint_ids`) to align with targets."""

    joint_ids: np.ndarray
    local_axes: np.ndarray
    weights: np.ndarray = field(default_factory=lambda: np.ones(0))


@dataclass
class IkResult:
    """Per-frame configurations and marker errors of an IK run."""

    q: np.ndarray
    errors_m: np.ndarray
    iterations: np.ndarray
    outliers: np.ndarray


class MarkerIK:
    """Weighted least-squares IK over a subset of the model's velocity coordinates."""

    def __init__(
        self,
        model: pin.Model,
        points: PointTargets,
        locked_joints: tuple[str, ...] = (),
        axes: AxisTargets | None = None,
        damping: float = 1e-6,
        tol: float = 1e-7,
        max_iterations: int = 30,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.points = points
        self.axes = axes
        self.damping = damping
        self.tol = tol
        self.max_iterations = max_iterations
        locked_v = set()
        for name in locked_joints:
            jid = model.getJointId(name)
            locked_v.update(range(model.idx_vs[jid], model.idx_vs[jid] + model.nvs[jid]))
        self.free_v = np.array([i for i in range(model.nv) if i not in locked_v])
        # Limits of the 1-DoF joints, mapped from q to v indices (the free-flyer has none).
        self._limited_q, self._limited_v = [], []
        for jid in range(2, model.njoints):
            if model.nqs[jid] == 1:
                self._limited_q.append(model.idx_qs[jid])
                self._limited_v.append(model.idx_vs[jid])
        self._limited_q = np.array(self._limited_q)
        self._limited_v = np.array(self._limited_v)
        # Position of each limited joint among the free coordinates (-1 if locked).
        free_pos = {v: k for k, v in enumerate(self.free_v)}
        self._limited_free = np.array([free_pos.get(v, -1) for v in self._limited_v])
        self._lower = model.lowerPositionLimit[self._limited_q]
        self._upper = model.upperPositionLimit[self._limited_q]

    def residuals(self, q: np.ndarray, targets_m: np.ndarray, axis_targets: np.ndarray | None = None):
        """Weighted residual vector and its Jacobian (over all v) at q; NaN targets are skipped."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        pts = self.points
        res = np.empty((len(pts.names), 3))
        jac = np.empty((len(pts.names), 3, model.nv))
        for j, idx in pts._groups:
            oMi = data.oMi[j]
            world = oMi.translation + pts.local_m[idx] @ oMi.rotation.T
            jj = pin.getJointJacobian(model, data, j, pin.LOCAL_WORLD_ALIGNED)
            lever = world - oMi.translation
            res[idx] = world - targets_m[idx]
            # v_point = v_joint + omega x lever  ->  J = J_lin - [lever]x J_ang
            lx, ly, lz = lever[:, 0, None], lever[:, 1, None], lever[:, 2, None]
            wx, wy, wz = jj[3], jj[4], jj[5]
            jac[idx, 0] = jj[0] - (ly * wz - lz * wy)
            jac[idx, 1] = jj[1] - (lz * wx - lx * wz)
            jac[idx, 2] = jj[2] - (lx * wy - ly * wx)
        ok = np.isfinite(targets_m).all(axis=1)
        sw = np.sqrt(pts.weights[ok])
        r = (res[ok] * sw[:, None]).reshape(-1)
        J = (jac[ok] * sw[:, None, None]).reshape(-1, model.nv)
        if self.axes is not None and axis_targets is not None:
            ra, Ja = self._axis_residuals(axis_targets)
            r, J = np.concatenate([r, ra]), np.vstack([J, Ja])
        return r, J, res

    def _axis_residuals(self, axis_targets: np.ndarray):
        """Residual R a - d of each axis target and its Jacobian -[R a]x J_ang."""
        model, data, ax = self.model, self.data, self.axes
        rs, js = [], []
        for k, j in enumerate(ax.joint_ids):
            if not np.isfinite(axis_targets[k]).all():
                continue
            world_axis = data.oMi[int(j)].rotation @ ax.local_axes[k]
            jj = pin.getJointJacobian(model, data, int(j), pin.LOCAL_WORLD_ALIGNED)
            w = np.sqrt(ax.weights[k])
            rs.append(w * (world_axis - axis_targets[k]))
            js.append(-w * np.cross(world_axis[:, None], jj[3:, :], axis=0))
        if not rs:
            return np.zeros(0), np.zeros((0, model.nv))
        return np.concatenate(rs), np.vstack(js)

    def solve_frame(self, q0: np.ndarray, targets_m: np.ndarray, axis_targets: np.ndarray | None = None):
        """Configuration fitting one frame's targets, from the initial guess q0."""
        q = q0.copy()
        free = self.free_v
        for it in range(1, self.max_iterations + 1):
            r, J, _ = self.residuals(q, targets_m, axis_targets)
            step = self._constrained_step(q, r, J[:, free], free)
            dv = np.zeros(self.model.nv)
            dv[free] = step
            q = pin.integrate(self.model, q, dv)
            q[self._limited_q] = np.clip(q[self._limited_q], self._lower, self._upper)
            if np.max(np.abs(step)) < self.tol:
                break
        _, _, res = self.residuals(q, targets_m, axis_targets)
        return q, np.linalg.norm(res, axis=1), it

    def _constrained_step(self, q: np.ndarray, r: np.ndarray, J: np.ndarray, free: np.ndarray) -> np.ndarray:
        """Damped Gauss-Newton step with joints at their limits removed when they push outwards."""
        H = J.T @ J
        g = J.T @ r
        H[np.diag_indices_from(H)] += self.damping
        active = np.zeros(len(free), dtype=bool)
        lim_k = self._limited_free
        qv = q[self._limited_q]
        for _ in range(4):
            keep = ~active
            step = np.zeros(len(free))
            step[keep] = -np.linalg.solve(H[np.ix_(keep, keep)], g[keep])
            sel = lim_k >= 0
            k = lim_k[sel]
            at_low = (qv[sel] <= self._lower[sel] + 1e-9) & (step[k] < 0)
            at_up = (qv[sel] >= self._upper[sel] - 1e-9) & (step[k] > 0)
            new = k[(at_low | at_up) & ~active[k]]
            if new.size == 0:
                return step
            active[new] = True
        return step

    def solve_trial(self, q0: np.ndarray, markers_m: np.ndarray, backtrack_frames: int = 20,
                    outlier_m: float = 0.08, progress=None) -> IkResult:
        """Solve every frame of markers_m (T, n_points, 3), each warm-started from the previous one.

        The first frames are then solved again backwards from frame `backtrack_frames`: the
        static pose that starts the forward pass can be far from the first walking pose (arms,
        a rotated thigh) and leave those frames in a poorer local minimum. A marker left more
        than `outlier_m` from its model point (several times the usual error: a swapped label
        or a knocked marker) is dropped from its frame, which is solved again; `IkResult.outliers`
        says where.
        """
        n_frames = markers_m.shape[0]
        targets = markers_m.copy()
        qs = np.empty((n_frames, self.model.nq))
        errors = np.empty((n_frames, markers_m.shape[1]))
        iterations = np.empty(n_frames, dtype=int)
        outliers = np.zeros(markers_m.shape[:2], dtype=bool)
        q = q0
        for t in range(n_frames):
            # A marker dropped in the previous frame stays out until its model point is back
            # within outlier_m of it: re-testing it by a second solve every frame costs 3x.
            if t > 0:
                carried = outliers[t - 1] & np.isfinite(markers_m[t]).all(axis=1)
                back = self._point_errors(qs[t - 1], markers_m[t]) <= outlier_m
                outliers[t] = carried & ~back
                targets[t, outliers[t]] = np.nan
            q, errors[t], iterations[t] = self._solve_robust(q, targets[t], outliers[t], outlier_m)
            qs[t] = q
            if progress is not None:
                progress(t)
        start = min(backtrack_frames, n_frames - 1)
        q = qs[start]
        for t in range(start - 1, -1, -1):
            trial_out = np.zeros_like(outliers[t])
            q, err, it = self._solve_robust(q, markers_m[t].copy(), trial_out, outlier_m)
            if _weighted_sse(err, self.points.weights) < _weighted_sse(errors[t], self.points.weights):
                qs[t], errors[t], outliers[t] = q, err, trial_out
            iterations[t] += it
        errors[~np.isfinite(markers_m).all(axis=2) | outliers] = np.nan
        return IkResult(qs, errors, iterations, outliers)

    def _point_errors(self, q: np.ndarray, targets_m: np.ndarray) -> np.ndarray:
        """Distance of every model point to its target at q (NaN where the target is missing)."""
        data = self.data
        pin.forwardKinematics(self.model, data, q)
        pts = self.points
        world = np.empty((len(pts.names), 3))
        for j, idx in pts._groups:
            world[idx] = data.oMi[j].translation + pts.local_m[idx] @ data.oMi[j].rotation.T
        return np.linalg.norm(world - targets_m, axis=1)

    def _solve_robust(self, q: np.ndarray, targets: np.ndarray, outliers: np.ndarray, outlier_m: float):
        """Solve a frame, dropping (in place, in targets and outliers) markers beyond outlier_m."""
        total = 0
        for _ in range(4):
            q, err, it = self.solve_frame(q, targets)
            total += it
            worst = int(np.nanargmax(np.where(np.isfinite(targets).all(axis=1), err, -1.0)))
            if err[worst] <= outlier_m:
                break
            targets[worst] = np.nan
            outliers[worst] = True
        return q, err, total


def _weighted_sse(errors_m: np.ndarray, weights: np.ndarray) -> float:
    """Weighted sum of squared marker errors, ignoring markers missing in the frame."""
    return float(np.nansum(weights * errors_m**2))


def rigidity_outliers(
    trial_m: np.ndarray, static_m: np.ndarray, segments: list[str], tolerance_m: float = 0.03,
    anchors: np.ndarray | None = None,
) -> np.ndarray:
    """Frames where a marker no longer keeps its static distances to the markers of its segment.

    A marker whose median change of distance to the anchor markers of its own segment exceeds
    `tolerance_m` has moved on the skin, been knocked or been mislabelled in that frame: the
    rigid-segment IK cannot explain it, so it is excluded there. Returns a (T, M) bool mask.
    """
    n_frames, n_markers, _ = trial_m.shape
    anchors = np.ones(n_markers, bool) if anchors is None else np.asarray(anchors, bool)
    out = np.zeros((n_frames, n_markers), dtype=bool)
    segs = np.asarray(segments)
    for i in range(n_markers):
        partners = np.flatnonzero((segs == segs[i]) & anchors)
        partners = partners[partners != i]
        if partners.size < 2:
            continue
        d_static = np.linalg.norm(static_m[partners] - static_m[i], axis=1)
        d_trial = np.linalg.norm(trial_m[:, partners] - trial_m[:, i : i + 1], axis=2)
        change = np.nanmedian(np.abs(d_trial - d_static), axis=1)
        out[:, i] = change > tolerance_m
    return out
