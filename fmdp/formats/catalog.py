"""The catalog of registered domains: names → declaration files, and loading any domain.

``fmdp.make("sysadmin", n=4)`` loads a registered domain with parameter overrides,
``fmdp.make("rddl:SysAdmin_MDP_ippc2011/1")`` an RDDL problem of rddlrepository, and
``fmdp.load(path)`` any domain file (TOML, SPUDD or RDDL).  Packages built on fmdp (``domains``)
register their entries from an entry point in the group ``fmdp.plugins`` (the Gymnasium
``entry_point`` pattern), loaded on the first look-up, so fmdp never imports a higher layer;
:func:`resolve` turns their ``"module:function"`` strings into objects.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from fmdp.errors import DomainError, did_you_mean
from fmdp.model.mdp import StructuredMDP

__all__ = ["register", "make", "load", "open_domain", "domain_names", "domain_path", "resolve", "load_plugins", "PLUGIN_GROUP"]

PLUGIN_GROUP = "fmdp.plugins"


@dataclass(frozen=True)
class DomainEntry:
    name: str
    path: Path
    description: str = ""


_DOMAINS: dict[str, DomainEntry] = {}
_plugins_loaded = False


def load_plugins() -> None:
    """Run every installed ``fmdp.plugins`` entry point, once.

    Not while a plugin's module is part way through its import and has not yet defined its entry
    point (``import domains`` imports fmdp first, whose import may look domains up): the next
    look-up loads them.
    """
    global _plugins_loaded
    if _plugins_loaded:
        return
    points = list(entry_points(group=PLUGIN_GROUP))
    if any(_initialising(ep.module) and not hasattr(sys.modules[ep.module], ep.attr) for ep in points):
        return
    _plugins_loaded = True
    for ep in points:
        ep.load()()


def _initialising(module: str) -> bool:
    """True while ``module`` is part way through its first import."""
    return getattr(getattr(sys.modules.get(module), "__spec__", None), "_initializing", False)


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


def domain_names() -> list[str]:
    load_plugins()
    return sorted(_DOMAINS)


def domain_path(name: str) -> Path:
    load_plugins()
    try:
        return _DOMAINS[name].path
    except KeyError:
        raise DomainError(
            "domain",
            f"a registered domain ({', '.join(sorted(_DOMAINS)) or 'none'}) or a file path",
            repr(name),
            did_you_mean(name, _DOMAINS),
        ) from None


def _load_rddl(spec: str, overrides: dict) -> StructuredMDP:
    from fmdp.formats.rddl import load_rddl

    if overrides:
        raise DomainError(spec, "no parameter overrides (an RDDL instance fixes its non-fluents)", ", ".join(overrides))
    return load_rddl(spec)


def load(path: str | Path, **overrides: Any) -> StructuredMDP:
    """Load any domain file: TOML (parameters may be overridden by keyword), SPUDD (.spudd, .dat)
    or RDDL (``domain.rddl,instance.rddl``, or one .rddl file holding both)."""
    from fmdp.formats.rddl.source import is_rddl_spec

    if is_rddl_spec(path):
        return _load_rddl(str(path), overrides)
    if Path(path).suffix in (".spudd", ".dat"):
        from fmdp.formats.spudd import load_spudd

        if overrides:
            raise DomainError(str(path), "no parameter overrides (a SPUDD file has no parameters)", ", ".join(overrides))
        return load_spudd(path)
    from fmdp.formats.loader import load_toml

    return load_toml(path, (), domain_path, **overrides)


def open_domain(target: str | Path, **overrides: Any) -> StructuredMDP:
    """A domain from a file path (TOML, SPUDD or RDDL), an RDDL problem of rddlrepository
    (``rddl:Wildfire_MDP_ippc2014/1``) or a registered name, with parameter overrides."""
    from fmdp.formats.rddl.source import is_rddl_spec

    if is_rddl_spec(target):
        return _load_rddl(str(target), overrides)
    path = Path(target)
    if path.suffix in (".toml", ".spudd", ".dat") or path.exists():
        return load(path, **overrides)
    return make(str(target), **overrides)


def make(name: str, **overrides: Any) -> StructuredMDP:
    """Load the registered domain ``name`` with parameter overrides (``make("sysadmin", n=4)``),
    or an RDDL problem (``make("rddl:Wildfire_MDP_ippc2014/1")``)."""
    from fmdp.formats.rddl.source import PREFIX

    if str(name).startswith(PREFIX):
        return _load_rddl(str(name), overrides)
    return load(domain_path(name), **overrides)
