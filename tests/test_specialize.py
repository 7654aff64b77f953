"""Loops specialized to their kernels (fmdp.compile.specialize): right kernels, and numba's disk cache
found by a new process (the agents' world episode compiled 15 s per process and reading before)."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from helpers import ROOT


MODULE = """
import numba
from fmdp.compile.specialize import specialized

@numba.njit(cache=True)
def inc(x):
    return x + 1

@numba.njit(cache=True)
def dec(x):
    return x - 1

def make(sign):
    @numba.njit(cache=True)
    def by(x):
        return x + sign
    return by

def loop(n):
    t = 0
    for _ in range(n):
        t = step(t)
    return t
"""


def _run(folder: Path, code: str) -> str:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(folder / "cache"), "PYTHONPATH": f"{folder}{os.pathsep}{ROOT}"}
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_each_choice_of_kernels_is_its_own_function_and_a_new_process_loads_it_from_disk(tmp_path):
    (tmp_path / "loops.py").write_text(MODULE)
    code = """
        import loops
        up, down = loops.specialized(loops.loop, step=loops.inc), loops.specialized(loops.loop, step=loops.dec)
        plus, minus = loops.specialized(loops.loop, step=loops.make(2)), loops.specialized(loops.loop, step=loops.make(-2))
        print(up(10), down(10), plus(10), minus(10), sum(f.stats.cache_hits.total() for f in (up, down, plus, minus)),
              up is loops.specialized(loops.loop, step=loops.inc))
    """
    assert _run(tmp_path, code) == "10 -10 20 -20 0 True"  # two closures of one factory are two kernels
    assert _run(tmp_path, code) == "10 -10 20 -20 4 True"  # every specialization from the disk cache


def test_a_template_that_does_not_call_the_name_is_refused():
    from fmdp.compile.specialize import specialized

    def loop(n):
        return n

    with pytest.raises(TypeError, match="calls no global named step"):
        specialized(loop, step=len)


def test_the_agents_world_episode_comes_from_the_disk_cache_in_a_new_process():
    code = """
        from domains.deictic_game.settings import agent_config, game_kernels
        from inference.agents import _world_episode, run_if
        kernels = game_kernels()
        config = agent_config(episodes=2, nlearn=0)
        run_if(kernels, config, 0)
        episode = _world_episode(kernels.world_step, *kernels.posterior(config).schema.kernels)
        print(episode.stats.cache_hits.total(), episode.stats.cache_misses.total())
    """
    _run_default = lambda: subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, cwd=ROOT, timeout=600
    )
    first = _run_default()  # compiles once if the cache is cold
    assert first.returncode == 0, first.stderr
    again = _run_default()
    assert again.returncode == 0 and again.stdout.split() == ["1", "0"], (again.stdout, again.stderr)
