"""The ``fmdp`` command line: check, info, prob, solve, export, render, reproduce, bench.

Every user error (a malformed file, an unknown name, a bad argument) is printed as one line per
problem on stderr, naming the file and field, with exit status 2 and never a traceback.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from .errors import DomainError
from .mdp import StructuredMDP
from .registry import benchmark, benchmark_names, domain_names, load, make

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error and exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def _parameter(text: str) -> tuple[str, object]:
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
    overrides = dict(parameters)
    path = Path(target)
    if path.suffix in (".toml", ".spudd", ".dat") or path.exists():
        return load(path, **overrides)
    return make(target, **overrides)


def _assignment(text: str, flag: str) -> dict[str, str]:
    out = {}
    for item in text.replace(",", " ").split():
        name, sep, value = item.partition("=")
        if not sep:
            raise DomainError(flag, "VAR=STATE pairs separated by commas", repr(item))
        out[name] = value
    return out


# --- commands ---------------------------------------------------------------------------------
def cmd_check(args: argparse.Namespace) -> int:
    mdp = load(args.file, **dict(args.param))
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
    from .describe import describe

    print(describe(mdp))
    return 0


def cmd_prob(args: argparse.Namespace) -> int:
    mdp = open_domain(args.domain, args.param)
    state = _assignment(args.state, "--state")
    next_state = _assignment(args.next, "--next")
    features = args.features.replace(",", " ").split() if args.features else None
    p = mdp.probability(next_state, state, args.action, features)
    lp = mdp.log_probability(next_state, state, args.action, features)
    what = "P" if features is None else f"P_J (J = {', '.join(features)})"
    print(f"{what} = {p!r}")
    print(f"log {what} = {lp!r}" + ("" if math.isfinite(lp) else "  (impossible transition)"))
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    from .registry import renderer

    render = renderer(args.domain)
    if args.steps < 0:
        raise DomainError("--steps", "a number of steps >= 0", str(args.steps))
    out = Path(args.out)
    if not out.parent.exists():
        raise DomainError("--out", "a path in an existing folder", str(out))
    print(f"wrote {render(str(out), seed=args.seed, steps=args.steps)}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from .registry import experiment

    return int(experiment(args.name)(args.arguments) or 0)


def cmd_solve(args: argparse.Namespace) -> int:
    import time

    from .solve import solve

    mdp = open_domain(args.domain, args.param)
    if args.horizon is not None and args.horizon < 1:
        raise DomainError("--horizon", "a positive number of steps", str(args.horizon))
    if args.discount is not None and not 0 <= args.discount < 1:
        raise DomainError("--discount", "a discount in [0, 1)", str(args.discount))
    fixed = args.fixed_action or ("noop" if "noop" in mdp.actions else None)
    start = time.perf_counter()
    sol = solve(mdp, horizon=args.horizon, discount=args.discount, fixed_action=fixed)
    seconds = time.perf_counter() - start
    how = f"horizon {sol.horizon}" if sol.horizon else f"discount {sol.discount:g}, {sol.iterations} iterations"
    print(f"{mdp.name}: {mdp.space.size:,} states, {len(mdp.actions)} actions; {how}; {sol.method} backups; {seconds:.2f} s")
    print(f"V*(s0) = {sol.value!r}")
    print(f"first greedy action: {sol.first_action}")
    print(f"V(s0), uniform-random policy = {sol.random_value!r}")
    if sol.fixed_action is not None:
        print(f"V(s0), always {sol.fixed_action} = {sol.fixed_value!r}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from .spudd import write_spudd

    text = write_spudd(open_domain(args.domain, args.param))
    if args.out:
        Path(args.out).write_text(text)
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(text)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    return int(benchmark(args.name)(quick=args.quick) or 0)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="fmdp", description="Factored MDPs as per-action 2-TBNs.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    param = dict(type=_parameter, action="append", default=[], metavar="NAME=VALUE", help="override a declared parameter")

    p = sub.add_parser("check", help="validate a domain file")
    p.add_argument("file")
    p.add_argument("--param", **param)
    p.add_argument("--no-pgmpy", dest="pgmpy", action="store_false", help="skip building the pgmpy models")
    p.set_defaults(run=cmd_check)

    p = sub.add_parser("info", help="describe a domain (file or registered name)")
    p.add_argument("domain", help=f"a domain file or one of: {', '.join(domain_names())}")
    p.add_argument("--param", **param)
    p.set_defaults(run=cmd_info)

    p = sub.add_parser("prob", help="P(s' | s, a) and log P by eq. 2")
    p.add_argument("domain")
    p.add_argument("--state", required=True, metavar="VAR=STATE,...")
    p.add_argument("--action", required=True)
    p.add_argument("--next", required=True, metavar="VAR=STATE,...")
    p.add_argument("--features", metavar="VAR,...", help="project the product onto these next-slice features")
    p.add_argument("--param", **param)
    p.set_defaults(run=cmd_prob)

    p = sub.add_parser("solve", help="exact V*(s0) by backward induction or value iteration")
    p.add_argument("domain")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--horizon", type=int, help="finite horizon (default: the model's, if any)")
    group.add_argument("--discount", type=float, help="discounted value iteration with this discount")
    p.add_argument("--fixed-action", help="also evaluate always taking this action (default: noop, if there is one)")
    p.add_argument("--param", **param)
    p.set_defaults(run=cmd_solve)

    p = sub.add_parser("export", help="write a domain in another format")
    p.add_argument("domain")
    p.add_argument("--format", choices=["spudd"], default="spudd")
    p.add_argument("--out", help="the file to write (default: standard output)")
    p.add_argument("--param", **param)
    p.set_defaults(run=cmd_export)

    p = sub.add_parser("render", help="write a PNG picture of a domain's state")
    p.add_argument("domain")
    p.add_argument("--out", required=True, help="the PNG file to write")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=20, help="random steps before the picture")
    p.set_defaults(run=cmd_render)

    p = sub.add_parser("reproduce", help="run a registered experiment (e.g. figure2 --quick)", add_help=False)
    p.add_argument("name")
    p.add_argument("arguments", nargs=argparse.REMAINDER, help="the experiment's own options (see NAME --help)")
    p.set_defaults(run=cmd_reproduce)

    p = sub.add_parser("bench", help="run a benchmark and print its figures")
    p.add_argument("name", help=f"one of: {', '.join(benchmark_names())}")
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    p.set_defaults(run=cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except DomainError as exc:
        for problem in exc.problems:
            print(str(problem), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
