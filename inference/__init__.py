"""Reasoning over fmdp models: projected likelihoods (eq. 3's P^l_O, and its ratio to a reference
model), factored Bayesian weight posteriors with distinct bindings and identification, their
compiled face for agents, and the binders that use them.  Imports flow one way: fmdp ← inference ← domains.
"""

from .binders import BayesianBinder, InstructedBinder
from .likelihood import LikelihoodRatio, ProjectedLikelihood
from .weights import (
    Cause,
    Conditioning,
    FactoredPosterior,
    Identification,
    Likelihood,
    eq3_log_update,
    first_identification,
    log_weight_trajectory,
    weight_step,
)

__all__ = [
    "BayesianBinder",
    "Cause",
    "Conditioning",
    "FactoredPosterior",
    "Identification",
    "InstructedBinder",
    "Likelihood",
    "LikelihoodRatio",
    "ProjectedLikelihood",
    "eq3_log_update",
    "first_identification",
    "log_weight_trajectory",
    "register",
    "weight_step",
]


def register() -> None:
    """The ``fmdp.plugins`` entry point: ``fmdp bench weights`` and ``fmdp learn``."""
    import fmdp
    from fmdp.plugins import register_command

    register_command(
        "learn", "inference.learn:main", "DOS, IF, IFgreedy or plain Q-learning on any world with a schema (fmdp learn --help)"
    )
    fmdp.register_experiment(
        "learn", "inference.learn:main", "the agents on any world with a schema (fmdp learn --help); sweepable", "inference.learn:plan"
    )

    fmdp.register_benchmark(
        "weights",
        "inference.benchmarks:weights",
        "projected likelihoods P^l_O per second, batched and step by step; recovery after a role swap",
    )


from fmdp.env.registration import install  # noqa: E402  (fmdp's Gymnasium ids, once this plugin is initialised)

install()
