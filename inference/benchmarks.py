"""``fmdp bench weights``: candidate-likelihood evaluations and eq. 3 updates per second."""

from __future__ import annotations

import numpy as np

from fmdp.cli.benchmarks import median_seconds
from fmdp.cli.benchmarks import print_row as _row
from fmdp.formats.catalog import make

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
    print(
        f"fmdp bench weights — pursuit with K = 8 objects: {per_call} candidates per component, "
        f"{len(schema.components)} components ({per_call * len(schema.components)} likelihoods per transition), {n:,} transitions, one core"
    )
    t_ind = median_seconds(lambda: chaser(states, actions, next_states), repeats)
    t_dep = median_seconds(lambda: follower(states, actions, next_states, context), repeats)
    _row("P^l_O, independent component, batched", f"{n * per_call / t_ind:,.0f} /s", "(target >= 10,000,000)")
    _row("P^l_O, dependent component (context per transition), batched", f"{n * per_call / t_dep:,.0f} /s", "(target >= 10,000,000)")

    def batched_update() -> None:  # identification "none": every update is made (a posterior that identifies stops early)
        FactoredPosterior(schema, identification="none").update_batch(states, actions, next_states)

    t_upd = median_seconds(batched_update, repeats)
    _row(
        "eq. 3 over both components, update_batch (compiled: likelihoods + updates)",
        f"{n * 2 * per_call / t_upd:,.0f} /s",
        f"{n / t_upd:,.0f} transitions/s",
    )
    steps = 2_000
    posterior = FactoredPosterior(schema, identification="none")

    def stepwise() -> None:
        for t in range(steps):
            posterior.update(states[t], int(actions[t]), next_states[t])

    t_step = median_seconds(stepwise, 3)
    _row(
        "eq. 3 over both components, one Python call per transition",
        f"{steps * 2 * per_call / t_step:,.0f} /s",
        f"{steps / t_step:,.0f} transitions/s",
    )
    recovery(quick)
    return 0


def recovery(quick: bool = False) -> None:
    """Updates a never-resetting posterior needs to find the delayer again after the roles swap.

    The deictic game under a random policy: adversary 1 delays for ``before`` updates, then
    adversary 2 (the same states, other dynamics); the posterior identifies nothing (``none``)
    and tracks the roles with forgetting rate λ. Recovery = updates after the swap until
    adversary 2 is the top candidate for 500 consecutive updates.
    """
    from .analysis import recovered_after, role_swap_run

    before, after = (5_000, 3_000) if quick else (20_000, 5_000)
    worlds = make("deictic_game", DELAYER=1, RETRIEVER=2), make("deictic_game", DELAYER=2, RETRIEVER=3)
    S, A, N = role_swap_run(*worlds, before, after, seed=3)
    schema = worlds[0].schemas["fetch"]
    print(
        f"recovery after a role swap — deictic game, random policy, delayer adversary 1 for {before:,} updates, then adversary 2 "
        f"for {after:,}: updates until adversary 2 is on top for 500 in a row"
    )
    for likelihood in ("projected", "ratio"):
        cells = []
        for forgetting in (0.0, 0.005, 0.02, 0.05):
            top = (
                FactoredPosterior(schema, identification="none", likelihood=likelihood, forgetting=forgetting)
                .update_batch(S, A, N)[0]
                .argmax(axis=1)
            )
            r = recovered_after(top[before:], 1)
            cells.append(f"λ={forgetting:g}: {'never' if r is None else f'{r:,}'}")
        _row(f"likelihood {likelihood}", "; ".join(cells))
