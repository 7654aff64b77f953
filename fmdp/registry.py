"""Registries of domains and benchmarks, found through ``"module:function"`` strings.

``fmdp.make("sysadmin", n=4)`` loads a registered domain with parameter overrides and
``fmdp.load(path)`` any domain file.  Packages built on fmdp (``domains``) register their entries
from an entry point in the group ``fmdp.plugins`` (the Gymnasium ``entry_point`` pattern), which
is loaded on the first look-up, so fmdp never imports a higher layer.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from .errors import DomainError, did_you_mean
from .mdp import StructuredMDP

__all__ = ["register", "register_benchmark", "register_renderer", "register_experiment", "renderer", "experiment", "make", "load", "open_domain", "domain_names", "domain_path", "benchmark", "benchmark_names", "resolve", "register_command", "command", "command_names"]

PLUGIN_GROUP = "fmdp.plugins"


@dataclass(frozen=True)
class DomainEntry:
    name: str
    path: Path
    description: str = ""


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
        _load_plugins()
        return sorted(self.targets)

    def listing(self) -> str:
        """One line per target: its name and what it does (for ``--help``)."""
        names = self.names()
        width = max(map(len, names), default=0)
        return "\n".join(f"  {name:<{width}}  {self.descriptions.get(name, '')}".rstrip() for name in names)

    def get(self, name: str) -> Callable[..., Any]:
        _load_plugins()
        if name not in self.targets:
            raise DomainError(self.kind, f"{self.described} ({', '.join(sorted(self.targets)) or 'none'})", repr(name), did_you_mean(name, self.targets))
        return resolve(self.targets[name])


_DOMAINS: dict[str, DomainEntry] = {}
_BENCHMARKS = _Targets("benchmark", "a benchmark", {
    "kernel": ("fmdp.benchmarks:kernel", "eq. 2 probabilities and sampling per second against pgmpy; loading; bytes"),
    "spudd": ("fmdp.benchmarks:spudd", "parse and compile the IPPC files, solve each instance that fits, V*(s0)"),
})
_RENDERERS = _Targets("render", "a domain with a renderer")
_EXPERIMENTS = _Targets("reproduce", "an experiment")
_COMMANDS = _Targets("command", "a command")
_plugins_loaded = False


def _load_plugins() -> None:
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    for ep in entry_points(group=PLUGIN_GROUP):
        ep.load()()


def resolve(target: str) -> Callable[..., Any]:
    """The object named by ``"module:attribute"``."""
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def register(name: str, path: str | Path, description: str = "") -> None:
    """Register a domain file under ``name`` (re-registering the same path is harmless)."""
    path = Path(path)
    old = _DOMAINS.get(name)
    if old is not None and old.path != path:
        raise ValueError(f"domain {name!r} is already registered for {old.path}")
    _DOMAINS[name] = DomainEntry(name, path, description)


def register_benchmark(name: str, target: str, description: str = "") -> None:
    """Register ``fmdp bench NAME`` as the function named by ``"module:function"`` (taking quick=)."""
    _BENCHMARKS.register(name, target, description)


def register_renderer(name: str, target: str, description: str = "") -> None:
    """Register ``fmdp render NAME`` as ``"module:function"`` taking (out, seed, steps)."""
    _RENDERERS.register(name, target, description)


def register_experiment(name: str, target: str, description: str = "") -> None:
    """Register ``fmdp reproduce NAME [ARGS...]`` as ``"module:function"`` taking the argument list."""
    _EXPERIMENTS.register(name, target, description)


def register_command(name: str, target: str, description: str = "") -> None:
    """Register ``fmdp NAME [ARGS...]`` as ``"module:function"`` taking the argument list (a layer above fmdp adds its commands)."""
    _COMMANDS.register(name, target, description)


benchmark, benchmark_names, benchmark_listing = _BENCHMARKS.get, _BENCHMARKS.names, _BENCHMARKS.listing
command, command_names, command_descriptions = _COMMANDS.get, _COMMANDS.names, _COMMANDS.descriptions
renderer, renderer_names = _RENDERERS.get, _RENDERERS.names
experiment, experiment_names, experiment_listing = _EXPERIMENTS.get, _EXPERIMENTS.names, _EXPERIMENTS.listing


def domain_names() -> list[str]:
    _load_plugins()
    return sorted(_DOMAINS)


def domain_path(name: str) -> Path:
    _load_plugins()
    try:
        return _DOMAINS[name].path
    except KeyError:
        raise DomainError("domain", f"a registered domain ({', '.join(sorted(_DOMAINS)) or 'none'}) or a file path", repr(name), did_you_mean(name, _DOMAINS)) from None


def load(path: str | Path, **overrides: Any) -> StructuredMDP:
    """Load any domain file: TOML (parameters may be overridden by keyword) or SPUDD (.spudd, .dat)."""
    if Path(path).suffix in (".spudd", ".dat"):
        from .spudd import load_spudd

        if overrides:
            raise DomainError(str(path), "no parameter overrides (a SPUDD file has no parameters)", ", ".join(overrides))
        return load_spudd(path)
    from .loader import load_toml

    return load_toml(path, **overrides)


def open_domain(target: str | Path, **overrides: Any) -> StructuredMDP:
    """A domain from a file path (TOML or SPUDD) or a registered name, with parameter overrides."""
    path = Path(target)
    if path.suffix in (".toml", ".spudd", ".dat") or path.exists():
        return load(path, **overrides)
    return make(str(target), **overrides)


def make(name: str, **overrides: Any) -> StructuredMDP:
    """Load the registered domain ``name`` with parameter overrides (``make("sysadmin", n=4)``)."""
    return load(domain_path(name), **overrides)
