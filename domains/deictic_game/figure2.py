"""``fmdp reproduce figure2``: the paper's Figure 2 — DOS vs IF (and IFgreedy) in the deictic game.

On the paper's episode axis: DOS learns for ``--nlearn`` episodes in the option MDP and then
plays ``--episodes`` game-world episodes; IF and IFgreedy play ``nlearn + episodes`` game-world
episodes (:mod:`domains.deictic_game.analysis`).  Independent seeded runs of each algorithm fan
out over worker processes; run r of algorithm A uses the seed ``SeedSequence([seed, r, A])``, so
results do not depend on ``--workers``.  Each run's results are written (atomically) to
``OUT/runs/A-r.npz`` as soon as it finishes, and a rerun of the same command skips finished runs:
an interrupted reproduction loses nothing.  At the end: a summary table with the paper's claims
(stdout, ``summary.txt``, ``summary.json``) and PNG panels (a) weight updates to identify the
delayer, DOS vs IF, (b) the same for the retriever, (c) return per episode of DOS (training,
then game world), IF and IFgreedy — means over runs with 95% bands; the moving average is for
display only.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict
from pathlib import Path

import numpy as np

import fmdp
from fmdp.cli import Interrupted, _Parser, output_folder, raise_interrupted
from fmdp.files import atomic_path, write_atomically

from . import analysis
from inference.agents import AgentConfig, AgentKernels, run_dos, run_if

from .settings import agent_config, game_kernels

__all__ = ["main", "summarize", "load_runs"]

ALGORITHMS = {"DOS": 0, "IF": 1}
DEFAULTS = {"runs": 50, "episodes": 20_000, "nlearn": 60_000}
QUICK = {"runs": 4, "episodes": 200, "nlearn": 2000}
SMOKE_TEST = ("--quick is a smoke test of the whole pipeline: at NLEARN 2,000 neither DOS's option policy nor IF has "
              "learnt to fetch the diamond (that takes 20,000-40,000 episodes), so the return curves stay near 0 and the "
              "claims are not meant to hold; `fmdp reproduce figure2` runs the paper's scale.")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="fmdp reproduce figure2", description="Reproduce Figure 2 of Korupolu & Ravindran (DOS vs IF) on the paper's episode axis.")
    p.add_argument("--runs", type=int, default=None, help=f"independent runs per algorithm (default {DEFAULTS['runs']})")
    p.add_argument("--episodes", type=int, default=None, help=f"game-world episodes after DOS's learning phase (default {DEFAULTS['episodes']})")
    p.add_argument("--nlearn", type=int, default=None, help=f"DOS learning-phase episodes; IF runs nlearn + episodes (default {DEFAULTS['nlearn']})")
    p.add_argument("--instruction-prob", type=float, default=0.1, help="IF: probability that an episode is instructed (default 0.1)")
    p.add_argument("--greedy-every", type=int, default=10, help="IFgreedy: every k-th IF episode (default 10)")
    p.add_argument("--identify", choices=("knowledge", "confirm-top", "threshold"), default="knowledge",
                   help="what identifies a pointer: its declared confirming event (default), the event only on the top candidate, or weight >= threshold")
    p.add_argument("--likelihood", choices=("projected", "ratio"), default="projected",
                   help="eq. 3 as written (default), or divided by the schema's reference model (the benign walk)")
    p.add_argument("--forgetting", type=float, default=0.0, help="forgetting rate of the log-weights, in [0, 1) (default 0)")
    p.add_argument("--seed", type=int, default=0, help="the experiment seed: run r of algorithm A uses SeedSequence([seed, r, A]) (default 0)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="worker processes; the results do not depend on it (default: the number of cores)")
    p.add_argument("--out", default="results/figure2", help="output folder (default results/figure2)")
    p.add_argument("--quick", action="store_true", help=f"a small preset {QUICK}: a smoke test, not a reproduction")
    return p


def _config(args: argparse.Namespace) -> tuple[int, AgentConfig]:
    preset = QUICK if args.quick else DEFAULTS
    runs, episodes, nlearn = (preset[k] if getattr(args, k) is None else getattr(args, k) for k in ("runs", "episodes", "nlearn"))
    if runs < 1:
        raise fmdp.DomainError("--runs", "at least 1 run", str(runs))
    if args.workers < 1:
        raise fmdp.DomainError("--workers", "at least 1 worker", str(args.workers))
    try:
        config = agent_config(episodes=episodes, nlearn=nlearn, instruction_prob=args.instruction_prob, greedy_every=args.greedy_every,
                             identify=args.identify, likelihood=args.likelihood, forgetting=args.forgetting)
    except fmdp.DomainError as exc:  # name the flag, not the field
        p = exc.problem
        raise fmdp.DomainError("--" + p.field.replace("_", "-"), p.expected, p.found) from None
    return runs, config


# --- workers ------------------------------------------------------------------------------------------
_KERNELS: AgentKernels | None = None


def _die_with_parent() -> None:
    """Linux: have the kernel end this worker if the process that started it dies (even by
    SIGKILL), so that no worker outlives its command."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the pool's own shutdown is all there is
        pass


def _init_worker() -> None:
    global _KERNELS
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the main process decides
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _KERNELS = game_kernels()


def _run(task: tuple[str, int, int, dict, str]) -> tuple[str, int, float]:
    algorithm, run, seed, config_dict, out = task
    start = time.perf_counter()
    config = AgentConfig(**config_dict)
    seed_seq = np.random.SeedSequence([seed, run, ALGORITHMS[algorithm]])
    run_seed = int(seed_seq.generate_state(1, dtype=np.uint64)[0])
    result = (run_dos if algorithm == "DOS" else run_if)(_KERNELS, config, run_seed)
    key = _run_key(algorithm, run, seed, config_dict)
    result["key"], result["checksum"] = np.array(key), np.array(_checksum(result))
    with atomic_path(_run_path(Path(out), algorithm, run)) as tmp, open(tmp, "wb") as f:  # a file object: savez adds no suffix
        np.savez_compressed(f, **result)
    return algorithm, run, time.perf_counter() - start


# --- run files that verify themselves ------------------------------------------------------------------------
def _run_path(out: Path, algorithm: str, run: int) -> Path:
    return out / "runs" / f"{algorithm}-{run:03d}.npz"


def _run_key(algorithm: str, run: int, seed: int, config_dict: dict) -> str:
    """What a run file is the result of: experiment, algorithm, run, seed and the settings' hash."""
    settings = hashlib.sha256(json.dumps(config_dict, sort_keys=True).encode()).hexdigest()[:16]
    return f"figure2/{algorithm}/run {run}/seed {seed}/settings {settings}"


def _checksum(arrays: dict) -> str:
    """SHA-256 over the names, dtypes, shapes and bytes of a run's arrays (key and checksum excluded)."""
    digest = hashlib.sha256()
    for name in sorted(k for k in arrays if k not in ("key", "checksum")):
        a = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        digest.update(a.tobytes())
    return digest.hexdigest()


def _verified(path: Path, key: str) -> str | None:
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
    if str(arrays["checksum"]) != _checksum(arrays):
        return "its checksum does not match its contents"
    return None


def _pending(out: Path, runs: int, seed: int, config_dict: dict) -> list[tuple]:
    """Tasks whose run file is missing, damaged or foreign (one warning line for each of the last two)."""
    tasks = []
    for r in range(runs):
        for a in ALGORITHMS:
            path = _run_path(out, a, r)
            if path.exists():
                problem = _verified(path, _run_key(a, r, seed, config_dict))
                if problem is None:
                    continue
                print(f"warning: {path}: {problem}; recomputing it", file=sys.stderr)
            tasks.append((a, r, seed, config_dict, str(out)))
    return tasks


def _progress(done: int, total: int, start: float) -> None:
    elapsed = time.perf_counter() - start
    eta = elapsed / done * (total - done) if done else float("nan")
    bar = "#" * int(30 * done / total) + "." * (30 - int(30 * done / total))
    print(f"\r[{bar}] {done}/{total} runs, {elapsed:5.0f} s elapsed, ~{eta:4.0f} s to go", end="", file=sys.stderr, flush=True)


def _check_settings(out: Path, settings: dict) -> None:
    """Refuse a folder holding another experiment's settings; (re)write a missing or damaged settings.json."""
    path = out / "settings.json"
    if path.exists():
        try:
            old = json.loads(path.read_text())
            if not isinstance(old, dict):
                raise ValueError("not a JSON object")
        except (ValueError, UnicodeDecodeError) as exc:
            print(f"warning: {path}: damaged ({type(exc).__name__}); writing it again (run files carry their own keys)", file=sys.stderr)
        else:
            if old != settings:
                changed = sorted(k for k in settings if old.get(k) != settings.get(k))
                raise fmdp.DomainError(str(path), f"the settings of the runs already in {out} (or another --out)", f"different {', '.join(changed)}")
            return
    write_atomically(path, json.dumps(settings, indent=1, sort_keys=True))


def _run_pool(tasks: list[tuple], workers: int, done: int, total: int) -> int:
    """Run the tasks on a process pool, showing progress; on Ctrl-C or SIGTERM end the workers at once."""
    start = time.perf_counter()
    pool = ProcessPoolExecutor(max_workers=min(workers, len(tasks)), initializer=_init_worker)
    try:
        futures = [pool.submit(_run, t) for t in tasks]
        for future in as_completed(futures):
            future.result()
            done += 1
            _progress(done, total, start)
    except BaseException:
        for process in list(getattr(pool, "_processes", {}).values()):  # running runs are lost; saved ones stay
            process.kill()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    print(file=sys.stderr)
    return done


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    runs, config = _config(args)
    out = output_folder(args.out)
    output_folder(out / "runs")
    settings = {"runs": runs, "seed": args.seed, **asdict(config)}
    _check_settings(out, settings)
    tasks = _pending(out, runs, args.seed, asdict(config))
    total, done = 2 * runs, 2 * runs - len(tasks)
    print(f"figure2: {runs} runs x (DOS, IF), NLEARN {config.nlearn} + {config.episodes} game-world episodes, identify {config.identify}, "
          f"likelihood {config.likelihood}, {args.workers} workers; {done} runs already done in {out}", file=sys.stderr)
    if args.quick:
        print(SMOKE_TEST, file=sys.stderr)
    start = time.perf_counter()
    if tasks:
        # IF runs first: they are the long ones (nlearn + episodes game-world episodes), so the pool stays busy
        tasks.sort(key=lambda t: (t[0] != "IF", t[1]))
        previous = signal.signal(signal.SIGTERM, raise_interrupted)
        try:
            done = _run_pool(tasks, args.workers, done, total)
        except (KeyboardInterrupt, Interrupted) as exc:
            saved = sum(_run_path(out, a, r).exists() for r in range(runs) for a in ALGORITHMS)
            print(f"\ninterrupted ({'SIGINT' if isinstance(exc, KeyboardInterrupt) else exc}): {saved} of {total} runs are saved in {out}; "
                  "the same command resumes from them", file=sys.stderr)
            return 130 if isinstance(exc, KeyboardInterrupt) else 128 + exc.signum
        finally:
            signal.signal(signal.SIGTERM, previous)
    wall = time.perf_counter() - start
    results = load_runs(out, runs)
    summary = summarize(results, config, runs)
    summary["wall_seconds_this_invocation"] = round(wall, 1)
    text = analysis.format_summary(summary)
    if args.quick:
        text += "\n\n" + SMOKE_TEST
    print(text)
    write_atomically(out / "summary.txt", text + "\n")
    write_atomically(out / "summary.json", json.dumps(summary, indent=1))
    from .plots import plot_figure2

    for path in plot_figure2(results, config, out):
        print(f"wrote {path}")
    return 0


# --- analysis (pure functions of the saved runs) ---------------------------------------------------------------
def load_runs(out: Path, runs: int) -> dict[str, list[dict[str, np.ndarray]]]:
    results: dict[str, list] = {a: [] for a in ALGORITHMS}
    for a in ALGORITHMS:
        for r in range(runs):
            with np.load(Path(out) / "runs" / f"{a}-{r:03d}.npz") as data:
                results[a].append({k: data[k] for k in data.files if k not in ("key", "checksum")})
    return results


def summarize(results: dict[str, list[dict]], config: AgentConfig, runs: int) -> dict:
    """Settings, identification figures, returns and claims, JSON-ready."""
    claims = analysis.claims(results, config.episodes, int(results["IF"][0]["role_block"]))
    for c in claims:
        c["text"] = analysis._values(c["value"])
    return analysis.to_json({"settings": asdict(config), "runs": runs,
                             "identification": analysis.identification_summary(results),
                             "performance": analysis.performance_summary(results, config.episodes),
                             "claims": claims})
