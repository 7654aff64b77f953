"""What a posterior over a schema's bindings holds per value of ψ(s) (:class:`Subproblem`), and
what the compiled face reads of a reference posterior (:class:`PosteriorSettings`): the two
records :mod:`inference.weights` (the reference) and :mod:`inference.compiled` (its compiled face)
share, kept here so that neither imports the other's internals."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from fmdp.deixis.schema import DeicticOptionSchema

from .readings import Cause, Conditioning, Identification, Likelihood

__all__ = ["Subproblem", "PosteriorSettings"]


@dataclass
class Subproblem:
    """The weights of one value of ψ(s), and what has been identified there."""

    log_w: list[np.ndarray]
    updates: np.ndarray
    identified: dict[int, int] = field(default_factory=dict)
    cause: dict[int, Cause] = field(default_factory=dict)
    #: per pointer: its component's updates when it was identified, the weights' own binding when
    #: its event first came (right or wrong), and the events ``confirm-top`` refused
    identified_after: dict[int, int] = field(default_factory=dict)
    top_at_event: dict[int, int] = field(default_factory=dict)
    refused: dict[int, int] = field(default_factory=dict)


class PosteriorSettings(Protocol):
    """A posterior's schema and readings (a :class:`inference.weights.FactoredPosterior` is one)."""

    schema: DeicticOptionSchema
    identification: Identification
    likelihood: Likelihood
    conditioning: Conditioning
    nu: float
    threshold: float
    forgetting: float
    keep_updating: bool
