"""``fmdp bench kernel``: the compiled face against pgmpy, loading, and table memory; ``fmdp bench
spudd`` and ``fmdp bench rddl``: the IPPC files and RDDL problems.

Figures are medians over repeats, measured in this process on one core (numpy is single
threaded for these operations).  pgmpy is measured in the same run on the same 2-TBNs.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from fmdp.formats.catalog import load, make

__all__ = ["kernel", "spudd", "rddl", "median_seconds", "print_row", "pyrddlgym_rate"]

# The IPPC 2011 SPUDD files vendored with the repository (tests/data/spudd/README.md: provenance
# and licences); FMDP_SPUDD_DATA may point ``fmdp bench spudd`` at another copy.
VENDORED_SPUDD = Path(__file__).resolve().parents[2] / "tests" / "data" / "spudd"


def median_seconds(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``fn()`` over ``repeats`` calls (after one warm-up call)."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def print_row(label: str, value: str, note: str = "", width: int = 62) -> None:
    """One figure of a benchmark: label, value, and the target or ratio it is read against."""
    print(f"  {label:<{width}} {value:>16}  {note}")


def _big_table_domain(folder: Path, how: str) -> Path:
    """A domain whose largest CPD has 10^6 entries: x' | y1..y5, all with 10 states."""
    states = ", ".join(f'"{k}"' for k in range(10))
    lines = [f'[[variables]]\nname = "{v}"\nstates = [{states}]\n' for v in ("x", "y1", "y2", "y3", "y4", "y5")]
    lines.append('[[actions]]\nname = "a"\n')
    lines += [f'[[cpds]]\nchild = "y{i}"\nparents = ["y{i}"]\nmechanism = "copy"\n' for i in range(1, 6)]
    big = 'child = "x"\nparents = ["y1", "y2", "y3", "y4", "y5"]\n'
    table = np.random.default_rng(0).dirichlet(np.ones(10), size=(10,) * 5)
    if how == "npy":
        np.save(folder / "x.npy", table)
        big += 'table_file = "x.npy"\n'
    elif how == "toml":
        big += "table = " + repr(table.tolist()) + "\n"
    else:
        big += 'mechanism = "uniform"\n'
    lines.append("[[cpds]]\n" + big)
    path = folder / f"big_{how}.toml"
    path.write_text("\n".join(lines))
    return path


def kernel(quick: bool = False) -> int:
    """Print the kernel's figures: eq. 2 and sampling throughput vs pgmpy, loading, bytes."""
    repeats = 3 if quick else 7
    batch = 100_000 if quick else 400_000
    mdp = make("sysadmin", n=10)
    m = len(mdp.space)
    rng = np.random.default_rng(0)
    states = rng.integers(0, 2, size=(batch, m))
    actions = rng.integers(0, len(mdp.actions), size=batch)
    next_states = mdp.sample_batch(states, actions, rng)

    print(f"fmdp bench kernel — SysAdmin n = 10 ({mdp.space.size} states, {len(mdp.actions)} actions), batch {batch:,}, one core")
    t_prob = median_seconds(lambda: mdp.probability_batch(next_states=next_states, states=states, actions=actions), repeats)
    t_logp = median_seconds(lambda: mdp.log_probability_batch(next_states=next_states, states=states, actions=actions), repeats)
    t_one = median_seconds(lambda: mdp.probability_batch(next_states=next_states, states=states, actions=0), repeats)
    t_samp = median_seconds(lambda: mdp.sample_batch(states, actions, rng), repeats)
    t_single = median_seconds(lambda: mdp.probability(next_state=next_states[0], state=states[0], action=0), 200)
    prob_rate, samp_rate = batch / t_prob, batch / t_samp
    print_row("exact P(s'|s,a), batched, mixed actions", f"{prob_rate:,.0f} /s", "(target >= 5,000,000)")
    print_row("exact log P(s'|s,a), batched, mixed actions", f"{batch / t_logp:,.0f} /s")
    print_row("exact P(s'|s,a), batched, one action", f"{batch / t_one:,.0f} /s")
    from fmdp.compile.jit import probability_batch as compiled_probability_batch

    compiled_probability_batch(mdp, next_states[:10], states[:10], actions[:10])  # compile (cached on disk)
    t_jit = median_seconds(lambda: compiled_probability_batch(mdp, next_states, states, actions), repeats)
    print_row("exact P(s'|s,a), batched, mixed actions, table-driven loop (fmdp.compile.jit)", f"{batch / t_jit:,.0f} /s")
    from fmdp.compile.codegen import probability_batch as generated_probability_batch

    generated_probability_batch(mdp, next_states[:10], states[:10], actions[:10])  # generate and compile (cached on disk)
    t_gen = median_seconds(lambda: generated_probability_batch(mdp, next_states, states, actions), repeats)
    print_row(
        "exact P(s'|s,a), batched, mixed actions, generated loop (fmdp.compile.codegen)",
        f"{batch / t_gen:,.0f} /s",
        f"(target >= 30,000,000; {t_prob / t_gen:.1f}x numpy)",
    )
    print_row("samples s' ~ P(.|s,a), batched, mixed actions", f"{samp_rate:,.0f} /s", "(target >= 1,000,000)")
    print_row("exact P(s'|s,a), one call per transition", f"{1 / t_single:,.0f} /s")

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        from pgmpy.inference import VariableElimination
        from pgmpy.sampling import BayesianModelSampling
    model = mdp.to_pgmpy("noop")
    ve = VariableElimination(model)
    targets = [f"{v.name}_tp1" for v in mdp.space]
    evidence = {f"{v.name}_t": v.states[int(x)] for v, x in zip(mdp.space, states[0])}
    wanted = {f"{v.name}_tp1": v.states[int(x)] for v, x in zip(mdp.space, next_states[0])}

    def ve_probability() -> float:
        return ve.query(targets, evidence=evidence, show_progress=False).get_value(**wanted)

    assert abs(ve_probability() - mdp.probability(next_state=next_states[0], state=states[0], action="noop")) < 1e-12
    t_ve = median_seconds(ve_probability, 5 if quick else 20)
    sampler = BayesianModelSampling(model)
    t_fs1 = median_seconds(lambda: sampler.forward_sample(size=1, show_progress=False, seed=1), 5 if quick else 20)
    n_fs = 10_000
    t_fsn = median_seconds(lambda: sampler.forward_sample(size=n_fs, show_progress=False, seed=1), 3)
    print_row("pgmpy VariableElimination, one query per transition", f"{1 / t_ve:,.0f} /s", f"compiled/pgmpy = {prob_rate * t_ve:,.0f}x")
    print_row("pgmpy forward_sample(size=1), per call", f"{1 / t_fs1:,.0f} /s", f"compiled/pgmpy = {samp_rate * t_fs1:,.0f}x")
    print_row(
        f"pgmpy forward_sample(size={n_fs:,}), batched", f"{n_fs / t_fsn:,.0f} /s", f"compiled/pgmpy = {samp_rate * t_fsn / n_fs:,.1f}x"
    )

    print("loading and compiling a domain whose largest table has 10^6 entries (in-process)")
    with tempfile.TemporaryDirectory() as tmp:
        for how, label in (("npy", "table_file (.npy)"), ("mechanism", "mechanism"), ("toml", "inline TOML table (20 MB of text)")):
            path = _big_table_domain(Path(tmp), how)
            runs = 1 if how == "toml" else repeats
            t = median_seconds(lambda: load(path).compiled, runs)
            big = load(path)
            print_row(f"load + compile, {label}", f"{t:.3f} s", "(target < 2 s)" if how != "toml" else "(tomllib parsing dominates)")
        print_row("compiled table bytes of that domain", f"{big.table_bytes():,} B")
    print_row("compiled table bytes, SysAdmin n = 10 (shared CPDs once)", f"{mdp.table_bytes():,} B", f"{mdp.unique_cpds()} unique CPDs")
    return 0


def spudd(quick: bool = False) -> int:
    """Parse/compile the largest IPPC file, solve sysadmin, and V*(s0) of every instance that fits."""
    import os

    from fmdp.solve.exact import MAX_STATES, solve

    folder = Path(os.environ.get("FMDP_SPUDD_DATA", VENDORED_SPUDD))
    ippc = folder / "ippc2011"
    if not ippc.exists():
        print(
            f"fmdp bench spudd: no SPUDD files in {folder}/ippc2011 (the repository's tests/data/spudd, or set FMDP_SPUDD_DATA)",
            file=sys.stderr,
        )
        return 2
    print(f"fmdp bench spudd — files in {folder}, one core")
    life = ippc / "game_of_life_inst_mdp__1.spudd"
    t = median_seconds(lambda: load(life).compiled, 1 if quick else 3)
    print_row(f"parse + compile {life.name} ({life.stat().st_size / 1e6:.1f} MB)", f"{t:.2f} s", "(target < 2 s)")
    sysadmin = load(ippc / "sysadmin_inst_mdp__1.spudd")
    start = time.perf_counter()
    solve(sysadmin, fixed_action="noop")
    print_row(
        "fmdp solve sysadmin_inst_mdp__1 (1024 states, 11 actions, horizon 40)", f"{time.perf_counter() - start:.2f} s", "(target < 5 s)"
    )
    print(f"  {'instance':34} {'states':>14} {'V*(s0)':>12} {'random':>12} {'noop':>12} {'first action':>28} {'time':>8}")
    for path in sorted(ippc.glob("*.spudd")):
        mdp = load(path)
        if mdp.space.size > MAX_STATES:
            print(
                f"  {path.stem:34} {mdp.space.size:>14,}  not solved: |S| past {MAX_STATES:,} (V alone would need {mdp.space.size * 8 / 2**30:.0f} GiB)"
            )
            continue
        start = time.perf_counter()
        sol = solve(mdp, fixed_action="noop" if "noop" in mdp.actions else None)
        noop = f"{sol.fixed_value:12.4f}" if sol.fixed_value is not None else f"{'-':>12}"
        print(
            f"  {path.stem:34} {mdp.space.size:>14,} {sol.value:12.4f} {sol.random_value:12.4f} {noop} {sol.first_action:>28} {time.perf_counter() - start:7.1f}s"
        )
    return 0


RDDL_INSTANCES = (
    "SysAdmin_MDP_ippc2011/1",
    "Elevators_MDP_ippc2011/1",
    "Traffic_MDP_ippc2014/1",
    "Wildfire_MDP_ippc2014/1",
    "TriangleTireworld_MDP_ippc2014/1",
    "AcademicAdvising_ippc2018/1",
    "RedFinnedBlueEye_ippc2018/1",
    "Manufacturer_ippc2018/1",
)


def pyrddlgym_rate(problem, grounding, labels: list[str], steps: int, seed: int) -> float:
    """Steps per second of pyRDDLGym's ``RDDLEnv.step`` under ``steps`` uniformly drawn joint actions (resets at episode ends)."""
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
    """Importing RDDL problems, and fmdp's compiled step against pyRDDLGym's simulator.

    For each of :data:`RDDL_INSTANCES`: the import time (pyRDDLGym's parse and fmdp's grounding and
    exact evaluation, median of in-process repeats after a first one that builds the parser), then
    steps per second of fmdp's compiled world step (:func:`fmdp.compile.codegen.random_rollout`:
    uniformly drawn joint actions, resets at terminal states and the horizon), of fmdp's Gymnasium
    environment (reward and ψ mask included) and of pyRDDLGym's ``RDDLEnv.step`` (reward
    included) on the same joint actions."""
    from fmdp.compile.codegen import random_rollout
    from fmdp.compile.jit import FastRandom
    from fmdp.formats.rddl import import_rddl, load_rddl

    repeats, rollout, sim_steps, env_steps = (1, 200_000, 300, 2_000) if quick else (3, 2_000_000, 2_000, 10_000)
    print(
        f"fmdp bench rddl — {len(RDDL_INSTANCES)} instances of rddlrepository, one core; steps per second under uniformly drawn joint actions"
    )
    start = time.perf_counter()
    load_rddl(f"rddl:{RDDL_INSTANCES[0]}")
    print_row(f"first import in a process ({RDDL_INSTANCES[0]}, pyRDDLGym's parser built)", f"{time.perf_counter() - start:.2f} s")
    ratios = []
    for name in RDDL_INSTANCES:
        spec = f"rddl:{name}"
        t_import = median_seconds(lambda: load_rddl(spec), repeats)
        mdp, problem, grounding = import_rddl(spec)
        largest = max(c.table.size for net in mdp.networks.values() for c in net.cpds.values())
        print(f"  {name}: {len(mdp.space)} features, {len(mdp.actions)} joint actions, largest CPD {largest:,} entries")
        print_row("    import (parse, ground, evaluate every CPF exactly)", f"{t_import:.2f} s")
        sim_rate = pyrddlgym_rate(problem, grounding, list(mdp.actions), sim_steps, seed=1)
        env_rate = _environment_rate(mdp, env_steps, seed=1)
        if len(mdp.compiled) == 1:
            fast = FastRandom(np.random.default_rng(0))
            random_rollout(mdp, 1000, fast, mdp.horizon or 1000)  # compile (cached on disk)
            t_roll = median_seconds(lambda: random_rollout(mdp, rollout, fast, mdp.horizon or 1_000_000), repeats)
            fmdp_rate = rollout / t_roll
            ratios.append(fmdp_rate / sim_rate)
            print_row(
                "    fmdp compiled step (fmdp.compile.codegen.random_rollout)",
                f"{fmdp_rate:,.0f} /s",
                f"{fmdp_rate / sim_rate:,.0f}x pyRDDLGym (target >= 100x)",
            )
        else:
            print_row("    fmdp compiled step", "not compiled", "(the joint actions' tables do not merge into one model)")
        print_row("    fmdp Gymnasium environment step (reward, ψ mask)", f"{env_rate:,.0f} /s", f"{env_rate / sim_rate:,.1f}x pyRDDLGym")
        print_row("    pyRDDLGym RDDLEnv.step (reward included)", f"{sim_rate:,.0f} /s")
    if ratios:
        print_row("compiled step / pyRDDLGym step, smallest over the instances", f"{min(ratios):,.0f}x", "(target >= 100x)")
    return 0
