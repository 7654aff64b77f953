"""``fmdp reproduce instructions``: the three kinds of instruction of paper §4, one at a time, and
the estimation of CHASE and HOLD of §7, in the deictic game with Figure 2's defaults (role block
10, CHASE 0.8, HOLD 0.7, the option MDP's 0.75 and 0.75, ν 0.01, the confirming events confirming
the weights' top, instructions for their episode) — IF over ``--episodes`` game-world episodes
(Figure 2's 80,000), IFgreedy an evaluation episode after every 20th.

Arms (:data:`ARMS`: each an :class:`inference.agents.AgentConfig` and the option MDP it reads,
recorded in the run folder's ``settings.json``):

- ``none``: no instruction — the pointers are found by eq. 3 and the confirming events alone;
- ``index``: the paper's IF, both indices told in an episode with probability 0.1 (the option
  MDP's CHASE and HOLD: the paper's "common constant");
- ``salient``: the salient features "the delayer will hold you" and "the retriever will take the
  diamond" as a prior over Q (held = yes worth −1, has = yes worth +1: a potential,
  :class:`inference.instructions.SalientFeatureInstruction`), no index;
- ``period``: "watch the retriever while the agent has the diamond" (its weights move only then), no index;
- ``all``: the three together;
- ``estimated``: ``index``, estimating CHASE and HOLD from the told transitions of the first
  ``--estimate-after`` episodes and reading the option MDP at the estimates after them
  (:func:`inference.estimation.run_if_estimating`);
- ``exact``: ``index`` with the option MDP at the world's own CHASE and HOLD (what perfect estimates
  give; with per-adversary values, at their means);
- ``model``: ``index`` with model-based identification: the option MDP's CHASE integrated out per
  candidate (``AgentConfig.unknown``, :mod:`inference.unknown`), from a uniform prior each block;
- ``model-estimated``: ``estimated`` and ``model`` together: after the first stage each candidate's
  prior over CHASE is its own adversary's posterior (per adversary, from the transitions in which
  the teacher had named it).

``--chase-range LO,HI`` and ``--hold-range LO,HI`` make the worlds heterogeneous: run r's world
draws its CHASE and HOLD uniformly from them (from ``SeedSequence([seed, r])``: run r of every arm
plays the same world, so arms compare paired), and the common constant is off by different
amounts — the setting in which §7 asks whether estimates help.  With ``--per-adversary`` each of
the 8 adversaries draws its own CHASE and HOLD (used whenever it plays the delayer or the
retriever: :class:`inference.objects.ObjectParameters`), and the estimated arms estimate each
adversary's apart (``object_estimate_*``; the summary's "per-adversary error").

Run r of arm number i uses ``SeedSequence([seed, r, i])`` (results do not depend on
``--workers``); runs are written as they finish and a rerun skips them.  At the end: a summary
table (stdout, ``summary.txt``, ``summary.json``) and PNG panels with 95% bands over runs —
``instructions-returns.png`` (IFgreedy's return: the policy learnt so far, played greedily with
no instruction; and IF's own), ``instructions-identification.png`` (updates to identify the
delayer and the retriever per role block, over the blocks the weights or an event decided),
``instructions-estimates.png`` (the estimates' error over the first stage's episodes) and
``instructions.png`` (the first four panels).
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

from fmdp.cli.main import CommandParser, output_folder
from fmdp.cli.runs import LocalExecutor, Plan, load_runs, run_plans, run_seed
from fmdp.errors import DomainError, did_you_mean
from fmdp.files import atomic_path, write_atomically
from inference.agents import AgentConfig, AgentKernels, run_if
from inference.estimation import Estimated, run_if_estimating, stage_length
from inference.objects import ObjectParameters
from inference.run_statistics import block_table, estimate, nanmean_rows, returns_matrix, updates_matrix

from .analysis import _cell, to_json
from .plots import _band
from .settings import SCHEMA, agent_config, canonical_world, declared_parameters, game_kernels

__all__ = ["ARMS", "main", "plan", "summarize", "work"]

SALIENT = "held=yes;has=yes:+1"
WATCH = "retriever:has=yes"
#: Each arm's instructions (the rest is Figure 2's IF) and the option MDP's CHASE and HOLD it reads:
#: declared (the common constant), estimated (§7) or exact (the world's).
ARMS = {
    "none": {"config": {"instruction_prob": 0.0}},
    "index": {"config": {"instruction_prob": 0.1}},
    "salient": {"config": {"instruction_prob": 0.0, "salient": SALIENT}},
    "period": {"config": {"instruction_prob": 0.0, "watch": WATCH}},
    "all": {"config": {"instruction_prob": 0.1, "salient": SALIENT, "watch": WATCH}},
    "estimated": {"config": {"instruction_prob": 0.1}, "option": "estimated"},
    "exact": {"config": {"instruction_prob": 0.1}, "option": "exact"},
    "model": {"config": {"instruction_prob": 0.1, "unknown": "OPTION_CHASE"}},
    "model-estimated": {"config": {"instruction_prob": 0.1, "unknown": "OPTION_CHASE"}, "option": "estimated"},
}
#: What the estimated arms estimate: pooled, from the canonical delayer (adversary 1 of the world the agents relabel) and the hold;
#: per adversary, from the features it moves (or holds) when it plays each role.
ESTIMATED = (
    Estimated("CHASE", "OPTION_CHASE", ("x1", "y1"), {"delayer": ("x1", "y1"), "retriever": ("x2", "y2")}),
    Estimated("HOLD", "OPTION_HOLD", ("held",), {"delayer": ("held",)}),
)
PARAMETERS = ("CHASE", "HOLD")
POINTERS = ("delayer", "retriever")
N_ADVERSARIES = 8
DEFAULTS = {"runs": 12, "episodes": 80_000, "estimate_after": 4_000}
QUICK = {"runs": 3, "episodes": 300, "estimate_after": 100}
COLORS = {
    "none": "tab:gray",
    "index": "tab:blue",
    "salient": "tab:orange",
    "period": "tab:green",
    "all": "tab:red",
    "estimated": "tab:purple",
    "exact": "tab:brown",
    "model": "tab:pink",
    "model-estimated": "tab:cyan",
}


def _parser() -> argparse.ArgumentParser:
    p = CommandParser(
        prog="fmdp reproduce instructions",
        description="The instruction kinds of paper §4 (index, salient feature, period) and the CHASE and HOLD estimates of §7: "
        "IF in the deictic game with Figure 2's defaults.",
    )
    p.add_argument("--runs", type=int, default=None, help=f"independent runs per arm (default {DEFAULTS['runs']})")
    p.add_argument("--episodes", type=int, default=None, help=f"game-world episodes of each IF run (default {DEFAULTS['episodes']:,})")
    p.add_argument("--arms", default=",".join(ARMS), help=f"comma-separated arms among {', '.join(ARMS)} (default: all)")
    p.add_argument(
        "--estimate-after",
        type=int,
        default=None,
        help=f"estimated: the episodes whose told transitions are the evidence (default {DEFAULTS['estimate_after']:,})",
    )
    p.add_argument(
        "--chase-range", type=_range, default=None, metavar="LO,HI", help="draw each run's world CHASE uniformly in [LO, HI] (default: 0.8)"
    )
    p.add_argument(
        "--hold-range", type=_range, default=None, metavar="LO,HI", help="draw each run's world HOLD uniformly in [LO, HI] (default: 0.7)"
    )
    p.add_argument(
        "--per-adversary", action="store_true", help="with the ranges: each adversary draws its own CHASE and HOLD (default: one per run)"
    )
    p.add_argument("--seed", type=int, default=0, help="the experiment seed: run r of arm i uses SeedSequence([seed, r, i]) (default 0)")
    p.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="worker processes; the results do not depend on it (default: the number of cores)",
    )
    p.add_argument("--out", default="results/instructions", help="output folder (default results/instructions)")
    p.add_argument("--quick", action="store_true", help=f"a small preset {QUICK}: a smoke test of the pipeline, not a measurement")
    return p


def _range(text: str) -> list[float]:
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO,HI (two numbers), found {text!r}") from None
    if not 0.0 <= lo <= hi <= 1.0:
        raise argparse.ArgumentTypeError(f"expected 0 <= LO <= HI <= 1, found {text!r}")
    return [lo, hi]


def _arms(text: str) -> tuple[str, ...]:
    arms = tuple(a.strip() for a in text.split(",") if a.strip())
    unknown = [a for a in arms if a not in ARMS]
    if unknown or not arms:
        raise DomainError(
            "--arms",
            f"arms among {', '.join(ARMS)}",
            repr(unknown[0] if unknown else text),
            did_you_mean(unknown[0], ARMS) if unknown else None,
        )
    return tuple(dict.fromkeys(arms))


def _plan(args: argparse.Namespace) -> Plan:
    preset = QUICK if args.quick else DEFAULTS
    runs, episodes, after = (preset[k] if getattr(args, k) is None else getattr(args, k) for k in ("runs", "episodes", "estimate_after"))
    for flag, value in (("--runs", runs), ("--episodes", episodes), ("--workers", args.workers), ("--estimate-after", after)):
        if value < 1:
            raise DomainError(flag, "an integer >= 1", str(value))
    arms = _arms(args.arms)
    if args.per_adversary and not (args.chase_range or args.hold_range):
        raise DomainError("--per-adversary", "--chase-range or --hold-range (the ranges each adversary draws from)", "neither")
    configs = {arm: agent_config(episodes=episodes, nlearn=0, **ARMS[arm]["config"]) for arm in arms}
    if any(ARMS[a].get("option") == "estimated" and stage_length(after, configs[a]) >= episodes for a in arms):
        raise DomainError("--estimate-after", f"fewer episodes than the run's {episodes:,} (whole role blocks)", str(after))
    settings = {
        "arms": {a: {**c.settings(), "option": ARMS[a].get("option", "declared")} for a, c in configs.items()},
        "world": {"CHASE": args.chase_range, "HOLD": args.hold_range},
        "estimate_after": after,
    }
    if args.chase_range or args.hold_range:  # run r of every arm plays the same drawn world: paired comparisons
        settings["worlds"] = [
            draw_world(settings["world"], args.seed, r, N_ADVERSARIES if args.per_adversary else None) for r in range(runs)
        ]
        settings["per_adversary"] = bool(args.per_adversary)
        settings["run_of_seed"] = {str(run_seed(args.seed, r, i)): r for i in range(len(arms)) for r in range(runs)}
    return Plan(
        "instructions",
        output_folder(args.out),
        arms,
        runs,
        args.seed,
        settings,
        work="domains.deictic_game.instruction_kinds:work",
        setup="domains.deictic_game.settings:game_kernels",
        metrics="inference.run_statistics:run_metrics",
        curve="inference.run_statistics:run_curve",
    )


def plan(argv: Sequence[str]) -> Plan:
    """The runs ``fmdp reproduce instructions ARGS`` would make (for ``fmdp sweep instructions``)."""
    return _plan(_parser().parse_args(argv))


def draw_world(ranges: dict, seed: int, run: int, adversaries: int | None = None) -> dict:
    """Run ``run``'s world CHASE and HOLD: uniform in the declared ranges (from ``SeedSequence([seed, run])``, whatever the arm), else the
    game's; with ``adversaries``, one value per adversary (lists)."""
    rng = np.random.default_rng([seed, run])
    size = adversaries or 1
    drawn = {
        name: rng.uniform(*ranges[name], size=size) if ranges[name] else np.full(size, float(declared_parameters()[name]))
        for name in PARAMETERS
    }
    return {name: [float(v) for v in values] if adversaries else float(values[0]) for name, values in drawn.items()}


def world_parameters(settings: dict, seed: int) -> dict[str, float]:
    """The world CHASE and HOLD of the run whose seed is ``seed``."""
    if "worlds" not in settings:
        return {name: float(declared_parameters()[name]) for name in PARAMETERS}
    return settings["worlds"][settings["run_of_seed"][str(seed)]]


def work(kernels: AgentKernels, arm: str, seed: int, settings: dict) -> dict[str, np.ndarray]:
    """One IF run of ``arm`` (a worker's task, :mod:`fmdp.cli.runs`), with the run's CHASE, HOLD and option MDP recorded."""
    entry = dict(settings["arms"][arm])
    option = entry.pop("option")
    config = AgentConfig(**entry)
    world = world_parameters(settings, seed)
    objects = world if settings.get("per_adversary") else None  # per-adversary values: the world's tables follow the role draws
    common = {name: float(np.mean(v)) for name, v in world.items()} if objects else world  # the declared world's (and "exact"'s) values
    if option == "estimated":
        out = run_if_estimating(
            canonical_world, {} if objects else world, SCHEMA, config, seed, ESTIMATED, settings["estimate_after"], objects=objects
        )
    else:
        values = {f"OPTION_{name}": common[name] for name in PARAMETERS} if option == "exact" else {}
        if option == "exact" or (any(settings["world"].values()) and not objects):
            kernels = game_kernels(**common, **values)
        out = run_if(kernels, config, seed, objects=ObjectParameters(canonical_world, SCHEMA, objects) if objects else None)
        option_parameters = kernels.schema.option_mdp.parameters
        for name in PARAMETERS:
            out[f"option_{name}"] = np.array(float(option_parameters[name]))
    for name in PARAMETERS:
        out[f"truth_{name}"] = np.array(common[name])
        if f"object_estimate_{name}" in out:
            out[f"object_truth_{name}"] = np.asarray(objects[name] if objects else [world[name]] * N_ADVERSARIES, dtype=float)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    the_plan = _plan(args)
    episodes = next(iter(the_plan.settings["arms"].values()))["episodes"]
    print(
        f"instructions: arms {', '.join(the_plan.labels)}; {the_plan.runs} IF runs each over {episodes:,} game-world episodes",
        file=sys.stderr,
    )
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
    return {
        "updates to identify": estimate(updates),
        "accuracy": estimate(accuracy),
        "told": estimate((how == 2).mean(axis=1)),
        "never": estimate((how < 0).mean(axis=1)),
        "updates per block": estimate(block_table(runs, pointer, "block_updates").mean(axis=1)),
    }


def summarize(results: dict[str, list[dict]]) -> dict:
    """Per arm: returns over all episodes and the last fifth (IF, IFgreedy), per pointer the
    identification figures, and the option MDP's error in CHASE and HOLD (|option − world|)."""
    return {
        "runs": len(next(iter(results.values()))),
        "episodes": len(next(iter(results.values()))[0]["returns"]),
        "arms": {
            arm: {
                "settings": ARMS[arm],
                "IF return, all episodes": estimate(returns_matrix(runs, "IF")[0].mean(axis=1)),
                "IF return, last fifth": estimate(_last_fifth(runs, "IF")),
                "IFgreedy return, last fifth": estimate(_last_fifth(runs, "IFgreedy")),
                **{
                    f"{name} error": estimate([abs(float(r[f"option_{name}"]) - float(r[f"truth_{name}"])) for r in runs])
                    for name in PARAMETERS
                },
                **{
                    f"{name} per-adversary error": estimate([_object_error(r, name) for r in runs])
                    for name in PARAMETERS
                    if f"object_estimate_{name}" in runs[0]
                },
                **{pointer: _pointer_summary(runs, pointer) for pointer in POINTERS},
            }
            for arm, runs in results.items()
        },
        "against index": _against_index(results),
    }


def _object_error(run: dict, name: str) -> float:
    """The mean over the adversaries the teacher named at least once of |their estimate − their value|."""
    told = np.asarray(run[f"object_told_{name}"]) > 0
    error = np.abs(np.asarray(run[f"object_estimate_{name}"]) - np.asarray(run[f"object_truth_{name}"]))
    return float(error[told].mean()) if told.any() else float("nan")


def _against_index(results: dict[str, list[dict]]) -> dict:
    """Each arm's IFgreedy return over the last fifth minus the index arm's, run r against run r
    (paired when the worlds are: heterogeneous runs share run r's world)."""
    if "index" not in results:
        return {}
    base = _last_fifth(results["index"], "IFgreedy")
    return {arm: estimate(_last_fifth(runs, "IFgreedy") - base) for arm, runs in results.items() if arm != "index"}


def format_summary(summary: dict) -> str:
    lines = [
        f"Instruction kinds (paper §4) — IF in the deictic game, {summary['runs']} runs per arm, {summary['episodes']:,} episodes each;",
        "returns: means over all episodes and over the last fifth (IFgreedy: played greedily, uninstructed); errors: |the option MDP's",
        "value - the world's| after estimation; updates: eq. 3 updates to identify, over the blocks the weights or an event decided;",
        "told / never: share of blocks; [a, b]: 95% intervals over runs.",
        "",
        f"  {'arm':15} {'IF return, all':>24} {'IF return, last fifth':>24} {'IFgreedy return':>24} {'CHASE error':>24} {'HOLD error':>24}",
    ]
    for arm, entry in summary["arms"].items():
        lines.append(
            f"  {arm:15} {_cell(entry['IF return, all episodes'], 3):>24} {_cell(entry['IF return, last fifth'], 3):>24} "
            f"{_cell(entry['IFgreedy return, last fifth'], 3):>24} {_cell(entry['CHASE error'], 3):>24} {_cell(entry['HOLD error'], 3):>24}"
        )
    for pointer in POINTERS:
        lines += ["", f"  {pointer:15} {'updates to identify':>24} {'accuracy':>24} {'told':>6} {'never':>6} {'updates per block':>18}"]
        for arm, entry in summary["arms"].items():
            p = entry[pointer]
            lines.append(
                f"  {arm:15} {_cell(p['updates to identify'], 1):>24} {_cell(p['accuracy'], 3):>24} {_mean(p['told']):>6} "
                f"{_mean(p['never']):>6} {_mean(p['updates per block'], 0):>18}"
            )
    per_object = [
        (arm, name, entry[f"{name} per-adversary error"])
        for arm, entry in summary["arms"].items()
        for name in PARAMETERS
        if f"{name} per-adversary error" in entry
    ]
    if per_object:
        lines += ["", "  per-adversary estimates: mean |estimate - value| over the adversaries named at least once:"]
        lines += [f"  {arm:15} {name:6} {_cell(value, 3):>24}" for arm, name, value in per_object]
    if summary.get("against index"):
        lines += ["", "  IFgreedy return (last fifth) minus the index arm's, run r against run r:"]
        lines += [f"  {arm:15} {_cell(value, 3):>24}" for arm, value in summary["against index"].items()]
    lines += ["", "arms: " + "; ".join(f"{arm} {entry['settings']}" for arm, entry in summary["arms"].items())]
    if "wall_seconds_this_invocation" in summary:
        lines.append(f"wall time of this invocation: {summary['wall_seconds_this_invocation']} s")
    return "\n".join(lines)


def _mean(value, digits: int = 2) -> str:
    mean = value["mean"] if isinstance(value, dict) else value.mean
    return "-" if mean is None or not np.isfinite(mean) else f"{mean:.{digits}f}"


# --- the panels ---------------------------------------------------------------------------------------------------
def plot(results: dict[str, list[dict]], out: Path) -> list[Path]:
    """instructions-returns.png, instructions-identification.png, instructions.png (those four panels)
    and, with the estimated arm, instructions-estimates.png."""
    from matplotlib.figure import Figure  # no pyplot: the caller's backend stays as it is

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

    def estimates_panel(ax):
        runs_ = results["estimated"]
        for name, color in zip(PARAMETERS, ("tab:purple", "tab:olive")):
            error = np.stack([np.abs(r[f"estimate_{name}"] - float(r[f"truth_{name}"])) for r in runs_])
            _band(ax, np.arange(1, error.shape[1] + 1), error, f"|{name} estimate - world's|", color, 1)
            common = np.mean([abs(float(declared_parameters()[f"OPTION_{name}"]) - float(r[f"truth_{name}"])) for r in runs_])
            ax.axhline(common, color=color, ls="--", lw=0.8, label=f"{name}: the common constant's error")
        ax.set_xscale("log")
        ax.set_xlabel("episode of the estimation stage (log scale)")
        ax.set_ylabel("absolute error")
        ax.set_title(f"estimated: posterior mean's error over episodes, mean of {len(runs_)} runs, 95% band", fontsize=9)
        ax.legend(fontsize=8)

    figures = {
        "instructions-returns.png": [lambda ax: returns_panel(ax, "IFgreedy"), lambda ax: returns_panel(ax, "IF")],
        "instructions-identification.png": [lambda ax, p=p: identification_panel(ax, p) for p in POINTERS],
    }
    figures["instructions.png"] = figures["instructions-returns.png"] + figures["instructions-identification.png"]
    if "estimated" in results:
        figures["instructions-estimates.png"] = [estimates_panel]
    paths = []
    for name, draws in figures.items():
        rows = 2 if len(draws) == 4 else 1
        columns = len(draws) // rows
        fig = Figure(figsize=(6.5 * columns, 4.3 * rows), dpi=100)
        axes = fig.subplots(rows, columns, squeeze=False)
        for ax, draw in zip(axes.flat, draws):
            draw(ax)
        fig.tight_layout()
        with atomic_path(Path(out) / name) as tmp:
            fig.savefig(tmp, format="png")
        paths.append(Path(out) / name)
    return paths
