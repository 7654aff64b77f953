"""Ground RDDL expressions (the small tree :mod:`fmdp.formats.rddl.ground` builds) evaluated exactly.

A ground expression is a nested tuple whose first item names the node:

- ``("c", value, kind)`` a constant; ``("v", key, kind)`` a fluent (``key = (name, objects)``,
  ``name`` primed for slice t+1);
- ``("op", name, args, kind)`` an operator or function of :data:`OPERATORS`;
  ``("agg", name, args, kind)`` an aggregation over its expanded operands (``sum``, ``prod``,
  ``avg``, ``minimum``, ``maximum``, ``forall``, ``exists``);
- ``("if", cond, then, else, kind)``; ``("switch", expr, ((value, branch), ...), default, kind)``;
- ``("bern", p)``, ``("binom", n, p)``, ``("discrete", kind, ((value, p), ...), unnormalized)``:
  the finite distributions (KronDelta is its argument).

:func:`evaluate` gives a :class:`~fmdp.formats.rddl.values.Values` over the rows of an
environment (each fluent the expression reads → its values per row); :func:`specialize` fixes some
fluents (the action) and folds what became constant, so each action's CPD reads only the fluents
that still matter.  Problems (a probability outside [0, 1], a division by zero) raise
:class:`RDDLValueError` with a message the compiler locates.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

from fmdp.formats.rddl.values import Values, column, combine, compress, constant, mixture

__all__ = ["OPERATORS", "RDDLValueError", "evaluate", "specialize", "fluents", "is_constant", "kind_of", "result_kind"]

#: Largest Binomial n expanded into its n + 1 values.
MAX_BINOMIAL = 10_000


class RDDLValueError(ValueError):
    """A value that makes an expression meaningless (the compiler adds where it happened)."""


def _divide(a, b):
    if np.any(np.asarray(b) == 0):
        raise RDDLValueError("a division by zero")
    return np.asarray(a, dtype=np.float64) / b


def _integer_divide(a, b):
    if np.any(np.asarray(b) == 0):
        raise RDDLValueError("an integer division by zero")
    return np.floor_divide(a, b)


def _modulo(a, b):
    if np.any(np.asarray(b) == 0):
        raise RDDLValueError("a modulo by zero")
    return np.mod(a, b)


def _truth(x):
    return np.asarray(x) != 0


#: name -> (function of float arrays, result kind: "bool", "real", or "same" as the operands)
OPERATORS: Mapping[str, tuple[Callable, str]] = {
    "+": (np.add, "same"),
    "-": (np.subtract, "same"),
    "*": (np.multiply, "same"),
    "/": (_divide, "real"),
    "neg": (np.negative, "same"),
    "^": (lambda a, b: _truth(a) & _truth(b), "bool"),
    "|": (lambda a, b: _truth(a) | _truth(b), "bool"),
    "~": (lambda a: ~_truth(a), "bool"),
    "=>": (lambda a, b: ~_truth(a) | _truth(b), "bool"),
    "<=>": (lambda a, b: _truth(a) == _truth(b), "bool"),
    "==": (np.equal, "bool"),
    "~=": (np.not_equal, "bool"),
    "<": (np.less, "bool"),
    "<=": (np.less_equal, "bool"),
    ">": (np.greater, "bool"),
    ">=": (np.greater_equal, "bool"),
    "abs": (np.abs, "same"),
    "sgn": (np.sign, "same"),
    "round": (np.round, "int"),
    "floor": (np.floor, "int"),
    "ceil": (np.ceil, "int"),
    "exp": (np.exp, "real"),
    "ln": (np.log, "real"),
    "log": (lambda a, b: np.log(a) / np.log(b), "real"),
    "sqrt": (np.sqrt, "real"),
    "pow": (np.power, "real"),
    "min": (np.minimum, "same"),
    "max": (np.maximum, "same"),
    "div": (_integer_divide, "int"),
    "mod": (_modulo, "int"),
    "fmod": (np.fmod, "real"),
    "hypot": (np.hypot, "real"),
    "cos": (np.cos, "real"),
    "sin": (np.sin, "real"),
    "tan": (np.tan, "real"),
    "acos": (np.arccos, "real"),
    "asin": (np.arcsin, "real"),
    "atan": (np.arctan, "real"),
    "cosh": (np.cosh, "real"),
    "sinh": (np.sinh, "real"),
    "tanh": (np.tanh, "real"),
}

_AGGREGATE = {"sum": "+", "prod": "*", "minimum": "min", "maximum": "max", "forall": "^", "exists": "|"}
_NUMPY_REDUCE = {"sum": np.sum, "prod": np.prod, "minimum": np.min, "maximum": np.max, "forall": np.all, "exists": np.any}


def result_kind(name: str, kinds: list[str]) -> str:
    """The kind of an operator's result from its operands' kinds."""
    how = OPERATORS[name][1]
    if how != "same":
        return how
    if name in ("min", "max", "abs", "sgn") and len(set(kinds)) == 1 and kinds[0] not in ("bool",):
        return kinds[0]
    return "real" if "real" in kinds else "int"


def is_constant(node) -> bool:
    return node[0] == "c"


def fluents(node, out: set | None = None) -> set:
    """The fluent keys a ground expression reads."""
    out = set() if out is None else out
    stack = [node]
    while stack:
        n = stack.pop()
        tag = n[0]
        if tag == "v":
            out.add(n[1])
        elif tag in ("op", "agg"):
            stack.extend(n[2])
        elif tag == "if":
            stack.extend(n[1:4])
        elif tag == "switch":
            stack.append(n[1])
            stack.extend(branch for _, branch in n[2])
            if n[3] is not None:
                stack.append(n[3])
        elif tag == "bern":
            stack.append(n[1])
        elif tag == "binom":
            stack.extend(n[1:3])
        elif tag == "discrete":
            stack.extend(p for _, p in n[2])
    return out


def evaluate(node, env: Mapping[tuple, Values]) -> Values:
    """The exact distribution of ``node`` on every row of ``env``."""
    tag = node[0]
    if tag == "c":
        return constant(node[1], node[2])
    if tag == "v":
        return env[node[1]]
    if tag == "op":
        fn = OPERATORS[node[1]][0]
        return combine(fn, [evaluate(a, env) for a in node[2]], node[3])
    if tag == "agg":
        return _aggregate(node[1], [evaluate(a, env) for a in node[2]], node[3])
    if tag == "if":
        cond = evaluate(node[1], env)
        if cond.deterministic and cond.rows > 1:  # each branch only where it is taken
            return _select(cond.column() != 0, node[2], node[3], env, node[4])
        p = cond.probability_true()
        return mixture([p, 1.0 - p], [evaluate(node[2], env), evaluate(node[3], env)], node[4])
    if tag == "switch":
        return _switch(node, env)
    if tag == "bern":
        p = evaluate(node[1], env).expectation()
        if not np.all((p >= 0) & (p <= 1)):
            bad = float(p[(p < 0) | (p > 1) | np.isnan(p)][0])
            raise RDDLValueError(f"a Bernoulli probability of {bad!r} (outside [0, 1])")
        v = np.broadcast_to(np.array([[0.0, 1.0]]), (len(p), 2))
        return compress(v, np.stack([1.0 - p, p], axis=1), "bool")
    if tag == "binom":
        return _binomial(evaluate(node[1], env), evaluate(node[2], env))
    if tag == "discrete":
        return _discrete(node, env)
    raise AssertionError(f"unknown node {tag!r}")


def _restrict(env: Mapping[tuple, Values], rows: np.ndarray) -> dict:
    return {k: (Values(v.values[rows], v.probs[rows], v.kind) if v.rows > 1 else v) for k, v in env.items()}


def _select(taken: np.ndarray, then, other, env, kind: str) -> Values:
    """``then`` on the rows where ``taken``, ``other`` on the rest (neither evaluated where it is not)."""
    parts = []
    for rows, branch in ((np.flatnonzero(taken), then), (np.flatnonzero(~taken), other)):
        if len(rows):
            part = evaluate(branch, _restrict(env, rows))
            parts.append(
                (
                    rows,
                    np.broadcast_to(part.values, (len(rows), part.values.shape[1])),
                    np.broadcast_to(part.probs, (len(rows), part.probs.shape[1])),
                )
            )
    width = max(v.shape[1] for _, v, _ in parts)
    values = np.zeros((len(taken), width))
    probs = np.zeros((len(taken), width))
    for rows, v, p in parts:
        values[rows, : v.shape[1]] = v
        values[rows, v.shape[1] :] = v[:, :1]
        probs[rows, : p.shape[1]] = p
    return Values(values, probs, kind)


def _aggregate(name: str, parts: list[Values], kind: str) -> Values:
    if name == "avg":
        total = _aggregate("sum", parts, "real")
        return combine(lambda a: a / len(parts), [total], "real")
    if all(p.deterministic for p in parts):
        rows = max(p.rows for p in parts)
        stacked = np.stack([np.broadcast_to(p.values[:, 0], (rows,)) for p in parts], axis=1)
        if name in ("forall", "exists"):
            stacked = stacked != 0
        return column(_NUMPY_REDUCE[name](stacked, axis=1), kind)
    fn = OPERATORS[_AGGREGATE[name]][0]
    acc = parts[0]
    for part in parts[1:]:
        acc = combine(fn, [acc, part], kind)
    return acc


def _switch(node, env) -> Values:
    subject = evaluate(node[1], env)
    weights, parts, covered = [], [], 0.0
    for value, branch in node[2]:
        w = (subject.probs * (subject.values == value)).sum(axis=1)
        weights.append(w)
        parts.append(evaluate(branch, env))
        covered = covered + w
    rest = 1.0 - covered
    if np.any(rest > 1e-12):
        if node[3] is None:
            raise RDDLValueError("a switch value with no case and no default")
        weights.append(rest)
        parts.append(evaluate(node[3], env))
    return mixture(weights, parts, node[4])


def _binomial(n: Values, p: Values) -> Values:
    if not (n.deterministic and p.deterministic):
        raise RDDLValueError("a Binomial whose n or p is random")
    rows = max(n.rows, p.rows)
    nn = np.broadcast_to(n.values[:, 0], (rows,))
    pp = np.broadcast_to(p.values[:, 0], (rows,))
    if np.any(nn != np.round(nn)) or np.any(nn < 0) or np.any(nn > MAX_BINOMIAL) or np.any((pp < 0) | (pp > 1)):
        raise RDDLValueError(f"a Binomial with n a whole number in 0..{MAX_BINOMIAL} and p in [0, 1]")
    from scipy.stats import binom

    top = int(nn.max())
    k = np.arange(top + 1, dtype=np.float64)
    probs = binom.pmf(k[None, :], nn[:, None], pp[:, None])
    return compress(np.broadcast_to(k, (rows, top + 1)).copy(), probs, "int")


def _discrete(node, env) -> Values:
    kind, cases, unnormalized = node[1], node[2], node[3]
    probs = [evaluate(p, env).expectation() for _, p in cases]
    rows = max(len(p) for p in probs)
    probs = np.stack([np.broadcast_to(p, (rows,)) for p in probs], axis=1)
    if np.any(probs < 0) or np.isnan(probs).any():
        raise RDDLValueError(f"a Discrete probability of {float(probs[(probs < 0) | np.isnan(probs)][0])!r}")
    total = probs.sum(axis=1, keepdims=True)
    if not unnormalized and not np.allclose(total, 1.0):  # pyRDDLGym's own check (numpy's default tolerances)
        raise RDDLValueError(f"Discrete probabilities summing to {float(total[~np.isclose(total, 1.0)][0])!r}, not 1")
    if np.any(total == 0):
        raise RDDLValueError("Discrete probabilities that are all zero")
    values = np.broadcast_to(np.array([v for v, _ in cases], dtype=np.float64), (rows, len(cases))).copy()
    return compress(values, probs / total, kind)


# --- fixing fluents ------------------------------------------------------------------------------
def kind_of(node) -> str:
    """The kind of a ground expression's values."""
    tag = node[0]
    return {"bern": "bool", "binom": "int"}.get(tag) or (node[1] if tag == "discrete" else node[-1])


def _children(node) -> list:
    tag = node[0]
    if tag in ("op", "agg"):
        return list(node[2])
    if tag == "if":
        return list(node[1:4])
    if tag == "switch":
        return [node[1], *(b for _, b in node[2]), *([node[3]] if node[3] is not None else [])]
    return []


def _fold(node):
    """``node`` itself, or its constant value when its operands are constants (random nodes stay)."""
    if not all(is_constant(c) for c in _children(node)):
        return node
    value = evaluate(node, {})
    if value.deterministic:
        return ("c", float(value.values[0, 0]), value.kind)
    return node


def specialize(node, fixed: Mapping[tuple, float], cache: dict | None = None):
    """``node`` with the fluents in ``fixed`` replaced by their values, constants folded and
    short-circuits taken (``false ^ x`` is false, ``if true then a else b`` is ``a``)."""
    cache = {} if cache is None else cache
    key = id(node)
    hit = cache.get(key)
    if hit is not None and hit[0] is node:
        return hit[1]
    out = _specialize(node, fixed, cache)
    cache[key] = (node, out)
    return out


def _specialize(node, fixed, cache):
    tag = node[0]
    if tag == "c":
        return node
    if tag == "v":
        return ("c", float(fixed[node[1]]), node[2]) if node[1] in fixed else node
    spec = lambda n: specialize(n, fixed, cache)  # noqa: E731
    if tag == "if":
        cond = spec(node[1])
        if is_constant(cond):
            return spec(node[2] if cond[1] != 0 else node[3])
        return _fold(("if", cond, spec(node[2]), spec(node[3]), node[4]))
    if tag in ("op", "agg"):
        args = [spec(a) for a in node[2]]
        name = node[1]
        short = _short_circuit(name, args)
        if short is not None:
            return short
        return _fold((tag, name, tuple(args), node[3]))
    if tag == "switch":
        subject = spec(node[1])
        cases = tuple((v, spec(b)) for v, b in node[2])
        default = spec(node[3]) if node[3] is not None else None
        if is_constant(subject):
            for v, b in cases:
                if v == subject[1]:
                    return b
            if default is not None:
                return default
        return _fold(("switch", subject, cases, default, node[4]))
    if tag == "bern":
        return ("bern", spec(node[1]))
    if tag == "binom":
        return ("binom", spec(node[1]), spec(node[2]))
    if tag == "discrete":
        return ("discrete", node[1], tuple((v, spec(p)) for v, p in node[2]), node[3])
    raise AssertionError(tag)


def _short_circuit(name: str, args: list):
    """and/or/implies with a constant operand that decides (or drops out)."""
    if name in ("^", "forall", "|", "exists"):
        absorbing = name in ("|", "exists")  # a true operand makes an or true; a false one an and false
        rest = []
        for a in args:
            if is_constant(a):
                if (a[1] != 0) == absorbing:
                    return ("c", float(absorbing), "bool")
                continue
            rest.append(a)
        if not rest:
            return ("c", float(not absorbing), "bool")
        if len(rest) == 1:
            return rest[0] if kind_of(rest[0]) == "bool" else None
        if len(rest) < len(args):
            return ("agg", "exists" if absorbing else "forall", tuple(rest), "bool")
        return None
    if name == "=>" and len(args) == 2:
        a, b = args
        if is_constant(a):
            return ("c", 1.0, "bool") if a[1] == 0 else (b if kind_of(b) == "bool" else None)
        if is_constant(b) and b[1] != 0:
            return ("c", 1.0, "bool")
    if name == "*" and any(is_constant(a) and a[1] == 0 for a in args) and all(_finite(a) for a in args):
        return ("c", 0.0, result_kind("*", [kind_of(a) for a in args]))
    return None


def _finite(node) -> bool:
    return not is_constant(node) or math.isfinite(node[1])
