"""Explicit arrays P[A, S, S] and R[S, A] of a structured MDP small enough to enumerate."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from fmdp.model.variables import StateSpace

__all__ = ["FlatMDP", "EnumerableMDP", "flatten", "expected_rewards"]


class EnumerableMDP(Protocol):
    """What enumerating a model reads (a :class:`fmdp.model.mdp.StructuredMDP` is one)."""

    space: StateSpace
    actions: tuple[str, ...]
    initial: Sequence[Any]  # factors with ``probability(states)``
    discount: float
    reward_reads_next_state: bool

    def probability_batch(self, *, next_states: np.ndarray, states: np.ndarray, actions) -> np.ndarray: ...

    def reward_batch(self, states: np.ndarray, actions, next_states: np.ndarray | None = None) -> np.ndarray: ...

    def admissible_batch(self, states: np.ndarray, actions) -> np.ndarray: ...

    def terminal_batch(self, states: np.ndarray) -> np.ndarray: ...


_CHUNK_PAIRS = 1 << 20  # transitions evaluated per batched call


@dataclass(frozen=True, eq=False)
class FlatMDP:
    """Explicit arrays of a small structured MDP.

    ``P[a, s, s']`` follows eq. 2 except that terminal states are absorbing (P[a, s, s] = 1,
    R[s, a] = 0); ``R[s, a]`` is the expected reward Σ_s' P R(s, a, s') when the reward reads
    s'; ``admissible[s, a]`` is ψ; states are flat indices of the state space.
    """

    P: np.ndarray
    R: np.ndarray
    admissible: np.ndarray
    terminal: np.ndarray
    initial: np.ndarray
    discount: float


def _transition_blocks(mdp: EnumerableMDP, states: np.ndarray, a: int):
    """(first row, P(· | rows, a), R(rows, a, ·) or None) over blocks of source states, every s' at once."""
    n = len(states)
    rows_per_chunk = max(1, _CHUNK_PAIRS // n)
    for start in range(0, n, rows_per_chunk):
        block = states[start : start + rows_per_chunk]
        s = np.repeat(block, n, axis=0)
        s_next = np.tile(states, (len(block), 1))
        p = mdp.probability_batch(next_states=s_next, states=s, actions=a).reshape(len(block), n)
        r = mdp.reward_batch(s, a, s_next).reshape(len(block), n) if mdp.reward_reads_next_state else None
        yield start, p, r


def expected_rewards(mdp: EnumerableMDP, a: int) -> np.ndarray:
    """R(s, a) = Σ_s' P(s' | s, a) R(s, a, s') for every state (flat order), without storing P."""
    states = mdp.space.all_values()
    if not mdp.reward_reads_next_state:
        return mdp.reward_batch(states, a)
    out = np.empty(len(states))
    for start, p, r in _transition_blocks(mdp, states, a):
        out[start : start + len(p)] = (p * r).sum(axis=1)
    return out


def flatten(mdp: EnumerableMDP) -> FlatMDP:
    """Enumerate eq. 2 for every (a, s, s'); terminal states become absorbing with R = 0."""
    n = mdp.space.size
    states = mdp.space.all_values()
    n_actions = len(mdp.actions)
    P = np.empty((n_actions, n, n))
    R = np.empty((n, n_actions))
    for a in range(n_actions):
        for start, p, r in _transition_blocks(mdp, states, a):
            P[a, start : start + len(p)] = p
            if r is not None:  # the expected reward Σ_s' P(s'|s,a) R(s, a, s')
                R[start : start + len(p), a] = (p * r).sum(axis=1)
        if not mdp.reward_reads_next_state:
            R[:, a] = mdp.reward_batch(states, a)
    admissible = np.stack([mdp.admissible_batch(states, a) for a in range(n_actions)], axis=1)
    terminal = mdp.terminal_batch(states)
    if terminal.any():
        P[:, terminal, :] = 0.0
        P[:, terminal, np.flatnonzero(terminal)] = 1.0
        R[terminal, :] = 0.0
    initial = np.ones(n)
    for factor in mdp.initial:
        initial *= factor.probability(states)
    for arr in (P, R, admissible, terminal, initial):
        arr.setflags(write=False)
    return FlatMDP(P=P, R=R, admissible=admissible, terminal=terminal, initial=initial, discount=mdp.discount)
