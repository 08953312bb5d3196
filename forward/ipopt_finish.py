"""IPOPT's finish of a cold FDDP solve that stopped short: the same OCP, solved on from where FDDP stopped.

FDDP can crawl or stall where the contact-cone barriers switch their Gauss-Newton rows on and
off (`forward.gait_solver`). IPOPT on the CasADi transcription of the same problem (soft mode:
the same costs and barriers, an exact Hessian, `forward.casadi`) does not. Measured on s01's fast
trial at the paper's weights: FDDP stopped on its 1000-iteration limit with stop 0.0527 (cost
644.65, friction-cone violation 0.94 N); IPOPT from there succeeded in 33 iterations (24 s, after
95 s expanding the NLP): cost 622.23, dynamics gap 5e-16, cone violation 0.0095 N.
"""

from __future__ import annotations

from dataclasses import replace

from forward.gait_problem import GaitProblem
from forward.solution import Solution
from forward.weights import Weights

MAX_IPOPT_ITERATIONS = 500


def finish(problem: GaitProblem, weights: Weights, solution: Solution,
           max_iterations: int = MAX_IPOPT_ITERATIONS) -> Solution:
    """The solution itself when FDDP converged; else IPOPT's from it (converged when IPOPT succeeds), or FDDP's with the reason."""
    if solution.converged:
        return solution
    from forward.casadi.memory import NlpTooLarge
    from forward.casadi.problem import CasadiGaitProblem

    try:
        result = CasadiGaitProblem(problem, "soft", max_iterations=max_iterations).solve(weights, warm=solution)
    except NlpTooLarge as err:
        return replace(solution, reason=f"{solution.reason}; IPOPT's finish not tried: {err}")
    ipopt = result.solution
    what = f"IPOPT {result.status} after {ipopt.iterations} iterations"
    if not ipopt.converged:
        return replace(solution, reason=f"{solution.reason}; then {what}")
    return replace(ipopt, iterations=solution.iterations + ipopt.iterations,
                   solve_time_s=solution.solve_time_s + result.setup_time_s + ipopt.solve_time_s,
                   finish=f"{what}, from FDDP's stop ({solution.reason})")
