"""``fmdp reproduce figure2``: the paper's Figure 2 — DOS vs IF (and IFgreedy) in the deictic game.

Independent seeded runs of each algorithm fan out over worker processes; run r of algorithm A
uses the seed ``SeedSequence([seed, r, A])``, so results do not depend on ``--workers``.  Each
run's results are written (atomically) to ``OUT/runs/A-r.npz`` as soon as it finishes, and a
rerun of the same command skips finished runs: an interrupted reproduction loses nothing.
At the end: a summary table (stdout, ``summary.txt``, ``summary.json``) and PNG panels
(a) weight updates to identify the delayer, DOS vs IF, (b) the same for the retriever,
(c) return per episode of DOS, IF and IFgreedy — means over runs with 95% bands; the moving
average is for display only.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict
from pathlib import Path

import numpy as np

import fmdp
from fmdp.cli import _Parser

from .agents import AgentConfig, GameKernels, run_dos, run_if

__all__ = ["main", "summarize", "load_runs"]

ALGORITHMS = {"DOS": 0, "IF": 1}
QUICK = {"runs": 4, "episodes": 200, "nlearn": 2000}
PAPER = {"delayer": "≈450", "retriever": "≈1250; IF's falls below DOS's as IF learns", "performance": "IF and IFgreedy above DOS"}


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="fmdp reproduce figure2", description="Reproduce Figure 2 of Korupolu & Ravindran (DOS vs IF).")
    p.add_argument("--runs", type=int, default=50, help="independent runs per algorithm (default 50)")
    p.add_argument("--episodes", type=int, default=1000, help="game-world episodes per run (default 1000)")
    p.add_argument("--nlearn", type=int, default=60_000, help="DOS learning-phase episodes (default 60000)")
    p.add_argument("--instruction-prob", type=float, default=0.1, help="IF: probability that an episode is instructed")
    p.add_argument("--greedy-every", type=int, default=10, help="IFgreedy: every k-th IF episode")
    p.add_argument("--keep-updating", action="store_true", help="go on updating weights after the threshold is reached")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--out", default="results/figure2", help="output folder (default results/figure2)")
    p.add_argument("--quick", action="store_true", help=f"a small preset that runs in under a minute: {QUICK}")
    return p


def _config(args: argparse.Namespace) -> tuple[int, AgentConfig]:
    runs, episodes, nlearn = (QUICK["runs"], QUICK["episodes"], QUICK["nlearn"]) if args.quick else (args.runs, args.episodes, args.nlearn)
    if runs < 1:
        raise fmdp.DomainError("--runs", "at least 1 run", str(runs))
    if args.workers < 1:
        raise fmdp.DomainError("--workers", "at least 1 worker", str(args.workers))
    config = AgentConfig(episodes=episodes, nlearn=nlearn, instruction_prob=args.instruction_prob, greedy_every=args.greedy_every,
                         keep_updating=args.keep_updating)
    return runs, config


# --- workers ------------------------------------------------------------------------------------------
_KERNELS: GameKernels | None = None


def _init_worker() -> None:
    global _KERNELS
    _KERNELS = GameKernels()


def _run(task: tuple[str, int, int, dict, str]) -> tuple[str, int, float]:
    algorithm, run, seed, config_dict, out = task
    start = time.perf_counter()
    config = AgentConfig(**config_dict)
    seed_seq = np.random.SeedSequence([seed, run, ALGORITHMS[algorithm]])
    run_seed = int(seed_seq.generate_state(1, dtype=np.uint64)[0])
    result = (run_dos if algorithm == "DOS" else run_if)(_KERNELS, config, run_seed)
    path = Path(out) / "runs" / f"{algorithm}-{run:03d}.npz"
    tmp = path.with_name(path.stem + ".partial.npz")
    np.savez_compressed(tmp, **result)
    os.replace(tmp, path)
    return algorithm, run, time.perf_counter() - start


def _progress(done: int, total: int, start: float) -> None:
    elapsed = time.perf_counter() - start
    eta = elapsed / done * (total - done) if done else float("nan")
    bar = "#" * int(30 * done / total) + "." * (30 - int(30 * done / total))
    print(f"\r[{bar}] {done}/{total} runs, {elapsed:5.0f} s elapsed, ~{eta:4.0f} s to go", end="", file=sys.stderr, flush=True)


def _check_settings(out: Path, settings: dict) -> None:
    path = out / "settings.json"
    if path.exists():
        old = json.loads(path.read_text())
        if old != settings:
            changed = sorted(k for k in settings if old.get(k) != settings.get(k))
            raise fmdp.DomainError(str(path), f"the settings of the runs already in {out} (or another --out)", f"different {', '.join(changed)}")
    else:
        path.write_text(json.dumps(settings, indent=1, sort_keys=True))


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    runs, config = _config(args)
    out = Path(args.out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    settings = {"runs": runs, "seed": args.seed, **asdict(config)}
    _check_settings(out, settings)
    tasks = [(a, r, args.seed, asdict(config), str(out)) for r in range(runs) for a in ALGORITHMS
             if not (out / "runs" / f"{a}-{r:03d}.npz").exists()]
    total, done = 2 * runs, 2 * runs - len(tasks)
    print(f"figure2: {runs} runs x (DOS, IF), {config.episodes} episodes, NLEARN {config.nlearn}, "
          f"{args.workers} workers; {done} runs already done in {out}", file=sys.stderr)
    start = time.perf_counter()
    if tasks:
        # DOS runs first: they are the long ones (their learning phase), so the pool stays busy
        tasks.sort(key=lambda t: (t[0] != "DOS", t[1]))
        with ProcessPoolExecutor(max_workers=min(args.workers, len(tasks)), initializer=_init_worker) as pool:
            futures = [pool.submit(_run, t) for t in tasks]
            for future in as_completed(futures):
                future.result()
                done += 1
                _progress(done, total, start)
        print(file=sys.stderr)
    wall = time.perf_counter() - start
    results = load_runs(out, runs)
    summary = summarize(results, config)
    summary["wall_seconds_this_invocation"] = round(wall, 1)
    text = format_summary(summary)
    print(text)
    (out / "summary.txt").write_text(text + "\n")
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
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
                results[a].append({k: data[k] for k in data.files})
    return results


def identification_updates(runs: list[dict], pointer: str, exclude_instructed: bool = True) -> np.ndarray:
    """(runs, blocks) eq. 3 updates to identify ``pointer`` per role block; NaN where not identified
    (or identified by an instruction, which says nothing about the weights)."""
    rows = []
    for run in runs:
        u = run[f"{pointer}_updates"].astype(float)
        how = run[f"{pointer}_how"]
        u[(how < 0) | ((how == 2) & exclude_instructed)] = np.nan
        rows.append(u)
    return np.stack(rows)


def mean_band(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean over runs (axis 0, NaNs ignored) and the half-width of its 95% normal band."""
    n = np.sum(~np.isnan(values), axis=0)
    with warnings.catch_warnings():  # columns with fewer than two values have no band: NaN, said here once
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(values, axis=0)
        sd = np.nanstd(values, axis=0, ddof=1)
    return mean, 1.96 * np.divide(sd, np.sqrt(n), out=np.full_like(mean, np.nan), where=n > 1)


def _returns(runs: list[dict], which: str) -> np.ndarray:
    """(runs, episodes) returns of the episodes of one kind (IF runs: 'IF' or 'IFgreedy')."""
    rows = []
    for run in runs:
        keep = run["greedy"] if which == "IFgreedy" else ~run["greedy"]
        rows.append(run["returns"][keep])
    length = min(len(r) for r in rows)
    return np.stack([r[:length] for r in rows])


def summarize(results: dict[str, list[dict]], config: AgentConfig) -> dict:
    def stats(values: np.ndarray) -> dict:
        flat = values[~np.isnan(values)]
        return {"mean": round(float(flat.mean()), 1) if flat.size else None, "blocks": int(flat.size)}

    summary: dict = {"episodes": config.episodes, "nlearn": config.nlearn, "runs": len(results["DOS"])}
    for pointer in ("delayer", "retriever"):
        entry = {}
        for a in ALGORITHMS:
            u = identification_updates(results[a], pointer)
            quarter = max(1, u.shape[1] // 4)
            entry[a] = {"all": stats(u), "first quarter": stats(u[:, :quarter]), "last quarter": stats(u[:, -quarter:])}
            correct = np.concatenate([r[f"{pointer}_correct"][r[f"{pointer}_how"] >= 0] for r in results[a]])
            how = np.concatenate([r[f"{pointer}_how"] for r in results[a]])
            entry[a]["correct"] = round(float(correct.mean()), 3) if correct.size else None
            entry[a]["by"] = {name: int((how == k).sum()) for k, name in ((0, "weights"), (1, "domain knowledge"), (2, "instruction"), (-1, "never"))}
        summary[pointer] = entry
    perf = {}
    for name, values in (("DOS", np.stack([r["returns"] for r in results["DOS"]])), ("IF", _returns(results["IF"], "IF")), ("IFgreedy", _returns(results["IF"], "IFgreedy"))):
        tail = values[:, -max(1, values.shape[1] // 5):]
        perf[name] = {"mean return": round(float(values.mean()), 4), "mean return, last fifth": round(float(tail.mean()), 4),
                      "mean steps": None}
    for name, runs in (("DOS", results["DOS"]), ("IF", results["IF"])):
        perf[name]["mean steps"] = round(float(np.mean([r["steps"].mean() for r in runs])), 1)
    summary["performance"] = perf
    summary["DOS learning phase mean return, last fifth"] = round(float(np.mean([r["learning_returns"][-max(1, config.nlearn // 5):].mean() for r in results["DOS"]])), 4) if config.nlearn else None
    return summary


def format_summary(summary: dict) -> str:
    lines = [f"Figure 2 — {summary['runs']} runs per algorithm, {summary['episodes']} episodes, NLEARN {summary['nlearn']}", ""]
    lines.append(f"{'':32} {'DOS':>22} {'IF':>22}   paper")
    for pointer in ("delayer", "retriever"):
        for part in ("all", "first quarter", "last quarter"):
            cells = [summary[pointer][a][part] for a in ALGORITHMS]
            text = [f"{c['mean']} ({c['blocks']} blocks)" if c["mean"] is not None else "-" for c in cells]
            claim = PAPER[pointer] if part == "all" else ""
            lines.append(f"{pointer + ' updates to identify, ' + part:32} {text[0]:>22} {text[1]:>22}   {claim}")
        acc = [summary[pointer][a]["correct"] for a in ALGORITHMS]
        lines.append(f"{pointer + ' identified right':32} {str(acc[0]):>22} {str(acc[1]):>22}")
        for a in ALGORITHMS:
            by = ", ".join(f"{k} {v}" for k, v in summary[pointer][a]["by"].items())
            lines.append(f"  {a} blocks identified by: {by}")
    lines.append("")
    perf = summary["performance"]
    lines.append(f"{'':32} {'DOS':>12} {'IF':>12} {'IFgreedy':>12}   paper: {PAPER['performance']}")
    for key in ("mean return", "mean return, last fifth", "mean steps"):
        lines.append(f"{key:32} {str(perf['DOS'][key]):>12} {str(perf['IF'][key]):>12} {str(perf['IFgreedy'].get(key, '')):>12}")
    lines.append(f"DOS learning phase, mean return over its last fifth: {summary['DOS learning phase mean return, last fifth']}")
    return "\n".join(lines)
