"""Binders (the :class:`fmdp.deixis.binder.Binder` protocol): Bayesian and instructed (paper §3.2, §4).

- :class:`BayesianBinder` binds every pointer to its most probable configuration under the
  factored posterior of eq. 3 and updates that posterior with every observed transition.
- :class:`InstructedBinder` takes a teacher's instruction (the configuration of some pointers,
  e.g. the delayer's and the retriever's indices) as absolute: those pointers are bound so from
  the first step, dependent ones included; the other pointers keep being inferred, conditioned on
  the instructed bindings.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from fmdp.deixis.schema import Binding

from .weights import FactoredPosterior

__all__ = ["BayesianBinder", "InstructedBinder"]


class BayesianBinder:
    """Argmax bindings of a :class:`FactoredPosterior`, updated by eq. 3 on every transition."""

    def __init__(self, posterior: FactoredPosterior) -> None:
        self.posterior = posterior

    def binding(self, state: np.ndarray) -> Binding:
        return self.posterior.binding(state)

    def observe(self, state: np.ndarray, action: int, next_state: np.ndarray) -> None:
        self.posterior.update(state, action, next_state)

    def reset(self) -> None:
        self.posterior.reset()


class InstructedBinder:
    """Instructed pointers bound as told; the rest inferred by the posterior (if one is given)."""

    def __init__(self, posterior: FactoredPosterior, instructions: Mapping[str, int | str]) -> None:
        self.posterior = posterior
        schema = posterior.schema
        self.instructions = {schema.pointer_index(p): schema.configuration_index(p, c) for p, c in instructions.items()}

    def binding(self, state: np.ndarray) -> Binding:
        """Instructed pointers as told; the others inferred and kept off the instructed objects."""
        return self.posterior.binding(state, fixed=self.instructions)

    def observe(self, state: np.ndarray, action: int, next_state: np.ndarray) -> None:
        if len(self.instructions) < len(self.posterior.schema.pointers):
            self.posterior.update(state, action, next_state, fixed=self.instructions)

    def reset(self) -> None:
        self.posterior.reset()
