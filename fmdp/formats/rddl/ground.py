"""Lifted RDDL expressions (pyRDDLGym's parse tree) grounded into the tuples of
:mod:`fmdp.formats.rddl.evaluate`.

Grounding substitutes objects for the free parameters (``?c`` → ``c1``), expands every
aggregation over its typed variables' objects (``sum_{?c : computer} running(?c)`` → one operand
per computer), replaces non-fluents and enum literals by their values and folds what became
constant.  Fluents become ``("v", (name, objects), kind)``; an intermediate or derived fluent
that the caller wants inlined (the reward, ψ and terminations read them through their
definitions) is replaced by its own ground definition.  Constructs that have no finite exact
reading are refused with :class:`UnsupportedConstruct`, naming the construct.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from fmdp.formats.rddl.evaluate import kind_of, result_kind, specialize

__all__ = ["Grounder", "UnsupportedConstruct", "BadExpression", "value_kind", "FINITE_DISTRIBUTIONS"]

FINITE_DISTRIBUTIONS = ("Bernoulli", "KronDelta", "Discrete", "UnnormDiscrete", "Binomial")
_BOOLEAN = {"^": "^", "&": "^", "|": "|", "~": "~", "=>": "=>", "<=>": "<=>"}


class UnsupportedConstruct(ValueError):
    """An RDDL construct outside the finite discrete fragment fmdp compiles (the message names it)."""


class BadExpression(ValueError):
    """An expression pyRDDLGym's parser let through that has no meaning: what was expected and found."""

    def __init__(self, expected: str, found: str) -> None:
        super().__init__(f"expected {expected}, found {found}")
        self.expected, self.found = expected, found


def value_kind(prange: str) -> str:
    """The kind of a fluent's values from its RDDL range: bool, int, real, or the type's name."""
    return prange if prange in ("bool", "int", "real") else prange


def _strip(obj: str) -> str:
    return obj[1:] if obj.startswith("@") else obj


class Grounder:
    """Grounds expressions of one pyRDDLGym ``RDDLLiftedModel`` (domain + instance)."""

    def __init__(self, model) -> None:
        self.model = model
        self.objects: Mapping[str, list[str]] = model.type_to_objects
        self.object_type: Mapping[str, str] = model.object_to_type
        self.object_index: Mapping[str, int] = model.object_to_index
        self._positions: dict[str, dict[tuple, int]] = {}
        self.nonfluents = self._nonfluent_values()

    # --- values ------------------------------------------------------------------------------
    def number(self, value, prange: str) -> float:
        """A fluent value (bool, number or object name) as the float the evaluator uses."""
        if isinstance(value, str):
            return float(self.object_index[_strip(value)])
        return float(value)

    def groundings(self, name: str) -> list[tuple[str, ...]]:
        """The object tuples of a fluent's groundings, in pyRDDLGym's order."""
        return [tuple(objs) for objs in self.model.ground_types(self.model.variable_params[name])]

    def value_of(self, values: Mapping[str, object], key: tuple) -> float:
        """A ground fluent's value in one of pyRDDLGym's per-fluent tables (initial states, action
        defaults: a list in grounding order, or a scalar), as the evaluator's float."""
        name, objs = key
        value = values[name]
        if self.model.variable_params[name]:
            if name not in self._positions:
                self._positions[name] = {o: i for i, o in enumerate(self.groundings(name))}
            value = value[self._positions[name][objs]]
        return self.number(value, self.model.variable_ranges[name])

    def _nonfluent_values(self) -> dict[tuple, tuple[float, str]]:
        out = {}
        for name, values in self.model.non_fluents.items():
            prange = self.model.variable_ranges[name]
            objs = self.groundings(name)
            values = values if self.model.variable_params[name] else [values]
            for o, v in zip(objs, values):
                out[(name, o)] = (self.number(v, prange), value_kind(prange))
        return out

    # --- grounding ---------------------------------------------------------------------------
    def ground(self, expr, sub: Mapping[str, str], inline: Callable[[tuple], object] | None = None):
        """The ground, folded expression of ``expr`` under the substitution ``sub`` (``?x`` → object)."""
        return specialize(self._ground(expr, dict(sub), inline), {})

    def _ground(self, expr, sub: dict, inline):
        group, name = expr.etype
        args = expr.args
        g = lambda e: self._ground(e, sub, inline)  # noqa: E731
        if group == "constant":
            value = args
            kind = "bool" if isinstance(value, bool) else "int" if isinstance(value, int) else "real"
            return ("c", float(value), kind)
        if group == "pvar":
            return self._pvar(args, sub, inline)
        if group in ("arithmetic", "boolean", "relational"):
            _check_arity(name, len(args))
        if group == "arithmetic":
            parts = [g(a) for a in args]
            if name == "-" and len(parts) == 1:
                return ("op", "neg", tuple(parts), result_kind("neg", [kind_of(parts[0])]))
            if len(parts) > 2 and name in ("+", "*"):
                kinds = [kind_of(p) for p in parts]
                return ("agg", "sum" if name == "+" else "prod", tuple(parts), "real" if "real" in kinds else "int")
            return self._binary(name, parts)
        if group == "boolean":
            op = _BOOLEAN[name]
            parts = [g(a) for a in args]
            if op == "~":
                return ("op", "~", tuple(parts), "bool")
            if len(parts) > 2:
                return ("agg", "forall" if op == "^" else "exists", tuple(parts), "bool")
            return ("op", op, tuple(parts), "bool")
        if group == "relational":
            return ("op", name, tuple(g(a) for a in args), "bool")
        if group == "func":
            from fmdp.formats.rddl.evaluate import OPERATORS

            if name not in OPERATORS:
                raise UnsupportedConstruct(f"the function {name!r}")
            parts = [g(a) for a in args]
            return ("op", name, tuple(parts), result_kind(name, [kind_of(p) for p in parts]))
        if group == "aggregation":
            return self._aggregation(name, args, sub, inline)
        if group == "control":
            if name == "if":
                c, t, e = (g(a) for a in args)
                return ("if", c, t, e, _join(kind_of(t), kind_of(e)))
            return self._switch(args, sub, inline)
        if group == "randomvar":
            return self._random(name, args, sub, inline)
        raise UnsupportedConstruct(f"{group} {name!r} expressions" if group != "UNKOWN" else "an expression pyRDDLGym does not name")

    def _literal(self, literal: str, ptype: str | None) -> float:
        """The index of an object literal (``@low``), checked to be an object (of ``ptype`` if given)."""
        obj = _strip(literal) if isinstance(literal, str) else literal
        if obj not in self.object_index or (ptype is not None and self.object_type.get(obj) != ptype):
            raise BadExpression(f"an object{f' of type {ptype!r}' if ptype else ''}", repr(literal))
        return float(self.object_index[obj])

    def _binary(self, name: str, parts: list):
        return ("op", name, tuple(parts), result_kind(name, [kind_of(p) for p in parts]))

    def _object(self, param, sub: dict, inline) -> str:
        """The object a pvariable argument names: a free parameter, a literal or a constant expression."""
        if isinstance(param, str):
            if param.startswith("?"):
                if param not in sub:
                    raise UnsupportedConstruct(f"the unbound parameter {param!r}")
                return sub[param]
            return _strip(param)
        node = self._ground(param, sub, inline)
        node = specialize(node, {})
        if node[0] != "c" or kind_of(node) in ("bool", "int", "real"):
            raise UnsupportedConstruct("a pvariable argument that depends on fluents (a nested pvariable)")
        return self.objects[kind_of(node)][int(node[1])]

    def _pvar(self, args, sub: dict, inline):
        name, params = args
        if name.startswith("?"):  # a free parameter used as a value: its object
            obj = sub.get(name)
            if obj is None:
                raise UnsupportedConstruct(f"the unbound parameter {name!r}")
            return ("c", float(self.object_index[obj]), self.object_type[obj])
        if not params and name not in self.model.variable_types and _strip(name) in self.object_type:
            obj = _strip(name)
            return ("c", float(self.object_index[obj]), self.object_type[obj])
        objs = tuple(self._object(p, sub, inline) for p in (params or ()))
        key = (name, objs)
        ftype = self.model.variable_types.get(name)
        if ftype is None:
            raise BadExpression("a declared pvariable", repr(name))
        types = self.model.variable_params[name]
        if len(objs) != len(types):
            raise BadExpression(f"{name}({', '.join(types)}): {len(types)} argument(s)", f"{len(objs)}")
        for obj, ptype in zip(objs, types):
            if self.object_type.get(obj) != ptype:
                raise BadExpression(f"an object of type {ptype!r} as an argument of {name}", repr(obj))
        if ftype == "non-fluent":
            value, kind = self.nonfluents[key]
            return ("c", value, kind)
        if ftype == "observ-fluent":
            raise UnsupportedConstruct(f"the observation fluent {name!r} (a POMDP)")
        if inline is not None and ftype in ("interm-fluent", "derived-fluent"):
            body = inline(key)
            if body is not None:
                return body
        return ("v", key, value_kind(self.model.variable_ranges[name]))

    def _typed_objects(self, typed: list[tuple[str, str]]) -> list[dict]:
        subs = [{}]
        for var, ptype in typed:
            if ptype not in self.objects:
                raise BadExpression("a declared type", repr(ptype))
            subs = [{**s, var: obj} for s in subs for obj in self.objects[ptype]]
        return subs

    def _aggregation(self, name: str, args, sub: dict, inline):
        if name in ("argmin", "argmax"):
            raise UnsupportedConstruct(f"the aggregation {name!r}")
        *typed, body = args
        typed = [t[1] for t in typed]  # ('typed_var', ('?x', 'type'))
        parts = tuple(self._ground(body, {**sub, **s}, inline) for s in self._typed_objects(typed))
        if not parts:  # over no objects: the identity of the operation
            empty = {"sum": 0.0, "prod": 1.0, "forall": 1.0, "exists": 0.0}
            if name not in empty:
                raise UnsupportedConstruct(f"a {name} over no objects")
            return ("c", empty[name], "bool" if name in ("forall", "exists") else "int")
        kinds = [kind_of(p) for p in parts]
        if name in ("forall", "exists"):
            kind = "bool"
        elif name == "avg":
            kind = "real"
        elif name in ("minimum", "maximum") and len(set(kinds)) == 1:
            kind = kinds[0]
        else:
            kind = "real" if "real" in kinds else "int"
        return ("agg", name, parts, kind)

    def _switch(self, args, sub: dict, inline):
        pred, *cases = args
        subject = self._ground(pred, sub, inline)
        subject_kind = kind_of(subject)
        branches, default = [], None
        for case_type, value in cases:
            if case_type == "default":
                default = self._ground(value, sub, inline)
                continue
            literal, body = value
            branches.append((self._literal(literal, None), self._ground(body, sub, inline)))
        kinds = {kind_of(b) for _, b in branches} | ({kind_of(default)} if default is not None else set())
        del subject_kind
        return ("switch", subject, tuple(branches), default, kinds.pop() if len(kinds) == 1 else "real")

    def _random(self, name: str, args, sub: dict, inline):
        g = lambda e: self._ground(e, sub, inline)  # noqa: E731
        if name == "Bernoulli":
            return ("bern", g(args[0]))
        if name in ("KronDelta", "DiracDelta"):
            return g(args[0])
        if name == "Binomial":
            return ("binom", g(args[0]), g(args[1]))
        if name in ("Discrete", "UnnormDiscrete"):
            (_, enum_type), *cases = args
            if not cases or not isinstance(cases[0], tuple):
                raise UnsupportedConstruct(f"a {name} over a pvariable of probabilities")
            if enum_type not in self.objects:
                raise BadExpression("an enumerated type", repr(enum_type))
            ground = tuple((self._literal(obj, enum_type), g(p)) for _, (obj, p) in cases)
            return ("discrete", enum_type, ground, name == "UnnormDiscrete")
        raise UnsupportedConstruct(f"the {name} distribution (fmdp compiles only finite ones: {', '.join(FINITE_DISTRIBUTIONS)})")


def _check_arity(op: str, n: int) -> None:
    unary = {"-", "~"}
    if (
        op == "~"
        and n != 1
        or op in ("+", "*", "^", "&", "|")
        and n < 2
        or op not in unary | {"+", "*", "^", "&", "|"}
        and n != 2
        or op == "-"
        and n not in (1, 2)
    ):
        raise BadExpression(f"the operator {op!r} with {'one operand' if op == '~' else 'two operands'}", f"{n}")


def _join(a: str, b: str) -> str:
    if a == b:
        return a
    if {a, b} <= {"bool", "int"}:
        return "int"
    return "real"
