"""The options of `ioc fit` (light: the command line builds them at start-up; they key the fit's cache)."""

from __future__ import annotations

from dataclasses import dataclass

from forward.model_variants import DEFAULT_MODEL, MODELS
from forward.phase_plan import CONTACT_PLANS, DEFAULT_CONTACTS
from forward.weights import criteria_from_option
from ioc.errors import IocError
from ioc.estimators.names import DEFAULT_OUTER, FIT_METHODS, HESSIANS, PHASE_SEARCHES

PAPER = "paper"


@dataclass(frozen=True)
class FitOptions:
    """Options of a subject's fit (part of its cache key)."""

    method: str = "both"
    max_solves: int = 20  # bilevel inner solves
    inner_iterations: int = 60  # FDDP iterations per bilevel solve
    final_iterations: int = 1000  # FDDP iterations of each final solve (as `ioc simulate`: s01 needed > 400)
    reconstruction_iterations: int = 200  # FDDP iterations of the MoCap reference's reconstruction
    outer: str = DEFAULT_OUTER  # the bilevel's outer method (ioc.estimators.names.OUTERS)
    warm_start: str = "start"  # the bilevel's solves from the start's solution, or the reconstructed MoCap
    single_level_iterations: int = 25  # SQP iterations of the single-level fit
    single_level_fddp_iterations: int = 20  # FDDP steps on the gait per single-level iteration
    weights_per: str = "cycle"  # one set of weights, or one per contact phase (ioc.estimators.kkt.WEIGHTS_PER)
    ipopt_finish: bool = True  # IPOPT finishes the final solves FDDP stops short of (forward.ipopt_finish)
    contacts: str = DEFAULT_CONTACTS  # the forward problem's contact plan (forward.phase_plan.CONTACT_PLANS)
    model: str = DEFAULT_MODEL  # the subject model's variant (forward.model_variants.MODELS)
    criteria: str = PAPER  # the basis: the paper's six, plus "all" or some of the library's (forward.criteria)
    sensitivity_hessian: str = HESSIANS[0]  # the search's sensitivities: FDDP's Gauss-Newton Hessian or the exact one
    phase_search: str = PHASE_SEARCHES[0]  # weights per phase: each term's level over the KKT profile, or each weight

    def __post_init__(self) -> None:
        from ioc.estimators.kkt import check_weights_per

        try:
            criteria_from_option(self.criteria)
        except ValueError as exc:
            raise IocError(str(exc)) from None
        if self.criteria != PAPER and self.method == "single-level":
            raise IocError("the single-level fit searches the paper's six weights: use --method kkt, bilevel or "
                           "both with --criteria")

        if self.method not in FIT_METHODS:
            raise IocError(f"unknown fit method {self.method!r}: use one of {', '.join(FIT_METHODS)}")
        check_weights_per(self.weights_per)
        if self.contacts not in CONTACT_PLANS:
            raise IocError(f"unknown contact plan {self.contacts!r}: use one of {', '.join(CONTACT_PLANS)}")
        if self.phase_search not in PHASE_SEARCHES:
            raise IocError(f"unknown phase search {self.phase_search!r}: use one of {', '.join(PHASE_SEARCHES)}")
        if self.phase_search == "each" and (self.weights_per != "phase" or self.outer != "sensitivity"):
            raise IocError("--phase-search each searches every phase's weights on their own: use it with "
                           "--weights-per phase and --outer sensitivity")
        if self.sensitivity_hessian not in HESSIANS:
            raise IocError(f"unknown sensitivity Hessian {self.sensitivity_hessian!r}: use one of {', '.join(HESSIANS)}")
        if self.model not in MODELS:
            raise IocError(f"unknown model {self.model!r}: use one of {', '.join(MODELS)}")
        if self.weights_per == "phase" and self.method in ("bilevel", "single-level"):
            raise IocError("weights per phase take their phase profile from the KKT fit (the bilevel search moves "
                           "each term's level over it): use --method kkt or both")
        if self.method in ("bilevel", "both"):
            from ioc.estimators.bilevel import check_search_options

            check_search_options(self.outer, self.warm_start)
