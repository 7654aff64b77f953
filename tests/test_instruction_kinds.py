"""``fmdp reproduce instructions`` (domains/deictic_game/instruction_kinds.py): the arms are the
declared instruction kinds, the runs do not depend on the number of workers, a rerun resumes,
the panels are PNG files, the summary's figures are the runs' own (checked by hand on made-up
runs), and a bad option is one line."""

import json
import subprocess
import sys

import numpy as np
import pytest

from helpers import assert_same_runs, run_files


def reproduce(out, *extra):
    return [
        sys.executable,
        "-m",
        "fmdp",
        "reproduce",
        "instructions",
        "--runs",
        "2",
        "--episodes",
        "40",
        "--estimate-after",
        "20",
        "--out",
        str(out),
        *extra,
    ]


@pytest.mark.slow
def test_the_experiment_runs_its_arms_the_same_on_any_number_of_workers_and_resumes(tmp_path):
    for workers in (1, 2):
        done = subprocess.run(reproduce(tmp_path / f"w{workers}", "--workers", str(workers)), capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
    assert_same_runs(run_files(tmp_path / "w1"), run_files(tmp_path / "w2"), 18)
    for png in ("instructions-returns.png", "instructions-identification.png", "instructions.png", "instructions-estimates.png"):
        assert (tmp_path / "w1" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((tmp_path / "w1" / "summary.json").read_text())
    assert list(summary["arms"]) == ["none", "index", "salient", "period", "all", "estimated", "exact", "model", "model-estimated"]
    assert summary["arms"]["exact"]["CHASE error"]["mean"] == 0.0 and summary["arms"]["index"]["CHASE error"]["mean"] == pytest.approx(
        0.05, abs=1e-12
    )  # |0.75 - 0.8|
    assert (
        summary["arms"]["salient"]["settings"]["config"]["salient"]
        and summary["arms"]["period"]["settings"]["config"]["watch"] == "retriever:has=yes"
    )
    assert summary["arms"]["none"]["retriever"]["told"]["mean"] == 0.0  # no instruction in the arm without
    settings = json.loads((tmp_path / "w1" / "settings.json").read_text())
    assert settings["arms"]["period"]["watch"] == "retriever:has=yes" and settings["arms"]["none"]["instruction_prob"] == 0.0
    again = subprocess.run(reproduce(tmp_path / "w1", "--workers", "1"), capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and "18 runs already done" in again.stderr
    assert again.stdout.split("wall time")[0] == done.stdout.split("wall time")[0].replace(str(tmp_path / "w2"), str(tmp_path / "w1"))


def _made_up_run(how, correct, updates, returns, greedy):
    run = {
        "returns": np.array(returns, dtype=float),
        "greedy_returns": np.array(greedy, dtype=float),
        "greedy_at": np.array([5, 10]),
        "role_block": np.array(2),
        "truth_CHASE": np.array(0.8),
        "option_CHASE": np.array(0.75),
        "truth_HOLD": np.array(0.7),
        "option_HOLD": np.array(0.72),
    }
    for pointer in ("delayer", "retriever"):
        run[f"{pointer}_how"], run[f"{pointer}_correct"] = np.array(how), np.array(correct, dtype=bool)
        run[f"{pointer}_updates"], run[f"{pointer}_block_updates"] = np.array(updates), np.array(updates) + 1
    return run


def test_the_summary_is_the_runs_own_figures():
    """By hand: blocks decided by the weights (0) or an event (1) count for the updates and the
    accuracy; told (2) and never (-1) are shares of blocks; returns over the last fifth, IF's
    episodes and IFgreedy's apart."""
    from domains.deictic_game.instruction_kinds import summarize

    a = _made_up_run([0, 1, 2, -1], [True, False, True, False], [10, 30, 5, -1], [0] * 8 + [1, 0], [0, 0.5])
    b = _made_up_run([1, 1, 0, 2], [True, True, True, True], [20, 40, 60, 7], [0] * 8 + [0, 1], [0, 1])
    arm = summarize({"index": [a, b]})["arms"]["index"]
    d = arm["delayer"]
    assert d["updates to identify"].mean == pytest.approx((20 + 40) / 2)  # run a: (10 + 30) / 2, run b: (20 + 40 + 60) / 3
    assert d["accuracy"].mean == pytest.approx((0.5 + 1.0) / 2)
    assert d["told"].mean == pytest.approx(0.25) and d["never"].mean == pytest.approx(0.125)
    assert d["updates per block"].mean == pytest.approx((np.mean([11, 31, 6, 0]) + np.mean([21, 41, 61, 8])) / 2)
    assert arm["IF return, last fifth"].mean == pytest.approx(0.5)  # IF episodes 9 and 10 are the last fifth
    assert arm["IFgreedy return, last fifth"].mean == pytest.approx(
        (0.5 + 1) / 2
    )  # the evaluation after episode 10 (the one after 5 is earlier)
    assert arm["IF return, all episodes"].mean == pytest.approx(0.1)
    assert arm["CHASE error"].mean == pytest.approx(0.05) and arm["HOLD error"].mean == pytest.approx(0.02)


@pytest.mark.parametrize(
    "extra, start",
    [
        (["--arms", "nonee"], "--arms: expected arms among"),
        (["--runs", "0"], "--runs"),
        (["--episodes", "-3"], "--episodes"),
        (["--workers", "0"], "--workers"),
        (["--estimate-after", "40"], "--estimate-after"),
        (["--chase-range", "0.9,0.2"], "fmdp reproduce instructions: "),
    ],
)
def test_a_bad_option_is_one_line_exit_2(tmp_path, extra, start):
    proc = subprocess.run(reproduce(tmp_path / "bad", *extra), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and proc.stderr.startswith(start), proc.stderr
    if extra[0] == "--arms":
        assert "did you mean 'none'?" in proc.stderr
