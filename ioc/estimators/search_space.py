"""Where the bilevel search moves: log10 of the free weights (one set, or per phase), under a ceiling.

The ceiling keeps every free weight within MAX_DECADES above its typical scale: the largest start
value for the paper's six (the paper's weights among the starts of `ioc fit`), 1 for a library
criterion (a typical paper term by its scale, `forward.criteria`). Unbounded, the Gauss-Newton
steps in log10 weight went 10-27 decades up on 11 of 16 subjects (`--criteria all`), where one
term outweighs all the others so far that the loss is flat along it and FDDP stops converging;
on s01 such solves ended in dead workers. A term a million times a typical one already acts as a
constraint, so the ceiling costs the search nothing it could identify.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from forward.weights import LIBRARY_NAMES, CostWeights, PhaseWeights, Weights

MAX_DECADES = 6.0
# A library criterion at zero in every start starts here, in typical paper terms: in log10 weight a
# criterion eight decades down has no gradient to climb.
LIBRARY_FLOOR = 1e-2


@dataclass(frozen=True)
class SearchSpace:
    """The search's start x0, its ceilings (same space) and the weights at a point."""

    x0: np.ndarray
    upper: np.ndarray
    weights_at_point: Callable[[np.ndarray], Weights]

    def weights_at(self, x: np.ndarray) -> Weights:
        """The weights at x, held at the ceiling where x is above it (a derivative-free search may step there)."""
        return self.weights_at_point(np.minimum(x, self.upper))


def term_values(weights: Weights, term: str) -> list[float]:
    """A term's weight in every phase (one value for one set of weights)."""
    sets = weights.weights if isinstance(weights, PhaseWeights) else (weights,)
    return [w.as_dict()[term] for w in sets]


def search_space(best: Weights, starts: tuple[Weights, ...], free: tuple[str, ...], parameters: tuple[str, ...],
                 phase_search: str, max_decades: float = MAX_DECADES) -> SearchSpace:
    """The search space around the best start.

    One set of weights: x is log10 of each free weight. Per phase, "level": x is log10 of a factor
    on each free term in every phase, so the search moves each term's level and keeps its phase
    profile (the start's, e.g. the per-phase KKT fit's); "each": x is log10 of every phase's weight
    of every free term ("<phase>/<term>" in `parameters`).
    """
    largest = {n: max(v for w in starts for v in term_values(w, n)) for n in best.names}
    # A weight at zero (a KKT bound) starts eight decades under the largest start value, from where
    # the search can still raise it; a library criterion at zero in every start at LIBRARY_FLOOR.
    floor = {n: 1e-8 * largest[n] if largest[n] else LIBRARY_FLOOR for n in best.names}
    typical = {n: 1.0 if n in LIBRARY_NAMES else largest[n] for n in best.names}
    ceiling = {n: max(10.0**max_decades * typical[n], largest[n], floor[n]) for n in best.names}

    def lifted(w: CostWeights) -> dict[str, float]:
        return {n: v if v > 0 or n not in free else floor[n] for n, v in w.as_dict().items()}

    if isinstance(best, PhaseWeights):
        profile = PhaseWeights(best.phases, tuple(CostWeights.from_dict(lifted(w)) for w in best.weights))
        if phase_search == "each":
            cells = [n.split("/") for n in parameters]
            x0 = np.log10([profile.for_phase(p).as_dict()[t] for p, t in cells])
            upper = np.log10([ceiling[t] for _, t in cells])
            return SearchSpace(x0, np.maximum(upper, x0), lambda x: profile.scaled(
                {n: float(10.0**(v - v0)) for n, v, v0 in zip(parameters, x, x0)}))
        x0 = np.zeros(len(free))
        upper = np.log10([ceiling[n] / max(term_values(profile, n)) for n in free])
        return SearchSpace(x0, np.maximum(upper, x0),
                           lambda x: profile.scaled({n: float(10.0**v) for n, v in zip(free, x)}))
    base = lifted(best)
    x0 = np.log10([base[n] for n in free])
    upper = np.log10([ceiling[n] for n in free])

    def weights_at(x: np.ndarray) -> CostWeights:
        values = dict(base)
        values.update({n: float(10.0**v) for n, v in zip(free, x)})
        return CostWeights.from_dict(values)

    return SearchSpace(x0, np.maximum(upper, x0), weights_at)
