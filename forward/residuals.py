"""Two residuals Crocoddyl 3.2.1 lacks: joint power and a landing's impulses (for `forward.criteria`).

Its `ResidualModelContactForce` reads zero on an impulse knot's data (measured: the residual is 0
where the 3D impulse is 1.8 N s), so the landing impulse is read from the impulse data directly.
"""

from __future__ import annotations

import crocoddyl
import numpy as np


class ResidualJointPower(crocoddyl.ResidualModelAbstract):
    """r_j = u_j v_j: each actuated joint's power (W), the controls times the joints' velocities."""

    def __init__(self, state: crocoddyl.StateMultibody, nu: int) -> None:
        crocoddyl.ResidualModelAbstract.__init__(self, state, nu, nu, False, True, True)
        self._v = slice(state.nq + state.nv - nu, state.nq + state.nv)  # the joints' velocities in x
        self._dv = slice(2 * state.nv - nu, 2 * state.nv)  # their columns in dx

    def calc(self, data, x, u=None) -> None:
        if u is None:
            data.r[:] = 0.0
            return
        data.r[:] = np.asarray(u) * np.asarray(x)[self._v]

    def calcDiff(self, data, x, u=None) -> None:
        if u is None:
            return
        data.Rx[:, self._dv] = np.diag(np.asarray(u))
        data.Ru[:, :] = np.diag(np.asarray(x)[self._v])


class ResidualLandingImpulse(crocoddyl.ResidualModelAbstract):
    """The impulses (N s, world-aligned) of some contacts of an impulse knot, stacked."""

    def __init__(self, state: crocoddyl.StateMultibody, points: tuple[str, ...]) -> None:
        crocoddyl.ResidualModelAbstract.__init__(self, state, 3 * len(points), 0, True, True, False)
        self.points = tuple(points)

    def calc(self, data, x, u=None) -> None:
        impulses = data.shared.impulses.impulses
        data.r[:] = np.concatenate([np.asarray(impulses[p].f.linear) for p in self.points])

    def calcDiff(self, data, x, u=None) -> None:
        impulses = data.shared.impulses.impulses
        data.Rx[:, :] = np.vstack([np.asarray(impulses[p].df_dx)[:3] for p in self.points])
