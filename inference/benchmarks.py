"""``fmdp bench weights``: candidate-likelihood evaluations and eq. 3 updates per second."""

from __future__ import annotations

import numpy as np

from fmdp.benchmarks import median_seconds
from fmdp.benchmarks import print_row as _row
from fmdp.registry import make

from .likelihood import ProjectedLikelihood
from .weights import FactoredPosterior

__all__ = ["weights"]


def weights(quick: bool = False) -> int:
    """Print the throughput of P^l_O over candidates, batched and step by step, on pursuit."""
    repeats = 3 if quick else 7
    n = 50_000 if quick else 200_000
    world = make("pursuit", K=8)
    schema = world.schemas["evade"]
    rng = np.random.default_rng(0)
    states = world.sample_initial(rng, size=n)
    actions = rng.integers(0, len(world.actions), size=n)
    next_states = world.sample_batch(states, actions, rng)
    chaser, follower = (ProjectedLikelihood(schema, c) for c in schema.components)
    context = rng.integers(0, len(schema.pointers[0]), size=(n, 1))
    per_call = chaser.n_candidates
    print(f"fmdp bench weights — pursuit with K = 8 objects: {per_call} candidates per component, "
          f"{len(schema.components)} components ({per_call * len(schema.components)} likelihoods per transition), {n:,} transitions, one core")
    t_ind = median_seconds(lambda: chaser(states, actions, next_states), repeats)
    t_dep = median_seconds(lambda: follower(states, actions, next_states, context), repeats)
    _row("P^l_O, independent component, batched", f"{n * per_call / t_ind:,.0f} /s", "(target >= 10,000,000)")
    _row("P^l_O, dependent component (context per transition), batched", f"{n * per_call / t_dep:,.0f} /s", "(target >= 10,000,000)")

    def batched_update() -> None:
        FactoredPosterior(schema).update_batch(states, actions, next_states)

    t_upd = median_seconds(batched_update, repeats)
    _row("eq. 3 over both components, batched (likelihoods + updates)", f"{n * 2 * per_call / t_upd:,.0f} /s", f"{n / t_upd:,.0f} transitions/s")
    steps = 2_000
    posterior = FactoredPosterior(schema)

    def stepwise() -> None:
        for t in range(steps):
            posterior.update(states[t], int(actions[t]), next_states[t])

    t_step = median_seconds(stepwise, 3)
    _row("eq. 3 over both components, one Python call per transition", f"{steps * 2 * per_call / t_step:,.0f} /s", f"{steps / t_step:,.0f} transitions/s")
    return 0
