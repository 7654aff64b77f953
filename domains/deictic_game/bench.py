"""``fmdp bench game``: the deictic game simulated from its compiled 2-TBNs, against pgmpy."""

from __future__ import annotations

import resource
import time
import tracemalloc
import warnings
from dataclasses import replace

import numpy as np

import fmdp
from fmdp.cli.benchmarks import median_seconds
from fmdp.cli.benchmarks import print_row as _row
from fmdp.compile.codegen import random_rollout
from fmdp.compile.jit import FastRandom

from . import reference
from .reference import GameRules


def game(quick: bool = False) -> int:
    """Print world steps per second (compiled loop, batched numpy, pgmpy) and the memory used."""
    tracemalloc.start()
    start = time.perf_counter()
    world = fmdp.make("deictic_game")
    option = world.schemas["fetch"].option_mdp
    world.compiled, option.compiled
    build_seconds = time.perf_counter() - start
    _, peak_build = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    n_adv = world.parameters["N_ADVERSARIES"]
    print(
        f"fmdp bench game — deictic game world: {len(world.space)} features ({n_adv} adversaries), "
        f"{sum(len(n.auxiliary) for n in world.networks.values()) // len(world.actions)} auxiliary nodes, one core"
    )
    steps = 1_000_000 if quick else 5_000_000
    fast = FastRandom(np.random.default_rng(0))
    random_rollout(world, 1000, fast, 1000)  # compile (cached on disk after the first run)
    t_jit = median_seconds(lambda: random_rollout(world, steps, fast, 1000), 3)
    jit_rate = steps / t_jit
    _row("world steps, compiled loop, generated step (random policy)", f"{jit_rate:,.0f} /s", "(target >= 8,000,000)")
    rules = GameRules.of(world)
    state = np.array([1], dtype=np.uint64)
    reference.rollout(1000, 1000, state, *rules.arrays)
    t_reference = median_seconds(lambda: reference.rollout(steps, 1000, state, *rules.arrays), 3)
    _row(
        "world steps, hand-written numba loop of the same rules (reference)",
        f"{steps / t_reference:,.0f} /s",
        f"fmdp/reference = {t_reference / t_jit:.2f}",
    )
    from fmdp.compile.jit import rollout_kernel, flat_episodes, flat_model, table_step

    flat = flat_model(world)
    table = lambda: rollout_kernel(table_step)(
        steps, len(world.actions), 1000, fast.state, flat.n_features, flat.n_columns, flat.arrays, flat_episodes(world).arrays
    )
    table()
    t_table = median_seconds(table, 3)
    _row("world steps, compiled loop, table-driven step", f"{steps / t_table:,.0f} /s", f"generated/table = {t_table / t_jit:.1f}x")

    rng = np.random.default_rng(1)
    games = 10_000
    states = world.sample_initial(rng, size=games)
    actions = rng.integers(0, 4, size=games)
    t_batch = median_seconds(lambda: world.sample_batch(states, actions, rng), 3 if quick else 7)
    _row(f"world steps, {games:,} games at once (numpy, batched)", f"{games / t_batch:,.0f} /s")

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        from pgmpy.sampling import BayesianModelSampling
    start = time.perf_counter()
    model = world.to_pgmpy("N")
    t_model = time.perf_counter() - start
    sampler = BayesianModelSampling(model)
    t_pgmpy = median_seconds(lambda: sampler.forward_sample(size=1, show_progress=False, seed=1), 3 if quick else 5)
    _row(
        "pgmpy forward_sample(size=1) of the same 2-TBN (action N)",
        f"{1 / t_pgmpy:,.1f} /s",
        f"compiled/pgmpy = {jit_rate * t_pgmpy:,.0f}x (target >= 10,000x)",
    )
    _row("building that pgmpy model", f"{t_model:.2f} s")

    q_bytes = option.space.size * len(option.actions) * 4
    _row("load + compile world and option MDP", f"{build_seconds:.2f} s")
    _row("peak Python memory while building them (tracemalloc)", f"{peak_build / 2**20:,.0f} MiB")
    _row("compiled tables: world / option MDP", f"{world.table_bytes() / 2**20:,.1f} / {option.table_bytes() / 2**20:,.1f} MiB")
    _row(
        f"option-MDP Q-table ({option.space.size:,} states x {len(option.actions)} actions, float32)",
        f"{q_bytes / 2**20:,.0f} MiB",
        f"total {(world.table_bytes() + option.table_bytes() + q_bytes) / 2**30:.2f} GiB (limit 2 GiB)",
    )
    _row("peak resident memory of this process", f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:,.0f} MiB")
    return 0


def agents(quick: bool = False) -> int:
    """The full agent loop (world step, projection, Q update, the posterior while a pointer is unknown) per second."""
    from inference.agents import run_dos, run_if

    from .settings import agent_config, game_kernels

    kernels = game_kernels()
    run_if(kernels, agent_config(episodes=20, nlearn=10), 0)  # compile
    run_dos(kernels, agent_config(episodes=20, nlearn=10), 0)
    episodes = 300 if quick else 1500
    print("fmdp bench agents — the deictic game, one core")
    rates = {}
    for label, config in (
        (
            "no instruction, knowledge, projected",
            agent_config(episodes=episodes, nlearn=0, instruction_prob=0.0, greedy_every=10**9, identify="knowledge"),
        ),
        (
            "no instruction, knowledge, ratio",
            agent_config(episodes=episodes, nlearn=0, instruction_prob=0.0, greedy_every=10**9, identify="knowledge", likelihood="ratio"),
        ),
        (
            "every episode instructed (no weights)",
            agent_config(episodes=episodes, nlearn=0, instruction_prob=1.0, greedy_every=10**9, identify="knowledge"),
        ),
        (
            "weights every step (identify none)",
            agent_config(episodes=episodes // 5, nlearn=0, instruction_prob=0.0, greedy_every=10**9, identify="none"),
        ),
        (
            "no instruction, knowledge, CHASE unknown (model-based)",
            agent_config(
                episodes=episodes, nlearn=0, instruction_prob=0.0, greedy_every=10**9, identify="knowledge", unknown="OPTION_CHASE"
            ),
        ),
        (
            "weights every step, CHASE unknown (model-based)",
            agent_config(
                episodes=episodes // 5, nlearn=0, instruction_prob=0.0, greedy_every=10**9, identify="none", unknown="OPTION_CHASE"
            ),
        ),
    ):
        run_if(kernels, replace(config, episodes=2), 1)  # compile this reading's loop
        start = time.perf_counter()
        out = run_if(kernels, config, 1)
        t = time.perf_counter() - start
        weighing = sum(int(out[f"{p}_block_updates"].sum()) for p in ("delayer", "retriever"))
        rates[label] = out["steps"].sum() / t
        _row(
            f"IF loop, {label}",
            f"{rates[label]:,.0f} steps/s",
            f"({weighing / out['steps'].sum():.2f} pointer updates of 8 likelihoods per step)",
        )
    world = kernels.world
    rules, option = GameRules.of(world), kernels.option
    log_table = reference.move_log_table(rules.option_open, option.parameters["CHASE"])
    q, state = kernels.new_q(), np.array([1], dtype=np.uint64)
    n_steps = 300_000 if quick else 1_500_000
    run = lambda n: reference.agent_steps(
        n,
        int(world.parameters["STEP_LIMIT"]),
        0.1,
        np.log(world.parameters["NU"]),
        q,
        log_table,
        state,
        rules.option_strides,
        *rules.arrays,
    )
    run(1000)
    t_reference = median_seconds(lambda: run(n_steps), 3)
    _row(
        "agent loop, weights every step, hand-written numba (reference)",
        f"{n_steps / t_reference:,.0f} steps/s",
        f"fmdp/reference = {rates['weights every step (identify none)'] * t_reference / n_steps:.2f} (fmdp target >= 3,500,000)",
    )
    nlearn = 5000 if quick else 20000
    start = time.perf_counter()
    out = run_dos(kernels, agent_config(episodes=1, nlearn=nlearn), 2)
    t = time.perf_counter() - start
    _row(f"DOS learning phase in the option MDP ({nlearn:,} episodes)", f"{t:.2f} s", f"{nlearn / t:,.0f} episodes/s")
    return 0
