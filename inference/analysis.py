"""Tracing a posterior over a simulated run, for notebooks: weights, entropy, identification
moments, and where in the world the evidence came from."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from fmdp.deixis.schema import DeicticOptionSchema
from fmdp.model.mdp import StructuredMDP

from .weights import FactoredPosterior

__all__ = ["PosteriorTrace", "entropy", "simulate", "trace_posterior", "evidence_map", "role_swap_run", "recovered_after"]


@dataclass(frozen=True)
class PosteriorTrace:
    """Weights after each update: ``log_weights[l]`` is (T, C_l); ``identified_at[l]`` the update
    at which the posterior identified component l's (first) pointer (-1 if never), by its event or
    the threshold as the posterior's identification rule says."""

    states: np.ndarray  # (T, M) world states before each update
    actions: np.ndarray
    next_states: np.ndarray
    log_weights: tuple[np.ndarray | None, ...]
    identified_at: tuple[int, ...]

    def weights(self, component: int) -> np.ndarray:
        return np.exp(self.log_weights[component])


def entropy(weights: np.ndarray) -> np.ndarray:
    """Shannon entropy in bits along the last axis."""
    w = np.clip(weights, 1e-300, 1.0)
    return -(w * np.log2(w)).sum(axis=-1)


def simulate(world: StructuredMDP, steps: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random actions in ``world`` (restarting at terminal states): (states, actions, next_states)."""
    states, actions, nexts = [], [], []
    s = world.sample_initial(rng)
    for _ in range(steps):
        a = int(rng.integers(len(world.actions)))
        n = world.sample(s, a, rng)
        states.append(s)
        actions.append(a)
        nexts.append(n)
        s = world.sample_initial(rng) if world.is_terminal(n) else n
    return np.array(states), np.array(actions), np.array(nexts)


def trace_posterior(
    schema: DeicticOptionSchema,
    states: np.ndarray,
    actions: np.ndarray,
    next_states: np.ndarray,
    nu: float = 0.01,
    threshold: float = 0.9,
    instructions: Mapping[str, int | str] | None = None,
    **options,
) -> PosteriorTrace:
    """Run the posterior over a recorded run (batched) and keep every intermediate weight vector.

    ``options`` go to :class:`FactoredPosterior` (identification, likelihood, forgetting, ...);
    the weights go on after identification (``keep_updating``) so that the trace is whole.
    """
    posterior = FactoredPosterior(schema, nu=nu, threshold=threshold, keep_updating=True, **options)
    logs = posterior.update_batch(states, actions, next_states, fixed=instructions)
    after = [posterior.identified_after(c.pointers[0]) for c in schema.components]
    identified = tuple(-1 if a is None else a - 1 for a in after)
    return PosteriorTrace(states, actions, next_states, tuple(logs), identified)


def evidence_map(trace: PosteriorTrace, component: int, truth: int, x: int, y: int | None, shape: tuple[int, int]) -> np.ndarray:
    """(height, width): per agent cell (state features x and y; y None for a single row), the total
    log-weight the true candidate gained on the transitions made from that cell — where the
    identifying evidence came from."""
    log_w = trace.log_weights[component]
    prior = np.vstack([np.full((1, log_w.shape[1]), -np.log(log_w.shape[1])), log_w[:-1]])
    gain = log_w[:, truth] - prior[:, truth]
    out = np.zeros(shape)
    rows = np.zeros(len(gain), dtype=np.int64) if y is None else trace.states[:, y]
    np.add.at(out, (rows, trace.states[:, x]), gain)
    return out


def role_swap_run(
    before: StructuredMDP, after: StructuredMDP, steps_before: int, steps_after: int, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random-policy run of ``before`` whose dynamics become ``after``'s (the same state space,
    other roles) at step ``steps_before``: (states, actions, next_states), compiled steps."""
    from fmdp.compile.jit import FastRandom, flat_model, step

    rng = np.random.default_rng(seed)
    fast = FastRandom(rng)
    s = before.sample_initial(rng)
    out = ([], [], [])
    for t in range(steps_before + steps_after):
        world = before if t < steps_before else after
        a = int(rng.integers(len(world.actions)))
        n = step(flat_model(world), s, a, fast)
        for column, value in zip(out, (s, a, n)):
            column.append(value)
        s = world.sample_initial(rng) if world.is_terminal(n) else n
    return tuple(np.array(c) for c in out)


def recovered_after(top: np.ndarray, truth: int, hold: int = 500) -> int | None:
    """Updates until ``truth`` is the top candidate and stays so for ``hold`` consecutive
    updates (``top``: the argmax after each update), or None if it never does."""
    run = np.zeros(len(top) + 1, dtype=np.int64)
    right = top == truth
    for t in range(len(top) - 1, -1, -1):  # run[t]: consecutive right updates from t on
        run[t] = run[t + 1] + 1 if right[t] else 0
    hits = np.flatnonzero(run[:-1] >= hold)
    return int(hits[0]) if len(hits) else None
