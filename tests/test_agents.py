"""DOS, IF and IFgreedy (inference.agents) in the deictic game: the learning schedule, instructions, DOS's frozen Q, and the runner."""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from helpers import assert_resumes, assert_same_runs, interrupt_when_saved, live_processes, run_files, run_fmdp, wait_until
from domains.deictic_game.settings import agent_config, game_kernels
from inference.agents import TransitionBuffer, _world_episode, _world_phase, relabelling, run_dos, run_if
from fmdp.compile.jit import FastRandom


@pytest.fixture(scope="module")
def kernels():
    return game_kernels()


def one_step(kernels, q, identified, alpha=0.2):
    """One IF step from the start (the agent at the door, where nothing can catch it), with the
    pointers identified as given (-1: not yet): only that identification drives the schedule."""
    compiled = kernels.posterior(agent_config())
    state = compiled.new_state()
    state.identified[:] = identified
    stats = np.zeros(3)  # return, steps, told
    truth = np.array([0, 1])
    buffer = TransitionBuffer(kernels.world_flat.n_features, 0)
    _world_episode(kernels.world_step, *compiled.schema.kernels)(
        *kernels.trigger(None),
        False,
        *kernels.watch(compiled, None),
        buffer.rows,
        buffer.actions,
        buffer.counter,
        q,
        np.arange(len(kernels.world.space)),
        truth,
        np.zeros(2, dtype=np.int64),
        np.full(2, -1),
        kernels.ranks(compiled),
        kernels.lift,
        True,
        True,
        False,
        alpha,
        kernels.option.discount,
        0.1,
        1,
        FastRandom(np.random.default_rng(0)).state,
        kernels.option_strides,
        kernels.world_flat.n_features,
        kernels.world_flat.n_columns,
        kernels.world_flat.arrays,
        kernels.world_episodes.arrays,
        kernels.world_rewards.arrays,
        state.arrays,
        compiled.schema.arrays,
        compiled.settings,
        stats,
    )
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
        assert q[tuple(changed[0])] == pytest.approx(1 + rate * (kernels.option.discount - 1), abs=1e-6)


def test_instructed_episodes_bind_the_true_roles_from_the_first_step(kernels):
    config = agent_config(episodes=40, nlearn=0, instruction_prob=1.0, greedy_every=10**6)
    out = _world_phase(
        kernels,
        config,
        40,
        kernels.new_q(),
        np.random.default_rng(0),
        FastRandom(np.random.default_rng(1)),
        learn=True,
        schedule=True,
        instruct=True,
    )
    assert out["instructed"].all()
    for pointer in ("delayer", "retriever"):
        assert (out[f"{pointer}_how"] == 2).all() and out[f"{pointer}_correct"].all()
        assert (out[f"{pointer}_block_updates"] == 0).all()  # no weight update at all


def test_dos_makes_no_q_update_in_the_game_world(kernels):
    q = np.random.default_rng(0).random((kernels.option.space.size, 4)).astype(np.float32)
    before = q.copy()
    config = agent_config(episodes=20, nlearn=0)
    _world_phase(
        kernels, config, 20, q, np.random.default_rng(1), FastRandom(np.random.default_rng(2)), learn=False, schedule=False, instruct=False
    )
    np.testing.assert_array_equal(q, before)


def test_ifgreedy_evaluations_start_uninstructed_and_unidentified_in_every_block_position(kernels):
    """Every IF episode instructed (its own posterior never updates): each evaluation episode, after
    IF episodes 3, 6, 9, ... (every place in the block of 10), still updates its weights from the
    prior — nothing carried in — and is never told."""
    out = run_if(kernels, agent_config(episodes=60, nlearn=0, instruction_prob=1.0, greedy_every=3), 3)
    assert out["instructed"].all() and (out["delayer_block_updates"] == 0).all()
    assert list(out["greedy_at"]) == list(range(3, 61, 3)) and {int(a) % 10 for a in out["greedy_at"]} == set(range(10))
    assert len(out["greedy_returns"]) == len(out["greedy_steps"]) == 20 and len(out["returns"]) == 60  # recorded apart
    assert (out["greedy_updates"][:, 0] > 0).all() and not out["greedy_told"].any()


def test_ifgreedy_evaluations_leave_if_unchanged(kernels):
    """IF's own episodes, blocks and Q are the same with or without the evaluation episodes."""
    config = agent_config(episodes=80, nlearn=0, instruction_prob=0.1)
    q_with, q_without = kernels.new_q(), kernels.new_q()
    with_evaluations = run_if(kernels, dataclasses.replace(config, greedy_every=4), 7, q=q_with)
    without = run_if(kernels, dataclasses.replace(config, greedy_every=10**6), 7, q=q_without)
    assert len(with_evaluations["greedy_returns"]) == 20 and len(without["greedy_returns"]) == 0
    np.testing.assert_array_equal(q_with, q_without)
    for key in without:
        if not key.startswith("greedy"):
            np.testing.assert_array_equal(with_evaluations[key], without[key], err_msg=key)


def _block_steps(out: dict, block: int) -> np.ndarray:
    """Cumulative steps of a block's episodes (the weights' updates while a pointer is unknown and untold)."""
    length = int(out["role_block"])
    return np.cumsum(out["steps"][block * length : (block + 1) * length])


def test_the_episode_count_runs_to_the_end_of_the_identifying_episode(kernels):
    """Uninstructed, a pointer is weighed every step from its block's start, so its count u lies in
    its identifying episode k (steps before k < u <= steps through k), and the episode-granularity
    count is the steps through k."""
    out = run_if(kernels, agent_config(episodes=120, nlearn=0, instruction_prob=0.0), 4)
    checked = 0
    for pointer in ("delayer", "retriever"):
        for b in np.flatnonzero((out[f"{pointer}_how"] == 0) | (out[f"{pointer}_how"] == 1)):
            steps, u = _block_steps(out, b), out[f"{pointer}_updates"][b]
            k = int(np.searchsorted(steps, u))
            assert out[f"{pointer}_through_episode"][b] == steps[k] and (k == 0 or steps[k - 1] < u)
            checked += 1
        assert (out[f"{pointer}_through_episode"][out[f"{pointer}_how"] < 0] == -1).all()
    assert checked >= 12


@pytest.mark.parametrize("scope", ["block", "episode"])
def test_a_told_block_records_the_updates_made_before_the_instruction(kernels, scope):
    """Told in every 5th episode: a pointer still unknown then has been weighed at every step of
    the block's first four episodes, and that is its count censored at the instruction; under the
    block scope no update comes after it."""
    from inference.run_statistics import censored_matrix

    out = run_if(kernels, agent_config(episodes=200, nlearn=0, instruction_every=5, instruction_scope=scope), 5)
    told_blocks = 0
    for pointer in ("delayer", "retriever"):
        told = out[f"{pointer}_told_after"]
        for b in np.flatnonzero(told >= 0):
            assert told[b] == _block_steps(out, b)[3]
            if scope == "block":
                assert out[f"{pointer}_block_updates"][b] == told[b] and out[f"{pointer}_how"][b] == 2
            told_blocks += 1
        censored = censored_matrix([out], pointer)[0]
        how = out[f"{pointer}_how"]
        np.testing.assert_array_equal(censored[how == 2], told[how == 2])
        np.testing.assert_array_equal(censored[how < 0], out[f"{pointer}_block_updates"][how < 0])
        found = (how == 0) | (how == 1)
        np.testing.assert_array_equal(censored[found], out[f"{pointer}_updates"][found])
    assert told_blocks >= 5


def test_if_runs_on_the_papers_axis(kernels):
    """IF plays nlearn + episodes game-world episodes; DOS nlearn in the option MDP, then episodes."""
    config = agent_config(episodes=30, nlearn=40)
    assert len(run_if(kernels, config, 0)["returns"]) == 70
    dos = run_dos(kernels, config, 0)
    assert len(dos["returns"]) == 30 and len(dos["learning_returns"]) == 40


def test_runs_are_deterministic_given_the_seed(kernels):
    config = agent_config(episodes=30, nlearn=200)
    a, b = run_dos(kernels, config, 7), run_dos(kernels, config, 7)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])


@pytest.mark.parametrize("likelihood", ["projected", pytest.param("ratio", marks=pytest.mark.slow)])
def test_knowledge_identifies_the_true_roles_and_the_delayer_first(kernels, likelihood):
    """Under knowledge the declared events identify the true adversaries in every block, and the
    delayer in fewer updates than the retriever."""
    from domains.deictic_game.analysis import updates_matrix

    runs = [
        run_if(kernels, agent_config(episodes=200, nlearn=0, instruction_prob=0.0, likelihood=likelihood, identify="knowledge"), seed)
        for seed in range(3)
    ]
    for pointer in ("delayer", "retriever"):
        how = np.concatenate([r[f"{pointer}_how"] for r in runs])
        correct = np.concatenate([r[f"{pointer}_correct"] for r in runs])
        assert (how == 1).mean() > 0.9 and correct[how >= 0].all()
    assert np.nanmean(updates_matrix(runs, "delayer")) < np.nanmean(updates_matrix(runs, "retriever"))


def test_two_pointers_never_bind_one_adversary_in_the_agents(kernels):
    """Threshold identification on eq. 3 (the mode most prone to it, as the noise decides): no
    block ends with the delayer and the retriever identified as the same adversary."""
    out = run_if(kernels, agent_config(episodes=300, nlearn=0, instruction_prob=0.0, identify="threshold"), 4)
    both = (out["delayer_identified"] >= 0) & (out["retriever_identified"] >= 0)
    assert both.sum() > 20 and (out["delayer_identified"][both] != out["retriever_identified"][both]).all()
    assert not out["retriever_correct"][both].all()  # eq. 3's own choices are often wrong: the rule, not luck, keeps them apart


def reproduce(out, *extra):
    return [
        sys.executable,
        "-m",
        "fmdp",
        "reproduce",
        "figure2",
        "--runs",
        "2",
        "--episodes",
        "30",
        "--nlearn",
        "300",
        "--out",
        str(out),
        *extra,
    ]


@pytest.mark.slow
def test_results_do_not_depend_on_the_number_of_workers(tmp_path):
    for workers in (1, 2):
        done = subprocess.run(reproduce(tmp_path / f"w{workers}", "--workers", str(workers)), capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
    assert_same_runs(run_files(tmp_path / "w1"), run_files(tmp_path / "w2"), 4)
    for png in ("figure2a.png", "figure2b.png", "figure2c.png", "figure2.png"):
        assert (tmp_path / "w1" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((tmp_path / "w1" / "summary.json").read_text())
    assert summary["runs"] == 2 and set(summary["identification"]["IF"]) == {"delayer", "retriever"}
    assert [c["claim"][:2] for c in summary["claims"]] == ["1.", "2.", "3.", "4."]
    assert all(isinstance(c["reproduced"], bool) and "text" in c for c in summary["claims"])
    assert summary["settings"]["identify"] == "confirm-top" and summary["settings"]["likelihood"] == "projected"
    assert summary["settings"]["instruction_scope"] == "episode" and summary["settings"]["room"] == "10x10"
    text = (tmp_path / "w1" / "summary.txt").read_text()
    assert "The paper's claims (each reproduced when its rule holds):" in text and "updates to identify" in text
    assert "through the identifying episode" in text and "every block (censored)" in text


def processes_mentioning(text):
    """PIDs of live processes whose command line contains ``text``."""
    return [pid for pid, (_, _, command) in live_processes().items() if text in command]


@pytest.mark.slow
def test_an_interrupted_reproduction_resumes(tmp_path):
    out = tmp_path / "resume"
    command = reproduce(out, "--workers", "1", "--episodes", "60", "--nlearn", "20000")  # ~3 s a DOS run: time to kill between runs
    stopped = interrupt_when_saved(command, out, how=None)  # SIGKILL: no chance to clean up; its workers must still not outlive it
    assert wait_until(lambda: not processes_mentioning(str(out)), timeout=10), "a worker outlived the killed reproduction"
    assert stopped.saved, "the first run should have finished before the kill"
    assert_resumes(command, out, stopped)
    fresh = tmp_path / "fresh"
    assert subprocess.run(reproduce(fresh, "--workers", "2", "--episodes", "60", "--nlearn", "20000"), capture_output=True).returncode == 0
    assert_same_runs(run_files(out), run_files(fresh))


def group_members(pgid):
    """PIDs of live processes in process group ``pgid``."""
    return [pid for pid, (_, group, _) in live_processes().items() if group == pgid]


@pytest.mark.slow
@pytest.mark.parametrize("how", ["SIGINT", "SIGTERM"])
def test_an_interrupt_stops_the_reproduction_within_seconds(tmp_path, how):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) or SIGTERM to the main
    process: exit 130 / 143 within a few seconds, saying what is saved, with no worker left."""
    out = tmp_path / "stop"
    command = reproduce(out, "--runs", "6", "--workers", "2", "--episodes", "60", "--nlearn", "20000")
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and not ((out / "runs").exists() and any((out / "runs").glob("*-000.npz"))):
        time.sleep(0.05)
    assert len(group_members(proc.pid)) >= 2, "the workers should be running"
    sent = time.time()
    if how == "SIGINT":
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGTERM)
    try:
        _, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert time.time() - sent < 10
    assert proc.returncode == (130 if how == "SIGINT" else 143), err
    assert "interrupted" in err and "the same command resumes" in err and "Traceback" not in err, err
    deadline = time.time() + 5
    while time.time() < deadline and group_members(proc.pid):
        time.sleep(0.1)
    assert not group_members(proc.pid), "a worker outlived the interrupted reproduction"


@pytest.mark.slow
def test_damaged_and_foreign_run_files_are_recomputed(tmp_path):
    """A truncated, an empty and a swapped-in run file, and a half-written settings.json: one warning
    line each, recomputed, and the same summary as the intact run."""
    out = tmp_path / "v"
    assert subprocess.run(reproduce(out), capture_output=True).returncode == 0
    intact = (out / "summary.json").read_text()
    runs = out / "runs"
    data = (runs / "DOS-000.npz").read_bytes()
    (runs / "DOS-000.npz").write_bytes(data[: len(data) // 2])
    (runs / "IF-000.npz").write_bytes(b"")
    (runs / "DOS-001.npz").write_bytes((runs / "IF-001.npz").read_bytes())  # a valid file of another run
    settings = (out / "settings.json").read_text()
    (out / "settings.json").write_text(settings[: len(settings) // 2])
    again = subprocess.run(reproduce(out), capture_output=True, text=True)
    assert again.returncode == 0 and "Traceback" not in again.stderr, again.stderr
    warnings = [line for line in again.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 4, again.stderr
    assert any("DOS-000.npz: unreadable" in w for w in warnings) and any("IF-000.npz: unreadable" in w for w in warnings)
    assert any("DOS-001.npz: the result of another run" in w for w in warnings) and any("settings.json: damaged" in w for w in warnings)
    assert "1 runs already done" in again.stderr
    strip = lambda text: {k: v for k, v in json.loads(text).items() if k != "wall_seconds_this_invocation"}
    assert strip((out / "summary.json").read_text()) == strip(intact)
    assert json.loads((out / "settings.json").read_text()) == json.loads(settings)


@pytest.mark.slow
def test_changed_settings_in_the_same_folder_are_refused(tmp_path):
    out = tmp_path / "x"
    assert subprocess.run(reproduce(out), capture_output=True).returncode == 0
    again = subprocess.run(reproduce(out)[:-2] + ["--episodes", "31", "--out", str(out)], capture_output=True, text=True)
    assert again.returncode == 2 and "different episodes" in again.stderr and "Traceback" not in again.stderr


@pytest.mark.slow
def test_bad_arguments(tmp_path):
    bad = subprocess.run(
        [sys.executable, "-m", "fmdp", "reproduce", "figure2", "--runs", "0", "--out", str(tmp_path)], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "--runs" in bad.stderr and "Traceback" not in bad.stderr
    for flag, value, expected in (
        ("--forgetting", "1.5", "a rate in [0, 1)"),
        ("--episodes", "0", "an integer >= 1"),
        ("--identify", "weights", "invalid choice"),
        ("--likelihood", "exact", "invalid choice"),
    ):
        bad = subprocess.run(
            [sys.executable, "-m", "fmdp", "reproduce", "figure2", flag, value, "--out", str(tmp_path)], capture_output=True, text=True
        )
        assert bad.returncode == 2 and flag in bad.stderr and expected in bad.stderr and "Traceback" not in bad.stderr, bad.stderr
    bad = run_fmdp("reproduce", "figure3")
    assert bad.returncode == 2 and "did you mean 'figure2'?" in bad.stderr


def test_agents_posterior_on_relabelled_worlds_is_the_librarys(kernels):
    """The agents read the canonical world through the role relabelling (world_at); their compiled
    posterior then equals inference's FactoredPosterior on the *observed* transitions, in every
    reading, weights and identification alike."""
    from domains.deictic_game.env import role_permutation
    from inference import FactoredPosterior
    from inference.analysis import simulate
    from inference.compiled import bind

    world = kernels.world
    names = world.space.names
    xs = np.array([names.index(f"x{k}") for k in range(1, 9)])
    ys = np.array([names.index(f"y{k}") for k in range(1, 9)])
    S, A, N = simulate(world, 1500, np.random.default_rng(5))
    order = role_permutation(8, 5, 2)

    def observe_state(v):
        out = v.copy()
        out[xs], out[ys] = v[xs[order]], v[ys[order]]
        return out

    for config in (
        agent_config(),
        agent_config(likelihood="ratio"),
        agent_config(identify="confirm-top"),
        agent_config(identify="threshold", forgetting=0.01),
    ):
        compiled = kernels.posterior(config)
        state = compiled.new_state()
        reference = FactoredPosterior(
            kernels.schema, identification=config.identify, likelihood=config.likelihood, forgetting=config.forgetting
        )
        world_at = relabelling(kernels.schema, order)
        for s, a, n in zip(S, A, N):
            bind(state.arrays, compiled.schema.arrays)
            compiled.observe(np.concatenate([s, n]), len(s), world_at, int(a), state)
            reference.update(observe_state(s), int(a), observe_state(n))
        for l, pointer in enumerate(("delayer", "retriever")):
            np.testing.assert_allclose(state.log_w[l], reference.log_weights(l), atol=1e-9)
            assert (state.identified[l] if state.identified[l] >= 0 else None) == reference.identified(pointer)
