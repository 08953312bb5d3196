"""Smooth target paths through the phase-end targets: the CoM, the swinging foot and the posture.

The OCP is told only the targets at each phase's end. Joined by straight lines, their velocity
jumps at every phase boundary, and with the paper's tracking weights (10^8 times the torque
weight) the optimum buys those corners with one-knot torque and velocity spikes at every contact
change. So the targets run along cubic Hermite curves through the phase-end targets (Catmull-Rom
tangents, C1 in time), which pass through every phase-end target exactly as the paper asks.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin


def hermite_path(times_s: np.ndarray, values: np.ndarray, start_rate: np.ndarray | None = None,
                 end_rate: np.ndarray | None = None) -> Callable[[float], np.ndarray]:
    """A C1 cubic through (time, value) nodes with Catmull-Rom rates, optionally given at the ends."""
    t = np.asarray(times_s, dtype=float)
    p = np.atleast_2d(np.asarray(values, dtype=float))
    if len(t) != len(p) or len(t) < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("a path needs two or more nodes at increasing times")
    rates = np.empty_like(p)
    rates[1:-1] = (p[2:] - p[:-2]) / (t[2:] - t[:-2])[:, None]
    rates[0] = (p[1] - p[0]) / (t[1] - t[0]) if start_rate is None else start_rate
    rates[-1] = (p[-1] - p[-2]) / (t[-1] - t[-2]) if end_rate is None else end_rate

    def at(time_s: float) -> np.ndarray:
        i = int(np.clip(np.searchsorted(t, time_s, side="right") - 1, 0, len(t) - 2))
        h = t[i + 1] - t[i]
        s = float(np.clip((time_s - t[i]) / h, 0.0, 1.0))
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        return h00 * p[i] + h10 * h * rates[i] + h01 * p[i + 1] + h11 * h * rates[i + 1]

    return at


def placement_path(times_s: np.ndarray, placements: list[np.ndarray],
                   end_at_rest: bool = False) -> Callable[[float], np.ndarray]:
    """A C1 path of 4x4 placements: the position as `hermite_path`, the rotation in the tangent space at the first."""
    base = np.asarray(placements[0], dtype=float)[:3, :3]
    positions = np.array([np.asarray(m, dtype=float)[:3, 3] for m in placements])
    rotations = np.array([pin.log3(base.T @ np.asarray(m, dtype=float)[:3, :3]) for m in placements])
    rest = np.zeros(3) if end_at_rest else None
    position, rotation = (hermite_path(times_s, x, end_rate=rest) for x in (positions, rotations))

    def at(time_s: float) -> np.ndarray:
        out = np.eye(4)
        out[:3, :3] = base @ pin.exp3(rotation(time_s))
        out[:3, 3] = position(time_s)
        return out

    return at


def posture_path(model: pin.Model, times_s: np.ndarray, postures: list[np.ndarray],
                 start_velocity: np.ndarray | None = None) -> Callable[[float], np.ndarray]:
    """A C1 path of configurations, in the tangent space at the first."""
    q0 = np.asarray(postures[0], dtype=float)
    tangents = np.array([pin.difference(model, q0, np.asarray(q, dtype=float)) for q in postures])
    path = hermite_path(times_s, tangents, start_rate=start_velocity)
    return lambda time_s: pin.integrate(model, q0, path(time_s))
