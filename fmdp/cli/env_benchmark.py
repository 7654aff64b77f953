"""``fmdp bench env``: steps per second of the environments a user touches, beside their ceiling.

For four RDDL problems of rddlrepository and the deictic game, in one run, on one core, under
uniformly drawn actions (a forbidden one is a no-op step, as the environments' default says):

- pyRDDLGym's ``RDDLEnv.step`` (the RDDL problems only), the baseline;
- fmdp's single environment, made by ``gymnasium.make`` (Gymnasium's wrappers included);
- Gymnasium's ``SyncVectorEnv`` over that single environment (``make_vec(..., "sync")``);
- fmdp's native vector environment (``make_vec(..., "vector_entry_point")``);
- the bare compiled step (:func:`fmdp.compile.codegen.random_rollout`: no reward, observation or
  mask), the ceiling an environment can approach.

Each figure is the best of ``repeats`` timed runs after a warm-up run (compilation is cached on
disk), in environment steps per second; a vector environment's step counts ``num_envs`` steps.
"""

from __future__ import annotations

import gc
import time
import warnings
from dataclasses import dataclass

import numpy as np

__all__ = ["env", "PROBLEMS", "GAME"]

PROBLEMS = ("SysAdmin_MDP_ippc2011/1", "Elevators_MDP_ippc2011/1", "AcademicAdvising_ippc2018/1", "RedFinnedBlueEye_ippc2018/1")
GAME = "fmdp/DeicticGame-v0"
GENERIC = "fmdp/FactoredMDP-v0"


@dataclass(frozen=True)
class Scale:
    """How long each figure is measured."""

    single_steps: int
    pyrddlgym_steps: int
    num_envs: int
    vector_calls: int
    sync_calls: int
    bare_steps: int
    repeats: int


FULL = Scale(single_steps=100_000, pyrddlgym_steps=3_000, num_envs=4096, vector_calls=200, sync_calls=3, bare_steps=5_000_000, repeats=3)
QUICK = Scale(single_steps=20_000, pyrddlgym_steps=500, num_envs=4096, vector_calls=40, sync_calls=1, bare_steps=1_000_000, repeats=1)


def _best_rate(run, steps: int, repeats: int) -> float:
    """``steps`` / the shortest of ``repeats`` timed calls of ``run`` (after a warm-up call)."""
    run()
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return steps / best


def _single_rate(env, steps: int, repeats: int, seed: int = 0) -> float:
    actions = [int(a) for a in np.random.default_rng(seed).integers(0, env.action_space.n, steps)]
    env.reset(seed=seed)

    def run():
        step, reset = env.step, env.reset
        for a in actions:
            _, _, terminated, truncated, _ = step(a)
            if terminated or truncated:
                reset()

    return _best_rate(run, steps, repeats)


def _vector_rate(env, calls: int, repeats: int, seed: int = 0) -> float:
    actions = np.random.default_rng(seed).integers(0, env.single_action_space.n, size=(calls, env.num_envs))
    env.reset(seed=seed)

    def run():
        for a in actions:
            env.step(a)

    return _best_rate(run, calls * env.num_envs, repeats)


def _bare_rate(mdp, horizon: int | None, steps: int, repeats: int) -> float:
    from fmdp.compile.codegen import random_rollout
    from fmdp.compile.jit import FastRandom

    fast = FastRandom(np.random.default_rng(0))
    return _best_rate(lambda: random_rollout(mdp, steps, fast, horizon or 1_000_000), steps, repeats)


def _pyrddlgym_rate(spec: str, mdp, steps: int, repeats: int) -> float:
    """The best of ``repeats`` runs of :func:`fmdp.cli.benchmarks.pyrddlgym_rate` (a warm-up run first)."""
    from fmdp.cli.benchmarks import pyrddlgym_rate
    from fmdp.formats.rddl import import_rddl

    _, problem, grounding = import_rddl(spec)
    return max(pyrddlgym_rate(problem, grounding, list(mdp.actions), steps, seed=0) for _ in range(repeats + 1))


def _row(label: str, rate: float | None, baselines: dict[str, float | None]) -> None:
    ratios = "  ".join(f"{rate / base:>9,.1f}x {name}" for name, base in baselines.items() if base and rate)
    value = f"{rate:,.0f} /s" if rate else "-"
    print(f"    {label:<46} {value:>16}  {ratios}", flush=True)


def _measure(title: str, env_id: str, kwargs: dict, scale: Scale, rddl_spec: str | None) -> None:
    import gymnasium

    from fmdp.env.environment import open_model

    if "domain" in kwargs:  # loaded once: every copy of the SyncVectorEnv shares the model
        kwargs = {**kwargs, "domain": open_model(kwargs["domain"])}
    single = gymnasium.make(env_id, **kwargs)
    mdp = single.unwrapped.mdp
    print(f"  {title}: {len(mdp.space)} features, {len(mdp.actions)} actions{', ψ' if mdp.constrained_actions() else ''}", flush=True)
    pyrddlgym = _pyrddlgym_rate(rddl_spec, mdp, scale.pyrddlgym_steps, scale.repeats) if rddl_spec else None
    one = _single_rate(single, scale.single_steps, scale.repeats)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the passive checker's notes on each copy's first step
        sync = gymnasium.make_vec(env_id, num_envs=scale.num_envs, vectorization_mode="sync", **kwargs)
    synced = _vector_rate(sync, scale.sync_calls, scale.repeats)
    sync.close()
    del sync
    gc.collect()  # its 4,096 environments' objects would slow every later collection of the timed runs
    native = gymnasium.make_vec(env_id, num_envs=scale.num_envs, vectorization_mode="vector_entry_point", **kwargs)
    vector = _vector_rate(native, scale.vector_calls, scale.repeats)
    bare = _bare_rate(mdp, single.unwrapped.horizon, scale.bare_steps, scale.repeats)
    _row("pyRDDLGym RDDLEnv.step", pyrddlgym, {})
    _row("fmdp single env (gymnasium.make)", one, {"pyRDDLGym": pyrddlgym})
    _row(f"Gymnasium SyncVectorEnv of it, N = {scale.num_envs}", synced, {"pyRDDLGym": pyrddlgym, "single": one})
    _row(f"fmdp vector env, N = {scale.num_envs}", vector, {"pyRDDLGym": pyrddlgym, "single": one, "sync": synced})
    _row("bare compiled step (the ceiling)", bare, {"pyRDDLGym": pyrddlgym, "vector": vector})


def env(quick: bool = False) -> int:
    """Print the table (module docstring); ``quick`` measures shorter runs, once."""
    import platform

    import gymnasium

    from fmdp.env.registration import register_envs

    register_envs()  # the plugins' ids (the game's)
    scale = QUICK if quick else FULL
    print(
        f"fmdp bench env — {time.strftime('%Y-%m-%d')}, {platform.processor() or platform.machine()}, one core; "
        f"environment steps per second under uniform random actions (best of {scale.repeats})",
        flush=True,
    )
    for name in PROBLEMS:
        spec = f"rddl:{name}"
        _measure(name, GENERIC, {"domain": spec}, scale, spec)
    if GAME in gymnasium.registry:
        _measure(f"deictic game ({GAME})", GAME, {}, scale, None)
    return 0
