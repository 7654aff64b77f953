"""The ``fmdp`` command line: check, info, prob, solve, simulate, export, render, reproduce, bench.

Every user error (a malformed file, an unknown name, a bad argument) is printed as one line per
problem on stderr, naming the file and field, with exit status 2 and never a traceback.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from fmdp.errors import DomainError, Interrupted, did_you_mean, raise_interrupted
from fmdp.model.mdp import StructuredMDP
from fmdp.plugins import benchmark, benchmark_listing, command, command_descriptions, command_names, experiment_listing, renderer_names
from fmdp.formats.catalog import domain_names
from fmdp.formats.catalog import open_domain as registry_open_domain

__all__ = ["main", "output_file", "output_folder", "write_output", "Interrupted", "raise_interrupted"]


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions and epilogs as written; every option's help ends with its default."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if (
            not action.option_strings
            or "default" in text
            or action.default is argparse.SUPPRESS
            or isinstance(action, (argparse._HelpAction, argparse._VersionAction))
        ):
            return text
        default = action.default
        if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
            shown = "on" if default else "off"
        elif default is None or default == []:
            shown = "none"
        else:
            shown = "%(default)s"
        return f"{text} (default: {shown})" if text else f"default: {shown}"


class CommandParser(argparse.ArgumentParser):
    """argparse with a one-line error and exit 2; a mistyped option or command gets a did-you-mean."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)
        self._raw: list[str] = []

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}{self._suggestion(message)}\n")

    def _suggestion(self, message: str) -> str:
        """' (did you mean --horizon?)' for an unknown option or command close to a known one."""
        import re

        options = [s for action in self._actions for s in action.option_strings]
        commands = [c for action in self._actions if isinstance(action, argparse._SubParsersAction) for c in action.choices]
        # an unrecognized option; else the first typed option that is no prefix of a known one (it made
        # "--state" missing, or the next word a command); else a command that is not one
        typed = self._raw
        if commands:  # a parser of commands: only what precedes the command is its own
            typed = typed[: next((k for k, a in enumerate(typed) if not a.startswith("-")), len(typed))]
        unknown = (
            re.findall(r"unrecognized arguments: (\S+)", message)
            or [a for a in typed if a.startswith("--") and not any(o.startswith(a.split("=")[0]) for o in options)][:1]
            or re.findall(r"invalid choice: '([^']+)'", message)
        )
        if not unknown:
            return ""
        near = did_you_mean(unknown[0].split("=")[0], options + commands)
        return f" ({near})" if near else ""

    def parse_known_args(self, args=None, namespace=None):  # type: ignore[override]
        self._raw = list(sys.argv[1:] if args is None else args)  # what the user typed, for _suggestion
        return super().parse_known_args(args, namespace)

    def parse_args(self, args=None, namespace=None):  # type: ignore[override]
        namespace, extras = self.parse_known_args(args, namespace)
        if extras:  # name the parser whose options were mistyped: the command's, not fmdp's
            parser = self._chosen_subparser(namespace) or self
            parser.error(f"unrecognized arguments: {' '.join(extras)}")
        return namespace

    def _chosen_subparser(self, namespace) -> "CommandParser | None":
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                chosen = getattr(namespace, action.dest, None)
                return action.choices.get(chosen) if chosen else None
        return None


def parse_parameter(text: str) -> tuple[str, object]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, found {text!r}")
    for kind in (int, float):
        try:
            return name, kind(value)
        except ValueError:
            pass
    if value.lower() in ("true", "false"):
        return name, value.lower() == "true"
    return name, value


def open_domain(target: str, parameters: Sequence[tuple[str, object]] = ()) -> StructuredMDP:
    """A domain from a file path or a registered name, with ``NAME=VALUE`` overrides."""
    return registry_open_domain(target, **dict(parameters))


def _assignment(text: str, flag: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in text.replace(",", " ").split():
        name, sep, value = item.partition("=")
        if not sep:
            raise DomainError(flag, "VAR=STATE pairs separated by commas", repr(item))
        if name in out:
            raise DomainError(flag, "each variable once", f"{name!r} twice ({name}={out[name]} and {name}={value})")
        out[name] = value
    return out


def _allow(modules: Sequence[str]) -> None:
    from fmdp.formats.mechanisms import allow_mechanisms

    for module in modules:
        try:
            allow_mechanisms(module)
        except Exception as exc:  # the caller's own module failed to import: say so in one line
            raise DomainError("--mechanisms", "an importable Python module", repr(module), f"{type(exc).__name__}: {exc}") from None


def output_file(path: str | Path, flag: str = "--out") -> Path:
    """A path a command may write a file to, or a DomainError naming the flag and what is wrong."""
    path = Path(path)
    if path.is_dir():
        raise DomainError(flag, "a file path", f"the directory {str(path)!r}")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise DomainError(
            flag,
            "a path in an existing folder",
            f"{str(path)!r}: " + ("a file where a folder is wanted" if parent.exists() else f"no folder {str(parent)!r}"),
        )
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise DomainError(flag, "a path this user may write", f"{str(path)!r}: permission denied")
    return path


def output_folder(path: str | Path, flag: str = "--out") -> Path:
    """A folder a command may write into (created with its parents), or a DomainError naming the flag."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise DomainError(flag, "a folder", f"the file {str(path)!r}")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DomainError(flag, "a folder that can be created", f"{str(path)!r}: {exc.strerror or exc}") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise DomainError(flag, "a folder this user may write", f"{str(path)!r}: permission denied")
    return path


def write_output(path: Path, text: str, flag: str = "--out") -> None:
    try:
        path.write_text(text)
    except OSError as exc:
        raise DomainError(flag, "a file that can be written", f"{str(path)!r}: {exc.strerror or exc}") from None


# --- commands ---------------------------------------------------------------------------------
def cmd_check(args: argparse.Namespace) -> int:
    mdp = open_domain(args.file, args.param)
    if args.pgmpy:
        for a in mdp.actions:
            mdp.to_pgmpy(a)
    print(
        f"{args.file}: ok — {mdp.name}: {len(mdp.space)} variables, {mdp.space.size:,} states, "
        f"{len(mdp.actions)} actions, {mdp.unique_cpds()} CPDs" + (", pgmpy models checked" if args.pgmpy else "")
    )
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    mdp = open_domain(args.domain, args.param)
    from fmdp.render.describe import describe

    print(describe(mdp))
    return 0


def _checked(mdp: StructuredMDP, assignment: dict[str, str], flag: str, needed: Sequence[str]) -> dict[str, str]:
    """``assignment`` with a valid state for each of ``needed`` (errors name the flag); others filled, unread."""
    for name, value in assignment.items():
        if name not in mdp.space.names:
            raise DomainError(flag, f"variables among {', '.join(mdp.space.names)}", repr(name), did_you_mean(name, mdp.space.names))
        var = mdp.space.variable(name)
        if value not in var.states:
            raise DomainError(
                f"{flag} {name}", f"a state of {name!r} ({', '.join(var.states)})", repr(value), did_you_mean(value, var.states)
            )
    missing = [n for n in needed if n not in assignment]
    if missing:
        raise DomainError(flag, f"a value for {', '.join(needed)}", f"no value for {', '.join(missing)}")
    return {v.name: assignment.get(v.name, v.states[0]) for v in mdp.space}


def cmd_prob(args: argparse.Namespace) -> int:
    mdp = open_domain(args.domain, args.param)
    mdp.action_index(args.action)
    features = args.features.replace(",", " ").split() if args.features else None
    for name in features or ():
        if name not in mdp.space.names:
            raise DomainError(
                "--features", f"variables among {', '.join(mdp.space.names)}", repr(name), did_you_mean(name, mdp.space.names)
            )
    state = _checked(mdp, _assignment(args.state, "--state"), "--state", mdp.space.names)
    next_state = _checked(
        mdp, _assignment(args.next, "--next"), "--next", mdp.read_by(args.action, features) if features else mdp.space.names
    )
    p = mdp.probability(next_state=next_state, state=state, action=args.action, features=features)
    lp = mdp.log_probability(next_state=next_state, state=state, action=args.action, features=features)
    what = "P" if features is None else f"P_J (J = {', '.join(features)})"
    print(f"{what} = {float(p)!r}")
    print(f"log {what} = {float(lp)!r}" + ("" if math.isfinite(lp) else "  (impossible transition)"))
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    if args.steps < 0:
        raise DomainError("--steps", "a number of steps >= 0", str(args.steps))
    if args.domain in renderer_names():  # a domain with a picture of its own
        from fmdp.plugins import renderer

        render = renderer(args.domain)
    else:  # any other domain: its features and values
        from fmdp.render.state_picture import render_state_png

        mdp = open_domain(args.domain, args.param)
        render = lambda out, seed, steps: render_state_png(mdp, out, seed=seed, steps=steps)  # noqa: E731
    out = output_file(args.out)
    try:
        written = render(str(out), seed=args.seed, steps=args.steps)
    except OSError as exc:
        raise DomainError("--out", "a file that can be written", f"{str(out)!r}: {exc.strerror or exc}") from None
    print(f"wrote {written}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from fmdp.plugins import experiment, experiment_names

    if args.name is None:
        raise DomainError(
            "reproduce", "the name of an experiment (fmdp reproduce --help lists them)", "none", f"one of: {', '.join(experiment_names())}"
        )
    return int(experiment(args.name)(args.arguments) or 0)


def _duration(seconds: float) -> str:
    """A duration as people read one: 42 s, 3 min 05 s, 2 h 07 min."""
    seconds = max(0.0, float(seconds))
    if seconds < 0.001:
        return "under 1 ms"
    if seconds < 1:
        return f"{seconds * 1000:.0f} ms"
    if seconds < 60:
        return f"{seconds:.0f} s" if seconds >= 10 else f"{seconds:.1f} s"
    if seconds < 3600:
        return f"{int(seconds // 60)} min {int(seconds % 60):02d} s"
    return f"{int(seconds // 3600)} h {int(seconds % 3600 // 60):02d} min"


class _SolveReport:
    """``fmdp solve``'s lines on stderr: the size and an estimate first, then, once it has run a
    second, what it is doing and an ETA (a line a second at most; redrawn in place on a terminal)."""

    def __init__(self, cost, clock=None) -> None:
        import time

        self.clock, self.cost = clock or time.perf_counter, cost
        self.start = self.backups_start = self.clock()
        self.shown = self.start - 1.0
        self.dirty = False

    def _line(self, text: str, force: bool = False) -> None:
        now = self.clock()
        if now - self.start >= 1.0 and (force or now - self.shown >= 1.0):  # a solve past a second; a line a second at most
            self.shown = now
            print(
                f"\rsolve: {text}\x1b[K" if sys.stderr.isatty() else f"solve: {text}",
                end="" if sys.stderr.isatty() else "\n",
                file=sys.stderr,
                flush=True,
            )
            self.dirty = sys.stderr.isatty()

    def stage(self, what: str) -> None:
        if what == "backups":
            self.backups_start = self.clock()
        self._line(f"{what} ({_duration(self.clock() - self.start)} elapsed)", force=True)

    def progress(self, done: int, total: int | None, residual: float) -> None:
        elapsed = self.clock() - self.backups_start
        remaining = (total if total is not None else self.cost.backups) - done
        eta = (
            f"ETA {_duration(elapsed / done * remaining)}"
            if total is not None
            else f"at most {_duration(elapsed / done * max(remaining, 0))} more"
        )
        steps = f"step {done}/{total}" if total else f"iteration {done} (at most {self.cost.backups:,}), residual {residual:.3g}"
        self._line(f"{steps}, {_duration(self.clock() - self.start)} elapsed, {eta}")

    def close(self) -> None:
        if self.dirty:
            print(file=sys.stderr)


def cmd_solve(args: argparse.Namespace) -> int:
    import time

    from fmdp.solve.exact import MAX_STATES, solve, solve_cost

    mdp = open_domain(args.domain, args.param)
    if args.horizon is not None and args.horizon < 1:
        raise DomainError("--horizon", "a positive number of steps", str(args.horizon))
    if args.discount is not None and not 0 <= args.discount < 1:
        raise DomainError("--discount", "a discount in [0, 1)", str(args.discount))
    fixed = args.fixed_action or ("noop" if "noop" in mdp.actions else None)
    if fixed is not None:
        mdp.action_index(fixed)
    policy_out = output_file(args.policy, "--policy") if args.policy else None
    cost = None
    if mdp.space.size <= MAX_STATES:  # solve() refuses larger ones in one line
        cost = solve_cost(mdp, horizon=args.horizon, discount=args.discount)
        backups = f"{cost.backups} backups" if cost.bounded else f"at most {cost.backups:,} value-iteration backups"
        print(
            f"solve: {mdp.name}: {mdp.space.size:,} states x {len(mdp.actions)} actions, {backups} ({cost.method}); "
            f"estimated {_duration(cost.seconds)} (set-up {_duration(cost.setup_seconds)}, {_duration(cost.backup_seconds)} a backup)",
            file=sys.stderr,
            flush=True,
        )
    report = _SolveReport(cost)
    start = time.perf_counter()
    try:
        sol = solve(
            mdp,
            horizon=args.horizon,
            discount=args.discount,
            fixed_action=fixed,
            progress=report.progress,
            stage=report.stage,
            policy=policy_out is not None,
        )
    finally:
        report.close()
    seconds = time.perf_counter() - start
    how = f"horizon {sol.horizon}" if sol.horizon else f"discount {sol.discount:g}, {sol.iterations} iterations"
    print(f"{mdp.name}: {mdp.space.size:,} states, {len(mdp.actions)} actions; {how}; {sol.method} backups; {seconds:.2f} s")
    print(f"V*(s0) = {sol.value!r}")
    print(f"first greedy action: {sol.first_action}")
    print(f"V(s0), uniform-random policy = {sol.random_value!r}")
    if sol.fixed_action is not None:
        print(f"V(s0), always {sol.fixed_action} = {sol.fixed_value!r}")
    if policy_out is not None:
        sol.policy.save(policy_out)
        kind = f"one table per step, {sol.horizon} x {mdp.space.size:,}" if sol.horizon else f"stationary, {mdp.space.size:,} states"
        print(f"policy: {policy_out} ({kind}; fmdp simulate {args.domain} --policy {policy_out})")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from fmdp.env.simulate import simulate
    from fmdp.env.steplog import StepLog
    from fmdp.solve.policy import Policy

    mdp = open_domain(args.domain, args.param)
    if (args.policy is None) == (args.agent is None):
        raise DomainError("simulate", "one of --policy FILE or --agent random|noop", "both" if args.policy else "neither")
    agent = Policy.load(args.policy) if args.policy else args.agent
    if args.steps is not None and args.steps < 1:
        raise DomainError("--steps", "a whole number of steps >= 1", str(args.steps))
    what = args.policy or f"the {args.agent} agent"

    def progress(done: int, total: int) -> None:
        print(f"simulate: {done:,} of {total:,} episodes", file=sys.stderr, flush=True)

    log = StepLog(output_file(args.log, "--log"), mdp) if args.log else None
    try:
        result = simulate(mdp, agent, args.episodes, seed=args.seed, steps=args.steps, progress=progress, log=log)
    finally:
        if log is not None:
            log.close()
    low, high = result.interval
    print(
        f"{mdp.name}: {what}, {len(result.returns):,} episodes of at most {result.steps} steps, discount {result.discount:g}, seed {args.seed}"
    )
    print(f"mean return = {result.mean!r}, 95% interval [{low!r}, {high!r}] (Student-t over the episodes)")
    if isinstance(agent, Policy):
        inside = "inside" if low <= agent.value <= high else "outside"
        print(f"V*(s0) = {agent.value!r} (from the policy file): {inside} the interval")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from fmdp.formats.spudd import write_spudd

    out = output_file(args.out) if args.out else None
    text = write_spudd(open_domain(args.domain, args.param))
    if out:
        write_output(out, text)
        print(f"wrote {out}")
    else:
        sys.stdout.write(text)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    return int(benchmark(args.name)(quick=args.quick) or 0)


def build_parser() -> argparse.ArgumentParser:
    from importlib.metadata import version

    parser = CommandParser(prog="fmdp", description="Factored MDPs as per-action 2-TBNs.")
    parser.add_argument("--version", action="version", version=f"fmdp {version('fmdp')}")
    parser.add_argument(
        "--mechanisms",
        action="append",
        default=[],
        metavar="MODULE",
        help="import MODULE's mechanisms and let domain files name it (files never choose code themselves)",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=CommandParser)
    param = dict(type=parse_parameter, action="append", default=[], metavar="NAME=VALUE", help="override a declared parameter (repeatable)")
    domain = dict(
        metavar="domain",
        help="a domain file (.toml, .spudd, .dat; RDDL: domain.rddl,instance.rddl), an RDDL problem "
        f"(rddl:Wildfire_MDP_ippc2014/1) or a registered name: {', '.join(domain_names())}",
    )

    p = sub.add_parser("check", help="validate a domain (file or registered name), as fmdp.load would")
    p.add_argument("file", **domain)
    p.add_argument("--param", **param)
    p.add_argument("--no-pgmpy", dest="pgmpy", action="store_false", help="skip building the pgmpy models")
    p.set_defaults(run=cmd_check)

    p = sub.add_parser("info", help="describe a domain (file or registered name)")
    p.add_argument("domain", **domain)
    p.add_argument("--param", **param)
    p.set_defaults(run=cmd_info)

    p = sub.add_parser("prob", help="P(s' | s, a) and log P by eq. 2")
    p.add_argument("domain", **domain)
    p.add_argument("--state", required=True, metavar="VAR=STATE,...", help="the state s at time t: every variable")
    p.add_argument("--action", required=True, help="the action a (a name)")
    p.add_argument("--next", required=True, metavar="VAR=STATE,...", help="the next state s' (with --features, only what J's CPDs read)")
    p.add_argument("--features", metavar="VAR,...", help="project the product onto these next-slice features")
    p.add_argument("--param", **param)
    p.set_defaults(run=cmd_prob)

    p = sub.add_parser("solve", help="exact V*(s0) by backward induction or value iteration")
    p.add_argument("domain", **domain)
    group = p.add_mutually_exclusive_group()
    group.add_argument("--horizon", type=int, help="finite horizon (default: the model's, if any)")
    group.add_argument("--discount", type=float, help="discounted value iteration with this discount")
    p.add_argument("--fixed-action", help="also evaluate always taking this action (default: noop, if there is one)")
    p.add_argument("--policy", metavar="FILE", help="write the optimal policy (per step, or stationary when discounted) to this .npz file")
    p.add_argument("--param", **param)
    p.set_defaults(run=cmd_solve)

    p = sub.add_parser("simulate", help="mean return of a policy (fmdp solve --policy) or an agent, with its 95%% interval")
    p.add_argument("domain", **domain)
    p.add_argument("--policy", metavar="FILE", help="a policy file written by fmdp solve --policy")
    p.add_argument("--agent", choices=["random", "noop"], help="a baseline agent instead: uniform over ψ's actions, or always noop")
    p.add_argument("--episodes", type=int, default=1000, help="episodes to run (default 1000)")
    p.add_argument("--seed", type=int, default=0, help="episode k is seeded with SEED + k (default 0)")
    p.add_argument("--steps", type=int, help="steps per episode (default: the horizon; discounted: until the discount falls below 1e-6)")
    p.add_argument(
        "--log",
        metavar="FILE",
        help="write every step as a row of this CSV file (episode, step, the state's features, action, reward, flags)",
    )
    p.add_argument("--param", **param)
    p.set_defaults(run=cmd_simulate)

    p = sub.add_parser("export", help="write a domain in another format")
    p.add_argument("domain", **domain)
    p.add_argument("--format", choices=["spudd"], default="spudd", help="the format to write (default spudd)")
    p.add_argument("--out", help="the file to write (default: standard output)")
    p.add_argument("--param", **param)
    p.set_defaults(run=cmd_export)

    p = sub.add_parser("render", help="write a PNG picture of a domain's state")
    p.add_argument(
        "domain",
        help=f"a domain (as for info); those with a picture of their own: {', '.join(renderer_names())}; "
        "any other is drawn as its features and values",
    )
    p.add_argument("--out", required=True, help="the PNG file to write")
    p.add_argument("--param", **param)
    p.add_argument("--seed", type=int, default=0, help="the seed of the random steps (default 0)")
    p.add_argument("--steps", type=int, default=20, help="random steps before the picture")
    p.set_defaults(run=cmd_render)

    p = sub.add_parser(
        "reproduce",
        help="run a registered experiment (e.g. figure2 --quick)",
        epilog=f"experiments (each has its own options: fmdp reproduce NAME --help):\n{experiment_listing()}",
    )
    p.add_argument("name", nargs="?", help="the experiment to run (listed below)")
    p.add_argument("arguments", nargs=argparse.REMAINDER, help="the experiment's own options (see NAME --help)")
    p.set_defaults(run=cmd_reproduce)

    p = sub.add_parser("bench", help="run a benchmark and print its figures", epilog=f"benchmarks:\n{benchmark_listing()}")
    p.add_argument("name", help="the benchmark to run (listed below)")
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    p.set_defaults(run=cmd_bench)

    for name in command_names():  # commands of the layers above (fmdp learn): their own parsers take every argument
        p = sub.add_parser(name, help=command_descriptions.get(name, ""), add_help=False)
        p.add_argument("arguments", nargs=argparse.REMAINDER, help=f"the arguments of fmdp {name} (fmdp {name} --help)")
        p.set_defaults(run=lambda args, name=name: int(command(name)(args.arguments) or 0))
    return parser


def _split_command(argv: list[str]) -> tuple[list[str], list[str] | None]:
    """(fmdp's own arguments up to a registered command's name, that command's arguments) — or (argv, None)."""
    k = 0
    while k < len(argv) and argv[k].startswith("-"):
        k += 2 if argv[k] == "--mechanisms" else 1
    if k < len(argv) and argv[k] in command_names():
        return argv[: k + 1], argv[k + 1 :]
    return argv, None


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; user errors, interrupts, closed pipes and bugs each end in one stderr line.

    Exit status: 0 done, 2 a user error (or a closed pipe), 130 Ctrl-C, 143 SIGTERM, 1 an internal
    error (set ``FMDP_DEBUG=1`` for its traceback).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    head, rest = _split_command(argv)
    parser = build_parser()
    if not argv:  # bare `fmdp`: the usage and the commands, as a user error
        parser.print_usage(sys.stderr)
        print("fmdp: error: a command is needed (fmdp --help describes each)", file=sys.stderr)
        return 2
    args = parser.parse_args(head)
    if rest is not None:  # a command of a layer above: every argument after its name is its own (--help included)
        args.arguments = rest
    previous = signal.signal(signal.SIGTERM, raise_interrupted)
    try:
        _allow(args.mechanisms)
        return args.run(args)
    except Interrupted as exc:
        print(f"interrupted ({exc})", file=sys.stderr)
        return 128 + exc.signum
    except DomainError as exc:
        for problem in exc.problems:
            print(str(problem), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `fmdp info X | head -1`: the reader has what it wanted; end quietly, as Unix tools do
        _silence_stdout()
        return 0
    except Exception as exc:
        if os.environ.get("FMDP_DEBUG"):
            raise
        message = " ".join(str(exc).split())[:300]
        print(
            f"fmdp: internal error, {type(exc).__name__}: {message} (a bug: please report it; FMDP_DEBUG=1 shows the traceback)",
            file=sys.stderr,
        )
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)
        try:
            sys.stdout.flush()  # a pipe closed after the last write fails here, not at exit
        except BrokenPipeError:
            _silence_stdout()


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's own flush at exit has nothing to complain of."""
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except OSError:
        pass


if __name__ == "__main__":
    sys.exit(main())
