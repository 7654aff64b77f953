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
import json
import os
import sys
import time
from collections.abc import Sequence

import numpy as np

import fmdp
from fmdp.cli.main import CommandParser, output_folder
from fmdp.files import write_atomically
from fmdp.cli.runs import LocalExecutor, Plan, load_runs, run_plans
from inference.agents import AgentConfig, AgentKernels, check_instructions, run_dos, run_if
from inference.learn import add_instruction_options, flag_name
from inference.unknown import parse_unknown, unknown_parameters

from . import analysis
from .settings import DECLARED_ROOM, SCHEMA, agent_config, canonical_world, room_parameters, rooms

__all__ = ["main", "plan", "summarize", "claim_measures", "work"]

ALGORITHMS = {"DOS": 0, "IF": 1}
#: 30 runs (the paper averages 50: ``--runs 50``) keep the default reading within 10 minutes on 2 cores.
DEFAULTS = {"runs": 30, "episodes": 20_000, "nlearn": 60_000}
QUICK = {"runs": 4, "episodes": 200, "nlearn": 2000}
SMOKE_TEST = (
    "--quick is a smoke test of the whole pipeline: at NLEARN 2,000 neither DOS's option policy nor IF has "
    "learnt to fetch the diamond (that takes 20,000-40,000 episodes), so the return curves stay near 0 and the "
    "claims are not meant to hold; `fmdp reproduce figure2` runs the paper's scale."
)


def _parser() -> argparse.ArgumentParser:
    p = CommandParser(
        prog="fmdp reproduce figure2", description="Reproduce Figure 2 of Korupolu & Ravindran (DOS vs IF) on the paper's episode axis."
    )
    p.add_argument("--runs", type=int, default=None, help=f"independent runs per algorithm (default {DEFAULTS['runs']})")
    p.add_argument(
        "--episodes", type=int, default=None, help=f"game-world episodes after DOS's learning phase (default {DEFAULTS['episodes']})"
    )
    p.add_argument(
        "--nlearn", type=int, default=None, help=f"DOS learning-phase episodes; IF runs nlearn + episodes (default {DEFAULTS['nlearn']})"
    )
    add_instruction_options(p)
    p.add_argument(
        "--greedy-every",
        type=int,
        default=AgentConfig().greedy_every,
        help=f"IFgreedy: an evaluation episode after every k-th IF episode (default {AgentConfig().greedy_every})",
    )
    p.add_argument(
        "--identify",
        choices=("confirm-top", "knowledge", "threshold"),
        default=AgentConfig().identify,
        help="what identifies a pointer: its declared confirming event on the top-weighted candidate (default: the weights nominate, "
        "the event confirms), the event on any candidate (the upper bound: events identify), or weight >= threshold (weights alone)",
    )
    p.add_argument(
        "--likelihood",
        choices=("projected", "ratio"),
        default="projected",
        help="eq. 3 as written (default), or divided by the schema's reference model (the benign walk)",
    )
    p.add_argument("--forgetting", type=float, default=0.0, help="forgetting rate of the log-weights, in [0, 1) (default 0)")
    p.add_argument(
        "--room",
        default=DECLARED_ROOM,
        help=f"the room: {', '.join(rooms())} (default {DECLARED_ROOM}, the declared one; the others: rooms.toml)",
    )
    p.add_argument(
        "--seed", type=int, default=0, help="the experiment seed: run r of algorithm A uses SeedSequence([seed, r, A]) (default 0)"
    )
    p.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="worker processes; the results do not depend on it (default: the number of cores)",
    )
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
        config = agent_config(
            episodes=episodes,
            nlearn=nlearn,
            instruction_prob=args.instruction_prob,
            instruction_scope=args.instruction_scope,
            instruction_every=args.instruction_every,
            instruction_at=args.instruction_at,
            salient=args.salient,
            watch=args.watch,
            greedy_every=args.greedy_every,
            identify=args.identify,
            likelihood=args.likelihood,
            forgetting=args.forgetting,
            unknown=args.unknown,
        )
        check_instructions(
            canonical_world().schemas[SCHEMA], config
        )  # a bad event, period or salient feature: one line here, not in every worker
        if config.unknown is not None:  # parameters the option MDP cannot take
            unknown_parameters(canonical_world, SCHEMA, parse_unknown(config.unknown))
    except fmdp.DomainError as exc:  # name the flag, not the field
        p = exc.problem
        raise fmdp.DomainError(flag_name(p.field), p.expected, p.found, p.hint) from None
    return runs, config


# --- runs ---------------------------------------------------------------------------------------------
def work(kernels: AgentKernels, algorithm: str, seed: int, settings: dict) -> dict[str, np.ndarray]:
    """One run (a worker's task, :mod:`fmdp.cli.runs`): DOS or IF with these agent settings (in the room the kernels were built in)."""
    return (run_dos if algorithm == "DOS" else run_if)(kernels, agent_settings(settings), seed)


def agent_settings(settings: dict) -> AgentConfig:
    """A plan's settings without its room: the agents' configuration."""
    return AgentConfig(**{k: v for k, v in settings.items() if k != "room"})


def _plan(args: argparse.Namespace) -> Plan:
    runs, config = _config(args)
    room_parameters(args.room, "--room")  # an unknown room: one line here
    room = {} if args.room == DECLARED_ROOM else {"room": args.room}  # the declared room's runs keep their keys
    # IF runs first: they are the long ones (nlearn + episodes game-world episodes), so the pool stays busy
    return Plan(
        "figure2",
        output_folder(args.out),
        tuple(ALGORITHMS),
        runs,
        args.seed,
        {**config.settings(), **room},
        work="domains.deictic_game.figure2:work",
        setup="domains.deictic_game.settings:room_kernels",
        setup_args=(args.room,),
        first=("IF",),
        metrics="inference.run_statistics:run_metrics",
        curve="inference.run_statistics:run_curve",
        summary="domains.deictic_game.figure2:claim_measures",
    )


def plan(argv: Sequence[str]) -> Plan:
    """The runs ``fmdp reproduce figure2 ARGS`` would make (for ``fmdp sweep figure2``)."""
    return _plan(_parser().parse_args(argv))


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    the_plan = _plan(args)
    config, runs, out = agent_settings(the_plan.settings), the_plan.runs, the_plan.out
    print(
        f"figure2: NLEARN {config.nlearn} + {config.episodes} game-world episodes, identify {config.identify}, likelihood {config.likelihood}, "
        f"room {args.room}",
        file=sys.stderr,
    )
    if args.quick:
        print(SMOKE_TEST, file=sys.stderr)
    start = time.perf_counter()
    stopped = run_plans([the_plan], LocalExecutor(args.workers))
    if stopped is not None:
        return stopped
    wall = time.perf_counter() - start
    results = load_runs(out, list(ALGORITHMS), runs)
    summary = summarize(results, config, runs, args.room)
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
def summarize(results: dict[str, list[dict]], config: AgentConfig, runs: int, room: str = DECLARED_ROOM) -> dict:
    """Settings (with the room), identification figures, returns and claims, JSON-ready."""
    block_length = int(results["IF"][0]["role_block"])
    claims = analysis.claims(results, config.episodes, block_length)
    for c in claims:
        c["text"] = analysis._values(c["value"])
        if "censored" in c:
            c["censored"]["text"] = analysis._values(c["censored"]["value"])
    return analysis.to_json(
        {
            "settings": {**config.settings(), "room": room},
            "runs": runs,
            "identification": analysis.identification_summary(results),
            "performance": analysis.performance_summary(results, config.episodes),
            "counting units": analysis.counting_units(results, config.episodes, block_length),
            "claims": claims,
        }
    )


def claim_measures(results: dict[str, list[dict]], settings: dict) -> dict[str, analysis.Estimate]:
    """The measures of claims 3 and 4 (the summary's), by name: a setting's row of ``fmdp sweep figure2``'s summary."""
    claims = analysis.claims(results, int(settings["episodes"]), int(results["IF"][0]["role_block"]))
    (falls, below), below_censored = claims[2]["value"], claims[2]["censored"]["value"][1]
    return {
        "claim 3: IF retriever updates, first - last quarter": falls,
        "claim 3: DOS - IF retriever updates (window)": below,
        "claim 3 censored: DOS - IF (window)": below_censored,
        "claim 4: IF - DOS return (window)": claims[3]["value"][0],
        "claim 4: IFgreedy - DOS return (window)": claims[3]["value"][1],
    }
