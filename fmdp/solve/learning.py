"""Tabular Q-learning as a pure update rule plus a small agent (Watkins 1989; rlax naming).

``q_learning(q_tm1_a, r_t, discount_t, q_t_max, alpha)`` is the whole rule,

    Q(s_{t-1}, a_{t-1}) ← Q + α (r_t + γ_t max_a Q(s_t, a) − Q),

with γ_t = 0 when s_t is terminal.  It is compiled with numba so that the compiled agent loops
call this very function; called from Python it runs the same code.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["q_learning", "greedy_action", "greedy_in_row", "row_max", "QLearner"]


@numba.njit(cache=True, nogil=True)
def q_learning(q_tm1_a: float, r_t: float, discount_t: float, q_t_max: float, alpha: float) -> float:
    """The Q-learning update of one action value (returns the new value)."""
    return q_tm1_a + alpha * (r_t + discount_t * q_t_max - q_tm1_a)


@numba.njit(cache=True, nogil=True)
def greedy_action(q_s: np.ndarray, u: float) -> int:
    """argmax_a q_s[a], ties broken uniformly by the uniform ``u`` in [0, 1)."""
    return greedy_in_row(q_s.reshape((1, len(q_s))), 0, u)


@numba.njit(cache=True, nogil=True, inline="always")
def greedy_in_row(q: np.ndarray, s: int, u: float) -> int:
    """:func:`greedy_action` of row ``s`` of a Q-table, read in place (compiled loops take no row
    views: each costs two atomic reference counts, every step)."""
    n = q.shape[1]
    best = q[s, 0]
    ties = 1
    for a in range(1, n):
        if q[s, a] > best:
            best = q[s, a]
            ties = 1
        elif q[s, a] == best:
            ties += 1
    pick = int(u * ties)
    for a in range(n):
        if q[s, a] == best:
            if pick == 0:
                return a
            pick -= 1
    return n - 1


@numba.njit(cache=True, nogil=True, inline="always")
def row_max(q: np.ndarray, s: int) -> float:
    """max_a q[s, a], read in place."""
    best = q[s, 0]
    for a in range(1, q.shape[1]):
        best = max(best, q[s, a])
    return best


class QLearner:
    """An ε-greedy tabular Q-learner over flat state indices, owning its Generator."""

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        alpha: float = 0.2,
        discount: float = 0.95,
        epsilon: float = 0.1,
        rng: np.random.Generator | None = None,
        dtype=np.float32,
    ) -> None:
        for name, value, low in (("alpha", alpha, 0.0), ("discount", discount, 0.0), ("epsilon", epsilon, 0.0)):
            if not low <= value <= 1.0:
                raise ValueError(f"QLearner: expected {name} in [0, 1], found {value}")
        self.q = np.zeros((n_states, n_actions), dtype=dtype)
        self.alpha, self.discount, self.epsilon = alpha, discount, epsilon
        self.rng = rng if rng is not None else np.random.default_rng()

    def act(self, state: int, greedy: bool = False) -> int:
        if not greedy and self.rng.random() < self.epsilon:
            return int(self.rng.integers(self.q.shape[1]))
        return int(greedy_action(self.q[state], self.rng.random()))

    def update(self, state: int, action: int, reward: float, next_state: int, terminal: bool, alpha: float | None = None) -> None:
        discount = 0.0 if terminal else self.discount
        self.q[state, action] = q_learning(
            float(self.q[state, action]), reward, discount, float(self.q[next_state].max()), self.alpha if alpha is None else alpha
        )
