"""Conditional probability tables Prob(s'_i | Parents(s'_i, a)) of a 2-TBN (paper eq. 2).

A :class:`CPD` is frozen: its table is a read-only float64 array with axes ``[*parents, child]``
(the child's distribution is the last axis), every entry finite and non-negative, every row
summing to one within :data:`ROW_SUM_TOLERANCE`.  A CPD that several actions share is one object
referenced by each action's network, never a copy.

Parent references follow the paper's prime notation: ``"x"`` is feature x in slice t, ``"x'"`` is
feature x in slice t+1 (an intra-slice arc), and an auxiliary node is named bare (it exists only
in the transition, between the slices).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fmdp.errors import DomainError

__all__ = ["CPD", "ROW_SUM_TOLERANCE", "check_table"]

#: Largest |Σ_x' P(x' | parents) − 1| accepted for a row (pgmpy only checks 0.01; docs/design.md).
ROW_SUM_TOLERANCE = 1e-12


def check_table(table: np.ndarray, field: str) -> np.ndarray:
    """A read-only float64 copy of ``table`` after checking it is a CPD table.

    Raises a :class:`DomainError` naming ``field`` for a NaN or infinite entry, a negative entry
    or a row whose sum differs from one by more than :data:`ROW_SUM_TOLERANCE`.
    """
    arr = np.array(table, dtype=np.float64, copy=True)
    if arr.ndim < 1 or arr.shape[-1] < 1:
        raise DomainError(field, "a table whose last axis is the child's distribution", f"shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise DomainError(field, "finite probabilities", f"{arr[where]} at index {list(where)}")
    if (arr < 0).any():
        where = tuple(int(i) for i in np.argwhere(arr < 0)[0])
        raise DomainError(field, "non-negative probabilities", f"{arr[where]!r} at index {list(where)}")
    sums = arr.sum(axis=-1)
    off = np.abs(sums - 1.0) > ROW_SUM_TOLERANCE
    if off.any():
        where = tuple(int(i) for i in np.argwhere(off)[0])
        raise DomainError(
            field,
            f"every row to sum to 1 (within {ROW_SUM_TOLERANCE:g})",
            f"row {list(where)} sums to {float(sums[where])!r}",
        )
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class CPD:
    """Prob(child | parents) as a table with axes ``[*parents, child]``.

    ``child`` names a state feature (meaning its slice t+1 node) or an auxiliary node;
    ``origin`` says where the CPD was declared (a file field or a mechanism call), for messages
    and for ``fmdp info``.  Equality is identity: two actions share a CPD only by holding the
    same object.
    """

    child: str
    parents: tuple[str, ...]
    table: np.ndarray
    origin: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "parents", tuple(self.parents))
        field = self.origin or f"CPD of {self.child!r}"
        if len(set(self.parents)) != len(self.parents):
            dup = next(p for p in self.parents if self.parents.count(p) > 1)
            raise DomainError(f"{field}.parents", "distinct parents", f"{dup!r} twice")
        table = check_table(self.table, f"{field}.table")
        if table.ndim != len(self.parents) + 1:
            raise DomainError(
                f"{field}.table",
                f"{len(self.parents) + 1} axes ({len(self.parents)} parents, then the child)",
                f"shape {table.shape}",
            )
        object.__setattr__(self, "table", table)

    @property
    def nbytes(self) -> int:
        return int(self.table.nbytes)

    @property
    def is_deterministic(self) -> bool:
        """True when every row puts probability one on a single child state."""
        return bool(np.all(np.abs(self.table.max(axis=-1) - 1.0) <= ROW_SUM_TOLERANCE))
