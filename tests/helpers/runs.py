"""Run files of experiments: read them, compare them bit for bit, and the interrupt-then-resume
scenario every experiment command is held to."""

from __future__ import annotations

import signal as signals
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .processes import wait_until

__all__ = ["run_files", "assert_same_runs", "Interrupted", "interrupt_when_saved", "assert_resumes"]


def run_files(out) -> dict:
    """Every run file under ``out`` (``runs/*.npz`` at any depth): relative path → its arrays."""
    out = Path(out)
    return {str(p.relative_to(out)): dict(np.load(p)) for p in sorted(out.rglob("runs/*.npz"))}


def assert_same_runs(a: dict, b: dict, count: int | None = None) -> None:
    """Two sets of run files (:func:`run_files`) hold the same runs, array for array, bit for bit."""
    assert a.keys() == b.keys() and (count is None or len(a) == count), (sorted(a), sorted(b))
    for name in a:
        assert a[name].keys() == b[name].keys(), name
        for key in a[name]:
            np.testing.assert_array_equal(a[name][key], b[name][key])


@dataclass(frozen=True)
class Interrupted:
    """A command stopped part way: its exit status, what it wrote to stderr, and the run files it
    had saved (name -> modification time, to check that a rerun keeps them)."""

    returncode: int
    stderr: str
    saved: dict[str, int]


def interrupt_when_saved(command: list[str], out: Path, how: signals.Signals | None = signals.SIGTERM, timeout: float = 60) -> Interrupted:
    """Start ``command``, wait for its first run file under ``out``, then send it ``how`` (None:
    SIGKILL, no chance to clean up) and wait for it to end."""
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        assert wait_until(lambda: any(Path(out).rglob("runs/*.npz"))), "no run was saved in time"
        if how is None:
            proc.kill()
        else:
            proc.send_signal(how)
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    saved = {str(p.relative_to(out)): p.stat().st_mtime_ns for p in Path(out).rglob("runs/*.npz")}
    return Interrupted(proc.returncode, err or "", saved)


def assert_resumes(command: list[str], out: Path, stopped: Interrupted, timeout: float = 600) -> subprocess.CompletedProcess:
    """Rerun ``command``: it must finish, say it found the saved runs, and keep them as they were."""
    done = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr
    assert f"{len(stopped.saved)} runs already done" in done.stderr, done.stderr
    for name, mtime in stopped.saved.items():
        assert (Path(out) / name).stat().st_mtime_ns == mtime, f"{name} was recomputed"
    return done
