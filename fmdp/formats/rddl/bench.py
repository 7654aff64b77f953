"""``fmdp bench rddl``: importing RDDL problems, and fmdp's compiled step against pyRDDLGym's simulator.

For each instance: the import time (pyRDDLGym's parse and fmdp's grounding and exact evaluation,
median of in-process repeats after a first one that builds the parser), then steps per second of
fmdp's compiled world step (:func:`fmdp.compile.codegen.random_rollout`: uniformly drawn joint
actions, resets at terminal states and the horizon), of fmdp's Gymnasium environment (reward and
ψ mask included) and of pyRDDLGym's ``RDDLEnv.step`` (reward included) on the same joint actions.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from fmdp.cli.benchmarks import median_seconds, print_row

__all__ = ["rddl", "INSTANCES"]

INSTANCES = ("SysAdmin_MDP_ippc2011/1", "Elevators_MDP_ippc2011/1", "Traffic_MDP_ippc2014/1", "Wildfire_MDP_ippc2014/1",
             "TriangleTireworld_MDP_ippc2014/1", "AcademicAdvising_ippc2018/1", "RedFinnedBlueEye_ippc2018/1", "Manufacturer_ippc2018/1")


def _pyrddlgym_rate(problem, grounding, labels: list[str], steps: int, seed: int) -> float:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from pyRDDLGym.core.env import RDDLEnv

        env = RDDLEnv(problem.domain_path, problem.instance_path)
    rng = np.random.default_rng(seed)
    actions = [grounding.action(labels[i]) for i in rng.integers(0, len(labels), steps)]
    env.reset(seed=seed)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def _environment_rate(mdp, steps: int, seed: int) -> float:
    from fmdp.env.environment import FactoredMDPEnv

    env = FactoredMDPEnv(mdp)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    for _ in range(steps):
        allowed = np.flatnonzero(env.action_mask())
        _, _, terminated, truncated, _ = env.step(int(rng.choice(allowed)))
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def rddl(quick: bool = False) -> int:
    """Print import times and step rates of :data:`INSTANCES`."""
    from fmdp.compile.codegen import random_rollout
    from fmdp.compile.jit import FastRandom
    from fmdp.formats.rddl import import_rddl, load_rddl

    repeats, rollout, sim_steps, env_steps = (1, 200_000, 300, 2_000) if quick else (3, 2_000_000, 2_000, 10_000)
    print(f"fmdp bench rddl — {len(INSTANCES)} instances of rddlrepository, one core; steps per second under uniformly drawn joint actions")
    start = time.perf_counter()
    load_rddl(f"rddl:{INSTANCES[0]}")
    print_row(f"first import in a process ({INSTANCES[0]}, pyRDDLGym's parser built)", f"{time.perf_counter() - start:.2f} s")
    ratios = []
    for name in INSTANCES:
        spec = f"rddl:{name}"
        t_import = median_seconds(lambda: load_rddl(spec), repeats)
        mdp, problem, grounding = import_rddl(spec)
        largest = max(c.table.size for net in mdp.networks.values() for c in net.cpds.values())
        print(f"  {name}: {len(mdp.space)} features, {len(mdp.actions)} joint actions, largest CPD {largest:,} entries")
        print_row("    import (parse, ground, evaluate every CPF exactly)", f"{t_import:.2f} s")
        sim_rate = _pyrddlgym_rate(problem, grounding, list(mdp.actions), sim_steps, seed=1)
        env_rate = _environment_rate(mdp, env_steps, seed=1)
        if len(mdp.compiled) == 1:
            fast = FastRandom(np.random.default_rng(0))
            random_rollout(mdp, 1000, fast, mdp.horizon or 1000)  # compile (cached on disk)
            t_roll = median_seconds(lambda: random_rollout(mdp, rollout, fast, mdp.horizon or 1_000_000), repeats)
            fmdp_rate = rollout / t_roll
            ratios.append(fmdp_rate / sim_rate)
            print_row("    fmdp compiled step (fmdp.compile.codegen.random_rollout)", f"{fmdp_rate:,.0f} /s", f"{fmdp_rate / sim_rate:,.0f}x pyRDDLGym (target >= 100x)")
        else:
            print_row("    fmdp compiled step", "not compiled", "(the joint actions' tables do not merge into one model)")
        print_row("    fmdp Gymnasium environment step (reward, ψ mask)", f"{env_rate:,.0f} /s", f"{env_rate / sim_rate:,.1f}x pyRDDLGym")
        print_row("    pyRDDLGym RDDLEnv.step (reward included)", f"{sim_rate:,.0f} /s")
    if ratios:
        print_row("compiled step / pyRDDLGym step, smallest over the instances", f"{min(ratios):,.0f}x", "(target >= 100x)")
    return 0
