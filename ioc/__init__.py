"""Inverse optimal control of human walking: fit gait cost weights to motion capture.

The public names load on first use, so that `import ioc` and the command line start without the
solver stack:

    import ioc
    paper = ioc.load_weights("paper")
    simulation, solution = ioc.simulate("s07", "normal", paper)

Subpackages by concern: `ioc.mocap` (c3d files to a Reference), `ioc.simulation` (a subject's
forward problem, its cached solves and their evaluation), `ioc.estimators` (the inverse
problems), `ioc.study` (fits, Table I, cohorts, benchmarks), `ioc.outputs` (tables, figures, the
results page) and `ioc.cli` (the command line).
"""

from forward.lazy_exports import lazy_exports

_EXPORTS = {
    "IocError": "ioc.errors",
    "Subject": "ioc.mocap.subjects",
    "get_subject": "ioc.mocap.subjects",
    "cohort": "ioc.mocap.subjects",
    "Reference": "ioc.mocap.reference",
    "ReferenceOptions": "ioc.mocap.reference",
    "build_reference": "ioc.mocap.pipeline",
    "load_weights": "ioc.assets",
    "Simulation": "ioc.simulation.simulate",
    "build_simulation": "ioc.simulation.simulate",
    "simulate": "ioc.simulation.simulate",
    "evaluate": "ioc.simulation.evaluation",
    "Demonstration": "ioc.estimators.demonstration",
    "from_reference": "ioc.estimators.demonstration",
    "from_solution": "ioc.estimators.demonstration",
    "reconstruct": "ioc.estimators.reconstruction",
    "KKTResidualIOC": "ioc.estimators.kkt",
    "BilevelIOC": "ioc.estimators.bilevel",
    "FitOptions": "ioc.study.fit_options",
    "fit_subject": "ioc.study.fit",
    "cached_fit_summary": "ioc.study.fit",
    "table_i": "ioc.study.table_i",
    "markdown_table": "ioc.outputs.table_i",
    "cycle_percent": "ioc.simulation.evaluation",
    "mirrored": "ioc.simulation.sides",
    "COST_NAMES": "forward.weights",
    "CostWeights": "forward.weights",
    "PhaseWeights": "forward.weights",
    "GaitProblem": "forward.gait_problem",
    "GaitSolver": "forward.gait_solver",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
