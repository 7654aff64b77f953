"""``fmdp rddl list`` and ``fmdp rddl table``: what rddlrepository holds, and what fmdp makes of it.

``fmdp rddl table`` imports instance 1 (or a problem's only instance) of every problem, each in
its own child process with a time limit, and writes one Markdown row per problem as soon as it
is known: the ground size (state features, states, joint actions, largest CPD), the import time,
and V*(s0) at the instance's horizon when the exact solver fits (|S| at most 2^24 and its (A, S)
arrays within ``--memory-gib``), else the reason — the construct fmdp refuses, the size, or the
time limit.  Progress goes to stderr; Ctrl-C stops within a second and keeps the rows written.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

from fmdp.errors import DomainError

__all__ = ["main", "survey"]

HEADER = (
    "| problem | instance | state features | states | joint actions | largest CPD | import | V*(s0) (horizon) |\n"
    "| --- | --- | ---: | ---: | ---: | ---: | ---: | --- |\n"
)


def survey(spec: str, solve_seconds: float, memory_gib: float) -> dict:
    """What importing (and, where it fits, solving) one problem gives, as a JSON-able dict."""
    from fmdp.formats.rddl import load_rddl
    from fmdp.solve.exact import MAX_STATES, solve

    start = time.perf_counter()
    try:
        mdp = load_rddl(spec)
    except DomainError as exc:
        return {"error": f"{exc.problem.field}: expected {exc.problem.expected}, found {exc.problem.found}"}
    seconds = time.perf_counter() - start
    out = {
        "features": len(mdp.space),
        "states": math.prod(int(c) for c in mdp.space.cards),
        "actions": len(mdp.actions),
        "largest_cpd": max(c.table.size for net in mdp.networks.values() for c in net.cpds.values()),
        "import": seconds,
        "horizon": mdp.horizon,
    }
    need = 4 * 8 * len(mdp.actions) * out["states"]  # rewards, Q, ψ and backups: (A, S) arrays
    if out["states"] > MAX_STATES:
        out["reason"] = f"2^{math.log2(out['states']):.1f} states, past the exact solver's 2^24"
    elif need > memory_gib * 2**30:
        out["reason"] = f"the solver's (A, S) arrays need {need / 2**30:.0f} GiB"
    else:
        start = time.perf_counter()
        out["value"] = solve(mdp).value
        out["solve"] = time.perf_counter() - start
    return out


def _row(name: str, instance: str, result: dict) -> str:
    if "error" in result:
        return f"| {name} | {instance} | — | — | — | — | — | refused: {result['error']} |\n"
    value = f"{result['value']:.4f} ({result['horizon']}; {result['solve']:.0f} s)" if "value" in result else result.get("reason", "")
    return (
        f"| {name} | {instance} | {result['features']} | {result['states']:,} | {result['actions']} | "
        f"{result['largest_cpd']:,} | {result['import']:.2f} s | {value} |\n"
    )


def _child(spec: str, solve_seconds: float, memory_gib: float, timeout: float) -> dict:
    code = (
        f"import json, sys; from fmdp.cli.rddl_survey import survey; print(json.dumps(survey({spec!r}, {solve_seconds!r}, {memory_gib!r})))"
    )
    try:
        run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"error": f"no result within {timeout:.0f} s (import and solve)"}
    lines = run.stdout.strip().splitlines()
    if run.returncode != 0 or not lines:
        last = (run.stderr.strip().splitlines() or ["no output"])[-1]
        return {"error": f"the import failed: {last[:200]}"}
    return json.loads(lines[-1])


def _problems() -> list[tuple[str, str]]:
    from fmdp.formats.rddl.source import repository_manager

    manager = repository_manager()
    out = []
    for name in sorted(manager.list_problems()):
        instances = [str(i) for i in manager.get_problem(name).list_instances()]
        out.append((name, "1" if "1" in instances else instances[0]))
    return out


def main(argv: list[str]) -> int:
    from fmdp.cli.main import CommandParser

    parser = CommandParser(prog="fmdp rddl", description="RDDL problems of rddlrepository: list them, or import every one and tabulate.")
    sub = parser.add_subparsers(dest="what", required=True, parser_class=CommandParser)
    sub.add_parser("list", help="every problem and its instances")
    table = sub.add_parser("table", help="import (and solve where it fits) instance 1 of every problem; Markdown rows")
    table.add_argument("--out", help="the Markdown file to write (default: standard output)")
    table.add_argument("--timeout", type=float, default=1800.0, help="seconds per problem, import and solve")
    table.add_argument("--memory-gib", type=float, default=8.0, help="largest (A, S) solver arrays to attempt, GiB")
    table.add_argument("--problems", nargs="*", help="only these problems (default: all)")
    args = parser.parse_args(argv)
    if args.what == "list":
        from fmdp.formats.rddl.source import repository_manager

        for name, _ in _problems():
            print(f"{name}: instances {', '.join(map(str, repository_manager().get_problem(name).list_instances()))}")
        return 0
    if args.timeout <= 0 or args.memory_gib <= 0:
        raise DomainError("--timeout/--memory-gib", "positive numbers", f"{args.timeout}, {args.memory_gib}")
    problems = [p for p in _problems() if not args.problems or p[0] in args.problems]
    out = open(args.out, "w") if args.out else sys.stdout
    try:
        out.write(HEADER)
        out.flush()
        for k, (name, instance) in enumerate(problems, 1):
            print(f"[{k}/{len(problems)}] {name}/{instance}", file=sys.stderr, flush=True)
            out.write(_row(name, instance, _child(f"rddl:{name}/{instance}", args.timeout, args.memory_gib, args.timeout)))
            out.flush()
    finally:
        if out is not sys.stdout:
            out.close()
    return 0
