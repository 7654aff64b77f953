"""``fmdp sweep``: an experiment over a grid of its options — the tidy table, resumption, common
seeds across settings, byte-identical results on local processes and on a Dask LocalCluster,
and interrupts that leave only whole run files."""

import pytest
import csv
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from helpers import assert_resumes, assert_same_runs, interrupt_when_saved, run_files, run_fmdp

SWEEP = [
    "learn",
    "pursuit",
    "--grid",
    "instruction-prob=0,1",
    "--runs",
    "2",
    "--episodes",
    "40",
    "--nlearn",
    "60",
    "--role-block",
    "10",
    "--agent",
    "dos,if",
]


def rows(out: Path) -> list[dict]:
    with open(out / "sweep.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_a_sweep_writes_one_row_per_setting_label_and_run_and_resumes(tmp_path):
    out = tmp_path / "local"
    done = run_fmdp("sweep", *SWEEP, "--workers", "2", "--out", out)
    assert done.returncode == 0, done.stderr
    table = rows(out)
    assert len(table) == 2 * 2 * 2 and {r["instruction-prob"] for r in table} == {"0", "1"}
    assert {"return", "chaser updates", "follower right", "seed"} <= set(table[0])
    by = {(r["instruction-prob"], r["label"], r["run"]): r for r in table}
    assert by[("0", "DOS", "0")] == {**by[("1", "DOS", "0")], "instruction-prob": "0"}  # DOS ignores the option: common seeds, same run
    assert by[("1", "IF", "0")]["chaser updates"] == ""  # every IF block instructed: no block for the weights to decide
    assert (out / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "instruction-prob=1" / "settings.json").exists()
    again = run_fmdp("sweep", *SWEEP, "--workers", "2", "--out", out)
    assert again.returncode == 0 and "8 runs already done" in again.stderr, again.stderr


@pytest.mark.slow
def test_dask_gives_the_same_bytes_as_local_processes(tmp_path):
    local, dask = tmp_path / "local", tmp_path / "dask"
    assert run_fmdp("sweep", *SWEEP, "--workers", "1", "--out", local).returncode == 0
    done = run_fmdp("sweep", *SWEEP, "--workers", "2", "--dask", "local", "--out", dask)
    assert done.returncode == 0 and "Dask LocalCluster of 2 workers" in done.stderr, done.stderr
    assert_same_runs(run_files(local), run_files(dask), 8)
    assert (local / "sweep.csv").read_bytes() == (dask / "sweep.csv").read_bytes()


@pytest.mark.slow
def test_an_interrupted_dask_sweep_keeps_whole_files_and_resumes(tmp_path):
    out = tmp_path / "stop"
    command = [
        sys.executable,
        "-m",
        "fmdp",
        "sweep",
        *SWEEP[:-6],
        "--episodes",
        "300",
        "--nlearn",
        "100000",
        "--role-block",
        "10",
        "--agent",
        "dos,if",
        "--workers",
        "2",
        "--dask",
        "local",
        "--out",
        str(out),
    ]  # ~2 s a run: the signal comes while runs are in flight
    stopped = interrupt_when_saved(command, out, how=signal.SIGTERM)
    assert stopped.returncode == 143 and "the same command resumes" in stopped.stderr and "Traceback" not in stopped.stderr, stopped.stderr
    assert stopped.saved and not list(out.rglob("*.tmp*"))
    for name in stopped.saved:  # whole files only
        with np.load(out / name) as data:
            assert "checksum" in data.files
    assert_resumes(command, out, stopped)


@pytest.mark.slow
def test_bad_sweeps_are_refused_in_one_line(tmp_path):
    for args, expected in (
        (["learn", "pursuit", "--runs", "1"], "--grid"),
        (["figure3", "--grid", "runs=1"], "did you mean 'figure2'?"),
        (["learn", "pursuit", "--grid", "instruction-prb=0,1"], "instruction-prb"),
        (["learn", "pursuit", "--grid", "instruction-prob"], "--grid"),
        (["learn", "pursuit", "--grid", "forgetting=0,2"], "--forgetting"),
        (["learn", "pursuit", "--grid", "runs=1", "--scheduler", "tcp://127.0.0.1:9"], "--scheduler"),
        (["learn", "pursuit", "--grid", "out=a,b"], "the sweep itself sets --out"),
    ):
        done = run_fmdp("sweep", *args, "--out", tmp_path / "x", timeout=120)
        assert done.returncode == 2 and expected in done.stderr and "Traceback" not in done.stderr, (args, done.stderr)


@pytest.mark.slow
def test_a_dask_worker_killed_mid_sweep_costs_nothing(tmp_path):
    """SIGKILL one LocalCluster worker while runs are in flight: Dask restarts it and reruns its
    task; the sweep ends normally with the same run files as an undisturbed local sweep."""
    from helpers import descendants

    args = [*SWEEP[:-6], "--episodes", "200", "--nlearn", "100000", "--role-block", "10", "--agent", "dos,if"]  # ~2 s a run
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "fmdp", "sweep", *args, "--workers", "2", "--dask", "local", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 120
    victims = []
    while time.time() < deadline and not victims:
        victims = [pid for pid, command in descendants(proc.pid) if "spawn_main" in command or "forkserver" in command]
        time.sleep(0.2)
    assert victims, "the cluster's worker processes should be running"
    while time.time() < deadline and not list(out.rglob("runs/*.npz")):  # the workers have taken tasks: one is done
        time.sleep(0.1)
    import os

    alive = [pid for pid, command in descendants(proc.pid) if pid in victims]
    assert alive and len(list(out.rglob("runs/*.npz"))) < 8, "the kill should come while runs are in flight"
    os.kill(alive[-1], signal.SIGKILL)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    reference = tmp_path / "reference"
    assert run_fmdp("sweep", *args, "--workers", "1", "--out", reference).returncode == 0
    assert_same_runs(run_files(out), run_files(reference), 8)


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_a_sweep_on_a_running_scheduler_as_the_readme_starts_it(tmp_path):
    """`dask scheduler` and `dask worker` as separate processes (what several machines would run),
    then `fmdp sweep --scheduler`: the same run files as local processes."""
    dask = Path(sys.executable).parent / "dask"
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    scheduler = subprocess.Popen(
        [str(dask), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    worker = subprocess.Popen(
        [str(dask), "worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        done = run_fmdp("sweep", *SWEEP, "--scheduler", address, "--out", tmp_path / "remote")
        assert done.returncode == 0 and f"Dask scheduler {address}" in done.stderr, done.stderr
    finally:
        for proc in (worker, scheduler):
            proc.terminate()
        for proc in (worker, scheduler):
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    assert run_fmdp("sweep", *SWEEP, "--workers", "2", "--out", tmp_path / "local").returncode == 0
    assert_same_runs(run_files(tmp_path / "remote"), run_files(tmp_path / "local"), 8)
