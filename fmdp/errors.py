"""Errors that tell the user what was expected, what was found, and where.

Every problem with a domain (a file, a field, a value) is a :class:`DomainError` whose one-line
message names the file, the field, what was expected and what was found, and the near name when
there is one (the Gymnasium "Did you mean ...?" convention).  A loader that finds several problems
raises :class:`DomainErrors`, which carries them all so that ``fmdp check`` can print one line each.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

__all__ = ["DomainError", "DomainErrors", "Interrupted", "near_name", "did_you_mean", "raise_interrupted"]


def near_name(name: str, candidates: Iterable[str]) -> str | None:
    """The candidate closest to ``name`` (difflib ratio >= 0.6), or None."""
    matches = difflib.get_close_matches(str(name), [str(c) for c in candidates], n=1, cutoff=0.6)
    return matches[0] if matches else None


def did_you_mean(name: str, candidates: Iterable[str]) -> str | None:
    """``"did you mean 'x'?"`` for the near name, or None."""
    near = near_name(name, candidates)
    return f"did you mean {near!r}?" if near is not None else None


@dataclass(frozen=True)
class Problem:
    """One problem: where it is, what was expected and what was found."""

    field: str
    expected: str
    found: str
    hint: str | None = None
    source: str | None = None

    def __str__(self) -> str:
        where = f"{self.source}: " if self.source else ""
        hint = f" ({self.hint})" if self.hint else ""
        return f"{where}{self.field}: expected {self.expected}, found {self.found}{hint}"


class DomainError(ValueError):
    """A single problem in a domain declaration or in a query against a domain."""

    def __init__(
        self,
        field: str,
        expected: str,
        found: str,
        hint: str | None = None,
        source: str | None = None,
    ) -> None:
        self.problem = Problem(field, expected, found, hint, source)
        super().__init__(str(self.problem))

    @property
    def problems(self) -> tuple[Problem, ...]:
        return (self.problem,)

    def located(self, source: str) -> DomainError:
        """The same error attributed to ``source`` (a file path) when it has no source yet."""
        p = self.problem
        return self if p.source else DomainError(p.field, p.expected, p.found, p.hint, source)


class DomainErrors(DomainError):
    """Several problems found in one pass; ``str`` gives one line per problem."""

    def __init__(self, problems: Sequence[Problem]) -> None:
        if not problems:
            raise ValueError("DomainErrors needs at least one problem")
        self._problems = tuple(problems)
        first = self._problems[0]
        ValueError.__init__(self, "\n".join(str(p) for p in self._problems))
        self.problem = first

    @property
    def problems(self) -> tuple[Problem, ...]:
        return self._problems

    def located(self, source: str) -> DomainErrors:
        return DomainErrors([p if p.source else Problem(p.field, p.expected, p.found, p.hint, source) for p in self._problems])


class Interrupted(Exception):
    """SIGTERM (or another signal) turned into an exception, so that a command stops as on Ctrl-C."""

    def __init__(self, signum: int) -> None:
        import signal

        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def raise_interrupted(signum: int, frame: object) -> None:
    """A signal handler: raise :class:`Interrupted` (install it for SIGTERM)."""
    raise Interrupted(signum)
