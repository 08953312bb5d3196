"""KKT-residual inverse optimal control: the weights that make a gait closest to optimal.

If a demonstrated trajectory (x_k, u_k) solves the forward OCP min sum_k l_k(x, u; w) subject to
x_{k+1} = f_k(x_k, u_k), there are costates lambda_1..lambda_N with

    u_k:  Lu_k(w) + Fu_k' lambda_{k+1}            = 0
    x_k:  Lx_k(w) + Fx_k' lambda_{k+1} - lambda_k = 0   (k >= 1; lambda_{N+1} = 0)

Both lines are linear in the weights and the costates, with the per-cost gradients and the
dynamics Jacobians taken from the very action models FDDP solves. The costates are free, so they
are eliminated exactly (a sparse least-squares projection); the active barriers get multipliers
>= 0; what is left is a small convex QP, solved with cvxpy. Dynamics gaps of the demonstration
enter only primal feasibility, which the fit does not use: they are reported (`dynamics_gap_`),
and a MoCap reference is first reconstructed on the model's dynamics (ioc.estimators.reconstruction).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from forward.weights import COST_NAMES, CostWeights, PhaseWeights, Weights
from ioc.estimators.demonstration import Demonstration
from ioc.estimators.names import WEIGHTS_PER
from ioc.estimators.stationarity import FitError, Stationarity, stationarity

# An unidentifiable weight is held at its start value if that lies within this many standard
# errors of its estimate (about 95 %), else at the nearest value that does.
HOLD_WITHIN_SE = 2.0


def check_weights_per(weights_per: str) -> None:
    """A FitError unless weights_per is one of WEIGHTS_PER."""
    if weights_per not in WEIGHTS_PER:
        raise FitError(f"unknown weights_per {weights_per!r}: use one of {', '.join(WEIGHTS_PER)} (one set of "
                       "weights for the whole cycle, or one per contact phase)")


def _term(name: str) -> str:
    """The cost term of a fitted weight's name ("a1_com" or "flexing_LF/a1_com")."""
    return name.rsplit("/", 1)[-1]


def check_free_weights(free: tuple[str, ...], basis: tuple[str, ...] = COST_NAMES) -> None:
    """A FitError unless `free` is a non-empty subset of the basis (the six weights by default)."""
    if not free or any(n not in basis for n in free):
        raise FitError(f"free weights must be a non-empty subset of {', '.join(basis)}; got {free}")


def _row_scale(G: np.ndarray, component: np.ndarray) -> np.ndarray:
    """Per row, 1 / RMS size of its component's cost gradients, so that no unit dominates.

    Components that almost no cost reaches (most velocity rows) are floored at 1 % of the median
    component: scaling them up to unit size would amplify what is left of the solver's tolerance.
    """
    size = np.linalg.norm(G, axis=1)
    rms = np.zeros(component.max() + 1)
    for c in np.unique(component):
        rms[c] = np.sqrt(np.mean(size[component == c] ** 2))
    floor = 1e-2 * np.median(rms[rms > 0]) if np.any(rms > 0) else 1.0
    return 1.0 / np.maximum(rms, floor)[component]


@dataclass
class _Reduced:
    """The fit after the costates are eliminated: residual = M z + Cm mu + m, z = weights / scale."""

    M: np.ndarray  # (rows, n) the weights' columns (six, or six per phase)
    Cm: np.ndarray  # (rows, n_active) the barrier multipliers' columns (unit norm), or (rows, 0)
    m: np.ndarray
    scale: np.ndarray
    gradients: np.ndarray  # row-scaled per-cost gradients before the projection (for relative sizes)
    costates: object  # (z, mu) -> the least-squares costates (N, ndx)
    dynamics_gap: float


def _reduce(st: Stationarity, G: np.ndarray, start: np.ndarray, multipliers: bool) -> _Reduced:
    scale = np.where(start > 0, start, 1.0)  # fit z = w / scale: the weights span eight decades
    Gz = G * scale
    S = _row_scale(Gz, st.component)
    fixed = st.e - st.C @ st.barrier_weights if multipliers else st.e
    Gs, es, Bs = S[:, None] * Gz, S * fixed, sp.diags(S) @ st.B
    Cs = (sp.diags(S) @ st.C).toarray() if multipliers else np.zeros((len(S), 0))
    Cs = Cs / np.maximum(np.linalg.norm(Cs, axis=0), 1e-300)
    factor = splu((Bs.T @ Bs).tocsc())
    columns = np.column_stack([Gs, Cs, es])
    projected = columns - Bs @ factor.solve(np.asarray(Bs.T @ columns))
    ndx = st.B.shape[1] // st.n_knots
    n_w = Gs.shape[1]

    def costates(z: np.ndarray, mu: np.ndarray) -> np.ndarray:
        return -factor.solve(np.asarray(Bs.T @ (Gs @ z + Cs @ mu + es))).reshape(-1, ndx)

    return _Reduced(projected[:, :n_w], projected[:, n_w:-1], projected[:, -1], scale, Gs, costates,
                    st.dynamics_gap)


def _least_squares(A: np.ndarray, offset: np.ndarray, label: str) -> np.ndarray:
    """min ||A x + offset||^2 over x >= 0: a convex QP, cvxpy."""
    import cvxpy as cp

    if A.shape[1] == 0:
        return np.zeros(0)
    # The same minimiser from the QP's square-root form: R of a thin QR, (columns + 1) rows.
    R = np.linalg.qr(np.column_stack([A, offset]), mode="r")
    x = cp.Variable(A.shape[1], nonneg=True)
    qp = cp.Problem(cp.Minimize(cp.sum_squares(R[:, :-1] @ x + R[:, -1])))
    qp.solve(solver=cp.CLARABEL)
    if qp.status not in ("optimal", "optimal_inaccurate") or x.value is None:
        raise FitError(f"{label}: the KKT QP is {qp.status}; nothing was fitted")
    return np.maximum(np.asarray(x.value), 0.0)


class KKTResidualIOC:
    """Weights a1..a6 that make a demonstrated gait closest to a stationary point of the OCP.

    start: the weights the fit starts from and scales by (e.g. `ioc.load_weights("paper")`); free:
    the weights to fit (the others stay at `start`); normalise: the free weight held at its start
    value (default the torque weight: the data cannot fix the weights' common scale).
    barriers: "multipliers" treats each active barrier item (joint limits, friction cones,
    floor) as the inequality constraint it stands for, with its own multiplier >= 0, so that a
    reference outside the generic model's joint ranges does not pass for evidence about the six
    weights; "fixed" keeps the barriers' built-in weights. A weight is identifiable when the data
    pin it down: its relative standard error (residual noise over the curvature along it, the
    others, the multipliers and the costates re-fitted) is below `max_relative_error`.
    Unidentifiable weights are held (at their start value where it lies within HOLD_WITHIN_SE
    standard errors of the estimate, else at the nearest value that does) and the rest
    re-fitted, so no value the data do not determine is returned as if they did. backend: the
    derivatives' source, Crocoddyl's action models or the CasADi functions of the same OCP.
    weights_per: "cycle" fits one set of six weights; "phase" one set per contact phase (the terms
    in `free` free in every phase, `normalise` held in every phase): weights_ is then PhaseWeights,
    and the identifiability is reported per "<phase>/<term>", a term absent from a phase's knots
    being unidentifiable there with the cause "inactive".
    """

    def __init__(self, start: Weights, free: tuple[str, ...] | None = None,
                 normalise: str = "a5_torque", barriers: str = "multipliers",
                 max_relative_error: float = 0.1, backend: str = "crocoddyl", weights_per: str = "cycle") -> None:
        self.free = free
        self.weights_per = weights_per
        self.backend = backend
        self.start = start
        self.normalise = normalise
        self.barriers = barriers
        self.max_relative_error = max_relative_error

    def _check(self, basis: tuple[str, ...] | None = None) -> None:
        if basis is not None:
            check_free_weights(self._free(basis), basis)
        if not isinstance(self.start, (CostWeights, PhaseWeights)):
            raise FitError(f"start={self.start!r}: give the six weights to start from, e.g. ioc.load_weights('paper')")
        check_weights_per(self.weights_per)
        if self.weights_per == "cycle" and isinstance(self.start, PhaseWeights):
            raise FitError("start is one set of weights per phase: fit with weights_per='phase'")
        if basis is not None and self.normalise not in self._free(basis):
            raise FitError(f"normalise={self.normalise!r}: use one of the free weights "
                           f"({', '.join(self._free(basis))})")
        if self.barriers not in ("multipliers", "fixed"):
            raise FitError(f"barriers={self.barriers!r}: use 'multipliers' or 'fixed'")
        if self.backend not in ("crocoddyl", "casadi"):
            raise FitError(f"backend={self.backend!r}: use 'crocoddyl' or 'casadi'")

    def fit(self, demonstration: Demonstration) -> KKTResidualIOC:
        """Fit the weights to a demonstration; results in weights_, residual_, identifiability_."""
        import time

        started = time.perf_counter()
        self._check()
        st = stationarity(demonstration.problem, demonstration.xs, demonstration.us, self.backend)
        self.fit_stationarity(st, demonstration.label)
        self.stationarity_ = st
        self.demonstration_ = demonstration
        self.fit_time_s_ = time.perf_counter() - started
        return self

    def _free(self, basis: tuple[str, ...]) -> tuple[str, ...]:
        """The free weights: those given, or the whole basis of the conditions fitted."""
        return tuple(basis if self.free is None else self.free)

    def fit_stationarity(self, st: Stationarity, label: str = "demonstration") -> KKTResidualIOC:
        """Fit the weights to assembled stationarity conditions (what `fit` does after assembling them).

        The conditions' basis is the problem's (the six, and the library criteria it was built with);
        a library criterion the start lacks is scaled by 1, a typical paper term by its scale
        (forward.criteria), and held at 0 if the data cannot identify it.
        """
        self._check(st.names)
        free = self._free(st.names)
        names, G = st.per_phase() if self.weights_per == "phase" else (list(st.names), st.G)
        start = (PhaseWeights.uniform(self.start, st.phases) if isinstance(self.start, CostWeights)
                 and self.weights_per == "phase" else self.start)
        w0 = np.array([start.for_phase(n.split("/")[0]).as_dict().get(_term(n), 1.0) for n in names])
        key = (self.weights_per, self.barriers, w0.tobytes())
        if key not in st.reductions:
            st.reductions[key] = _reduce(st, G, w0, self.barriers == "multipliers")
        red = st.reductions[key]
        held = {i for i, n in enumerate(names) if _term(n) not in free or _term(n) == self.normalise}
        # A term with no item on a phase's knots has nothing to be fitted from there.
        inactive = [i for i in range(len(names)) if i not in held and not np.any(G[:, i])]
        var = [i for i in range(len(names)) if i not in held and i not in inactive]
        self._names = names
        # Where a weight not fitted stays: its start value (z = 1), or 0 for a library criterion the start lacks.
        anchor = np.array([1.0 if _term(n) in start.names else 0.0 for n in names])
        z, mu = self._solve(red, var, anchor, label)
        self.identifiability_ = self._identifiability(red, var, z, mu)
        per_weight = self.identifiability_["weights"]
        for i in inactive:
            per_weight[names[i]] = {"identifiable": False, "relative_standard_error": float("inf"),
                                    "standard_error": float("inf"), "cause": "inactive"}
        # A library criterion the start lacks (forward.criteria) is selected when the data set it apart
        # from 0, by more than HOLD_WITHIN_SE standard errors, however loosely they fix its value; it
        # is then fitted as any weight, else left out (held at 0).
        for i in var:
            entry = per_weight[names[i]]
            if anchor[i] == 0.0 and entry.get("cause") == "uncertain":
                entry["significant"] = bool(z[i] * red.scale[i] > HOLD_WITHIN_SE * entry["standard_error"])
        unidentified = [i for i in var if not per_weight[names[i]]["identifiable"]
                        and not per_weight[names[i]].get("significant", False)]
        if unidentified:
            # Held at the start value where the data allow it, else at the allowed value nearest to it:
            # a weight the data bound to a few units must not go back to a start 1e5 times larger.
            held_at = anchor.copy()
            for i in unidentified:
                se = per_weight[names[i]]["standard_error"] / red.scale[i]
                held_at[i] = np.clip(anchor[i], max(z[i] - HOLD_WITHIN_SE * se, 0.0), z[i] + HOLD_WITHIN_SE * se)
            z, mu = self._solve(red, [i for i in var if i not in unidentified], held_at, label)
        values = dict(zip(names, (float(v) for v in z * red.scale)))
        if self.weights_per == "phase":
            self.weights_ = PhaseWeights(st.phases, tuple(
                CostWeights.from_dict({n: values[f"{p}/{n}"] for n in st.names}) for p in st.phases))
        else:
            self.weights_ = CostWeights.from_dict(values)
        r = red.M @ z + red.Cm @ mu + red.m
        size = float(np.linalg.norm(red.gradients @ z))
        self.residual_ = float(np.linalg.norm(r) / size) if size > 0 else float("inf")
        self.costates_ = red.costates(z, mu)
        self.active_barriers_ = int(np.sum(mu > 1e-9))
        self.dynamics_gap_ = red.dynamics_gap
        self.unidentifiable_ = [names[i] for i in sorted(unidentified + inactive)]
        self.inactive_ = [names[i] for i in inactive]  # unidentifiable because their term has no item there
        self.at_bound_ = [names[i] for i in var if i not in unidentified and z[i] < 1e-6]
        return self

    @staticmethod
    def _solve(red: _Reduced, var: list[int], held_at: np.ndarray, label: str) -> tuple[np.ndarray, np.ndarray]:
        """z (every weight; those outside `var` at `held_at`) and the barrier multipliers."""
        z = held_at.copy()
        held = [i for i in range(len(z)) if i not in var]
        offset = red.m + red.M[:, held] @ z[held]
        x = _least_squares(np.column_stack([red.M[:, var], red.Cm]), offset, label)
        z[var] = x[:len(var)]
        return z, x[len(var):]

    def _identifiability(self, red: _Reduced, var: list[int], z: np.ndarray, mu: np.ndarray) -> dict:
        """Conditioning of the fit and, per fitted weight, its relative standard error."""
        if not var:
            return {"condition_number": float("nan"), "weights": {}}
        # The multipliers of the barriers in use are re-fitted along with the other weights.
        A = np.column_stack([red.M[:, var], red.Cm[:, mu > 1e-9]])
        H = A.T @ A
        eig = np.linalg.eigvalsh(H[:len(var), :len(var)])
        residual = red.M @ z + red.Cm @ mu + red.m
        sigma = float(np.linalg.norm(residual)) / np.sqrt(max(len(residual) - A.shape[1], 1))
        tiny = 1e-12 * max(float(np.max(np.diag(H))), 1e-300)
        out = {}
        for j, i in enumerate(var):
            others = [o for o in range(A.shape[1]) if o != j]
            coupled = H[j, others] @ np.linalg.pinv(H[np.ix_(others, others)]) @ H[others, j] if others else 0.0
            curvature = float(H[j, j] - coupled)
            size = z[i] if z[i] > 1e-6 else 1.0  # a weight at zero: relative to its start value
            z_error = sigma / np.sqrt(curvature) if curvature > tiny else float("inf")
            error = z_error / size
            entry = {"identifiable": bool(error < self.max_relative_error), "relative_standard_error": float(error),
                     "standard_error": float(z_error * red.scale[i])}
            if not entry["identifiable"]:
                # flat: the others' columns absorb its own; uncertain: some curvature, too little for the data's scatter.
                entry["cause"] = "flat" if curvature <= tiny else "uncertain"
            out[self._names[i]] = entry
        return {"condition_number": float(eig[-1] / eig[0]) if eig[0] > 0 else float("inf"), "weights": out}
