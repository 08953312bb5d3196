"""Forward problem: whole-body walking optimal control of the human model (Crocoddyl FDDP, CasADi IPOPT).

The public names load on first use, so that `import forward` imports no solver:

    from forward import CostWeights, GaitProblem, GaitSolver
"""

from forward.lazy_exports import lazy_exports

_EXPORTS = {
    "COST_NAMES": "forward.weights",
    "CostWeights": "forward.weights",
    "PhysicalWeights": "forward.weights",
    "PhaseWeights": "forward.weights",
    "PhasePlan": "forward.phase_plan",
    "PhaseSpec": "forward.phase_plan",
    "GaitProblem": "forward.gait_problem",
    "GaitSolver": "forward.gait_solver",
    "Solution": "forward.solution",
    "JointLimits": "forward.limits",
    "PostureProfile": "forward.posture",
    "build_human_model": "forward.human_model",
    "CasadiGaitProblem": "forward.casadi.problem",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
