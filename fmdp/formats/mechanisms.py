"""Named CPD mechanisms: registered Python functions that return a CPD table (docs/file-format.md, "Mechanism providers").

A declaration names a mechanism and its arguments (``mechanism = "copy"``); nothing in a file is
evaluated.  A mechanism is called as ``fn(child, parents, **arguments)`` with the child's and the
parents' :class:`~fmdp.model.variables.Variable` and returns an array with axes ``[*parents, child]``.
Arguments are checked against the function's signature and annotations before the call, so an
unknown or mistyped argument is reported with the near name.

Register a mechanism with the decorator::

    @fmdp.mechanism("noisy_copy")
    def noisy_copy(child, parents, p: float) -> np.ndarray: ...

**No code from data.** A domain file never decides which Python runs.  Its ``domain.mechanisms``
list only *names* the providers it needs, and a name is honoured when it is

- an installed provider: an entry point of the group ``fmdp.mechanisms`` (``name = "module"``) of
  an installed package — installing a package is the user's decision; or
- a module the caller allowed in Python (:func:`allow_mechanisms`) or with ``fmdp --mechanisms
  MODULE`` on the command line.

Nothing is imported from the file's folder or the working directory on the file's say-so.  A
mechanism of an installed provider is usable only by the files that list that provider, so a
file is valid or not whatever else the process happens to have imported (``fmdp check`` gives
the verdict of a fresh ``fmdp.load``).  Mechanisms registered by the caller's own code (a
notebook, a script, an allowed module) and the built-ins are usable by every file.
"""

from __future__ import annotations

import importlib
import inspect
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from importlib.metadata import entry_points
from typing import Annotated, Any, get_args, get_origin, get_type_hints

import numpy as np

from fmdp.errors import DomainError, did_you_mean
from fmdp.model.variables import Variable

__all__ = [
    "mechanism",
    "get_mechanism",
    "mechanism_names",
    "Mechanism",
    "allow_mechanisms",
    "require_providers",
    "PROVIDER_GROUP",
    "Probability",
    "Range",
]

PROVIDER_GROUP = "fmdp.mechanisms"
_MODULE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")

MechanismFn = Callable[..., np.ndarray]


@dataclass(frozen=True)
class Mechanism:
    """A registered mechanism: its name, function and the arguments it accepts."""

    name: str
    fn: MechanismFn

    @property
    def module(self) -> str:
        return self.fn.__module__

    @property
    def arguments(self) -> dict[str, inspect.Parameter]:
        params = list(inspect.signature(self.fn).parameters.values())[2:]
        return {p.name: p for p in params}

    def check_arguments(self, args: Mapping[str, Any], field: str, parameters: Sequence[str] = ()) -> None:
        """Raise DomainError for an unknown, missing, mistyped or out-of-range argument.

        Types come from the annotations (``float`` takes any finite real, ``int`` only an integer,
        ``str``, ``list``), ranges from ``Annotated[float, Range(lo, hi)]`` (e.g. :data:`Probability`).
        ``parameters`` (the declared parameter names) lets a mistyped reference get its near name.
        """
        accepted = self.arguments
        hints = get_type_hints(self.fn, include_extras=True)
        for key, value in args.items():
            if key not in accepted:
                raise DomainError(
                    f"{field}.{key}",
                    f"an argument of mechanism {self.name!r} ({', '.join(accepted) or 'none'})",
                    repr(key),
                    did_you_mean(key, accepted),
                )
            _check_value(value, hints.get(key), f"{field}.{key}", parameters)
        for key, p in accepted.items():
            if p.default is inspect.Parameter.empty and key not in args:
                raise DomainError(f"{field}", f"argument {key!r} of mechanism {self.name!r}", "none")

    def __call__(
        self, child: Variable, parents: Sequence[Variable], args: Mapping[str, Any], field: str, parameters: Sequence[str] = ()
    ) -> np.ndarray:
        """The table of this mechanism for ``child`` given ``parents`` (shape checked by the caller).

        A DomainError of the mechanism keeps its own field; any other exception is a bug of the
        mechanism or an input it did not foresee, and becomes one located line naming it.
        """
        self.check_arguments(args, field, parameters)
        try:
            with np.errstate(over="raise", invalid="raise", divide="raise", under="ignore"):  # a NaN or inf is the input's fault
                table = self.fn(child, tuple(parents), **args)
                return np.asarray(table, dtype=np.float64)
        except DomainError:
            raise
        except (RecursionError, MemoryError) as exc:
            raise DomainError(field, f"mechanism {self.name!r} to build a table of manageable size", type(exc).__name__) from None
        except Exception as exc:
            raise DomainError(
                field,
                f"arguments mechanism {self.name!r} ({self.module}) can build a table from",
                f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:300],
            ) from None


@dataclass(frozen=True)
class Range:
    """A closed interval ``[low, high]`` that a numeric argument must lie in (``Annotated[float, Range(0, 1)]``)."""

    low: float = -math.inf
    high: float = math.inf


Probability = Annotated[float, Range(0.0, 1.0)]


def _check_value(value: Any, hint: Any, field: str, parameters: Sequence[str]) -> None:
    """``value`` has the annotated type and lies in the annotated range."""
    ranges = [m for m in getattr(hint, "__metadata__", ()) if isinstance(m, Range)]
    kind = get_args(hint)[0] if ranges or get_origin(hint) is Annotated else hint
    if kind in (float, int):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (kind is int and not isinstance(value, int)):
            hint_text = did_you_mean(value, parameters) if isinstance(value, str) else None
            raise DomainError(field, f"{'an integer' if kind is int else 'a number'} or the name of a parameter", repr(value), hint_text)
        if not math.isfinite(value):
            raise DomainError(field, "a finite number", repr(value))
        for r in ranges:
            if not r.low <= value <= r.high:
                raise DomainError(field, f"a number in [{r.low:g}, {r.high:g}]", repr(value))
    elif kind is str and not isinstance(value, str):
        raise DomainError(field, "a string", repr(value))
    elif kind is list and not isinstance(value, (list, np.ndarray)):
        raise DomainError(field, "a list", repr(value))


_REGISTRY: dict[str, Mechanism] = {}


def mechanism(name: str) -> Callable[[MechanismFn], MechanismFn]:
    """Decorator registering ``fn(child, parents, **arguments) -> table`` under ``name``."""

    def register(fn: MechanismFn) -> MechanismFn:
        if name in _REGISTRY and _REGISTRY[name].fn is not fn:
            raise ValueError(f"mechanism {name!r} is already registered by {_REGISTRY[name].fn.__module__}")
        _REGISTRY[name] = Mechanism(name, fn)
        return fn

    return register


_ALLOWED: set[str] = set()


@cache
def installed_providers() -> dict[str, str]:
    """Installed mechanism providers: entry-point name → module (group ``fmdp.mechanisms``)."""
    return {ep.name: ep.value.partition(":")[0] for ep in entry_points(group=PROVIDER_GROUP)}


def allow_mechanisms(*modules: str) -> None:
    """Import ``modules`` (the caller's choice) so that their mechanisms register, and let files name them."""
    for module in modules:
        importlib.import_module(module)
        _ALLOWED.add(module)


def require_providers(names: Any, field: str = "domain.mechanisms") -> frozenset[str]:
    """The provider modules a file's ``domain.mechanisms`` names, imported if installed.

    Raises DomainError for a name that is neither an installed provider nor an allowed module.
    """
    names = [names] if isinstance(names, str) else names
    if not isinstance(names, list):
        raise DomainError(field, "a list of mechanism providers (module names)", type(names).__name__)
    installed = installed_providers()
    modules = set()
    for k, name in enumerate(names):
        where = f"{field}[{k}]"
        if not isinstance(name, str) or not _MODULE_NAME.fullmatch(name):
            raise DomainError(where, "a module name such as 'package.module'", repr(name))
        module = installed.get(name, name)
        if module in installed.values():
            try:
                importlib.import_module(module)
            except Exception as exc:  # an installed plugin that is broken: say which
                raise DomainError(where, f"the installed provider {module!r} to import", f"{type(exc).__name__}: {exc}") from None
        elif module not in _ALLOWED:
            offered = sorted({*installed, *_ALLOWED}) or ["none"]
            raise DomainError(
                where,
                f"an installed mechanism provider ({', '.join(offered)}) or a module allowed by the caller "
                "(fmdp --mechanisms MODULE, fmdp.allow_mechanisms); files never choose the code that runs",
                repr(name),
            )
        modules.add(module)
    return frozenset(modules)


def get_mechanism(name: str, field: str = "mechanism", providers: frozenset[str] | None = None) -> Mechanism:
    """The mechanism ``name``; with ``providers`` (a file's listed modules), refuse one of an unlisted installed provider."""
    mech = _REGISTRY.get(name)
    if mech is not None and providers is not None and mech.module in installed_providers().values() and mech.module not in providers:
        mech = None
    if mech is None:
        usable = [
            n
            for n in _REGISTRY
            if providers is None or _REGISTRY[n].module not in installed_providers().values() or _REGISTRY[n].module in providers
        ]
        hint = did_you_mean(name, usable)
        if name not in _REGISTRY:  # an installed provider not imported yet may have it: say which (installed code, never the file's choice)
            for module in installed_providers().values():
                importlib.import_module(module)
        if name in _REGISTRY:
            hint = f"{name!r} is provided by {_REGISTRY[name].module!r}: list it in domain.mechanisms"
        raise DomainError(
            field, f"a mechanism of the built-ins or of the providers in domain.mechanisms ({', '.join(sorted(usable))})", repr(name), hint
        )
    return mech


def mechanism_names() -> list[str]:
    return sorted(_REGISTRY)


def _shape(child: Variable, parents: Sequence[Variable]) -> tuple[int, ...]:
    return (*(p.card for p in parents), child.card)


def _state_index(variable: Variable, state: str, field: str) -> int:
    if state not in variable.states:
        raise DomainError(
            field, f"a state of {variable.name!r} ({', '.join(variable.states)})", repr(state), did_you_mean(state, variable.states)
        )
    return variable.states.index(state)


# --- built-in mechanisms -------------------------------------------------------------------
@mechanism("table")
def table(child: Variable, parents: Sequence[Variable], values: list) -> np.ndarray:
    """An explicit table, nested by parents (in order) then the child's states."""
    try:
        return np.array(values, dtype=np.float64)
    except (ValueError, TypeError):
        raise DomainError("values", "a rectangular array of numbers", "a ragged or non-numeric list") from None


@mechanism("copy")
def copy(child: Variable, parents: Sequence[Variable], of: str = "") -> np.ndarray:
    """The child takes the state (by name) of parent ``of`` (default: the only parent): x' = x."""
    names = [p.name for p in parents]
    if not of:
        if len(parents) != 1:
            raise DomainError("of", "the parent to copy (needed with several parents)", f"parents {names}")
        of = names[0]
    if of not in names:
        raise DomainError("of", f"one of the parents {names}", repr(of), did_you_mean(of, names))
    source = parents[names.index(of)]
    out = np.zeros(_shape(child, parents))
    for k, state in enumerate(source.states):
        target = _state_index(child, state, "of")
        index = [slice(None)] * len(parents) + [target]
        index[names.index(of)] = k
        out[tuple(index)] = 1.0
    return out


@mechanism("constant")
def constant(child: Variable, parents: Sequence[Variable], state: str) -> np.ndarray:
    """The child is ``state`` with probability one, whatever the parents."""
    out = np.zeros(_shape(child, parents))
    out[..., _state_index(child, state, "state")] = 1.0
    return out


@mechanism("categorical")
def categorical(child: Variable, parents: Sequence[Variable], probs: list) -> np.ndarray:
    """The same distribution ``probs`` (one entry per child state) for every parent row."""
    p = np.asarray(probs, dtype=np.float64)
    if p.shape != (child.card,):
        raise DomainError("probs", f"{child.card} probabilities (one per state of {child.name!r})", f"{p.size}")
    return np.broadcast_to(p, _shape(child, parents)).copy()


@mechanism("uniform")
def uniform(child: Variable, parents: Sequence[Variable]) -> np.ndarray:
    """Every child state equally likely, whatever the parents."""
    return np.full(_shape(child, parents), 1.0 / child.card)
