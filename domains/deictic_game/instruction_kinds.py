"""``fmdp reproduce instructions``: the three kinds of instruction of paper §4, one at a time, in the
deictic game with Figure 2's defaults (role block 10, CHASE 0.8, HOLD 0.7, ν 0.01, the confirming
events) — IF over ``--episodes`` game-world episodes, IFgreedy every 10th.

Arms (each an :class:`inference.agents.AgentConfig`, declared in :data:`ARMS`, recorded in the
run folder's ``settings.json``):

- ``none``: no instruction — the pointers are found by eq. 3 and the confirming events alone;
- ``index``: the paper's IF, both indices told in an episode with probability 0.1;
- ``salient``: the salient features "the delayer will hold you" and "the retriever will take the
  diamond" as a prior over Q (held = yes worth −1, has = yes worth +1: a potential,
  :class:`inference.instructions.SalientFeatureInstruction`), no index;
- ``period``: "watch the retriever while the agent has the diamond" (its weights move only then), no index;
- ``all``: the three together.

Run r of arm number i uses ``SeedSequence([seed, r, i])`` (results do not depend on
``--workers``); runs are written as they finish and a rerun skips them.  At the end: a summary
table (stdout, ``summary.txt``, ``summary.json``) and PNG panels with 95% bands over runs —
``instructions-returns.png`` (IFgreedy's return: the policy learnt so far, played greedily with
no instruction; and IF's own), ``instructions-identification.png`` (updates to identify the
delayer and the retriever per role block, over the blocks the weights or an event decided) and
``instructions.png`` (all four).  The parameter-estimation arm of the plan (CHASE and HOLD
estimated inside the agents) is not built: the estimators are :mod:`inference.parameters`'s.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from fmdp.cli.main import _Parser, output_folder
from fmdp.cli.runs import LocalExecutor, Plan, load_runs, run_plans
from fmdp.files import atomic_path, write_atomically
from inference.agents import AgentConfig, AgentKernels, run_if
from fmdp.errors import DomainError, did_you_mean
from inference.run_statistics import block_table, estimate, nanmean_rows, returns_matrix, updates_matrix

from .analysis import _cell, to_json
from .plots import _band
from .settings import agent_config

__all__ = ["ARMS", "main", "plan", "summarize", "work"]

SALIENT = "held=yes;has=yes:+1"
WATCH = "retriever:has=yes"
#: Each arm's instructions (the rest is Figure 2's IF).
ARMS = {"none": {"instruction_prob": 0.0}, "index": {"instruction_prob": 0.1}, "salient": {"instruction_prob": 0.0, "salient": SALIENT},
        "period": {"instruction_prob": 0.0, "watch": WATCH}, "all": {"instruction_prob": 0.1, "salient": SALIENT, "watch": WATCH}}
POINTERS = ("delayer", "retriever")
DEFAULTS = {"runs": 20, "episodes": 40_000}
QUICK = {"runs": 3, "episodes": 300}
COLORS = {"none": "tab:gray", "index": "tab:blue", "salient": "tab:orange", "period": "tab:green", "all": "tab:red"}


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="fmdp reproduce instructions",
                description="The instruction kinds of paper §4 (index, salient feature, period) against none, IF in the deictic game.")
    p.add_argument("--runs", type=int, default=None, help=f"independent runs per arm (default {DEFAULTS['runs']})")
    p.add_argument("--episodes", type=int, default=None, help=f"game-world episodes of each IF run (default {DEFAULTS['episodes']:,})")
    p.add_argument("--arms", default=",".join(ARMS), help=f"comma-separated arms among {', '.join(ARMS)} (default: all)")
    p.add_argument("--seed", type=int, default=0, help="the experiment seed: run r of arm i uses SeedSequence([seed, r, i]) (default 0)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="worker processes; the results do not depend on it (default: the number of cores)")
    p.add_argument("--out", default="results/instructions", help="output folder (default results/instructions)")
    p.add_argument("--quick", action="store_true", help=f"a small preset {QUICK}: a smoke test of the pipeline, not a measurement")
    return p


def _arms(text: str) -> tuple[str, ...]:
    arms = tuple(a.strip() for a in text.split(",") if a.strip())
    unknown = [a for a in arms if a not in ARMS]
    if unknown or not arms:
        raise DomainError("--arms", f"arms among {', '.join(ARMS)}", repr(unknown[0] if unknown else text),
                          did_you_mean(unknown[0], ARMS) if unknown else None)
    return tuple(dict.fromkeys(arms))


def _plan(args: argparse.Namespace) -> Plan:
    preset = QUICK if args.quick else DEFAULTS
    runs, episodes = (preset[k] if getattr(args, k) is None else getattr(args, k) for k in ("runs", "episodes"))
    for flag, value in (("--runs", runs), ("--episodes", episodes), ("--workers", args.workers)):
        if value < 1:
            raise DomainError(flag, "an integer >= 1", str(value))
    arms = _arms(args.arms)
    configs = {arm: agent_config(episodes=episodes, nlearn=0, **ARMS[arm]) for arm in arms}
    return Plan("instructions", output_folder(args.out), arms, runs, args.seed, {"arms": {a: c.settings() for a, c in configs.items()}},
                work="domains.deictic_game.instruction_kinds:work", setup="domains.deictic_game.settings:game_kernels")


def plan(argv: Sequence[str]) -> Plan:
    """The runs ``fmdp reproduce instructions ARGS`` would make (for ``fmdp sweep instructions``)."""
    return _plan(_parser().parse_args(argv))


def work(kernels: AgentKernels, arm: str, seed: int, settings: dict) -> dict[str, np.ndarray]:
    """One IF run of ``arm`` (a worker's task, :mod:`fmdp.cli.runs`)."""
    return run_if(kernels, AgentConfig(**settings["arms"][arm]), seed)


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    the_plan = _plan(args)
    episodes = next(iter(the_plan.settings["arms"].values()))["episodes"]
    print(f"instructions: arms {', '.join(the_plan.labels)}; {the_plan.runs} IF runs each over {episodes:,} game-world episodes", file=sys.stderr)
    start = time.perf_counter()
    stopped = run_plans([the_plan], LocalExecutor(args.workers))
    if stopped is not None:
        return stopped
    results = load_runs(the_plan.out, list(the_plan.labels), the_plan.runs)
    summary = summarize(results)
    summary["wall_seconds_this_invocation"] = round(time.perf_counter() - start, 1)
    text = format_summary(summary)
    print(text)
    write_atomically(the_plan.out / "summary.txt", text + "\n")
    write_atomically(the_plan.out / "summary.json", json.dumps(to_json(summary), indent=1))
    for path in plot(results, the_plan.out):
        print(f"wrote {path}")
    return 0


# --- analysis (pure functions of the saved runs) ---------------------------------------------------------------
def _last_fifth(runs: list[dict], which: str) -> np.ndarray:
    values, at = returns_matrix(runs, which)
    total = len(runs[0]["returns"])
    return values[:, at > total - max(1, total // 5)].mean(axis=1)


def _pointer_summary(runs: list[dict], pointer: str) -> dict:
    how = block_table(runs, pointer, "how")
    decided = (how == 0) | (how == 1)
    correct = block_table(runs, pointer, "correct").astype(float)
    accuracy = np.array([c[d].mean() if d.any() else np.nan for c, d in zip(correct, decided)])
    updates = nanmean_rows(updates_matrix(runs, pointer))
    return {"updates to identify": estimate(updates), "accuracy": estimate(accuracy),
            "told": estimate((how == 2).mean(axis=1)), "never": estimate((how < 0).mean(axis=1)),
            "updates per block": estimate(block_table(runs, pointer, "block_updates").mean(axis=1))}


def summarize(results: dict[str, list[dict]]) -> dict:
    """Per arm: returns over the last fifth (IF, IFgreedy) and per pointer the identification figures."""
    return {"runs": len(next(iter(results.values()))), "episodes": len(next(iter(results.values()))[0]["returns"]),
            "arms": {arm: {"settings": {k: v for k, v in ARMS[arm].items()},
                           "IF return, last fifth": estimate(_last_fifth(runs, "IF")),
                           "IFgreedy return, last fifth": estimate(_last_fifth(runs, "IFgreedy")),
                           **{pointer: _pointer_summary(runs, pointer) for pointer in POINTERS}}
                     for arm, runs in results.items()}}


def format_summary(summary: dict) -> str:
    lines = [f"Instruction kinds (paper §4) — IF in the deictic game, {summary['runs']} runs per arm, {summary['episodes']:,} episodes each;",
             "returns: means over the last fifth of the episodes (IFgreedy: played greedily, uninstructed); updates: eq. 3 updates",
             "to identify, over the blocks the weights or an event decided; told / never: share of blocks; [a, b]: 95% intervals over runs.", "",
             f"  {'arm':8} {'IF return':>24} {'IFgreedy return':>24}"]
    for arm, entry in summary["arms"].items():
        lines.append(f"  {arm:8} {_cell(entry['IF return, last fifth'], 3):>24} {_cell(entry['IFgreedy return, last fifth'], 3):>24}")
    for pointer in POINTERS:
        lines += ["", f"  {pointer:8} {'updates to identify':>24} {'accuracy':>24} {'told':>6} {'never':>6} {'updates per block':>18}"]
        for arm, entry in summary["arms"].items():
            p = entry[pointer]
            lines.append(f"  {arm:8} {_cell(p['updates to identify'], 1):>24} {_cell(p['accuracy'], 3):>24} {_mean(p['told']):>6} "
                         f"{_mean(p['never']):>6} {_mean(p['updates per block'], 0):>18}")
    lines += ["", "arms: " + "; ".join(f"{arm} {entry['settings']}" for arm, entry in summary["arms"].items())]
    if "wall_seconds_this_invocation" in summary:
        lines.append(f"wall time of this invocation: {summary['wall_seconds_this_invocation']} s")
    return "\n".join(lines)


def _mean(value, digits: int = 2) -> str:
    mean = value["mean"] if isinstance(value, dict) else value.mean
    return "-" if mean is None or not np.isfinite(mean) else f"{mean:.{digits}f}"


# --- the panels ---------------------------------------------------------------------------------------------------
def plot(results: dict[str, list[dict]], out: Path) -> list[Path]:
    """instructions-returns.png, instructions-identification.png and instructions.png (all four panels)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = len(next(iter(results.values())))

    def returns_panel(ax, which):
        for arm, arm_runs in results.items():
            values, at = returns_matrix(arm_runs, which)
            _band(ax, at, values, arm, COLORS[arm], max(1, values.shape[1] // 50))
        ax.set_xlabel("episode")
        ax.set_ylabel("return per episode")
        ax.set_title(f"{which}: return, mean of {runs} runs, 95% band (smoothed)", fontsize=9)
        ax.legend(fontsize=8, loc="upper left")

    def identification_panel(ax, pointer):
        for arm, arm_runs in results.items():
            u = updates_matrix(arm_runs, pointer)
            if np.isfinite(u).any():
                block = int(arm_runs[0]["role_block"])
                _band(ax, block * np.arange(u.shape[1]) + 1, u, arm, COLORS[arm], max(1, u.shape[1] // 40))
        ax.set_xlabel("episode (first of its role block)")
        ax.set_ylabel(f"eq. 3 updates to identify the {pointer}")
        ax.set_title(f"{pointer}: updates to identify per block, mean of {runs} runs, 95% band", fontsize=9)
        ax.legend(fontsize=8)

    figures = {"instructions-returns.png": [lambda ax: returns_panel(ax, "IFgreedy"), lambda ax: returns_panel(ax, "IF")],
               "instructions-identification.png": [lambda ax: identification_panel(ax, p) for p in POINTERS]}
    figures["instructions.png"] = figures["instructions-returns.png"] + figures["instructions-identification.png"]
    paths = []
    for name, draws in figures.items():
        fig, axes = plt.subplots(1, len(draws), figsize=(6.5 * len(draws), 4.3), dpi=100, squeeze=False)
        for ax, draw in zip(axes[0], draws):
            draw(ax)
        fig.tight_layout()
        with atomic_path(Path(out) / name) as tmp:
            fig.savefig(tmp, format="png")
        plt.close(fig)
        paths.append(Path(out) / name)
    return paths

