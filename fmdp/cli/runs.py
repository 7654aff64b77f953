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
  even on SIGKILL); :func:`run_plans` then says how many runs are saved and returns 130 / 143.
"""

from __future__ import annotations

import hashlib
import json
import logging
import signal
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from fmdp.errors import DomainError, Interrupted, raise_interrupted
from fmdp.files import atomic_path, write_atomically
from fmdp.formats.catalog import resolve

__all__ = [
    "Plan",
    "Task",
    "run_plans",
    "run_seed",
    "executor",
    "LocalExecutor",
    "DaskExecutor",
    "compute",
    "load_runs",
    "run_path",
    "run_key",
    "checksum",
    "verified",
    "check_settings",
]


@dataclass(frozen=True)
class Plan:
    """One experiment's runs: where they go, what they are, and the targets that compute them.

    ``work(context, label, seed, settings)`` returns one run's arrays, ``context`` being
    ``setup(*setup_args)`` built once per worker process; ``first`` labels start first."""

    experiment: str
    out: Path
    labels: tuple[str, ...]
    runs: int
    seed: int
    settings: dict
    work: str
    setup: str
    setup_args: tuple = ()
    first: tuple[str, ...] = ()
    metrics: str = ""  # "module:function": (arrays, label, settings) → {name: number}, one row of a sweep's table
    curve: str = ""  # "module:function": (arrays, label, settings) → (x, y), a sweep's panels
    summary: str = ""  # "module:function": (runs per label, settings) → {name: Estimate}, a setting's row of a sweep's summary


@dataclass(frozen=True)
class Task:
    """One run to compute: what it is, where it goes, how to check it later, and how to compute it."""

    label: str
    run: int
    seed: int  # the run's own seed (from SeedSequence([experiment seed, run, label number]))
    key: str
    path: str
    settings: dict
    work: str = ""
    setup: str = ""
    setup_args: tuple = ()


def run_seed(seed: int, run: int, label_number: int) -> int:
    """The seed of run ``run`` of the ``label_number``-th label: from ``SeedSequence([seed, run, label_number])``."""
    return int(np.random.SeedSequence([seed, run, label_number]).generate_state(1, dtype=np.uint64)[0])


def run_path(out: Path, label: str, run: int) -> Path:
    return Path(out) / "runs" / f"{label}-{run:03d}.npz"


RUN_FORMAT = 2  # what a run holds; 2: IFgreedy as evaluation episodes (greedy_returns, greedy_at). A change recomputes old runs.


def run_key(experiment: str, label: str, run: int, seed: int, settings: dict) -> str:
    """What a run file is the result of: experiment, label, run, seed, the settings' hash and :data:`RUN_FORMAT`."""
    digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]
    return f"{experiment}/{label}/run {run}/seed {seed}/settings {digest}/format {RUN_FORMAT}"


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
                raise DomainError(
                    str(path), f"the settings of the runs already in {out} (or another --out)", f"different {', '.join(changed)}"
                )
            return
    write_atomically(path, json.dumps(settings, indent=1, sort_keys=True))


def _tasks(plan: Plan) -> list[Task]:
    """Every run of ``plan`` whose file is missing, damaged or foreign (one warning line for each of the last two)."""
    tasks = []
    for r in range(plan.runs):
        for i, label in enumerate(plan.labels):
            path, key = run_path(plan.out, label, r), run_key(plan.experiment, label, r, plan.seed, plan.settings)
            if path.exists():
                problem = verified(path, key)
                if problem is None:
                    continue
                print(f"warning: {path}: {problem}; recomputing it", file=sys.stderr)
            tasks.append(
                Task(label, r, run_seed(plan.seed, r, i), key, str(path), plan.settings, plan.work, plan.setup, tuple(plan.setup_args))
            )
    return sorted(tasks, key=lambda t: (t.label not in plan.first, t.run))


# --- computing a run, in any worker process ---------------------------------------------------------------
_CONTEXTS: dict[tuple[str, str], Any] = {}  # per worker process: (setup, repr(setup_args)) → what its runs share


def _die_with_parent() -> None:
    """Linux: have the kernel end this worker if the process that started it dies (even by
    SIGKILL), so that no worker outlives its command."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the pool's own shutdown is all there is
        pass


def _init_local_worker() -> None:
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the main process decides
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def compute(task: Task) -> dict[str, np.ndarray]:
    """One run's arrays, with its key and checksum (the context built once per process and setup)."""
    where = (task.setup, repr(task.setup_args))  # setup arguments may hold dicts (parameter overrides)
    if where not in _CONTEXTS:
        _CONTEXTS[where] = resolve(task.setup)(*task.setup_args)
    result = dict(resolve(task.work)(_CONTEXTS[where], task.label, task.seed, task.settings))
    result["key"], result["checksum"] = np.array(task.key), np.array(checksum(result))
    return result


def _save(task: Task, result: dict[str, np.ndarray]) -> None:
    """Written by the main process only, atomically: a run file is whole or absent."""
    with atomic_path(Path(task.path)) as tmp, open(tmp, "wb") as f:  # a file object: savez adds no suffix
        np.savez_compressed(f, **result)


# --- executors: where runs are computed ----------------------------------------------------------------------
class LocalExecutor:
    """Worker processes on this machine (the default)."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.pool: ProcessPoolExecutor | None = None

    def describe(self) -> str:
        return f"{self.workers} local workers"

    def run(self, tasks: list[Task]):
        """Yield (task, result) as runs finish."""
        self.pool = ProcessPoolExecutor(max_workers=max(1, min(self.workers, len(tasks))), initializer=_init_local_worker)
        futures = {self.pool.submit(compute, t): t for t in tasks}
        for future in as_completed(futures):
            yield futures[future], future.result()
        self.pool.shutdown()

    def abort(self) -> None:
        if self.pool is not None:
            for process in list(getattr(self.pool, "_processes", {}).values()):  # running runs are lost; saved ones stay
                process.kill()
            self.pool.shutdown(wait=False, cancel_futures=True)


class DaskExecutor:
    """Dask distributed: a scheduler at ``address`` (``tcp://HOST:PORT``, workers started with
    ``dask worker``), or a LocalCluster of ``workers`` single-threaded processes when None.
    Workers compute and send the arrays back; only this process writes run files."""

    def __init__(self, address: str | None, workers: int) -> None:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise DomainError(
                "--dask/--scheduler", "Dask distributed installed (pip install 'fmdp[dask]')", "no dask.distributed"
            ) from None
        self.address, self.workers = address, workers
        # silence_logs: a worker that loses its scheduler (an interrupt) logs tracebacks at ERROR; a task's own error reaches the client
        self.cluster = (
            None
            if address
            else LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.CRITICAL
            )
        )
        try:
            self.client = Client(address or self.cluster, timeout="20s")
        except OSError as exc:
            raise DomainError("--scheduler", "the address of a running Dask scheduler (tcp://HOST:PORT)", f"{address} ({exc})") from None
        self.futures: list = []

    def describe(self) -> str:
        return f"Dask scheduler {self.address}" if self.address else f"a Dask LocalCluster of {self.workers} workers"

    def run(self, tasks: list[Task]):
        from dask.distributed import as_completed as dask_completed

        self.futures = [self.client.submit(compute, t, pure=False, key=f"fmdp-{t.key}") for t in tasks]
        by_key = {f.key: t for f, t in zip(self.futures, tasks)}
        for future in dask_completed(self.futures):
            yield by_key[future.key], future.result()

    def abort(self) -> None:
        for name in list(logging.root.manager.loggerDict):  # closing on an interrupt: this process's Dask logs say nothing more
            if name.split(".")[0] in ("distributed", "tornado", "asyncio"):
                logging.getLogger(name).setLevel(logging.CRITICAL)
        if self.futures:
            self.client.cancel(self.futures)

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def executor(workers: int, dask: bool = False, scheduler: str | None = None):
    """The executor the command line asks for: local processes, a Dask LocalCluster, or a scheduler."""
    return DaskExecutor(scheduler, workers) if (dask or scheduler) else LocalExecutor(workers)


def run_plans(plans: Sequence[Plan], runner=None, workers: int = 1) -> int | None:
    """Compute every missing run of ``plans`` (one pool for all of them); None when all are saved,
    or, after saying what is saved, the exit status of an interrupt (130 Ctrl-C, 128 + signal) or
    1 when a local worker process died (Dask reruns a dead worker's task itself)."""
    tasks: list[Task] = []
    for plan in plans:
        (Path(plan.out) / "runs").mkdir(parents=True, exist_ok=True)
        check_settings(plan.out, {"runs": plan.runs, "seed": plan.seed, "format": RUN_FORMAT, **plan.settings})
        tasks += _tasks(plan)
    total = sum(len(p.labels) * p.runs for p in plans)
    done = total - len(tasks)
    name = plans[0].experiment if len(plans) == 1 else f"{plans[0].experiment.split('/')[0]} sweep ({len(plans)} settings)"
    runner = runner or LocalExecutor(workers)
    where = plans[0].out if len(plans) == 1 else Path(plans[0].out).parent
    print(f"{name}: {total} runs on {runner.describe()}; {done} runs already done in {where}", file=sys.stderr)
    previous = signal.signal(signal.SIGTERM, raise_interrupted)
    bar = tqdm(total=total, initial=done, desc=name, unit="run", file=sys.stderr, disable=None, dynamic_ncols=True)  # quiet off a terminal
    try:
        if tasks:
            for task, result in runner.run(tasks):
                _save(task, result)
                bar.update(1)
    except (KeyboardInterrupt, Interrupted) as exc:
        runner.abort()
        saved = sum(run_path(p.out, label, r).exists() for p in plans for r in range(p.runs) for label in p.labels)
        print(
            f"\ninterrupted ({'SIGINT' if isinstance(exc, KeyboardInterrupt) else exc}): {saved} of {total} runs are saved; "
            "the same command resumes from them",
            file=sys.stderr,
        )
        return 130 if isinstance(exc, KeyboardInterrupt) else 128 + exc.signum
    except BrokenProcessPool:  # a local worker was killed (by the kernel's OOM killer, say): what is saved stays
        runner.abort()
        saved = sum(run_path(p.out, label, r).exists() for p in plans for r in range(p.runs) for label in p.labels)
        print(
            f"\na worker process died (killed, or out of memory): {saved} of {total} runs are saved; the same command resumes from them",
            file=sys.stderr,
        )
        return 1
    except BaseException:
        runner.abort()
        raise
    finally:
        bar.close()
        signal.signal(signal.SIGTERM, previous)
        if hasattr(runner, "close"):
            runner.close()
    return None


def load_runs(out: Path, labels: Sequence[str], runs: int) -> dict[str, list[dict[str, np.ndarray]]]:
    """Every run's arrays (key and checksum left out), per label in run order."""
    results: dict[str, list] = {label: [] for label in labels}
    for label in labels:
        for r in range(runs):
            with np.load(run_path(out, label, r), allow_pickle=False) as data:
                results[label].append({k: data[k] for k in data.files if k not in ("key", "checksum")})
    return results
