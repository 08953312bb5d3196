"""Nelder-Mead that tells its evaluator, before each point, the point it will most likely ask next.

The steps are scipy's non-adaptive Nelder-Mead (reflection 1, expansion 2, contraction 0.5,
shrink 0.5, the same tests and the same order of points). It is written out here because
scipy's `minimize` asks for one point at a time and says nothing of the next, while a bilevel
point is a 10 s forward solve on a machine with a second core idle: told the likely next point,
the evaluator solves both side by side. The guess is the next reflection if the point asked for
enters the simplex without becoming its worst vertex, which an accepted reflection always does:
on s07's fit 8 of the 10 iterations accepted their reflection. A wrong guess costs a solve on
the idle core, never a different search: the points asked for, their order and the result are
those of the search without guesses.

The centroid is summed exactly (math.fsum), so that a reflection depends only on which vertices
the simplex keeps, not on the order they were sorted in: a guessed point is then the point the
search asks for bit for bit, not within rounding.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

REFLECTION, EXPANSION, CONTRACTION, SHRINK = 1.0, 2.0, 0.5, 0.5

Point = np.ndarray


def minimize(f: Callable[[Point], float], simplex: np.ndarray, xatol: float, fatol: float,
             max_iterations: int = 10_000, prefetch: Callable[[Sequence[Point]], None] | None = None) -> tuple[Point, float]:
    """The best vertex and its value once the simplex is within xatol and fatol (or f raises to stop).

    f: the value at one point. prefetch: called with the points about to be asked for, the one
    needed first and then the guess, so that an evaluator can compute them side by side.
    """
    ask = prefetch or (lambda points: None)
    sim = np.array(simplex, dtype=float)
    n = sim.shape[1]
    ask(list(sim))
    fsim = np.array([f(x) for x in sim])
    sim, fsim = _sorted(sim, fsim)
    for _ in range(max_iterations):
        if np.max(np.abs(sim[1:] - sim[0])) <= xatol and np.max(np.abs(fsim[0] - fsim[1:])) <= fatol:
            break
        xbar = _centroid(sim[:-1])
        worst = sim[-1]
        xr = (1 + REFLECTION) * xbar - REFLECTION * worst
        ask([xr, next_reflection(sim, xr)])
        fxr = f(xr)
        if fxr < fsim[0]:
            xe = (1 + REFLECTION * EXPANSION) * xbar - REFLECTION * EXPANSION * worst
            ask([xe, next_reflection(sim, xe)])
            fxe = f(xe)
            sim[-1], fsim[-1] = (xe, fxe) if fxe < fxr else (xr, fxr)
        elif fxr < fsim[-2]:
            sim[-1], fsim[-1] = xr, fxr
        else:
            outside = fxr < fsim[-1]
            xc = ((1 + CONTRACTION * REFLECTION) * xbar - CONTRACTION * REFLECTION * worst if outside
                  else (1 - CONTRACTION) * xbar + CONTRACTION * worst)
            ask([xc, next_reflection(sim, xc)])
            fxc = f(xc)
            if (fxc <= fxr) if outside else (fxc < fsim[-1]):
                sim[-1], fsim[-1] = xc, fxc
            else:
                shrunk = [sim[0] + SHRINK * (sim[j] - sim[0]) for j in range(1, n + 1)]
                ask(shrunk)
                for j, x in enumerate(shrunk, start=1):
                    sim[j], fsim[j] = x, f(x)
        sim, fsim = _sorted(sim, fsim)
    return sim[0].copy(), float(fsim[0])


def next_reflection(sim: np.ndarray, entering: Point) -> Point:
    """The reflection of the next iteration if `entering` replaces the worst vertex and is not the worst itself."""
    kept = np.vstack([sim[:-2], entering])  # the second worst becomes the worst and is reflected
    return (1 + REFLECTION) * _centroid(kept) - REFLECTION * sim[-2]


def _centroid(vertices: np.ndarray) -> Point:
    return np.array([math.fsum(column) for column in vertices.T]) / len(vertices)


def _sorted(sim: np.ndarray, fsim: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(fsim, kind="stable")
    return sim[order], fsim[order]
