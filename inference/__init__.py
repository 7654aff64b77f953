"""Reasoning over fmdp models: projected likelihoods (eq. 3's P^l_O), factored Bayesian weight
posteriors and the binders that use them.  Imports flow one way: fmdp ← inference ← domains.
"""

from .binders import BayesianBinder, InstructedBinder
from .likelihood import ProjectedLikelihood
from .weights import Conditioning, FactoredPosterior, eq3_log_update, first_identification, log_weight_trajectory

__all__ = [
    "BayesianBinder",
    "Conditioning",
    "FactoredPosterior",
    "InstructedBinder",
    "ProjectedLikelihood",
    "eq3_log_update",
    "first_identification",
    "log_weight_trajectory",
    "register",
]


def register() -> None:
    """The ``fmdp.plugins`` entry point: ``fmdp bench weights``."""
    import fmdp

    fmdp.register_benchmark("weights", "inference.benchmarks:weights")
