"""Solves side by side on worker processes give what the same solves give in this process."""

import pickle

import numpy as np
import pytest

from forward.solver_pool import SolverPool, SolveTask


@pytest.fixture(scope="module")
def s02_problem():
    from ioc.assets import load_weights
    from ioc.simulation.simulate import build_simulation

    return build_simulation("s02", "normal", load_weights("paper")).problem


def test_a_pickled_problem_is_the_same_problem(s02_problem) -> None:
    copy = pickle.loads(pickle.dumps(s02_problem))
    xs = [s02_problem.problem.x0] * (s02_problem.problem.T + 1)
    us = list(s02_problem.problem.quasiStatic(xs[:-1]))
    assert copy.weights == s02_problem.weights and len(copy.knots) == len(s02_problem.knots)
    assert copy.problem.calc(xs, us) == s02_problem.problem.calc(xs, us)


def test_workers_solve_exactly_as_this_process(s02_problem) -> None:
    from ioc.assets import load_weights

    paper = load_weights("paper")
    tasks = [SolveTask(paper.scaled({"a1_com": f}), max_iterations=4) for f in (0.5, 2.0, 3.0)]
    with SolverPool(s02_problem, workers=1) as here, SolverPool(s02_problem, workers=2) as there:
        local, remote = here.map(tasks), there.map(tasks)
        submitted = [there.submit(t) for t in tasks]
        waited = [f.result() for f in submitted]
        with pytest.raises(ValueError, match="submit needs worker processes"):
            here.submit(tasks[0])
    for a, b, c in zip(local, remote, waited):
        assert a.iterations == b.iterations == c.iterations == 4 and a.cost == b.cost == c.cost
        assert np.array_equal(a.xs, b.xs) and np.array_equal(a.xs, c.xs) and a.cost_terms == b.cost_terms
    # Different weights, different gaits: the tasks' weights reached the workers.
    assert len({s.cost for s in remote}) == 3


def test_workers_must_be_positive(s02_problem) -> None:
    with pytest.raises(ValueError, match="at least 1"):
        SolverPool(s02_problem, workers=0)
