"""``fmdp learn``: the generic agents from the command line — files, resumption, worker
independence, and one-line refusals."""

import pytest
import json
import subprocess
import sys

from helpers import assert_same_runs, run_files, run_fmdp


@pytest.mark.slow
def test_learn_writes_a_summary_and_curves_resumes_and_ignores_the_worker_count(tmp_path):
    common = ["pursuit", "--agent", "dos,if,ifgreedy,q", "--runs", "2", "--episodes", "100", "--nlearn", "200", "--role-block", "10"]
    first = run_fmdp("learn", *common, "--workers", "2", "--out", tmp_path / "a")
    assert first.returncode == 0, first.stderr
    for name in ("summary.txt", "summary.json", "returns.png", "identification.png"):
        assert (tmp_path / "a" / name).exists(), name
    assert (tmp_path / "a" / "returns.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert set(summary["performance"]) == {"DOS", "IF", "IFgreedy", "Q"}
    assert set(summary["identification"]["IF"]) == {"chaser", "follower"}
    assert (
        summary["identification"]["DOS"]["chaser"]["blocks"]["weights"] + summary["identification"]["DOS"]["chaser"]["blocks"]["never"]
        == 2 * 10
    )
    assert "return per episode" in first.stdout and "updates to identify" in first.stdout
    again = run_fmdp("learn", *common, "--workers", "2", "--out", tmp_path / "a")
    assert again.returncode == 0 and "6 runs already done" in again.stderr, again.stderr
    other = run_fmdp("learn", *common, "--workers", "1", "--out", tmp_path / "b")
    assert other.returncode == 0, other.stderr
    assert_same_runs(run_files(tmp_path / "a"), run_files(tmp_path / "b"), 6)


def test_learn_refuses_in_one_line(tmp_path):
    cases = [
        (["pursuit", "--agent", "dos,sarsa"], "--agent"),
        (["sysadmin"], "a world with a deictic option schema"),
        (["deictic_game", "--agent", "q"], "world Q-table of at most"),
        (["pursuit", "--runs", "0"], "--runs"),
        (["pursuit", "--forgetting", "2"], "--forgetting"),
        (["pursuit", "--schema", "evad"], "schema"),
        (["pursuit", "--param", "K=0"], "K"),
    ]
    for args, expected in cases:
        done = run_fmdp("learn", *args, "--out", tmp_path / "x")
        assert done.returncode == 2 and expected in done.stderr and "Traceback" not in done.stderr, (args, done.stderr)
        assert len(done.stderr.strip().splitlines()) <= 2, done.stderr
    assert run_fmdp("learn", "--help").returncode == 0


@pytest.mark.slow
def test_a_killed_worker_ends_the_command_in_one_line_and_the_rerun_resumes(tmp_path):
    """SIGKILL a local worker (as the kernel's OOM killer would): exit 1 with one line saying what
    is saved, no traceback, no process left; the same command then finishes from the saved runs."""
    import os
    import signal
    import time

    from helpers import descendants

    out = tmp_path / "killed"
    command = [
        sys.executable,
        "-m",
        "fmdp",
        "learn",
        "pursuit",
        "--agent",
        "dos,if",
        "--runs",
        "4",
        "--episodes",
        "600",
        "--nlearn",
        "6000",
        "--role-block",
        "10",
        "--workers",
        "2",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not list(out.glob("runs/*.npz")):  # the first run is saved: the others are in flight
        time.sleep(0.05)
    workers = [pid for pid, _ in descendants(proc.pid)]  # the pool's processes (forked: the same command line)
    assert workers, "the workers should be running"
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:  # the victim had finished its share already: nothing to test this time
        return
    assert proc.returncode == 1 and "a worker process died" in err and "the same command resumes" in err and "Traceback" not in err, err
    saved = len(list(out.glob("runs/*.npz")))
    again = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and f"{saved} runs already done" in again.stderr, again.stderr
