"""The names the estimators are chosen by (light: the command line imports them at start-up)."""

# `ioc fit --method`: the KKT QP, the bilevel search, the search from the KKT weights, single-level IOC.
FIT_METHODS = ("kkt", "bilevel", "both", "single-level")
# `ioc fit --weights-per`: one set of weights for the cycle, or one per contact phase.
WEIGHTS_PER = ("cycle", "phase")
# The bilevel search's outer loop (ioc.estimators.bilevel): Gauss-Newton with the Jacobian from the
# solver's Riccati sensitivities, Gauss-Newton by finite differences, Nelder-Mead.
OUTERS = ("sensitivity", "least-squares", "nelder-mead")
DEFAULT_OUTER = "sensitivity"
# The Hessians of the sensitivities' Riccati pass: FDDP's Gauss-Newton ones, or the Lagrangian's exact one.
HESSIANS = ("gauss-newton", "exact")
# How a search over weights per phase moves them: each term's level over its phase profile, or every
# phase's weight of every term on its own (with the sensitivities' Jacobian: no solve per weight).
PHASE_SEARCHES = ("level", "each")
