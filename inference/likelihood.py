"""Projected likelihoods P^l_O(f(s), g_s(a), f(s')) of eq. 3, for every candidate at once.

For weight component l of a deictic option schema, a *candidate* is one joint configuration of
the component's pointers (one configuration for a single pointer; the product for a mutually
dependent set).  Under candidate c, with the pointers that l depends on bound by a *context*,
the world transition (s, a, s') is projected onto the option MDP and scored by the product of the
option MDP's CPD entries over the component's features J (``WeightComponent.features``):

    P^l_O(f(s), g_s(a), f(s')) = Π_{j∈J} Prob(f(s')_j | Parents(f(s')_j, g_s^{-1}(a)))

evaluated on the option MDP's compiled tables, for T transitions × C candidates in one batch.
Pointers that are neither in l nor among its dependencies fill their slots with their first
configuration: J's CPDs never read those slots (that is what the dependency analysis says).
A world action that lifts from no option action says nothing about the binding: likelihood 1.

:class:`LikelihoodRatio` divides by the same product under the schema's *reference* model (a
benign walk in the game), max(ν, P^l_O) / max(ν, P^l_ref): a transition the reference explains
as well as the option MDP scores 1 and leaves the weights alone.  With every other candidate
behaving as the reference says, this ratio is what the exact posterior over "which candidate is
the pointer's object" multiplies by, where eq. 3 as written scores each candidate alone.
"""

from __future__ import annotations

import itertools

import numpy as np

from fmdp.model.compiled import CHUNK
from fmdp.deixis.dependencies import WeightComponent
from fmdp.deixis.schema import DeicticOptionSchema

__all__ = ["ProjectedLikelihood", "LikelihoodRatio"]


class ProjectedLikelihood:
    """P^l_O for one component of a schema; call it on batches of world transitions."""

    def __init__(self, schema: DeicticOptionSchema, component: WeightComponent) -> None:
        self.schema = schema
        self.component = component
        self.members = [schema.pointer_index(p) for p in component.pointers]
        self.dependencies = [schema.pointer_index(p) for p in component.depends_on]
        self.features = frozenset(component.features)
        #: candidate c -> the configuration of each member pointer, (C, len(members))
        self.candidates = np.array(list(itertools.product(*(range(len(schema.pointers[i])) for i in self.members))), dtype=np.int64)
        base = schema.projection_index(tuple(0 for _ in schema.pointers))
        index = np.tile(base, (len(self.candidates), 1))
        for k, i in enumerate(self.members):
            index[:, schema.slot_positions[i]] = schema.configuration_positions[i][self.candidates[:, k]]
        self._candidate_index = index  # (C, M_option) world positions, dependencies' slots at config 0

    @property
    def n_candidates(self) -> int:
        return len(self.candidates)

    @property
    def context_sizes(self) -> tuple[int, ...]:
        """Number of configurations of each pointer this component depends on."""
        return tuple(len(self.schema.pointers[i]) for i in self.dependencies)

    def _index(self, context: np.ndarray | None, n: int) -> np.ndarray:
        """(T, C, M_option) world positions for each transition and candidate."""
        index = np.broadcast_to(self._candidate_index, (n, *self._candidate_index.shape))
        if not self.dependencies:
            return index
        if context is None or np.shape(context) != (n, len(self.dependencies)):
            raise ValueError(
                f"component {self.component.pointers} needs a context of shape ({n}, {len(self.dependencies)}), found {np.shape(context)}"
            )
        index = index.copy()
        for d, i in enumerate(self.dependencies):
            slots = self.schema.slot_positions[i]
            index[:, :, slots] = self.schema.configuration_positions[i][context[:, d]][:, None, :]
        return index

    def __call__(self, states: np.ndarray, actions: np.ndarray, next_states: np.ndarray, context: np.ndarray | None = None) -> np.ndarray:
        """(T, C) likelihoods for world transitions (T, M), (T,), (T, M).

        ``context[t, d]`` is the configuration bound to the d-th pointer this component depends
        on (``component.depends_on``) at transition t; None for a component that depends on none.
        Long batches run in chunks whose work arrays stay in cache.
        """
        states, next_states = np.atleast_2d(states), np.atleast_2d(next_states)
        actions = np.broadcast_to(np.asarray(actions, dtype=np.int64), (len(states),))
        context = None if context is None else np.asarray(context, dtype=np.int64)
        step = max(1, CHUNK // self.n_candidates)
        if len(states) <= step:
            return self._chunk(states, actions, next_states, context)
        return np.concatenate(
            [
                self._chunk(
                    states[lo : lo + step],
                    actions[lo : lo + step],
                    next_states[lo : lo + step],
                    None if context is None else context[lo : lo + step],
                )
                for lo in range(0, len(states), step)
            ]
        )

    def _chunk(self, states: np.ndarray, actions: np.ndarray, next_states: np.ndarray, context: np.ndarray | None) -> np.ndarray:
        n, c = len(states), self.n_candidates
        index = self._index(context, n)
        option_s = np.take_along_axis(states[:, None, :], index, axis=2).reshape(n * c, -1)
        option_next = np.take_along_axis(next_states[:, None, :], index, axis=2).reshape(n * c, -1)
        option_a = self.schema.option_action_of[actions]
        known = option_a >= 0
        out = np.ones((n, c))
        if known.all():
            out[:] = self._score(option_next, option_s, np.repeat(option_a, c)).reshape(n, c)
        elif known.any():
            rows = np.repeat(known, c)
            out[known] = self._score(option_next[rows], option_s[rows], np.repeat(option_a[known], c)).reshape(-1, c)
        return out

    def _score(self, option_next: np.ndarray, option_s: np.ndarray, option_a: np.ndarray) -> np.ndarray:
        """P^l_O of projected option transitions (rows)."""
        return self.schema.option_mdp.probability_batch(next_states=option_next, states=option_s, actions=option_a, features=self.features)

    def all_contexts(self, states: np.ndarray, actions: np.ndarray, next_states: np.ndarray) -> np.ndarray:
        """(T, G, C) likelihoods under every context g (the product of the dependencies' D_i)."""
        contexts = list(itertools.product(*(range(k) for k in self.context_sizes)))
        n = len(np.atleast_2d(states))
        out = np.empty((n, len(contexts), self.n_candidates))
        for g, ctx in enumerate(contexts):
            out[:, g] = self(states, actions, next_states, np.tile(np.array(ctx, dtype=np.int64), (n, 1)) if ctx else None)
        return out


class LikelihoodRatio(ProjectedLikelihood):
    """max(ν, P^l_O) / max(ν, P^l_ref) over the same projected transitions (module docstring)."""

    def __init__(self, schema: DeicticOptionSchema, component: WeightComponent, nu: float) -> None:
        if schema.reference is None:
            raise ValueError(f"schema {schema.name!r} declares no reference model")
        super().__init__(schema, component)
        self.nu = nu

    def _score(self, option_next: np.ndarray, option_s: np.ndarray, option_a: np.ndarray) -> np.ndarray:
        numerator = self.schema.option_mdp.probability_batch(
            next_states=option_next, states=option_s, actions=option_a, features=self.features
        )
        denominator = self.schema.reference.probability_batch(
            next_states=option_next, states=option_s, actions=option_a, features=self.features
        )
        return np.maximum(self.nu, numerator) / np.maximum(self.nu, denominator)
