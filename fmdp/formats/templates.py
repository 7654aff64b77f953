"""Indexed families in declarations: ``foreach`` and ``{i}``, ``{i+1}``, ``{i-1}`` placeholders.

A domain with n computers or k adversaries declares each family once.  Indices are declared in
``[index]`` as inclusive integer ranges whose bounds may name parameters
(``i = { from = 1, to = "n", cyclic = true }``), optionally skipping some values
(``skip = ["DELAYER"]``).  An entry with ``foreach = "i"`` (or a list of
indices, for their product) is repeated for every value, and every string in it has its
placeholders replaced.  A placeholder is an index name with an optional integer offset; on a
cyclic index the offset wraps around (a ring), otherwise leaving the range is an error.  An
integer parameter may stand in a placeholder too (``"o{CHASER}"``), with plain offsets.
Nothing is evaluated: the grammar is the regular expression :data:`PLACEHOLDER`.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from fmdp.errors import DomainError, did_you_mean

__all__ = ["IndexRange", "PLACEHOLDER", "expand", "substitute"]

MAX_INDEX_VALUES = 100_000  # values of one index range
MAX_EXPANSION = 100_000  # entries one foreach may expand into
PLACEHOLDER = re.compile(r"\{\s*([A-Za-z_]\w*)\s*(?:([+-])\s*(\d+))?\s*\}")


@dataclass(frozen=True)
class IndexRange:
    """An inclusive integer range ``first..last``; cyclic ranges wrap offsets around."""

    name: str
    first: int
    last: int
    cyclic: bool = False
    skip: frozenset[int] = frozenset()

    def __post_init__(self) -> None:
        if self.last < self.first:
            raise DomainError(f"index.{self.name}", "'to' at least 'from'", f"{self.first}..{self.last}")
        if self.last - self.first + 1 > MAX_INDEX_VALUES:
            raise DomainError(
                f"index.{self.name}", f"a range of at most {MAX_INDEX_VALUES:,} values", f"{self.last - self.first + 1:,} values"
            )

    def values(self) -> list[int]:
        return [v for v in range(self.first, self.last + 1) if v not in self.skip]

    def offset(self, value: int, delta: int, field: str) -> int:
        target = value + delta
        if self.cyclic:
            size = self.last - self.first + 1
            return self.first + (target - self.first) % size
        if not self.first <= target <= self.last:
            raise DomainError(
                field, f"{{{self.name}{delta:+d}}} within {self.first}..{self.last} (declare the index cyclic to wrap)", str(target)
            )
        return target


def substitute(
    text: str, binding: Mapping[str, int], ranges: Mapping[str, IndexRange], field: str, constants: Mapping[str, int] | None = None
) -> str:
    """Replace every placeholder of ``text`` under ``binding`` (index name → value) and ``constants``."""
    constants = constants or {}

    def replace(match: re.Match) -> str:
        name, sign, digits = match.groups()
        delta = int(digits) * (-1 if sign == "-" else 1) if digits else 0
        if name in binding:
            return str(ranges[name].offset(binding[name], delta, field))
        if name in constants:
            return str(constants[name] + delta)
        known = [*binding, *constants]
        raise DomainError(
            field,
            f"a placeholder over this entry's foreach or an integer parameter ({', '.join(known) or 'none'})",
            f"{{{name}}}",
            did_you_mean(name, known),
        )

    return PLACEHOLDER.sub(replace, text)


def _substitute_all(
    value: Any, binding: Mapping[str, int], ranges: Mapping[str, IndexRange], field: str, constants: Mapping[str, int]
) -> Any:
    if isinstance(value, str):
        return substitute(value, binding, ranges, field, constants)
    if isinstance(value, list):
        return [_substitute_all(v, binding, ranges, field, constants) for v in value]
    if isinstance(value, dict):
        return {
            substitute(k, binding, ranges, field, constants): _substitute_all(v, binding, ranges, field, constants)
            for k, v in value.items()
        }
    return value


def expand(
    entry: Mapping[str, Any], ranges: Mapping[str, IndexRange], field: str, constants: Mapping[str, int] | None = None
) -> Iterator[tuple[str, dict[str, Any]]]:
    """Yield ``(field, entry)`` for each value of the entry's ``foreach`` (once if it has none).

    ``constants`` (integer parameters) may appear in placeholders as well.
    """
    foreach = entry.get("foreach", [])
    if not isinstance(foreach, (str, list)):
        raise DomainError(f"{field}.foreach", "an index name or a list of index names", repr(foreach))
    names = [foreach] if isinstance(foreach, str) else foreach
    for name in names:
        if not isinstance(name, str) or name not in ranges:
            raise DomainError(
                f"{field}.foreach",
                f"an index declared in [index] ({', '.join(ranges) or 'none'})",
                repr(name),
                did_you_mean(str(name), ranges),
            )
    if len(set(names)) != len(names):
        raise DomainError(f"{field}.foreach", "distinct index names", repr(names))
    count = 1
    for name in names:
        count *= len(ranges[name].values())
    if count > MAX_EXPANSION:
        raise DomainError(f"{field}.foreach", f"at most {MAX_EXPANSION:,} entries from one foreach", f"{count:,}")
    body = {k: v for k, v in entry.items() if k != "foreach"}
    for values in itertools.product(*(ranges[n].values() for n in names)):
        binding = dict(zip(names, values))
        where = field + ("{" + ",".join(f"{k}={v}" for k, v in binding.items()) + "}" if binding else "")
        yield where, _substitute_all(body, binding, ranges, where, constants or {})
