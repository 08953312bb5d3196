"""The bilevel's Nelder-Mead: scipy's search point for point, and guesses that are the points it asks next."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize as scipy_minimize

from ioc.estimators import nelder_mead


def rosenbrock(x: np.ndarray) -> float:
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def simplex_at(x0: np.ndarray, step: float) -> np.ndarray:
    return np.vstack([x0] + [x0 + step * e for e in np.eye(len(x0))])


@pytest.mark.parametrize("x0, step", [(np.array([-1.2, 1.0, 0.5, 2.0, -0.3]), 0.5),
                                      (np.array([3.0, -2.0, 1.0]), 0.1)])
def test_the_search_asks_for_scipys_points_in_scipys_order(x0, step) -> None:
    simplex = simplex_at(x0, step)
    theirs, ours = [], []
    scipy_minimize(lambda x: theirs.append(x.copy()) or rosenbrock(x), x0, method="Nelder-Mead",
                   options={"initial_simplex": simplex, "xatol": 1e-3, "fatol": 1e-3, "maxfev": 100_000})
    best, value = nelder_mead.minimize(lambda x: ours.append(x.copy()) or rosenbrock(x), simplex, 1e-3, 1e-3)
    assert len(ours) == len(theirs) > 100
    # Equal up to the rounding of the centroid, which is summed exactly here.
    np.testing.assert_allclose(np.array(ours), np.array(theirs), rtol=1e-9, atol=1e-12)
    assert value == pytest.approx(min(rosenbrock(x) for x in theirs), rel=1e-9)
    assert rosenbrock(best) == value


def test_every_point_is_announced_and_most_guesses_are_asked_for_bit_for_bit() -> None:
    simplex = simplex_at(np.array([-1.2, 1.0, 0.5, 2.0, -0.3]), 0.5)
    announced: list[np.ndarray] = []
    guesses: list[bytes] = []
    asked: list[np.ndarray] = []

    def prefetch(points) -> None:
        announced.append(points[0].copy())
        guesses.extend(p.tobytes() for p in points[1:])

    nelder_mead.minimize(lambda x: asked.append(x.copy()) or rosenbrock(x), simplex, 1e-3, 1e-3,
                         prefetch=prefetch)
    asked_bytes = {x.tobytes() for x in asked}
    # Whatever is asked for was announced as needed or guessed before.
    known = {x.tobytes() for x in announced} | set(guesses)
    assert all(x.tobytes() in known for x in asked)
    hits = sum(g in asked_bytes for g in guesses)
    assert hits > 0.4 * len(guesses)


def test_a_raising_value_stops_the_search_where_it_is() -> None:
    class Spent(Exception):
        pass

    calls = []

    def budget(x: np.ndarray) -> float:
        if len(calls) == 9:
            raise Spent
        calls.append(x)
        return rosenbrock(x)

    with pytest.raises(Spent):
        nelder_mead.minimize(budget, simplex_at(np.zeros(4), 0.5), 1e-3, 1e-3)
    assert len(calls) == 9
