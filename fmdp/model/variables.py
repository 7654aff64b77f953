"""Finite variables with named states, and the factored state space S ⊆ Π_i S_i (paper §2.5).

A state is an assignment of one value to each of the M features.  Three encodings are used:
the assignment ``{"x": "office", ...}`` (for people), the value vector ``(0, 1, ...)`` of state
indices in variable order (for tables), and the flat index in a mixed-radix number whose *last*
variable varies fastest (for explicit P[A, S, S] matrices).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from fmdp.errors import DomainError, did_you_mean

__all__ = ["Variable", "StateSpace"]


@dataclass(frozen=True)
class Variable:
    """A finite variable: a name and its ordered, distinct state names."""

    name: str
    states: tuple[str, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise DomainError("variable name", "an identifier (letters, digits, _)", repr(self.name))
        object.__setattr__(self, "states", tuple(str(s) for s in self.states))
        if len(self.states) < 1:
            raise DomainError(f"variable {self.name!r}: states", "at least one state", "none")
        if len(set(self.states)) != len(self.states):
            dup = next(s for s in self.states if self.states.count(s) > 1)
            raise DomainError(f"variable {self.name!r}: states", "distinct state names", f"{dup!r} twice")

    @property
    def card(self) -> int:
        """Number of states |S_i|."""
        return len(self.states)

    def index(self, state: str | int) -> int:
        """Index of a state given by name (or already as an index)."""
        if isinstance(state, (int, np.integer)) and not isinstance(state, bool):
            if 0 <= state < self.card:
                return int(state)
            raise DomainError(f"variable {self.name!r}", f"a state index in 0..{self.card - 1}", str(state))
        try:
            return self.states.index(str(state))
        except ValueError:
            raise DomainError(
                f"variable {self.name!r}",
                f"one of {list(self.states)}",
                repr(state),
                did_you_mean(str(state), self.states),
            ) from None


@dataclass(frozen=True)
class StateSpace:
    """The product of a tuple of variables, with encode/decode between the three encodings."""

    variables: tuple[Variable, ...]
    _position: Mapping[str, int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "variables", tuple(self.variables))
        names = [v.name for v in self.variables]
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise DomainError("variables", "distinct variable names", f"{dup!r} twice")
        object.__setattr__(self, "_position", {n: i for i, n in enumerate(names)})

    def __len__(self) -> int:
        return len(self.variables)

    def __iter__(self):
        return iter(self.variables)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.variables)

    @cached_property
    def cards(self) -> np.ndarray:
        """Cardinalities, one per variable (read-only int64 array)."""
        cards = np.array([v.card for v in self.variables], dtype=np.int64)
        cards.setflags(write=False)
        return cards

    @cached_property
    def size(self) -> int:
        """|S| = Π_i |S_i| as a Python int (may exceed int64 for large domains)."""
        size = 1
        for v in self.variables:
            size *= v.card
        return size

    @cached_property
    def strides(self) -> np.ndarray:
        """Mixed-radix weights, last variable fastest; only defined while |S| fits in int64."""
        if self.size >= 2**63:
            raise DomainError("state space", "fewer than 2^63 states for flat indices", f"{self.size} states")
        strides = np.ones(len(self.variables), dtype=np.int64)
        for i in range(len(self.variables) - 2, -1, -1):
            strides[i] = strides[i + 1] * self.variables[i + 1].card
        strides.setflags(write=False)
        return strides

    def position(self, name: str) -> int:
        """Position of a variable in the state vector."""
        try:
            return self._position[name]
        except KeyError:
            raise DomainError("variable", f"one of {list(self.names)}", repr(name), did_you_mean(name, self.names)) from None

    def variable(self, name: str) -> Variable:
        return self.variables[self.position(name)]

    # --- encodings -------------------------------------------------------------------------
    def values(self, assignment: Mapping[str, str | int], what: str = "state", needed: Sequence[str] | None = None) -> np.ndarray:
        """Value vector of an assignment {name: state name or index} of every variable — or of
        ``needed`` ones only, the others filled with their first state (read by nothing).
        ``what`` names the assignment in errors ("state", "next state")."""
        unknown = [k for k in assignment if k not in self._position]
        if unknown:
            raise DomainError(what, f"variables among {list(self.names)}", repr(unknown[0]), did_you_mean(unknown[0], self.names))
        missing = [n for n in (self.names if needed is None else needed) if n not in assignment]
        if missing:
            whose = "every variable" if needed is None else f"{', '.join(needed)} (the features and what their CPDs read)"
            raise DomainError(what, f"a value for {whose}", f"no value for {missing}")
        return np.array([v.index(assignment.get(v.name, 0)) for v in self.variables], dtype=np.int64)

    def assignment(self, values: Sequence[int]) -> dict[str, str]:
        """Assignment {name: state name} of a value vector."""
        values = self.check_values(values)
        return {v.name: v.states[int(x)] for v, x in zip(self.variables, values)}

    def check_values(self, values: Sequence[int] | np.ndarray) -> np.ndarray:
        """Value vectors (shape (..., M)) as int64, after checking their range."""
        arr = np.asarray(values)
        if arr.shape[-1:] != (len(self.variables),):
            raise DomainError("state values", f"trailing dimension {len(self.variables)}", f"shape {arr.shape}")
        if not np.issubdtype(arr.dtype, np.integer):
            raise DomainError("state values", "integer state indices", f"dtype {arr.dtype}")
        arr = arr.astype(np.int64, copy=False)
        if not arr.size or (arr.min() >= 0 and arr.max() < self.cards.min()):  # the fast common case
            return arr
        if np.any(arr < 0) or np.any(arr >= self.cards):
            bad = np.argwhere((arr < 0) | (arr >= self.cards))[0]
            name = self.variables[bad[-1]].name
            raise DomainError(f"state values [{name}]", f"an index in 0..{self.variables[bad[-1]].card - 1}", str(arr[tuple(bad)]))
        return arr

    def encode(self, values: Sequence[int] | np.ndarray) -> np.ndarray | int:
        """Flat index (or indices) of value vectors; last variable fastest."""
        arr = self.check_values(values)
        flat = arr @ self.strides
        return int(flat) if arr.ndim == 1 else flat

    def decode(self, index: int | np.ndarray) -> np.ndarray:
        """Value vectors of flat indices (inverse of :meth:`encode`)."""
        idx = np.asarray(index, dtype=np.int64)
        if idx.size and (np.any(idx < 0) or np.any(idx >= self.size)):
            raise DomainError("flat state index", f"an index in 0..{self.size - 1}", str(idx.min() if np.any(idx < 0) else idx.max()))
        return (idx[..., None] // self.strides) % self.cards

    def all_values(self) -> np.ndarray:
        """Every state's value vector, in flat-index order (shape (|S|, M))."""
        return self.decode(np.arange(self.size, dtype=np.int64))
