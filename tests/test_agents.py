"""DOS, IF and IFgreedy: the learning schedule, instructions, DOS's frozen Q, and the runner."""

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from domains.deictic_game.agents import AgentConfig, GameKernels, _game_episode, _game_phase, run_dos, run_if
from fmdp.jit import FastRandom


@pytest.fixture(scope="module")
def kernels():
    return GameKernels()


def one_step(kernels, q, identified, alpha=0.2):
    """One IF step from the start (the agent at the door, where nothing can catch it): weights
    never reach an impossible threshold, so only the given identification drives the schedule."""
    confirmed = identified.copy()
    log_w = np.full((2, 8), -np.log(8))
    stats = np.zeros(2)
    order = np.arange(8)
    _game_episode(q, order, identified.copy(), np.full(2, -1), confirmed, np.zeros(2, dtype=np.int64), log_w,
                  True, True, False, False, alpha, kernels.gamma, 0.1, 0.01, 2.0, 1, FastRandom(np.random.default_rng(0)).state,
                  8, kernels.option_strides, kernels.world_flat.n_features, kernels.world_flat.n_columns, kernels.option_flat.n_columns,
                  kernels.world_flat.arrays, kernels.world_episodes.arrays, kernels.world_rewards.arrays,
                  kernels.option_flat.probability_arrays, kernels.delayer_mask, kernels.retriever_mask, stats)
    assert stats[1] == 1 and stats[0] == 0.0
    return q


@pytest.mark.parametrize("identified,rate", [((-1, -1), 0.0), ((3, -1), 0.1), ((3, 5), 0.2)])
def test_if_learning_rate_schedule(kernels, identified, rate):
    """No Q update before the delayer is identified, α/2 until the retriever is, α after.
    With every Q value 1 and reward 0 the one updated entry becomes 1 + rate (γ − 1)."""
    q = np.ones((kernels.option.space.size, 4), dtype=np.float32)
    one_step(kernels, q, np.array(identified, dtype=np.int64))
    changed = np.argwhere(q != 1.0)
    if rate == 0.0:
        assert len(changed) == 0
    else:
        assert len(changed) == 1
        assert q[tuple(changed[0])] == pytest.approx(1 + rate * (kernels.gamma - 1), abs=1e-6)


def test_instructed_episodes_bind_the_true_roles_from_the_first_step(kernels):
    config = AgentConfig(episodes=40, nlearn=0, instruction_prob=1.0, greedy_every=10**6)
    out = _game_phase(kernels, config, kernels.new_q(), np.random.default_rng(0), FastRandom(np.random.default_rng(1)),
                      learn=True, schedule=True, instruct=True, greedy_every=None)
    assert out["instructed"].all()
    for pointer in ("delayer", "retriever"):
        assert (out[f"{pointer}_how"] == 2).all() and out[f"{pointer}_correct"].all()
        assert (out[f"{pointer}_updates"] == 0).all()  # identified before any weight update


def test_dos_makes_no_q_update_in_the_game_world(kernels):
    q = np.random.default_rng(0).random((kernels.option.space.size, 4)).astype(np.float32)
    before = q.copy()
    config = AgentConfig(episodes=20, nlearn=0)
    _game_phase(kernels, config, q, np.random.default_rng(1), FastRandom(np.random.default_rng(2)),
                learn=False, schedule=False, instruct=False, greedy_every=None)
    np.testing.assert_array_equal(q, before)


def test_ifgreedy_episodes_are_marked_and_never_instructed(kernels):
    out = run_if(kernels, AgentConfig(episodes=50, nlearn=0, instruction_prob=1.0, greedy_every=5), 3)
    assert out["greedy"].sum() == 10 and not (out["greedy"] & out["instructed"]).any()
    assert out["instructed"][~out["greedy"]].all()


def test_runs_are_deterministic_given_the_seed(kernels):
    config = AgentConfig(episodes=30, nlearn=200)
    a, b = run_dos(kernels, config, 7), run_dos(kernels, config, 7)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])


def test_delayer_is_identified_in_fewer_updates_than_the_retriever(kernels):
    from domains.deictic_game.figure2 import identification_updates

    runs = [run_if(kernels, AgentConfig(episodes=200, nlearn=0, instruction_prob=0.0), seed) for seed in range(3)]
    delayer = np.nanmean(identification_updates(runs, "delayer"))
    retriever = np.nanmean(identification_updates(runs, "retriever"))
    assert delayer < retriever


def reproduce(out, *extra):
    return [sys.executable, "-m", "fmdp", "reproduce", "figure2", "--runs", "2", "--episodes", "30", "--nlearn", "300", "--out", str(out), *extra]


def run_files(out):
    return {p.name: dict(np.load(p)) for p in sorted((Path(out) / "runs").glob("*.npz"))}


def test_results_do_not_depend_on_the_number_of_workers(tmp_path):
    for workers in (1, 2):
        done = subprocess.run(reproduce(tmp_path / f"w{workers}", "--workers", str(workers)), capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
    one, two = run_files(tmp_path / "w1"), run_files(tmp_path / "w2")
    assert one.keys() == two.keys() and len(one) == 4
    for name in one:
        for key in one[name]:
            np.testing.assert_array_equal(one[name][key], two[name][key])
    for png in ("figure2a.png", "figure2b.png", "figure2c.png", "figure2.png"):
        assert (tmp_path / "w1" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((tmp_path / "w1" / "summary.json").read_text())
    assert summary["runs"] == 2 and "delayer" in summary


def test_an_interrupted_reproduction_resumes(tmp_path):
    out = tmp_path / "resume"
    command = reproduce(out, "--workers", "1", "--episodes", "60", "--nlearn", "20000")  # ~3 s a DOS run: time to kill between runs
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    runs = out / "runs"
    deadline = time.time() + 120
    while time.time() < deadline and not (runs.exists() and any(runs.glob("*-000.npz"))):
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    finished = {p.name: p.stat().st_mtime_ns for p in runs.glob("*.npz") if not p.name.endswith(".partial.npz")}
    assert finished, "the first run should have finished before the kill"
    done = subprocess.run(command, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert f"{len(finished)} runs already done" in done.stderr
    for name, mtime in finished.items():
        assert (runs / name).stat().st_mtime_ns == mtime  # kept, not recomputed
    fresh = tmp_path / "fresh"
    assert subprocess.run(reproduce(fresh, "--workers", "2", "--episodes", "60", "--nlearn", "20000"), capture_output=True).returncode == 0
    a, b = run_files(out), run_files(fresh)
    for name in b:
        for key in b[name]:
            np.testing.assert_array_equal(a[name][key], b[name][key])


def test_changed_settings_in_the_same_folder_are_refused(tmp_path):
    out = tmp_path / "x"
    assert subprocess.run(reproduce(out), capture_output=True).returncode == 0
    again = subprocess.run(reproduce(out)[:-2] + ["--episodes", "31", "--out", str(out)], capture_output=True, text=True)
    assert again.returncode == 2 and "different episodes" in again.stderr and "Traceback" not in again.stderr


def test_bad_arguments(tmp_path):
    bad = subprocess.run([sys.executable, "-m", "fmdp", "reproduce", "figure2", "--runs", "0", "--out", str(tmp_path)], capture_output=True, text=True)
    assert bad.returncode == 2 and "--runs" in bad.stderr and "Traceback" not in bad.stderr
    bad = subprocess.run([sys.executable, "-m", "fmdp", "reproduce", "figure3"], capture_output=True, text=True)
    assert bad.returncode == 2 and "did you mean 'figure2'?" in bad.stderr


def test_compiled_weight_update_is_eq3_of_the_library(kernels):
    """The agents' compiled eq. 3 equals inference's ProjectedLikelihood + eq3_log_update, on
    observed (relabelled) states, for both pointers, the retriever conditioned on a delayer."""
    from domains.deictic_game.agents import _weights_step
    from domains.deictic_game.env import role_permutation
    from inference import ProjectedLikelihood, eq3_log_update

    world = kernels.world
    schema = world.schemas["fetch"]
    likelihoods = [ProjectedLikelihood(schema, c) for c in schema.components]
    names = world.space.names
    xs = np.array([names.index(f"x{k}") for k in range(1, 9)])
    ys = np.array([names.index(f"y{k}") for k in range(1, 9)])
    rng = np.random.default_rng(5)
    mw, mo = kernels.world_flat.n_features, len(kernels.option_strides)
    checked = 0
    for trial in range(40):
        order = role_permutation(8, *rng.choice(8, size=2, replace=False))
        s = world.sample_initial(rng)
        s[names.index("ax")], s[names.index("ay")] = rng.integers(0, 10), rng.integers(0, 10)
        s[names.index("has")] = trial % 2
        a = int(rng.integers(4))
        s_next = world.sample(s, a, rng)

        def observe(v):
            out = v.copy()
            out[xs], out[ys] = v[xs[order]], v[ys[order]]
            return out

        xw = np.zeros(kernels.world_flat.n_columns, dtype=np.int64)
        xw[:mw], xw[mw : 2 * mw] = s, s_next
        d = int(rng.integers(8))
        for pointer, mask in ((0, kernels.delayer_mask), (1, kernels.retriever_mask)):
            log_w = np.log(rng.dirichlet(np.ones(8), size=2))
            expected = log_w[pointer].copy()
            context = None if pointer == 0 else np.array([[d]])
            p = likelihoods[pointer](observe(s)[None], np.array([a]), observe(s_next)[None], context)[0]
            expected = eq3_log_update(expected, p, 0.01)
            xo = np.zeros(kernels.option_flat.n_columns, dtype=np.int64)
            _weights_step(pointer, xw, mw, order, d, 0, 8, a, xo, mo, mask, kernels.option_flat.probability_arrays, log_w, 0.01)
            np.testing.assert_allclose(log_w[pointer], expected, atol=1e-12)
            checked += 1
    assert checked == 80
