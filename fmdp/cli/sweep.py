"""``fmdp sweep EXPERIMENT --grid option=v1,v2,... [--grid ...] [ARGS...]``: an experiment's runs
over the product of option values, on one pool of workers (local processes or Dask).

A grid key is one of the experiment's own options, written without its dashes (``--grid
instruction-prob=0,0.1,0.5``), so each setting is exactly the command ``fmdp reproduce
EXPERIMENT ARGS --instruction-prob 0.1`` and is checked by the experiment's own parser. Each
setting's runs go to ``OUT/<option=value,...>/`` (self-verifying run files, resumable, the same
per-run seeds in every setting and under every executor); then one tidy table ``OUT/sweep.csv``
(one row per setting × label × run: the grid values, the label, the run, its seed, and the
experiment's per-run numbers) and ``OUT/sweep.png`` (one panel per setting, each label's mean
curve with a 95% band).  An experiment whose plan names a ``summary`` (Figure 2: its claims'
measures) also gets ``OUT/summary.csv`` and ``summary.txt`` (one row per setting: each measure's
mean and 95% interval over the setting's runs) and ``OUT/summary.png`` (each measure against the
settings, with its interval).
"""

from __future__ import annotations

import argparse
import csv
import io
import itertools
import os
from collections.abc import Sequence
from pathlib import Path

from fmdp.plugins import experiment_plan, plan_listing
from fmdp.cli.runs import Plan, executor, load_runs, run_plans, run_seed
from fmdp.errors import DomainError
from fmdp.files import write_atomically
from fmdp.formats.catalog import resolve
from fmdp.render.curves import plot_estimates, plot_panels

__all__ = ["main", "grid_points", "tidy_rows", "summary_lines", "write_summary"]

SWEEP_OWN = {"out", "workers"}  # options the sweep sets for every setting: not grid keys


def _grid(text: str) -> tuple[str, list[str]]:
    key, sep, values = text.partition("=")
    key = key.strip().lstrip("-")
    items = [v.strip() for v in values.split(",") if v.strip()]
    if not sep or not key or not items:
        raise argparse.ArgumentTypeError(f"expected OPTION=V1,V2,... (an option of the experiment, without its dashes), found {text!r}")
    return key, items


def parser() -> argparse.ArgumentParser:
    from fmdp.cli.main import CommandParser

    p = CommandParser(
        prog="fmdp sweep",
        description="An experiment over the product of option values; every other argument goes to the experiment.",
        epilog=f"sweepable experiments:\n{plan_listing()}\n\nexample: fmdp sweep learn pursuit --grid instruction-prob=0,0.1,0.5 --runs 5 --role-block 10",
    )
    p.add_argument("experiment", help="a sweepable experiment (listed below)")
    p.add_argument(
        "--grid",
        type=_grid,
        action="append",
        default=[],
        metavar="OPTION=V1,V2,...",
        help="values of one of the experiment's options (repeatable: the product is swept)",
    )
    p.add_argument("--out", help="output folder (default results/sweep/EXPERIMENT)")
    p.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="local worker processes, or the LocalCluster's with --dask local (default: the number of cores)",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument("--dask", choices=["local"], help="run on a Dask LocalCluster of --workers processes (needs fmdp[dask])")
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on the workers of a running Dask scheduler (needs fmdp[dask])")
    return p


def grid_points(grid: Sequence[tuple[str, list[str]]]) -> list[tuple[tuple[str, str], ...]]:
    """Every combination of the grid's values, in the order given."""
    if not grid:
        raise DomainError("--grid", "at least one OPTION=V1,V2,...", "none")
    keys = [k for k, _ in grid]
    own = sorted({k for k in keys if k in SWEEP_OWN})
    if own:
        raise DomainError("--grid", "an option of the experiment (the sweep itself sets --out and --workers per setting)", ", ".join(own))
    repeated = sorted({k for k in keys if keys.count(k) > 1})
    if repeated:
        raise DomainError("--grid", "each option once", f"{', '.join(repeated)} more than once")
    return [tuple(zip(keys, values)) for values in itertools.product(*(v for _, v in grid))]


def _name(point: tuple[tuple[str, str], ...]) -> str:
    return ",".join(f"{k}={v}" for k, v in point)


def tidy_rows(
    plans: Sequence[Plan], points: Sequence[tuple[tuple[str, str], ...]], results: Sequence[dict]
) -> tuple[list[str], list[dict]]:
    """The sweep's table: one row per setting × label × run, the grid values first (``results``: each plan's loaded runs)."""
    rows = []
    for plan, point, runs in zip(plans, points, results):
        metrics = resolve(plan.metrics) if plan.metrics else (lambda arrays, label, settings: {})
        for i, label in enumerate(plan.labels):
            for r, arrays in enumerate(runs[label]):
                rows.append(
                    {**dict(point), "label": label, "run": r, "seed": run_seed(plan.seed, r, i), **metrics(arrays, label, plan.settings)}
                )
    keys = [k for k, _ in points[0]] + ["label", "run", "seed"]
    columns = keys + sorted({c for row in rows for c in row} - set(keys))
    return columns, rows


def _csv(columns: list[str], rows: list[dict]) -> str:
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=columns, restval="", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow(
            {k: (("" if v != v else repr(float(v))) if isinstance(v, float) else v) for k, v in row.items()}
        )  # NaN: an empty cell
    return text.getvalue()


def summary_lines(points: Sequence[tuple[tuple[str, str], ...]], summaries: Sequence[dict]) -> list[str]:
    """The text of ``summary.txt``: per measure, each setting's mean and 95% interval."""
    width = max(len(_name(p)) for p in points) + 2
    lines = ["Per setting: mean [95% interval] over its runs.", ""]
    for n in summaries[0]:
        lines.append(n)
        lines += [f"  {_name(point):{width}} {s[n].text(2)}" for point, s in zip(points, summaries)]
        lines.append("")
    return lines


def write_summary(out: Path, points: Sequence[tuple[tuple[str, str], ...]], summaries: Sequence[dict]) -> list[Path]:
    """``summary.csv``, ``summary.txt`` and ``summary.png``: per setting, each measure's mean and 95% interval (its Estimate)."""
    names = list(summaries[0])
    keys = [k for k, _ in points[0]]
    rows = [
        {
            **dict(point),
            **{f"{n} {part}": value for n in names for part, value in zip(("mean", "low", "high"), (s[n].mean, s[n].low, s[n].high))},
        }
        for point, s in zip(points, summaries)
    ]
    write_atomically(out / "summary.csv", _csv(keys + [c for c in rows[0] if c not in keys], rows))
    lines = summary_lines(points, summaries)
    write_atomically(out / "summary.txt", "\n".join(lines))
    print("\n".join(lines))
    return [out / "summary.csv", out / "summary.txt", plot_estimates({_name(p): s for p, s in zip(points, summaries)}, out / "summary.png")]


def main(argv: Sequence[str] | None = None) -> int:
    args, rest = parser().parse_known_args(argv)
    plan_of = experiment_plan(args.experiment)
    points = grid_points(args.grid)
    out = Path(args.out or f"results/sweep/{args.experiment}")
    plans = [plan_of([*rest, *(a for k, v in point for a in (f"--{k}", v)), "--out", str(out / _name(point))]) for point in points]
    if args.workers < 1:
        raise DomainError("--workers", "at least 1 worker", str(args.workers))
    stopped = run_plans(plans, executor(args.workers, dask=args.dask == "local", scheduler=args.scheduler))
    if stopped is not None:
        return stopped
    results = [load_runs(plan.out, plan.labels, plan.runs) for plan in plans]
    columns, rows = tidy_rows(plans, points, results)
    write_atomically(out / "sweep.csv", _csv(columns, rows))
    print(f"wrote {out / 'sweep.csv'} ({len(rows)} rows: {len(points)} settings x runs x labels)")
    if all(plan.summary for plan in plans):
        for path in write_summary(out, points, [resolve(plan.summary)(runs, plan.settings) for plan, runs in zip(plans, results)]):
            print(f"wrote {path}")
    panels = {
        _name(point): {label: [resolve(plan.curve)(a, label, plan.settings) for a in runs[label]] for label in plan.labels}
        for plan, point, runs in zip(plans, points, results)
        if plan.curve
    }
    if panels:
        print(f"wrote {plot_panels(panels, out / 'sweep.png')}")
    return 0
