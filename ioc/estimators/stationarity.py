"""The first-order conditions of the gait OCP at a trajectory, per cost term: what the KKT fit and the
sensitivities read.

At a trajectory on a problem's knots, each cost item's gradient (Crocoddyl's calcDiff, or the
CasADi functions of the same OCP), the dynamics' Jacobians and the active barriers assemble into
rows = G w + e + B lambda: G one column per criterion of the problem's basis, e the fixed
physical terms, B the costates' blocks.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from forward.cost_spec import term_of
from forward.gait_problem import GaitProblem, ItemGradients, KnotDerivatives
from forward.weights import COST_NAMES
from ioc.errors import IocError

# The physical extras that are barriers: inequality constraints in the KKT sense.
BARRIERS = ("joint_limits", "velocity_limits", "torque_limits", "friction_cone", "floor")


class FitError(IocError):
    """An inverse problem that cannot be solved as posed (bad options, failed QP)."""


def dynamics_gap(problem: GaitProblem, xs: list[np.ndarray], us: list[np.ndarray] | None = None) -> float:
    """Largest |x_{k+1} - f(x_k, u_k)| over the knots (after problem.calc at xs, us if given)."""
    shooting = problem.problem
    if us is not None:
        shooting.calc(xs, us)
    return max(float(np.max(np.abs(m.state.diff(np.asarray(d.xnext), xs[k + 1]))))
               for k, (m, d) in enumerate(zip(shooting.runningModels, shooting.runningDatas)))


@dataclass
class Stationarity:
    """The first-order conditions at a trajectory: rows = G w + e + B lambda."""

    G: np.ndarray  # (rows, len(names)): d(row)/d(weight) of each criterion of the basis
    e: np.ndarray  # (rows,): the physical extras' part, whose weights are fixed
    B: sp.csr_matrix  # (rows, N * ndx): d(row)/d(costates)
    component: np.ndarray  # (rows,): 0..ndx-1 for state rows, ndx + j for the j-th control
    # (rows, n_active): gradient of each barrier item that is active at its knot; with
    # barriers="multipliers" each gets its own multiplier >= 0 instead of its weight, whose part
    # of e is C @ barrier_weights.
    C: sp.csc_matrix
    barrier_weights: np.ndarray  # (n_active,)
    dynamics_gap: float  # largest |x_{k+1} - f(x_k, u_k)| over the knots
    n_knots: int  # costate blocks (one per non-terminal knot)
    phase: np.ndarray  # (rows,): index in `phases` of each row's knot
    phases: tuple[str, ...]  # the plan's contact phases in cycle order
    names: tuple[str, ...] = COST_NAMES  # the basis: G's columns
    # The KKT fit's eliminations of the costates (ioc.estimators.kkt), by how they were made: refits
    # on the same conditions with other free weights share them (the elimination is 70 % of a fit).
    reductions: dict = field(default_factory=dict, repr=False, compare=False)

    def scaled(self, factor: float) -> Stationarity:
        """The same conditions multiplied by a constant (they have the same solutions)."""
        return Stationarity(factor * self.G, factor * self.e, factor * self.B, self.component, factor * self.C,
                            self.barrier_weights, self.dynamics_gap, self.n_knots, self.phase, self.phases,
                            self.names)

    def per_phase(self) -> tuple[list[str], np.ndarray]:
        """Columns "<phase>/<term>" of one weight per term and phase: each row keeps its knot's phase's part of G."""
        names = [f"{p}/{n}" for p in self.phases for n in self.names]
        G = np.zeros((self.G.shape[0], len(names)))
        n = len(self.names)
        for i in range(len(self.phases)):
            rows = self.phase == i
            G[rows, i * n:(i + 1) * n] = self.G[rows]
        return names, G


def stacked(conditions: list[Stationarity]) -> Stationarity:
    """The conditions of several demonstrations as one system: one set of weights, each its own costates.

    Their rows are stacked and their costates and barrier multipliers kept apart (block-diagonal);
    the phases are the union of theirs, in order of appearance.
    """
    names = conditions[0].names
    if any(st.names != names for st in conditions):
        raise FitError("the demonstrations' problems have different cost bases: build them with the same criteria")
    phases = tuple(dict.fromkeys(p for st in conditions for p in st.phases))
    phase = np.concatenate([np.array([phases.index(st.phases[i]) for i in st.phase], dtype=int) for st in conditions])
    return Stationarity(np.vstack([st.G for st in conditions]), np.concatenate([st.e for st in conditions]),
                        sp.block_diag([st.B for st in conditions], format="csr"),
                        np.concatenate([st.component for st in conditions]),
                        sp.block_diag([st.C for st in conditions], format="csc"),
                        np.concatenate([st.barrier_weights for st in conditions]),
                        max(st.dynamics_gap for st in conditions), sum(st.n_knots for st in conditions), phase,
                        phases, names)


def stationarity(problem: GaitProblem, xs: list[np.ndarray], us: list[np.ndarray],
                 backend: str = "crocoddyl") -> Stationarity:
    """Assemble the stationarity conditions of `problem` at (xs, us), per cost term.

    backend: where the derivatives come from, Crocoddyl's calcDiff or the CasADi functions of
    the same OCP (forward.casadi.derivatives); both must give the same conditions.
    """
    if backend == "crocoddyl":
        knots = crocoddyl_derivatives(problem, xs, us)
    elif backend == "casadi":
        from forward.casadi.derivatives import knot_derivatives
        from forward.casadi.problem import CasadiGaitProblem

        knots = knot_derivatives(CasadiGaitProblem(problem, build=False), xs, us)
    else:
        raise FitError(f"backend={backend!r}: use 'crocoddyl' or 'casadi'")
    return _assemble(problem, knots, xs)


def crocoddyl_derivatives(problem: GaitProblem, xs: list[np.ndarray], us: list[np.ndarray]) -> list:
    """Per knot, each item's unweighted gradients (times dt on running knots) and Fx, Fu."""
    shooting = problem.problem
    shooting.calc(xs, us)
    shooting.calcDiff(xs, us)
    datas = list(shooting.runningDatas) + [shooting.terminalData]
    out = []
    for knot, data in zip(problem.knots, datas):
        cost_datas, dt = problem.knot_cost_data(knot, data)
        items = [ItemGradients(item, factor, dt * np.asarray(cost_datas[item].Lx),
                               dt * np.asarray(cost_datas[item].Lu) if knot.kind == "running" else np.zeros(0))
                 for item, factor in knot.costs.multipliers.items()]
        dynamics = knot.kind != "terminal"
        out.append(KnotDerivatives(knot.kind, items, np.asarray(data.Fx) if dynamics else None,
                                   np.asarray(data.Fu) if knot.kind == "running" else None))
    return out


def _assemble(problem: GaitProblem, knots: list, xs: list[np.ndarray]) -> Stationarity:
    ndx, n = problem.state.ndx, len(knots) - 1
    item_weights = problem.item_weights()
    basis = COST_NAMES + problem.criteria
    column = {name: i for i, name in enumerate(basis)}
    G_rows, e_rows, components, blocks, phase_rows = [], [], [], [], []
    barrier_cols: dict[tuple[int, str], list[tuple[int, np.ndarray]]] = {}
    row = 0
    for k, (knot, derivs) in enumerate(zip(problem.knots, knots)):
        weight = item_weights[k]
        # x_0 is given, so it has no condition; the terminal knot has no control.
        grads = [("Lx", ndx)] if k > 0 else []
        if derivs.Fu is not None:
            grads.append(("Lu", derivs.Fu.shape[1]))
        for attr, size in grads:
            per_cost = np.zeros((size, len(basis)))
            rest = np.zeros(size)
            for entry in derivs.items:
                term, grad = term_of(entry.name), getattr(entry, attr)
                if term in column:
                    per_cost[:, column[term]] += entry.multiplier * grad
                else:
                    rest += weight[entry.name] * grad
                    if term in BARRIERS and np.any(grad):
                        barrier_cols.setdefault((k, entry.name), []).append((row, grad))
            G_rows.append(per_cost)
            e_rows.append(rest)
            components.append(np.arange(size) + (0 if attr == "Lx" else ndx))
            phase_rows.append(np.full(size, knot.phase))
            # The costate blocks of these rows: (first row, costate block, matrix).
            if attr == "Lu":
                blocks.append((row, k, derivs.Fu.T))
            else:
                if k < n:
                    blocks.append((row, k, derivs.Fx.T))
                blocks.append((row, k - 1, -np.eye(ndx)))
            row += size
    B = sp.lil_matrix((row, n * ndx))
    for r0, c, block in blocks:
        B[r0:r0 + block.shape[0], c * ndx:(c + 1) * ndx] = block
    C = sp.lil_matrix((row, len(barrier_cols)))
    for j, parts in enumerate(barrier_cols.values()):
        for r0, grad in parts:
            C[r0:r0 + len(grad), j] = grad[:, None]
    weights = np.array([item_weights[k][item] for k, item in barrier_cols])
    return Stationarity(np.vstack(G_rows), np.concatenate(e_rows), B.tocsr(), np.concatenate(components),
                        C.tocsc(), weights, dynamics_gap(problem, xs), n, np.concatenate(phase_rows),
                        problem.phase_names(), basis)
