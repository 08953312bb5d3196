"""OpenSim in and out: the subject's model as .osim, trials as .trc/.mot/.sto, tool setups.

Everything here goes through OpenSim's own Python API (the optional extra `gait-ioc[opensim]`),
so the files are written and read by the program that will open them. OpenSim's ground is
Y-up (x forward, y up, z right); this toolkit's world is z-up (x forward, y left, z up).
"""

from __future__ import annotations

import numpy as np

from ioc.errors import IocError

INSTALL_HINT = 'pip install "gait-ioc[opensim]" (OpenSim 4.6 from the package index)'

# OpenSim ground coordinates of a toolkit world vector: X = x, Y = z, Z = -y.
OPENSIM_FROM_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


class OpenSimMissingError(IocError):
    """OpenSim's Python package is not installed."""


def require_opensim():
    """The `opensim` module, or an error that says how to install it."""
    try:
        import opensim
    except ImportError as exc:
        raise OpenSimMissingError(
            f"OpenSim's Python package is not installed ({exc}); install it with {INSTALL_HINT}"
        ) from None
    # OpenSim otherwise writes opensim.log into whatever folder the user runs from, and prints a
    # line per IK frame on stdout (where this toolkit's JSON goes); its warnings still show.
    opensim.Logger.removeFileSink()
    if opensim.Logger.shouldLog(opensim.Logger.Level_Info):
        opensim.Logger.setLevelString("warn")
    return opensim


def to_opensim(xyz: np.ndarray) -> np.ndarray:
    """World (z-up) vectors (..., 3) in OpenSim's Y-up ground frame."""
    return np.asarray(xyz, float) @ OPENSIM_FROM_WORLD.T


def from_opensim(xyz: np.ndarray) -> np.ndarray:
    """OpenSim ground (Y-up) vectors (..., 3) in the toolkit's z-up world frame."""
    return np.asarray(xyz, float) @ OPENSIM_FROM_WORLD
