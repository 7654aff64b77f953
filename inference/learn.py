"""``fmdp learn WORLD --agent dos,if,ifgreedy,q``: the agents of :mod:`inference.agents` on any
registered world or file with a deictic option schema.

Seeded independent runs on worker processes, resumable run files and Ctrl-C handling
(:mod:`fmdp.cli.runs`); then a summary (stdout, ``summary.txt``, ``summary.json``) and two PNG
figures: ``returns.png`` (return per episode, mean over runs with a 95% band, smoothed for
display; DOS's option-MDP learning phase first, then its world episodes, on IF's axis) and
``identification.png`` (per role block, the eq. 3 updates to identify each pointer and the
share of blocks identified right, DOS against IF).

Agents: ``dos`` (Algorithm 1), ``if`` (Algorithm 2), ``ifgreedy`` (its evaluation episodes, from the
same runs as ``if``) and ``q`` (plain Q-learning on the world's own state). Settings are those of
:class:`inference.agents.AgentConfig`; pointers without a confirming event are identified by the
threshold rule whatever ``--identify`` says.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path
import numpy as np

import fmdp
from fmdp.cli.main import CommandParser, parse_parameter, output_folder
from fmdp.errors import DomainError
from fmdp.files import atomic_path, write_atomically
from fmdp.formats.catalog import open_domain
from fmdp.cli.runs import LocalExecutor, Plan, load_runs, run_plans

from .agents import AGENTS, BINDERS, SCOPES, AgentConfig, AgentKernels, run_agent
from .run_statistics import CAUSES, block_table, estimate, mean_band, nanmean_rows, returns_matrix, smooth, updates_matrix

__all__ = ["main", "plan", "kernels", "work", "summarize"]

LABELS = {"dos": "DOS", "if": "IF", "ifgreedy": "IF", "q": "Q"}  # the runs each agent's curves come from
CURVES = {"dos": "DOS", "if": "IF", "ifgreedy": "IFgreedy", "q": "Q"}
QUICK = {"runs": 2, "episodes": 200, "nlearn": 500}
DEFAULTS = {"runs": 10, "episodes": 2000, "nlearn": 5000}
COLORS = {"DOS": "tab:red", "IF": "tab:blue", "IFgreedy": "tab:green", "Q": "tab:gray"}


def _agents(text: str) -> list[str]:
    agents = [a.strip().lower() for a in text.split(",") if a.strip()]
    bad = [a for a in agents if a not in AGENTS]
    if bad or not agents:
        raise argparse.ArgumentTypeError(f"expected agents among {', '.join(AGENTS)} (comma-separated), found {text!r}")
    return list(dict.fromkeys(agents))


def _parser() -> argparse.ArgumentParser:
    d = AgentConfig()
    p = CommandParser(prog="fmdp learn", description="DOS, IF, IFgreedy and plain Q-learning on any world with a deictic option schema.")
    p.add_argument("world", help="a registered domain or a domain file with a [[schemas]] section")
    p.add_argument(
        "--agent", type=_agents, default=["dos", "if"], help=f"comma-separated agents among {', '.join(AGENTS)} (default dos,if)"
    )
    p.add_argument("--schema", help="the schema to use (default: the world's first)")
    p.add_argument(
        "--param", type=parse_parameter, action="append", default=[], metavar="NAME=VALUE", help="override a world parameter (repeatable)"
    )
    p.add_argument("--runs", type=int, help=f"independent runs per agent (default {DEFAULTS['runs']})")
    p.add_argument(
        "--episodes",
        type=int,
        help=f"world episodes after DOS's learning phase; IF and Q run nlearn + episodes (default {DEFAULTS['episodes']})",
    )
    p.add_argument("--nlearn", type=int, help=f"DOS's learning-phase episodes in the option MDP (default {DEFAULTS['nlearn']})")
    p.add_argument("--step-limit", type=int, help="truncation of every episode (default: the world's horizon, else 1000)")
    p.add_argument("--role-block", type=int, help="redraw the pointers' true objects every k episodes (default: never)")
    add_instruction_options(p)
    p.add_argument(
        "--greedy-every",
        type=int,
        default=d.greedy_every,
        help=f"IFgreedy: an evaluation episode after every k-th IF episode (default {d.greedy_every})",
    )
    p.add_argument(
        "--binder", choices=BINDERS, default=d.binder, help="bayes: the weights of eq. 3 (default); oracle: the true binding from the start"
    )
    p.add_argument(
        "--identify",
        choices=("confirm-top", "knowledge", "threshold"),
        default=d.identify,
        help=f"a pointer's confirming event on its top-weighted candidate, the event on any candidate, or weight >= --threshold (default {d.identify})",
    )
    p.add_argument(
        "--likelihood",
        choices=("projected", "ratio"),
        default=d.likelihood,
        help="eq. 3 as written (default) or divided by the reference model",
    )
    p.add_argument(
        "--forgetting", type=float, default=d.forgetting, help=f"forgetting rate of the log-weights in [0, 1) (default {d.forgetting})"
    )
    p.add_argument("--nu", type=float, default=d.nu, help=f"the floor of eq. 3 (default {d.nu})")
    p.add_argument(
        "--threshold", type=float, default=d.threshold, help=f"the weight that identifies under the threshold rule (default {d.threshold})"
    )
    p.add_argument("--alpha", type=float, default=d.alpha, help=f"Q-learning rate (default {d.alpha})")
    p.add_argument("--epsilon", type=float, default=d.epsilon, help=f"exploration rate (default {d.epsilon})")
    p.add_argument("--seed", type=int, default=0, help="the experiment seed: run r of agent i uses SeedSequence([seed, r, i]) (default 0)")
    p.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="worker processes; the results do not depend on it (default: the number of cores)",
    )
    p.add_argument("--out", help="output folder (default results/learn/WORLD)")
    p.add_argument("--quick", action="store_true", help=f"a small preset {QUICK} (explicit options win)")
    return p


def add_instruction_options(p: argparse.ArgumentParser) -> None:
    """The instruction options of the agents' commands (``fmdp learn``, ``fmdp reproduce figure2``), and ``--unknown``: AgentConfig's fields."""
    d = AgentConfig()
    p.add_argument(
        "--instruction-prob",
        type=float,
        default=d.instruction_prob,
        help=f"IF: probability that an episode is instructed (default {d.instruction_prob})",
    )
    p.add_argument(
        "--instruction-scope",
        choices=SCOPES,
        default=d.instruction_scope,
        help=f"IF: the teacher's names hold for their episode (Algorithm 2) or the rest of the role block (default {d.instruction_scope})",
    )
    p.add_argument(
        "--instruction-every",
        type=int,
        default=None,
        metavar="K",
        help="IF: instruct every K-th episode instead of the uniform draws (a fixed schedule)",
    )
    p.add_argument(
        "--instruction-at",
        default=None,
        metavar="CONDITION",
        help='IF: instruct at an event instead, e.g. "has=no,has\'=yes": world features, primed for slice t+1, and their states',
    )
    p.add_argument(
        "--salient",
        default=None,
        metavar="FEATURES",
        help='DOS, IF: salient features as a prior over Q, e.g. "held=yes;has=yes:+1" (option-MDP states and their worth; default -max|R|)',
    )
    p.add_argument(
        "--watch",
        default=None,
        metavar="POINTER:CONDITION",
        help='DOS, IF: a period instruction, e.g. "retriever:has=yes" (the pointer\'s weights move only on transitions meeting it)',
    )
    p.add_argument(
        "--unknown",
        default=None,
        metavar="PARAMETERS",
        help="model-based identification: world parameters that set the option MDP's, integrated out per candidate, e.g. OPTION_CHASE",
    )


def flag_name(field: str) -> str:
    """An AgentConfig field as its command-line flag, what follows a dot kept (``unknown.OPTION_HOLD`` -> ``--unknown.OPTION_HOLD``)."""
    head, dot, rest = field.partition(".")
    return "--" + head.replace("_", "-") + dot + rest


def _settings(args: argparse.Namespace, world: fmdp.StructuredMDP) -> tuple[int, AgentConfig]:
    preset = QUICK if args.quick else DEFAULTS
    runs, episodes, nlearn = (preset[k] if getattr(args, k) is None else getattr(args, k) for k in ("runs", "episodes", "nlearn"))
    if runs < 1:
        raise DomainError("--runs", "at least 1 run", str(runs))
    if args.workers < 1:
        raise DomainError("--workers", "at least 1 worker", str(args.workers))
    step_limit = args.step_limit if args.step_limit is not None else (world.horizon or 1000)
    values = {
        "episodes": episodes,
        "nlearn": nlearn,
        "step_limit": step_limit,
        "role_block": args.role_block,
        **{f.name: getattr(args, f.name) for f in fields(AgentConfig) if f.name not in ("episodes", "nlearn", "step_limit", "role_block")},
    }
    try:
        return runs, AgentConfig(**values)
    except DomainError as exc:  # name the flag, not the field
        p = exc.problem
        raise DomainError(flag_name(p.field), p.expected, p.found) from None


# --- the runs (each worker's share, through fmdp.cli.runs) --------------------------------------------------------
def kernels(world: str, parameters: dict, schema: str | None) -> AgentKernels:
    """A worker's compiled world, built once per process."""
    return AgentKernels(open_domain(world, **parameters), schema, lambda **other: open_domain(world, **{**parameters, **other}))


def _agent_config(settings: dict) -> AgentConfig:
    """The agents' settings among a run's settings (which also name the world)."""
    return AgentConfig(**{k: v for k, v in settings.items() if k in {f.name for f in fields(AgentConfig)}})


def work(shared: AgentKernels, label: str, seed: int, settings: dict) -> dict[str, np.ndarray]:
    return run_agent({"DOS": "dos", "IF": "if", "Q": "q"}[label], shared, _agent_config(settings), seed)


def _flag_errors(check) -> None:
    """Run ``check``, naming the flag, not the field, in its one-line error."""
    try:
        check()
    except DomainError as exc:
        p = exc.problem
        raise DomainError(flag_name(p.field), p.expected, p.found, p.hint) from None


def _plan(args: argparse.Namespace) -> tuple[Plan, AgentKernels]:
    parameters = dict(args.param)
    world = open_domain(args.world, **parameters)
    shared = AgentKernels(
        world, args.schema, lambda **other: open_domain(args.world, **{**parameters, **other})
    )  # refuses a world without a usable schema, here
    runs, config = _settings(args, world)
    _flag_errors(lambda: shared.posterior(config))  # unknown parameters the option MDP cannot take: one line here
    teacher = bool({"if", "ifgreedy"} & set(args.agent))
    if teacher or ("dos" in args.agent and (config.binder == "oracle" or config.role_block is not None)):
        shared.truth  # a teacher, an oracle and role redraws need the declared truths: refuse here, before any run
    if "q" in args.agent:
        shared.check_q()
    _flag_errors(lambda: shared.check_instructions(config))  # a bad event, period or salient feature: one line here, not in every worker
    labels = tuple(dict.fromkeys(LABELS[a] for a in args.agent))
    target = str(Path(args.world).resolve()) if Path(args.world).exists() else args.world
    out = output_folder(args.out or f"results/learn/{world.name}")
    settings = {"world": target, "parameters": parameters, "schema": shared.schema.name, **config.settings()}
    plan = Plan(
        f"learn/{world.name}",
        out,
        labels,
        runs,
        args.seed,
        settings,
        work="inference.learn:work",
        setup="inference.learn:kernels",
        setup_args=(target, parameters, args.schema),
        first=("IF", "Q"),
        metrics="inference.run_statistics:run_metrics",
        curve="inference.run_statistics:run_curve",
    )
    return plan, shared


def plan(argv: Sequence[str]) -> Plan:
    """The runs ``fmdp learn ARGS`` would make (for ``fmdp sweep learn``)."""
    return _plan(_parser().parse_args(argv))[0]


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    the_plan, shared = _plan(args)
    config = _agent_config(the_plan.settings)
    start = time.perf_counter()
    stopped = run_plans([the_plan], LocalExecutor(args.workers))
    if stopped is not None:
        return stopped
    out = the_plan.out
    results = load_runs(out, the_plan.labels, the_plan.runs)
    summary = summarize(results, args.agent, config, shared)
    summary.update(
        world=shared.world.name,
        runs=the_plan.runs,
        settings=the_plan.settings,
        wall_seconds_this_invocation=round(time.perf_counter() - start, 1),
    )
    text = format_summary(summary)
    print(text)
    write_atomically(out / "summary.txt", text + "\n")
    write_atomically(out / "summary.json", json.dumps(summary, indent=1))
    for path in plot(results, args.agent, config, shared, out):
        print(f"wrote {path}")
    return 0


# --- analysis (pure functions of the saved runs) -------------------------------------------------------------
def _curve(results: dict, agent: str, config: AgentConfig) -> tuple[np.ndarray, np.ndarray]:
    """(runs, episodes) returns of an agent on the common axis, with their 1-based episode numbers:
    DOS's learning returns then its world returns; IF's episodes; IFgreedy's evaluation episodes; Q's."""
    runs = results[LABELS[agent]]
    if agent == "dos":
        values = np.stack([np.concatenate([r["learning_returns"], r["returns"]]) for r in runs])
        return values, np.arange(1, values.shape[1] + 1)
    if agent == "q":
        values = np.stack([r["returns"] for r in runs])
        return values, np.arange(1, values.shape[1] + 1)
    return returns_matrix(runs, CURVES[agent])


def summarize(results: dict, agents: list[str], config: AgentConfig, shared: AgentKernels) -> dict:
    """Returns over the world window (the last ``episodes`` episodes) and the last fifth of it, per
    agent; per pointer and schema agent, updates to identify, accuracy and the blocks by cause."""
    performance = {}
    for agent in agents:
        values, x = _curve(results, agent, config)
        window = x > x[-1] - config.episodes if agent != "dos" else x > config.nlearn
        tail = x > x[-1] - max(1, config.episodes // 5)
        performance[CURVES[agent]] = {
            "return, world window": estimate(values[:, window].mean(axis=1)).as_dict(),
            "return, last fifth": estimate(values[:, tail].mean(axis=1)).as_dict(),
        }
    identification = {}
    for label in ("DOS", "IF"):
        if label not in results:
            continue
        identification[label] = {}
        for pointer in (p.name for p in shared.schema.pointers):
            runs = results[label]
            how = block_table(runs, pointer, "how")
            correct = block_table(runs, pointer, "correct").astype(float)
            found = (how >= 0) & (how != 2)
            accuracy = np.where(found, correct, np.nan)
            identification[label][pointer] = {
                "updates to identify": estimate(nanmean_rows(updates_matrix(runs, pointer))).as_dict(),
                "identified right": estimate(nanmean_rows(accuracy)).as_dict(),
                "blocks": {CAUSES[c]: int((how == c).sum()) for c in sorted(CAUSES)},
            }
    return {"performance": performance, "identification": identification}


def _cell(e: dict, digits: int) -> str:
    mean, (low, high) = e["mean"], e["ci95"]
    if mean is None:
        return "-"
    return f"{mean:.{digits}f}" if low is None else f"{mean:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def format_summary(summary: dict) -> str:
    s = summary["settings"]
    lines = [
        f"fmdp learn {summary['world']} — {summary['runs']} runs per agent; NLEARN {s['nlearn']} + {s['episodes']} world episodes; "
        f"binder {s['binder']}, identify {s['identify']}, likelihood {s['likelihood']}, instruction probability {s['instruction_prob']}, "
        f"role block {s['role_block'] or 'none'}",
        "[a, b] are 95% intervals over runs.",
        "",
        f"  {'return per episode':<28}{'world window':>26}{'last fifth':>26}",
    ]
    for agent, p in summary["performance"].items():
        lines.append(f"  {agent:<28}{_cell(p['return, world window'], 3):>26}{_cell(p['return, last fifth'], 3):>26}")
    for label, pointers in summary["identification"].items():
        lines += ["", f"  {label + ': identification':<28}{'updates to identify':>26}{'identified right':>26}   blocks by cause"]
        for pointer, v in pointers.items():
            causes = ", ".join(f"{k} {n}" for k, n in v["blocks"].items())
            lines.append(f"  {pointer:<28}{_cell(v['updates to identify'], 1):>26}{_cell(v['identified right'], 3):>26}   {causes}")
    lines.append(f"\nwall time of this invocation: {summary['wall_seconds_this_invocation']} s")
    return "\n".join(lines)


def plot(results: dict, agents: list[str], config: AgentConfig, shared: AgentKernels, out: Path) -> list[Path]:
    """returns.png and, with a schema agent, identification.png."""
    from matplotlib.figure import Figure  # no pyplot: the caller's backend stays as it is

    paths = []
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    for agent in agents:
        values, x = _curve(results, agent, config)
        mean, half = mean_band(values)
        window = max(1, len(x) // 100)
        mean, half = smooth(mean, window), smooth(half, window)
        ax.plot(x, mean, label=CURVES[agent], color=COLORS[CURVES[agent]], lw=1.2)
        ax.fill_between(x, mean - half, mean + half, color=COLORS[CURVES[agent]], alpha=0.2, linewidth=0)
    if "dos" in agents and config.nlearn:
        ax.axvline(config.nlearn + 0.5, color="k", lw=0.6, ls=":")
    ax.set(xlabel="episode (DOS: option-MDP learning, then the world)", ylabel="return per episode", title=f"{shared.world.name}: return")
    ax.legend(frameon=False)
    paths.append(_save(fig, Path(out) / "returns.png"))
    labels = [label for label in ("DOS", "IF") if label in results]
    if labels:
        pointers = [p.name for p in shared.schema.pointers]
        fig = Figure(figsize=(4 * len(pointers), 6))
        axes = fig.subplots(2, len(pointers), squeeze=False)
        for j, pointer in enumerate(pointers):
            for label in labels:
                runs = results[label]
                block = int(runs[0]["role_block"])
                offset = config.nlearn if label == "DOS" else 0
                u = updates_matrix(runs, pointer)
                x = offset + block * (np.arange(u.shape[1]) + 1)
                for row, values in (
                    (0, u),
                    (1, np.where(block_table(runs, pointer, "how") >= 0, block_table(runs, pointer, "correct"), np.nan)),
                ):
                    mean, half = mean_band(values.astype(float))
                    w = max(1, len(x) // 50)
                    mean, half = smooth(mean, w), smooth(half, w)
                    axes[row, j].plot(x, mean, label=label, color=COLORS[label], lw=1.2, marker="o" if len(x) < 20 else None)
                    axes[row, j].fill_between(x, mean - half, mean + half, color=COLORS[label], alpha=0.2, linewidth=0)
            axes[0, j].set(title=pointer, ylabel="eq. 3 updates to identify")
            axes[1, j].set(xlabel="episode", ylabel="identified right (share of blocks)", ylim=(-0.05, 1.05))
            axes[0, j].legend(frameon=False)
        paths.append(_save(fig, Path(out) / "identification.png"))
    return paths


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        fig.savefig(f, format="png", dpi=110)
    return path
