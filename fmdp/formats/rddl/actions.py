"""The joint actions of an RDDL instance: every assignment of the action fluents with at most
``max-nondef-actions`` of them off their default that the action-only preconditions allow.

The assignments are found by a depth-first search over the action fluents that prunes a partial
assignment as soon as the count of non-default fluents passes the limit or some precondition is
false whatever the unassigned fluents are, decided by interval arithmetic on the ground
expressions (:func:`bounds`: an unassigned fluent is [min, max] of its values, a state fluent
too).  Preconditions that read the state only prune here when no state can satisfy them; they
are applied per state as ψ.  The search visits about (joint actions × fluents) nodes instead of
the 2^n sets, so ``sum_{?c} assign(?c) <= 1`` over 24 fluents costs 25 leaves, not 16 million.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from fmdp.formats.rddl.evaluate import evaluate, fluents
from fmdp.formats.rddl.values import constant

__all__ = ["bounds", "search", "TooMany"]

Interval = tuple[float, float]
UNKNOWN: Interval = (-np.inf, np.inf)


class TooMany(Exception):
    """More joint actions than the caller allows (``args[0]``: the limit)."""


def _hull(*intervals: Interval) -> Interval:
    return min(i[0] for i in intervals), max(i[1] for i in intervals)


def _product(a: Interval, b: Interval) -> Interval:
    with np.errstate(invalid="ignore"):
        corners = [a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]]
    corners = [c for c in corners if not np.isnan(c)] or [-np.inf, np.inf]
    return min(corners), max(corners)


def _truth(a: Interval) -> Interval:
    """The interval of (a != 0) as 0/1."""
    if a[0] == a[1]:
        return (float(a[0] != 0),) * 2
    if a[0] > 0 or a[1] < 0:
        return (1.0, 1.0)
    return (0.0, 1.0)


def _compare(op: str, a: Interval, b: Interval) -> Interval:
    definite = {
        "<=": (a[1] <= b[0], a[0] > b[1]),
        "<": (a[1] < b[0], a[0] >= b[1]),
        ">=": (a[0] >= b[1], a[1] < b[0]),
        ">": (a[0] > b[1], a[1] <= b[0]),
        "==": (a[0] == a[1] == b[0] == b[1], a[1] < b[0] or b[1] < a[0]),
        "~=": (a[1] < b[0] or b[1] < a[0], a[0] == a[1] == b[0] == b[1]),
    }[op]
    return (1.0, 1.0) if definite[0] else (0.0, 0.0) if definite[1] else (0.0, 1.0)


def bounds(node, env: Mapping[tuple, Interval]) -> Interval:
    """An interval holding every value ``node`` can take when each fluent lies in its ``env`` interval."""
    tag = node[0]
    if tag == "c":
        return (node[1], node[1])
    if tag == "v":
        return env.get(node[1], UNKNOWN)
    if tag in ("op", "agg"):
        parts = [bounds(a, env) for a in node[2]]
        return _operator(node[1], parts)
    if tag == "if":
        cond = _truth(bounds(node[1], env))
        if cond == (1.0, 1.0):
            return bounds(node[2], env)
        if cond == (0.0, 0.0):
            return bounds(node[3], env)
        return _hull(bounds(node[2], env), bounds(node[3], env))
    if tag == "bern":
        return (0.0, 1.0)
    return UNKNOWN


def _operator(name: str, parts: list[Interval]) -> Interval:
    if name in ("+", "sum"):
        return sum(p[0] for p in parts), sum(p[1] for p in parts)
    if name == "-":
        (a, b) = parts
        return a[0] - b[1], a[1] - b[0]
    if name == "neg":
        return -parts[0][1], -parts[0][0]
    if name in ("*", "prod"):
        out = parts[0]
        for p in parts[1:]:
            out = _product(out, p)
        return out
    if name in ("^", "forall"):
        truths = [_truth(p) for p in parts]
        return min(t[0] for t in truths), min(t[1] for t in truths)
    if name in ("|", "exists"):
        truths = [_truth(p) for p in parts]
        return max(t[0] for t in truths), max(t[1] for t in truths)
    if name == "~":
        t = _truth(parts[0])
        return 1.0 - t[1], 1.0 - t[0]
    if name == "=>":
        a, b = (_truth(p) for p in parts)
        return max(1.0 - a[1], b[0]), max(1.0 - a[0], b[1])
    if name in ("<=", "<", ">=", ">", "==", "~="):
        return _compare(name, *parts)
    if name in ("min", "minimum"):
        return min(p[0] for p in parts), min(p[1] for p in parts)
    if name in ("max", "maximum"):
        return max(p[0] for p in parts), max(p[1] for p in parts)
    return UNKNOWN


def search(
    keys: list[tuple],
    choices: list[np.ndarray],
    defaults: list[float],
    limit: int,
    exact: list,
    prune: list,
    state_bounds: Mapping[tuple, Interval],
    most: int,
) -> list[dict[tuple, float]]:
    """Every assignment of ``keys`` (each to one of its ``choices``) with at most ``limit`` values
    off ``defaults`` under which every expression of ``exact`` (reading actions only) holds, in
    order: fewer non-default fluents first.  ``prune`` (reading the state as well) only cuts
    partial assignments no state can complete.  Raises :class:`TooMany` past ``most``."""
    found: list[dict[tuple, float]] = []
    env: dict[tuple, Interval] = dict(state_bounds)
    spans = {k: (float(np.min(c)), float(np.max(c))) for k, c in zip(keys, choices)}
    env.update(spans)
    position = {k: i for i, k in enumerate(keys)}
    watching: list[list] = [list(exact + prune)] + [[] for _ in keys]  # what to recheck once fluent i - 1 is set
    for c in exact + prune:
        for k in fluents(c):
            if k in position:
                watching[position[k] + 1].append(c)

    def feasible(i: int) -> bool:
        return all(_truth(bounds(c, env))[1] > 0 for c in watching[i])

    def visit(i: int, changed: int, assignment: dict) -> None:
        if not feasible(i):
            return
        if i == len(keys):
            if not _holds(exact, assignment):
                return
            found.append(dict(assignment))
            if len(found) > most:
                raise TooMany(most)
            return
        key = keys[i]
        for value in [defaults[i]] + [float(v) for v in choices[i] if v != defaults[i]]:
            off = changed + (value != defaults[i])
            if off > limit:
                continue
            env[key] = (value, value)
            assignment[key] = value
            visit(i + 1, off, assignment)
        env[key] = spans[key]
        assignment.pop(key, None)

    visit(0, 0, {})
    found.sort(key=lambda a: sum(a[k] != d for k, d in zip(keys, defaults)))
    return found


def _holds(exact: list, assignment: dict) -> bool:
    """Every action-only precondition, evaluated exactly on a complete assignment (the intervals
    are exact there only for the operators :func:`bounds` knows)."""
    env = {k: constant(v, "") for k, v in assignment.items()}
    return all(evaluate(c, env).probability_true()[0] > 0.5 for c in exact)
