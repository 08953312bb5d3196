"""Zero-lag low-pass filtering of markers and joint angles, and derivatives on the configuration space."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.signal import butter, filtfilt

from ioc.mocap.c3d import COP_MIN_FORCE_N, ForcePlate

# A 2nd-order Butterworth run forwards and backwards: the zero-lag, 4th-order filter of gait
# analysis (Winter), whose cut-off is corrected for the double pass.
_PASSES_ORDER = 2


def butter_zero_lag(signal: np.ndarray, rate_hz: float, cutoff_hz: float = 6.0) -> np.ndarray:
    """Filter along axis 0; NaN gaps stay NaN and each valid run is filtered on its own."""
    x = np.asarray(signal, dtype=float)
    # Double-pass correction of the cut-off (Winter 2009, eq. 3.11).
    corrected = cutoff_hz / (2.0**0.5 - 1.0) ** 0.25
    b, a = butter(_PASSES_ORDER, corrected / (0.5 * rate_hz))
    out = np.full_like(x, np.nan)
    flat = x.reshape(x.shape[0], -1)
    res = out.reshape(x.shape[0], -1)
    pad = 3 * max(len(a), len(b))
    for col in range(flat.shape[1]):
        valid = np.isfinite(flat[:, col])
        edges = np.flatnonzero(np.diff(np.concatenate([[0], valid.astype(int), [0]])))
        for start, stop in zip(edges[::2], edges[1::2]):
            if stop - start > pad:
                res[start:stop, col] = filtfilt(b, a, flat[start:stop, col])
    return out


def filter_configurations(model: pin.Model, q: np.ndarray, rate_hz: float, cutoff_hz: float = 6.0) -> np.ndarray:
    """Filter a configuration trajectory in the tangent space at its first frame (keeps unit quaternions)."""
    q_ref = q[0]
    tangent = np.array([pin.difference(model, q_ref, qt) for qt in q])
    smooth = butter_zero_lag(tangent, rate_hz, cutoff_hz)
    return np.array([pin.integrate(model, q_ref, z) for z in smooth])


def configuration_derivatives(model: pin.Model, q: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations by central differences on the configuration space (one-sided at the ends)."""
    dt = 1.0 / rate_hz
    n = len(q)
    fwd = np.array([pin.difference(model, q[t], q[min(t + 1, n - 1)]) for t in range(n)])
    bwd = np.array([pin.difference(model, q[t], q[max(t - 1, 0)]) for t in range(n)])
    v = (fwd - bwd) / (2 * dt)
    v[0], v[-1] = fwd[0] / dt, -bwd[-1] / dt
    a = (fwd + bwd) / dt**2
    a[0], a[-1] = a[1], a[-2]
    return v, a


def delayed(signal: np.ndarray, rate_hz: float, delay_s: float) -> np.ndarray:
    """The signal (T, k) read delay_s later, linearly interpolated, edge values held."""
    if delay_s == 0.0:
        return signal
    frames = np.arange(len(signal), dtype=float)
    shifted = frames + delay_s * rate_hz
    return np.stack([np.interp(shifted, frames, col) for col in signal.T], axis=1)


def filter_plate(plate: ForcePlate, rate_hz: float, cutoff_hz: float = 6.0, delay_s: float = 0.0) -> ForcePlate:
    """Low-pass a plate's wrench at the kinematics' cut-off (consistent inverse dynamics).

    Force and moment about the world origin are filtered, since the COP is undefined off load,
    then split again into the COP on the plate's surface and the free moment about it. A plate
    that lags the markers by delay_s is read delay_s later (edge values held).
    """
    loaded = np.isfinite(plate.cop_m).all(axis=1)
    moment = np.cross(np.where(loaded[:, None], plate.cop_m, 0.0), plate.force_n) + plate.free_moment_nm
    moment[~loaded] = 0.0
    force = delayed(butter_zero_lag(plate.force_n, rate_hz, cutoff_hz), rate_hz, delay_s)
    moment = delayed(butter_zero_lag(moment, rate_hz, cutoff_hz), rate_hz, delay_s)
    z0 = float(plate.corners_m[:, 2].mean())
    ok = force[:, 2] > COP_MIN_FORCE_N
    cop = np.full_like(force, np.nan)
    cop[ok, 0] = (z0 * force[ok, 0] - moment[ok, 1]) / force[ok, 2]
    cop[ok, 1] = (moment[ok, 0] + z0 * force[ok, 1]) / force[ok, 2]
    cop[ok, 2] = z0
    free = np.zeros_like(force)
    free[ok, 2] = moment[ok, 2] - (cop[ok, 0] * force[ok, 1] - cop[ok, 1] * force[ok, 0])
    force[~ok] = 0.0
    return ForcePlate(force, free, cop, plate.corners_m)
