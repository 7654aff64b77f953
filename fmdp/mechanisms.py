"""Named CPD mechanisms: registered Python functions that return a CPD table (DESIGN §3).

A declaration names a mechanism and its arguments (``mechanism = "copy"``); nothing in a file is
evaluated.  A mechanism is called as ``fn(child, parents, **arguments)`` with the child's and the
parents' :class:`~fmdp.variables.Variable` and returns an array with axes ``[*parents, child]``.
Arguments are checked against the function's signature and annotations before the call, so an
unknown or mistyped argument is reported with the near name.

Register a mechanism with the decorator::

    @fmdp.mechanism("noisy_copy")
    def noisy_copy(child, parents, p: float) -> np.ndarray: ...
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, get_type_hints

import numpy as np

from .errors import DomainError, did_you_mean
from .variables import Variable

__all__ = ["mechanism", "get_mechanism", "mechanism_names", "Mechanism"]

MechanismFn = Callable[..., np.ndarray]


@dataclass(frozen=True)
class Mechanism:
    """A registered mechanism: its name, function and the arguments it accepts."""

    name: str
    fn: MechanismFn

    @property
    def arguments(self) -> dict[str, inspect.Parameter]:
        params = list(inspect.signature(self.fn).parameters.values())[2:]
        return {p.name: p for p in params}

    def check_arguments(self, args: Mapping[str, Any], field: str, parameters: Sequence[str] = ()) -> None:
        """Raise DomainError for an unknown, missing or mistyped argument.

        ``parameters`` (the declared parameter names) lets a mistyped reference get its near name.
        """
        accepted = self.arguments
        hints = get_type_hints(self.fn)
        for key, value in args.items():
            if key not in accepted:
                raise DomainError(f"{field}.{key}", f"an argument of mechanism {self.name!r} ({', '.join(accepted) or 'none'})", repr(key), did_you_mean(key, accepted))
            expected = hints.get(key)
            if expected in (float, int) and (isinstance(value, bool) or not isinstance(value, (int, float))):
                hint = did_you_mean(value, parameters) if isinstance(value, str) else None
                raise DomainError(f"{field}.{key}", "a number or the name of a parameter", repr(value), hint)
            if expected is str and not isinstance(value, str):
                raise DomainError(f"{field}.{key}", "a string", repr(value))
        for key, p in accepted.items():
            if p.default is inspect.Parameter.empty and key not in args:
                raise DomainError(f"{field}", f"argument {key!r} of mechanism {self.name!r}", "none")

    def __call__(self, child: Variable, parents: Sequence[Variable], args: Mapping[str, Any], field: str, parameters: Sequence[str] = ()) -> np.ndarray:
        """The table of this mechanism for ``child`` given ``parents`` (shape checked by the caller)."""
        self.check_arguments(args, field, parameters)
        return np.asarray(self.fn(child, tuple(parents), **args), dtype=np.float64)


_REGISTRY: dict[str, Mechanism] = {}


def mechanism(name: str) -> Callable[[MechanismFn], MechanismFn]:
    """Decorator registering ``fn(child, parents, **arguments) -> table`` under ``name``."""

    def register(fn: MechanismFn) -> MechanismFn:
        if name in _REGISTRY and _REGISTRY[name].fn is not fn:
            raise ValueError(f"mechanism {name!r} is already registered by {_REGISTRY[name].fn.__module__}")
        _REGISTRY[name] = Mechanism(name, fn)
        return fn

    return register


def get_mechanism(name: str, field: str = "mechanism") -> Mechanism:
    try:
        return _REGISTRY[name]
    except KeyError:
        raise DomainError(field, f"a registered mechanism ({', '.join(sorted(_REGISTRY))})", repr(name), did_you_mean(name, _REGISTRY)) from None


def mechanism_names() -> list[str]:
    return sorted(_REGISTRY)


def _shape(child: Variable, parents: Sequence[Variable]) -> tuple[int, ...]:
    return (*(p.card for p in parents), child.card)


def _state_index(variable: Variable, state: str, field: str) -> int:
    if state not in variable.states:
        raise DomainError(field, f"a state of {variable.name!r} ({', '.join(variable.states)})", repr(state), did_you_mean(state, variable.states))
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
