"""The registries plugins fill for the command line: benchmarks, renderers, experiments and
commands, each a name bound to a ``"module:function"`` string (registered by plugins, resolved on
first use).  Below :mod:`fmdp.cli`, so that ``import fmdp`` (whose ``register_*`` functions are
these) never imports the command line."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fmdp.errors import DomainError, did_you_mean
from fmdp.formats.catalog import load_plugins, resolve

__all__ = [
    "register_benchmark",
    "register_renderer",
    "register_experiment",
    "register_command",
    "benchmark",
    "benchmark_names",
    "benchmark_listing",
    "renderer",
    "renderer_names",
    "experiment",
    "experiment_names",
    "experiment_listing",
    "command",
    "command_names",
    "command_descriptions",
    "experiment_plan",
    "plan_listing",
]


class _Targets:
    """Named ``"module:function"`` targets of one kind (benchmarks, renderers, experiments)."""

    def __init__(self, kind: str, described: str, initial: dict[str, tuple[str, str]] | None = None) -> None:
        self.kind, self.described = kind, described
        self.targets = {name: target for name, (target, _) in (initial or {}).items()}
        self.descriptions = {name: text for name, (_, text) in (initial or {}).items()}

    def register(self, name: str, target: str, description: str = "") -> None:
        self.targets[name] = target
        self.descriptions[name] = description

    def names(self) -> list[str]:
        load_plugins()
        return sorted(self.targets)

    def listing(self) -> str:
        """One line per target: its name and what it does (for ``--help``)."""
        names = self.names()
        width = max(map(len, names), default=0)
        return "\n".join(f"  {name:<{width}}  {self.descriptions.get(name, '')}".rstrip() for name in names)

    def get(self, name: str) -> Callable[..., Any]:
        load_plugins()
        if name not in self.targets:
            raise DomainError(
                self.kind, f"{self.described} ({', '.join(sorted(self.targets)) or 'none'})", repr(name), did_you_mean(name, self.targets)
            )
        return resolve(self.targets[name])


_BENCHMARKS = _Targets(
    "benchmark",
    "a benchmark",
    {
        "kernel": ("fmdp.cli.benchmarks:kernel", "eq. 2 probabilities and sampling per second against pgmpy; loading; bytes"),
        "spudd": ("fmdp.cli.benchmarks:spudd", "parse and compile the IPPC files, solve each instance that fits, V*(s0)"),
        "rddl": ("fmdp.cli.benchmarks:rddl", "import RDDL problems; fmdp's compiled step and environment against pyRDDLGym's simulator"),
        "env": (
            "fmdp.cli.env_benchmark:env",
            "single, Gymnasium-vectorised and native vector environments against pyRDDLGym and the bare compiled step",
        ),
    },
)
_RENDERERS = _Targets("render", "a domain with a renderer")
_EXPERIMENTS = _Targets("reproduce", "an experiment")
_COMMANDS = _Targets(
    "command",
    "a command",
    {
        "sweep": ("fmdp.cli.sweep:main", "an experiment over a grid of its options, on local processes or Dask (fmdp sweep --help)"),
        "rddl": (
            "fmdp.cli.rddl_survey:main",
            "rddlrepository's problems: list them, or import (and solve) each and tabulate (fmdp rddl --help)",
        ),
    },
)
_PLANS = _Targets("sweep", "an experiment that can be swept")


def register_benchmark(name: str, target: str, description: str = "") -> None:
    """Register ``fmdp bench NAME`` as the function named by ``"module:function"`` (taking quick=)."""
    _BENCHMARKS.register(name, target, description)


def register_renderer(name: str, target: str, description: str = "") -> None:
    """Register ``fmdp render NAME`` as ``"module:function"`` taking (out, seed, steps)."""
    _RENDERERS.register(name, target, description)


def register_experiment(name: str, target: str, description: str = "", plan: str = "") -> None:
    """Register ``fmdp reproduce NAME [ARGS...]`` as ``"module:function"`` taking the argument list;
    ``plan`` (``"module:function"``: argument list → :class:`fmdp.cli.runs.Plan`) makes it sweepable (``fmdp sweep NAME``)."""
    _EXPERIMENTS.register(name, target, description)
    if plan:
        _PLANS.register(name, plan, description)


def register_command(name: str, target: str, description: str = "") -> None:
    """Register ``fmdp NAME [ARGS...]`` as ``"module:function"`` taking the argument list (a layer above fmdp adds its commands)."""
    _COMMANDS.register(name, target, description)


benchmark, benchmark_names, benchmark_listing = _BENCHMARKS.get, _BENCHMARKS.names, _BENCHMARKS.listing
command, command_names, command_descriptions = _COMMANDS.get, _COMMANDS.names, _COMMANDS.descriptions
renderer, renderer_names = _RENDERERS.get, _RENDERERS.names
experiment, experiment_names, experiment_listing = _EXPERIMENTS.get, _EXPERIMENTS.names, _EXPERIMENTS.listing
experiment_plan, plan_listing = _PLANS.get, _PLANS.listing
