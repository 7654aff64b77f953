"""Independent seeded runs of an experiment on worker processes, written as they finish.

An experiment names its algorithms (``labels``), the number of runs and one settings dict; a
*setup* (``"module:function"``, called once per worker process with ``setup_args``) builds what
the runs share (compiled models), and a *work* function (``"module:function"``, called as
``work(context, label, seed, settings)``) returns one run's arrays.  Targets are strings so
that fmdp never imports the layer that defines them.

- **Seeds**: run r of label number i uses ``SeedSequence([seed, r, i])``: the same numbers
  whatever the number of workers.
- **Run files** ``OUT/runs/LABEL-RRR.npz`` are written atomically and carry their key
  (experiment, label, run, seed, a hash of the settings) and a SHA-256 checksum of their
  arrays; a rerun skips the intact ones and recomputes a damaged, truncated or foreign file with
  one warning line.  ``OUT/settings.json`` refuses a folder that holds other settings.
- **Interrupts**: Ctrl-C or SIGTERM kills the workers at once (and a worker dies with its parent,
  even on SIGKILL); :func:`execute` then says how many runs are saved and returns 130 / 143.
"""

from __future__ import annotations

import hashlib
import json
import signal
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fmdp.errors import DomainError, Interrupted, raise_interrupted
from fmdp.files import atomic_path, write_atomically
from fmdp.formats.catalog import resolve

__all__ = ["Task", "execute", "load_runs", "run_path", "run_key", "checksum", "verified", "check_settings"]


@dataclass(frozen=True)
class Task:
    """One run to compute: what it is, where it goes, and how to check it later."""

    label: str
    run: int
    seed: int  # the run's own seed (from SeedSequence([experiment seed, run, label number]))
    key: str
    path: str
    settings: dict


def run_path(out: Path, label: str, run: int) -> Path:
    return Path(out) / "runs" / f"{label}-{run:03d}.npz"


def run_key(experiment: str, label: str, run: int, seed: int, settings: dict) -> str:
    """What a run file is the result of: experiment, label, run, seed and the settings' hash."""
    digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]
    return f"{experiment}/{label}/run {run}/seed {seed}/settings {digest}"


def checksum(arrays: dict) -> str:
    """SHA-256 over the names, dtypes, shapes and bytes of a run's arrays (key and checksum excluded)."""
    digest = hashlib.sha256()
    for name in sorted(k for k in arrays if k not in ("key", "checksum")):
        a = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        digest.update(a.tobytes())
    return digest.hexdigest()


def verified(path: Path, key: str) -> str | None:
    """None if ``path`` is a complete run file of ``key``, else what is wrong with it."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception as exc:  # truncated, empty, not a zip, bad member: a damaged file, recomputed
        return f"unreadable ({type(exc).__name__})"
    if "key" not in arrays or "checksum" not in arrays:
        return "no key or checksum (written by an older fmdp or another program)"
    if str(arrays["key"]) != key:
        return f"the result of another run ({arrays['key']})"
    if str(arrays["checksum"]) != checksum(arrays):
        return "its checksum does not match its contents"
    return None


def check_settings(out: Path, settings: dict) -> None:
    """Refuse a folder holding another experiment's settings; (re)write a missing or damaged settings.json."""
    path = Path(out) / "settings.json"
    if path.exists():
        try:
            old = json.loads(path.read_text())
            if not isinstance(old, dict):
                raise ValueError("not a JSON object")
        except (ValueError, UnicodeDecodeError) as exc:
            print(f"warning: {path}: damaged ({type(exc).__name__}); writing it again (run files carry their own keys)", file=sys.stderr)
        else:
            if old != settings:
                changed = sorted(k for k in {*settings, *old} if old.get(k) != settings.get(k))
                raise DomainError(str(path), f"the settings of the runs already in {out} (or another --out)", f"different {', '.join(changed)}")
            return
    write_atomically(path, json.dumps(settings, indent=1, sort_keys=True))


def _tasks(experiment: str, out: Path, labels: Sequence[str], runs: int, seed: int, settings: dict) -> list[Task]:
    """Every run whose file is missing, damaged or foreign (one warning line for each of the last two)."""
    tasks = []
    for r in range(runs):
        for i, label in enumerate(labels):
            path, key = run_path(out, label, r), run_key(experiment, label, r, seed, settings)
            if path.exists():
                problem = verified(path, key)
                if problem is None:
                    continue
                print(f"warning: {path}: {problem}; recomputing it", file=sys.stderr)
            run_seed = int(np.random.SeedSequence([seed, r, i]).generate_state(1, dtype=np.uint64)[0])
            tasks.append(Task(label, r, run_seed, key, str(path), settings))
    return tasks


# --- workers ----------------------------------------------------------------------------------------------
_CONTEXT: Any = None
_WORK: Any = None


def _die_with_parent() -> None:
    """Linux: have the kernel end this worker if the process that started it dies (even by
    SIGKILL), so that no worker outlives its command."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the pool's own shutdown is all there is
        pass


def _init_worker(setup: str, setup_args: tuple, work: str) -> None:
    global _CONTEXT, _WORK
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the main process decides
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _CONTEXT, _WORK = resolve(setup)(*setup_args), resolve(work)


def _execute(task: Task) -> tuple[str, int, float]:
    start = time.perf_counter()
    result = dict(_WORK(_CONTEXT, task.label, task.seed, task.settings))
    result["key"], result["checksum"] = np.array(task.key), np.array(checksum(result))
    with atomic_path(Path(task.path)) as tmp, open(tmp, "wb") as f:  # a file object: savez adds no suffix
        np.savez_compressed(f, **result)
    return task.label, task.run, time.perf_counter() - start


def _progress(name: str, done: int, total: int, start: float) -> None:
    elapsed = time.perf_counter() - start
    eta = elapsed / done * (total - done) if done else float("nan")
    bar = "#" * int(30 * done / total) + "." * (30 - int(30 * done / total))
    print(f"\r{name} [{bar}] {done}/{total} runs, {elapsed:5.0f} s elapsed, ~{eta:4.0f} s to go", end="", file=sys.stderr, flush=True)


def _run_pool(name: str, tasks: list[Task], workers: int, initargs: tuple, done: int, total: int) -> int:
    """Run the tasks on a process pool, showing progress; on Ctrl-C or SIGTERM end the workers at once."""
    start = time.perf_counter()
    pool = ProcessPoolExecutor(max_workers=min(workers, len(tasks)), initializer=_init_worker, initargs=initargs)
    try:
        futures = [pool.submit(_execute, t) for t in tasks]
        for future in as_completed(futures):
            future.result()
            done += 1
            _progress(name, done, total, start)
    except BaseException:
        for process in list(getattr(pool, "_processes", {}).values()):  # running runs are lost; saved ones stay
            process.kill()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    print(file=sys.stderr)
    return done


def execute(experiment: str, out: Path, labels: Sequence[str], runs: int, seed: int, settings: dict, *, work: str, setup: str,
            setup_args: tuple = (), workers: int = 1, first: Sequence[str] = ()) -> int | None:
    """Compute every missing run of ``labels`` × ``runs`` into ``out``; None when all are saved, or
    the exit status of an interrupt (130 Ctrl-C, 128 + signal) after saying what is saved.
    ``first`` labels are started first (the long ones, so that the pool stays busy)."""
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    check_settings(out, {"runs": runs, "seed": seed, **settings})
    tasks = _tasks(experiment, out, labels, runs, seed, settings)
    total = len(labels) * runs
    done = total - len(tasks)
    print(f"{experiment}: {runs} runs x ({', '.join(labels)}), {workers} workers; {done} runs already done in {out}", file=sys.stderr)
    if not tasks:
        return None
    tasks.sort(key=lambda t: (t.label not in first, t.run))
    previous = signal.signal(signal.SIGTERM, raise_interrupted)
    try:
        _run_pool(experiment, tasks, workers, (setup, tuple(setup_args), work), done, total)
    except (KeyboardInterrupt, Interrupted) as exc:
        saved = sum(run_path(out, label, r).exists() for r in range(runs) for label in labels)
        print(f"\ninterrupted ({'SIGINT' if isinstance(exc, KeyboardInterrupt) else exc}): {saved} of {total} runs are saved in {out}; "
              "the same command resumes from them", file=sys.stderr)
        return 130 if isinstance(exc, KeyboardInterrupt) else 128 + exc.signum
    finally:
        signal.signal(signal.SIGTERM, previous)
    return None


def load_runs(out: Path, labels: Sequence[str], runs: int) -> dict[str, list[dict[str, np.ndarray]]]:
    """Every run's arrays (key and checksum left out), per label in run order."""
    results: dict[str, list] = {label: [] for label in labels}
    for label in labels:
        for r in range(runs):
            with np.load(run_path(out, label, r), allow_pickle=False) as data:
                results[label].append({k: data[k] for k in data.files if k not in ("key", "checksum")})
    return results
