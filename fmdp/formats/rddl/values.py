"""Exact row-wise distributions: the values an RDDL expression takes on every parent assignment.

An expression evaluated on R rows (assignments of the fluents it reads) is a :class:`Values`: per
row a finite distribution, stored as ``values`` (R, K) and ``probs`` (R, K) — row r takes value
``values[r, k]`` with probability ``probs[r, k]`` (a deterministic expression has K = 1 and
probability 1).  Every value is a float64: booleans are 0/1, integers exact, an object or enum
value is its index in its type's object list; ``kind`` says which ("bool", "int", "real" or the
type's name).  A constant has R = 1 and broadcasts.

Operations combine *independent* operands by the product of their distributions: in a ground
RDDL expression every random draw (Bernoulli, Discrete, ...) is a separate draw, and every fluent
it reads is fixed by the row, so the product is exact.  :func:`compress` merges equal values of a
row and drops impossible ones, so that a deterministic result is back to K = 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Values", "constant", "column", "combine", "compress", "mixture", "NUMERIC"]

NUMERIC = ("bool", "int", "real")


@dataclass(frozen=True)
class Values:
    values: np.ndarray  # (R, K) float64
    probs: np.ndarray  # (R, K) float64
    kind: str

    @property
    def rows(self) -> int:
        return self.values.shape[0]

    @property
    def deterministic(self) -> bool:
        return self.values.shape[1] == 1

    def column(self) -> np.ndarray:
        """The (R,) values of a deterministic expression."""
        assert self.deterministic
        return self.values[:, 0]

    def expectation(self) -> np.ndarray:
        """E[value] per row (R,)."""
        return (self.values * self.probs).sum(axis=1)

    def probability_true(self) -> np.ndarray:
        """P(value != 0) per row (R,): the chance a boolean expression holds."""
        return (self.probs * (self.values != 0)).sum(axis=1)


def constant(value: float, kind: str) -> Values:
    return Values(np.array([[float(value)]]), np.ones((1, 1)), kind)


def column(values: np.ndarray, kind: str) -> Values:
    """A deterministic expression whose value on row r is ``values[r]``."""
    v = np.asarray(values, dtype=np.float64).reshape(-1, 1)
    return Values(v, np.ones_like(v), kind)


def _rows(*operands: Values) -> int:
    rows = {o.rows for o in operands} - {1}
    assert len(rows) <= 1, "operands over different rows"
    return rows.pop() if rows else 1


def _broadcast(v: Values, rows: int) -> tuple[np.ndarray, np.ndarray]:
    if v.rows == rows:
        return v.values, v.probs
    return np.broadcast_to(v.values, (rows, v.values.shape[1])), np.broadcast_to(v.probs, (rows, v.probs.shape[1]))


def compress(values: np.ndarray, probs: np.ndarray, kind: str) -> Values:
    """Merge equal values within each row and drop the impossible ones (K shrinks to the largest support)."""
    rows, k = values.shape
    if k == 1:
        return Values(np.ascontiguousarray(values), np.ascontiguousarray(probs), kind)
    live = probs > 0
    key = np.where(live, values, np.inf)
    order = np.argsort(key, axis=1, kind="stable")
    key = np.take_along_axis(key, order, axis=1)
    p = np.take_along_axis(np.where(live, probs, 0.0), order, axis=1)
    start = np.ones((rows, k), dtype=bool)
    start[:, 1:] = key[:, 1:] != key[:, :-1]
    start &= np.isfinite(key)
    group = np.cumsum(start, axis=1) - 1
    width = max(1, int(start.sum(axis=1).max()))
    out_v = np.zeros((rows, width))
    out_p = np.zeros((rows, width))
    finite = np.isfinite(key)
    r, c = np.nonzero(finite)
    np.add.at(out_p, (r, group[r, c]), p[r, c])
    out_v[r, group[r, c]] = key[r, c]
    empty = out_p == 0  # padding: repeat the row's first value so that every column is a real value
    if empty.any():
        out_v = np.where(empty, out_v[:, :1], out_v)
    return Values(out_v, out_p, kind)


def combine(op, operands: list[Values], kind: str) -> Values:
    """``op`` (a numpy function of as many arrays) on independent operands, exactly: evaluated on
    every combination of their supports, each weighted by the product of its probabilities."""
    rows = _rows(*operands)
    if all(o.deterministic for o in operands):
        cols = [o.values[:, 0] for o in operands]
        out = np.asarray(op(*cols), dtype=np.float64).reshape(-1, 1)
        if out.shape[0] != rows:
            out = np.broadcast_to(out, (rows, 1)).copy()
        return Values(out, np.ones_like(out), kind)
    return _apply_joint(op, operands, rows, kind)


def _apply_joint(op, operands: list[Values], rows: int, kind: str) -> Values:
    """Evaluate ``op`` on every combination of the operands' supports, weighted by the product."""
    grids_v, grids_p = [], []
    shape = [o.values.shape[1] for o in operands]
    for i, o in enumerate(operands):
        v, p = _broadcast(o, rows)
        view = [rows] + [1] * len(operands)
        view[i + 1] = shape[i]
        grids_v.append(v.reshape(view))
        grids_p.append(p.reshape(view))
    out = np.asarray(op(*grids_v), dtype=np.float64)
    prob = grids_p[0]
    for p in grids_p[1:]:
        prob = prob * p
    out, prob = np.broadcast_arrays(out, prob)
    return compress(out.reshape(rows, -1), prob.reshape(rows, -1), kind)


def mixture(weights: list[np.ndarray], parts: list[Values], kind: str) -> Values:
    """Σ_i weights[i] · parts[i] per row: part i chosen with probability weights[i] (R,)."""
    rows = max(_rows(*parts), max(len(np.atleast_1d(w)) for w in weights))
    vs, ps = [], []
    for w, part in zip(weights, parts):
        v, p = _broadcast(part, rows)
        vs.append(v)
        ps.append(p * np.broadcast_to(np.asarray(w, dtype=np.float64).reshape(-1, 1), (rows, 1)))
    return compress(np.concatenate(vs, axis=1), np.concatenate(ps, axis=1), kind)
