"""Commands a test runs, and the processes they leave: the ``fmdp`` command line and Python
snippets in a subprocess, waiting for a file to appear, and what is still alive under a pid."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

__all__ = ["ROOT", "run_fmdp", "run_python", "wait_until", "live_processes", "descendants"]

#: The repository (commands run from it unless told otherwise).
ROOT = Path(__file__).resolve().parents[2]


def run_fmdp(*args, cwd: str | Path | None = ROOT, timeout: float = 600, env: dict | None = None) -> subprocess.CompletedProcess:
    """``python -m fmdp ARGS`` (arguments converted to text), its output captured as text."""
    return subprocess.run(
        [sys.executable, "-m", "fmdp", *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=timeout, env=env
    )


def run_python(code: str, cwd: str | Path | None = ROOT, timeout: float = 300, env: dict | None = None) -> subprocess.CompletedProcess:
    """``python -c CODE`` in a fresh interpreter, its output captured as text."""
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=cwd, timeout=timeout, env=env)


def wait_until(condition: Callable[[], bool], timeout: float = 120, every: float = 0.05) -> bool:
    """Poll ``condition`` until it holds or ``timeout`` seconds pass; whether it held."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        if condition():
            return True
        time.sleep(every)
    return condition()


def live_processes() -> dict[int, tuple[int, int, str]]:
    """Live (non-zombie) processes: pid -> (parent pid, process group, command line) (Linux /proc)."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        if fields[0] != "Z":
            found[int(entry.name)] = (int(fields[1]), int(fields[2]), command)
    return found


def descendants(pid: int) -> list[tuple[int, str]]:
    """Live descendants of ``pid`` with their command lines."""
    processes = live_processes()
    children: dict[int, list[int]] = {}
    for p, (parent, _, _) in processes.items():
        children.setdefault(parent, []).append(p)
    found, stack = [], list(children.get(pid, []))
    while stack:
        p = stack.pop()
        found.append((p, processes[p][2][:200]))
        stack.extend(children.get(p, []))
    return found
