"""Exact dynamic programming on the flat export of a small structured MDP."""

from __future__ import annotations

import numpy as np

from .mdp import FlatMDP

__all__ = ["q_values", "value_iteration"]


def q_values(flat: FlatMDP, v: np.ndarray) -> np.ndarray:
    """Q(s, a) = R(s, a) + γ Σ_s' P(s' | s, a) V(s'), −inf where (s, a) ∉ ψ."""
    q = flat.R + flat.discount * np.einsum("ast,t->sa", flat.P, v)
    return np.where(flat.admissible, q, -np.inf)


def value_iteration(flat: FlatMDP, tolerance: float = 1e-10, max_iterations: int = 100_000) -> tuple[np.ndarray, np.ndarray]:
    """V* and a greedy policy by value iteration, stopped when the sup-norm change ≤ tolerance·(1−γ)/(2γ).

    That stopping rule bounds ‖V − V*‖∞ by ``tolerance`` (Puterman 1994, Thm 6.3.1).
    Requires γ < 1; states with no admissible action get value 0.
    """
    if not flat.discount < 1.0:
        raise ValueError(f"value_iteration: expected a discount below 1, found {flat.discount}")
    gamma = flat.discount
    threshold = tolerance * (1 - gamma) / (2 * gamma) if gamma > 0 else 0.0
    v = np.zeros(flat.R.shape[0])
    for _ in range(max_iterations):
        q = q_values(flat, v)
        v_new = np.where(np.isfinite(q).any(axis=1), q.max(axis=1), 0.0)
        done = np.max(np.abs(v_new - v)) <= threshold
        v = v_new
        if done:
            break
    else:
        raise RuntimeError(f"value_iteration: no convergence in {max_iterations} iterations")
    return v, q_values(flat, v).argmax(axis=1)
