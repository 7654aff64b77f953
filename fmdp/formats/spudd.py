"""SPUDD files (Hoey, St-Aubin, Hu & Boutilier 1999) as fmdp models, both ways.

Two dialects are read:

- **rddlsim's** translations of the IPPC 2011 domains: boolean variables ``(x true false)``;
  ``init [* ...]``; per action and variable a decision diagram over unprimed parents ending in a
  branch on the primed child with scalar leaves; an optional ``cost`` per action (a diagram or
  ``[+ ...]``); ``reward``, ``discount``, ``horizon``. R(s, a) = reward(s) − cost_a(s).
- **classic** SPUDD: multi-valued variables; leaves that are probability vectors over the
  child's values in declaration order; ``discount`` and ``tolerance``; no ``init`` (uniform).

A linear-time tokenizer feeds a recursive reader; each diagram becomes a CPD table by
evaluating it on every assignment of the variables it branches on, which become the CPD's
parents (a branch on another variable's primed copy becomes an intra-slice arc).  Identical
tables under several actions become one shared CPD.  Every problem is reported with the file,
line and column.  POMDP constructs (``observations``, ``observe``) and concurrent actions are
refused.  :func:`write_spudd` exports a model (rddlsim's dialect when every variable is
``true``/``false``, classic otherwise).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmdp.model.cpd import CPD, ROW_SUM_TOLERANCE
from fmdp.errors import DomainError, did_you_mean
from fmdp.files import read_text_file
from fmdp.model.mdp import InitialFactor, RewardTerm, StructuredMDP
from fmdp.model.network import TwoSliceTBN, is_next
from fmdp.model.variables import StateSpace, Variable

__all__ = ["load_spudd", "parse_spudd", "write_spudd"]

MAX_DEPTH = 200  # nesting of one decision diagram
MAX_HORIZON = 10**6
ONCE = {"init", "reward", "discount", "horizon", "tolerance"}  # said once per file
MAX_TABLE_ENTRIES = 2**25  # numbers to evaluate one CPT or reward diagram (the IPPC files need 2^16 at most)
_TOKEN = re.compile(r"//[^\n]*|(?P<tok>\(|\)|\[|\]|[^\s()\[\]]+)|(?P<nl>\n)|\s+")
REFUSED = {
    "observations": "a POMDP (observations)",
    "observe": "a POMDP (observe)",
    "concurrent": "concurrent actions",
    "concurrency": "concurrent actions",
    "actionsets": "concurrent actions",
}


@dataclass(frozen=True)
class Token:
    text: str
    line: int
    column: int


def tokenize(text: str) -> list[Token]:
    """Tokens with their line and column, comments dropped (one pass over the text)."""
    tokens, line, line_start = [], 1, 0
    for match in _TOKEN.finditer(text):
        if match.group("nl") is not None:
            line += 1
            line_start = match.end()
        elif match.group("tok") is not None:
            tokens.append(Token(match.group("tok"), line, match.start() - line_start + 1))
        else:
            newlines = match.group(0).count("\n")
            if newlines:
                line += newlines
                line_start = match.start() + match.group(0).rindex("\n") + 1
    return tokens


@dataclass
class Leaf:
    values: tuple[float, ...]
    token: Token


@dataclass
class Branch:
    variable: str
    children: dict[str, object]  # value -> Leaf | Branch
    token: Token


@dataclass
class Combination:
    op: str  # "+" or "*"
    terms: list


class _Reader:
    def __init__(self, tokens: list[Token], source: str) -> None:
        self.tokens, self.i, self.source = tokens, 0, source

    # --- basics -----------------------------------------------------------------------------------
    def error(self, token: Token | None, expected: str, found: str) -> DomainError:
        if token is None:  # the end of the file: point just past the last token
            last = self.tokens[-1] if self.tokens else Token("", 1, 0)
            token = Token("", last.line, last.column + len(last.text))
        return DomainError(f"line {token.line}, column {token.column}", expected, found, source=self.source)

    def peek(self) -> Token | None:
        return self.tokens[self.i] if self.i < len(self.tokens) else None

    def take(self, expected: str | None = None) -> Token:
        token = self.peek()
        if token is None:
            raise self.error(None, repr(expected) if expected else "more input", "the end of the file (an unclosed parenthesis?)")
        if expected is not None and token.text != expected:
            raise self.error(token, repr(expected), repr(token.text))
        self.i += 1
        return token

    def number(self, token: Token) -> float:
        """A finite number (a leaf, a discount, a horizon): NaN, inf and overflow are refused."""
        try:
            value = float(token.text)
        except ValueError:
            raise self.error(token, "a number", repr(token.text)) from None
        if not math.isfinite(value):
            raise self.error(token, "a finite number", repr(token.text))
        return value

    def setting(self, word: str, token: Token) -> float | int:
        """The value of ``discount`` (in [0, 1]), ``tolerance`` (> 0) or ``horizon`` (a whole number >= 1)."""
        value = self.number(token)
        if word == "discount" and not 0.0 <= value <= 1.0:
            raise self.error(token, "a discount in [0, 1]", repr(token.text))
        if word == "tolerance" and not value > 0.0:
            raise self.error(token, "a tolerance > 0", repr(token.text))
        if word == "horizon":
            if not (value.is_integer() and 1 <= value <= MAX_HORIZON):
                raise self.error(token, f"a horizon that is a whole number in 1..{MAX_HORIZON:,}", repr(token.text))
            return int(value)
        return value

    # --- diagrams -------------------------------------------------------------------------------
    def diagram(self, depth: int = 0):
        token = self.peek()
        if depth > MAX_DEPTH:
            raise self.error(token, f"diagrams nested at most {MAX_DEPTH} levels deep", "deeper nesting")
        if token is not None and token.text == "[":
            self.take("[")
            op = self.take()
            if op.text not in ("+", "*"):
                raise self.error(op, "'+' or '*' after '['", repr(op.text))
            terms = []
            while self.peek() is not None and self.peek().text != "]":
                terms.append(self.diagram(depth + 1))
            self.take("]")
            return Combination(op.text, terms)
        self.take("(")
        first = self.take()
        if first.text in ("(", ")"):
            raise self.error(first, "a variable or a number", repr(first.text))
        if _is_number(first.text):
            values = [self.number(first)]
            while self.peek() is not None and self.peek().text != ")":
                values.append(self.number(self.take()))
            self.take(")")
            return Leaf(tuple(values), first)
        children: dict[str, object] = {}
        while self.peek() is not None and self.peek().text == "(":
            self.take("(")
            value = self.take()
            if value.text in children:
                raise self.error(value, f"one branch per value of {first.text!r}", f"a second branch for {value.text!r}")
            children[value.text] = self.diagram(depth + 1)
            self.take(")")
        self.take(")")
        if not children:
            raise self.error(first, f"branches of {first.text!r}", "none")
        return Branch(first.text, children, first)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


@dataclass
class _File:
    variables: list[Variable]
    actions: dict[str, dict[str, tuple[object, Token]]]
    costs: dict[str, object]
    reward: object | None
    init: object | None
    discount: float
    horizon: int | None
    tolerance: float | None
    action_tokens: dict[str, Token]
    keywords: dict[str, Token]  # where reward, init, discount, horizon, tolerance were given


def _read(text: str, source: str) -> _File:
    reader = _Reader(tokenize(text), source)
    variables: list[Variable] = []
    actions: dict[str, dict] = {}
    action_tokens: dict[str, Token] = {}
    costs: dict[str, object] = {}
    reward = init = None
    discount, horizon, tolerance = 1.0, None, None
    keywords: dict[str, Token] = {}
    while reader.peek() is not None:
        token = reader.take()
        word = token.text.lower()
        if word in ONCE and word in keywords:
            first = keywords[word]
            raise reader.error(token, f"one {word!r} per file", f"a second one (the first at line {first.line}, column {first.column})")
        keywords.setdefault(word, token)
        if word in REFUSED:
            raise reader.error(token, "an MDP (fmdp reads neither POMDPs nor concurrent actions)", REFUSED[word])
        if token.text == "(":
            head = reader.take()
            if head.text != "variables":
                raise reader.error(head, "'variables'", repr(head.text))
            while reader.peek() is not None and reader.peek().text == "(":
                reader.take("(")
                name = reader.take()
                states = []
                while reader.peek() is not None and reader.peek().text != ")":
                    states.append(reader.take().text)
                reader.take(")")
                if any(v.name == name.text for v in variables):
                    raise reader.error(name, "distinct variable names", f"{name.text!r} twice")
                try:
                    variables.append(Variable(name.text, tuple(states)))
                except DomainError as exc:
                    raise reader.error(name, exc.problem.expected, exc.problem.found) from None
            reader.take(")")
        elif word == "init":
            init = reader.diagram()
        elif word == "action":
            name = reader.take()
            if name.text in actions:
                raise reader.error(name, "distinct action names", f"{name.text!r} twice")
            cpts: dict[str, tuple] = {}
            while reader.peek() is not None and reader.peek().text != "endaction":
                key = reader.take()
                if key.text in REFUSED:
                    raise reader.error(key, "an MDP (fmdp reads neither POMDPs nor concurrent actions)", REFUSED[key.text])
                if key.text == "cost":
                    costs[name.text] = reader.diagram()
                    continue
                if key.text in cpts:
                    raise reader.error(key, f"one CPT for {key.text!r} in action {name.text!r}", "a second one")
                cpts[key.text] = (reader.diagram(), key)
            reader.take("endaction")
            actions[name.text] = cpts
            action_tokens[name.text] = name
        elif word == "reward":
            reward = reader.diagram()
        elif word in ("discount", "tolerance", "horizon"):
            value = reader.setting(word, reader.take())
            if word == "discount":
                discount = value
            elif word == "tolerance":
                tolerance = value
            else:
                horizon = value
        else:
            raise reader.error(token, "variables, init, action, reward, discount, horizon or tolerance", repr(token.text))
    if not variables:
        raise reader.error(None, "a (variables ...) block", "none in the file")
    if not actions:
        raise reader.error(None, "at least one action ... endaction block", "none in the file")
    return _File(variables, actions, costs, reward, init, discount, horizon, tolerance, action_tokens, keywords)


# --- diagrams to tables -----------------------------------------------------------------------
class _Tables:
    def __init__(self, space: StateSpace, source: str) -> None:
        self.space, self.source = space, source

    def error(self, token: Token, expected: str, found: str) -> DomainError:
        return DomainError(f"line {token.line}, column {token.column}", expected, found, source=self.source)

    def variables_in(self, node, child: str | None) -> list[str]:
        """Branching variables of a diagram (first appearance order), the child's own primed copy excluded."""
        out: list[str] = []

        def walk(n):
            if isinstance(n, Branch):
                if n.variable != f"{child}'" and n.variable not in out:
                    out.append(n.variable)
                for sub in n.children.values():
                    walk(sub)
            elif isinstance(n, Combination):
                for t in n.terms:
                    walk(t)

        walk(node)
        return out

    def variable(self, ref: str, token: Token) -> Variable:
        base = ref[:-1] if is_next(ref) else ref
        if base not in self.space.names:
            raise DomainError(
                f"line {token.line}, column {token.column}",
                "a declared variable",
                repr(ref),
                did_you_mean(base, self.space.names),
                source=self.source,
            )
        return self.space.variable(base)

    def evaluate(self, node, scope: list[str], width: int, child: str | None = None) -> np.ndarray:
        """(Π cards of scope, width) values of a diagram on every assignment of ``scope``."""
        cards = [self.variable(v, _first_token(node)).card for v in scope]
        rows = math.prod(cards)
        if rows * (width + len(scope)) > MAX_TABLE_ENTRIES:  # the table and the assignments that evaluate it
            raise self.error(
                _first_token(node),
                f"a diagram whose table and parent assignments hold at most {MAX_TABLE_ENTRIES:,} numbers",
                f"{rows * (width + len(scope)):,} ({len(scope)} variables: {' x '.join(map(str, cards))}; {width} per row)",
            )
        assignments = np.stack(np.unravel_index(np.arange(rows), cards), axis=1) if scope else np.zeros((1, 0), dtype=np.int64)
        out = np.full((rows, width), np.nan)
        self._fill(node, np.arange(rows), assignments, scope, out, child)
        return out

    def _fill(self, node, rows, assignments, scope, out, child) -> None:
        if len(rows) == 0:
            return
        if isinstance(node, Combination):
            parts = []
            for term in node.terms:
                part = np.full((len(rows), out.shape[1]), np.nan)
                self._fill(term, np.arange(len(rows)), assignments[rows], scope, part, child)
                parts.append(part)
            out[rows] = np.sum(parts, axis=0) if node.op == "+" else np.prod(parts, axis=0)
            return
        if isinstance(node, Leaf):
            if len(node.values) != out.shape[1]:
                raise self.error(node.token, f"a leaf of {out.shape[1]} number(s)", f"{len(node.values)}: {list(node.values)}")
            out[rows] = node.values
            return
        var = self.variable(node.variable, node.token)
        for value in node.children:
            if value not in var.states:
                raise self.error(node.token, f"a value of {var.name!r} ({', '.join(var.states)})", repr(value))
        missing = [v for v in var.states if v not in node.children]
        if missing:
            raise self.error(node.token, f"a branch for every value of {node.variable!r}", f"none for {missing}")
        if child is not None and node.variable == f"{child}'":  # the distribution over the child
            for k, value in enumerate(var.states):
                sub = node.children[value]
                if not isinstance(sub, Leaf) or len(sub.values) != 1:
                    raise self.error(node.token, f"a scalar leaf under {node.variable!r} = {value}", "a diagram")
                out[rows, k] = sub.values[0]
            return
        column = scope.index(node.variable)
        for k, value in enumerate(var.states):
            self._fill(node.children[value], rows[assignments[rows, column] == k], assignments, scope, out, child)


def _first_token(node) -> Token:
    while not isinstance(node, Branch):
        if isinstance(node, Combination) and node.terms:
            node = node.terms[0]
        else:
            return Token("", 0, 0)
    return node.token


def parse_spudd(text: str, source: str = "<spudd>") -> StructuredMDP:
    """A StructuredMDP from SPUDD text (either dialect)."""
    f = _read(text, source)
    space = StateSpace(tuple(f.variables))
    tables = _Tables(space, source)
    shared: dict[tuple, CPD] = {}
    networks = {}
    for action, cpts in f.actions.items():
        token = f.action_tokens[action]
        missing = [v.name for v in space if v.name not in cpts]
        if missing:
            raise DomainError(
                f"line {token.line}, column {token.column}",
                f"a CPT for every variable in action {action!r}",
                f"none for {missing}",
                source=source,
            )
        cpds = {}
        for name, (node, key) in cpts.items():
            if name not in space.names:
                raise DomainError(
                    f"line {key.line}, column {key.column}",
                    "a CPT for a declared variable",
                    repr(name),
                    did_you_mean(name, space.names),
                    source=source,
                )
            child = space.variable(name)
            scope = tables.variables_in(node, name)
            values = tables.evaluate(node, scope, child.card, child=name)
            if np.isnan(values).any():
                raise DomainError(
                    f"line {key.line}, column {key.column}",
                    f"a distribution over {name}' at every leaf",
                    "a leaf without one",
                    source=source,
                )
            sums = values.sum(axis=1)
            if (np.abs(sums - 1.0) > ROW_SUM_TOLERANCE).any() or (values < 0).any():
                bad = int(np.argmax(np.abs(sums - 1.0)))
                raise DomainError(
                    f"line {key.line}, column {key.column}",
                    f"the CPT of {name!r} in {action!r} to sum to 1",
                    f"a row summing to {sums[bad]!r}",
                    source=source,
                )
            table = values.reshape(*[tables.variable(v, key).card for v in scope], child.card)
            signature = (name, tuple(scope), table.tobytes())
            if signature not in shared:
                shared[signature] = CPD(name, tuple(scope), table, origin=f"{Path(source).name}:{key.line}")
            cpds[name] = shared[signature]
        networks[action] = TwoSliceTBN(action, space, cpds)
    rewards = []
    for term in _terms(f.reward):
        rewards.append(_reward_term(tables, space, term, None, 1.0))
    for action, cost in f.costs.items():
        for term in _terms(cost):
            rewards.append(_reward_term(tables, space, term, frozenset([list(f.actions).index(action)]), -1.0))
    initial = _initial(tables, space, f.init, source) if f.init is not None else None
    parameters = {"tolerance": f.tolerance} if f.tolerance is not None else {}
    try:
        return StructuredMDP(
            name=Path(source).stem,
            space=space,
            actions=tuple(f.actions),
            networks=networks,
            rewards=tuple(rewards),
            initial=initial,
            discount=f.discount,
            horizon=f.horizon,
            parameters=parameters,
            source=source,
        )
    except DomainError as exc:  # a model-level problem: point at the keyword that set it
        problem = exc.problem
        key = {"discount": "discount", "horizon": "horizon", "reward": "reward"}.get(
            problem.field, "init" if problem.field.startswith("initial") else None
        )
        token = f.keywords.get(key) if key else None
        where = f"line {token.line}, column {token.column} ({problem.field})" if token else problem.field
        raise DomainError(where, problem.expected, problem.found, problem.hint, source=source) from None


def _terms(node) -> list:
    if node is None:
        return []
    if isinstance(node, Combination) and node.op == "+":
        return [t for sub in node.terms for t in _terms(sub)]
    return [node]


def _current_scope(tables: _Tables, node, what: str) -> list[str]:
    """The variables a reward, cost or init diagram branches on: current-state ones only."""
    scope = tables.variables_in(node, None)
    for name in scope:
        if is_next(name):
            raise tables.error(_branch_token(node, name), f"a {what} over current-state variables", f"the primed variable {name!r}")
    return scope


def _branch_token(node, name: str) -> Token:
    """The token of the first branch on ``name`` in a diagram."""
    stack = [node]
    while stack:
        n = stack.pop()
        if isinstance(n, Branch):
            if n.variable == name:
                return n.token
            stack.extend(n.children.values())
        elif isinstance(n, Combination):
            stack.extend(n.terms)
    return Token("", 0, 0)


def _reward_term(tables: _Tables, space: StateSpace, node, actions, sign: float) -> RewardTerm:
    scope = _current_scope(tables, node, "reward or cost")
    values = tables.evaluate(node, scope, 1)[:, 0] * sign
    shape = [space.variable(v).card for v in scope]
    return RewardTerm(tuple(space.position(v) for v in scope), values.reshape(shape) if scope else values[0], actions)


def _initial(tables: _Tables, space: StateSpace, node, source: str) -> tuple[InitialFactor, ...]:
    factors = node.terms if isinstance(node, Combination) and node.op == "*" else [node]
    out, seen = [], set()
    for factor in factors:
        scope = _current_scope(tables, factor, "init factor")
        values = tables.evaluate(factor, scope, 1)[:, 0]
        if (values < 0).any() or abs(values.sum() - 1.0) > 1e-9 or seen.intersection(scope):
            token = _first_token(factor) if scope else Token("init", 0, 0)
            found = (
                "a variable in two factors"
                if seen.intersection(scope)
                else f"values summing to {float(values.sum())!r}" + (" with a negative one" if (values < 0).any() else "")
            )
            raise DomainError(
                f"line {token.line}, column {token.column}" if token.line else "init",
                "init factors that are distributions (non-negative, summing to 1) over disjoint variables",
                found,
                source=source,
            )
        out.append(InitialFactor(tuple(space.position(v) for v in scope), values.reshape([space.variable(v).card for v in scope])))
        seen.update(scope)
    for v in space:  # variables the init leaves out: uniform
        if v.name not in seen:
            out.append(InitialFactor((space.position(v.name),), np.full(v.card, 1.0 / v.card)))
    return tuple(out)


def load_spudd(path: str | Path) -> StructuredMDP:
    path = Path(path)
    return parse_spudd(read_text_file(path, "SPUDD file"), str(path))


# --- export ----------------------------------------------------------------------------------------
def _tree(variables: list[tuple[str, tuple[str, ...]]], leaf, prefix: tuple = ()) -> str:
    """A full decision tree over ``variables`` ((name, states) pairs) whose leaves ``leaf(assignment)`` writes."""
    if len(prefix) == len(variables):
        return leaf(prefix)
    name, states = variables[len(prefix)]
    branches = " ".join(f"({state} {_tree(variables, leaf, prefix + (k,))})" for k, state in enumerate(states))
    return f"({name} {branches})"


def _number(x) -> str:
    return repr(float(x))


def write_spudd(mdp: StructuredMDP, path: str | Path | None = None) -> str:
    """SPUDD text for ``mdp`` (rddlsim's dialect when every variable is true/false, else classic).

    Arcs within slice t+1 are written as branches on primed variables (which this reader takes
    back). Not written, since SPUDD cannot say them: terminal states, ψ (the admissible actions),
    and in the classic dialect the initial distribution (the file says so in a comment). Auxiliary
    nodes, which SPUDD has not, are composed into the CPDs that read them (:func:`without_auxiliary`).
    Refused (a DomainError): rewards that read s', and composed tables past :data:`MAX_TABLE_ENTRIES`.
    """
    boolean = all(set(v.states) == {"true", "false"} for v in mdp.space)
    cpds_of = {action: without_auxiliary(net, f"export {mdp.name}") for action, net in mdp.networks.items()}
    if mdp.reward_reads_next_state:
        raise DomainError(f"export {mdp.name}", "a reward over s (SPUDD rewards do not read s')", "a term over s'")
    lines = [f"// exported by fmdp from {mdp.source or mdp.name}"]
    if mdp.terminal:
        lines.append("// the model's terminal states are not written: SPUDD has no way to say them")
    if any(mdp.admissible.values()):
        lines.append("// the model's admissible actions (psi) are not written: SPUDD has no way to say them")
    if not boolean:
        lines.append("// classic SPUDD has no init: the initial distribution is not written")
    lines.append("(variables")
    lines += [f"\t({v.name} {' '.join(v.states)})" for v in mdp.space]
    lines.append(")")
    if boolean:
        lines.append("init [*")
        for f in mdp.initial:
            scope = [(mdp.space.variables[i].name, mdp.space.variables[i].states) for i in f.scope]
            lines.append("\t" + _tree(scope, lambda a, f=f: f"({_number(f.table[a])})"))
        lines.append("]")
    for a, action in enumerate(mdp.actions):
        lines.append(f"action {action}")
        for v in mdp.space:
            cpd = cpds_of[action][v.name]
            parents = [(p, mdp.space.variable(p.rstrip("'")).states) for p in cpd.parents]
            if boolean:

                def leaf(assign, cpd=cpd, v=v):
                    branches = " ".join(f"({s} ({_number(cpd.table[assign][k])}))" for k, s in enumerate(v.states))
                    return f"({v.name}' {branches})"
            else:

                def leaf(assign, cpd=cpd):
                    return "(" + " ".join(_number(x) for x in cpd.table[assign]) + ")"

            lines.append(f"\t{v.name} " + (_tree(parents, leaf) if parents else leaf(())))
        costs = [t for t in mdp.rewards if t.actions is not None and a in t.actions]
        if costs:
            lines.append("\tcost [+ " + " ".join(_term_tree(mdp, t, -1.0) for t in costs) + " ]")
        lines.append("endaction")
    common = [t for t in mdp.rewards if t.actions is None]
    lines.append("reward " + ("[+ " + " ".join(_term_tree(mdp, t, 1.0) for t in common) + " ]" if common else "(0.0)"))
    lines.append(f"discount {mdp.discount!r}")
    if mdp.horizon:
        lines.append(f"horizon {mdp.horizon}")
    if not boolean and "tolerance" in mdp.parameters:
        lines.append(f"tolerance {mdp.parameters['tolerance']!r}")
    text = "\n".join(lines) + "\n"
    if path is not None:
        Path(path).write_text(text)
    return text


def without_auxiliary(net: TwoSliceTBN, field: str) -> dict[str, CPD]:
    """The CPDs of the state features with every auxiliary parent replaced by the slice t and t+1
    features it is a function of (its table composed in): the same P(s' | s, a), no auxiliary node."""
    if not net.auxiliary:
        return dict(net.cpds)
    aux = {a.name for a in net.auxiliary}
    resolved: dict[str, tuple[tuple[str, ...], np.ndarray]] = {}  # aux -> (feature parents, value index per assignment)
    for child in net.order:
        if child in aux:
            cpd = net.cpds[child]
            parents, table = _compose(net, cpd.parents, cpd.table, resolved, field, child)
            resolved[child] = (parents, table.argmax(axis=-1))
    out = {}
    for v in net.space:
        cpd = net.cpds[v.name]
        if any(p in aux for p in cpd.parents):
            parents, table = _compose(net, cpd.parents, cpd.table, resolved, field, v.name)
            cpd = CPD(v.name, parents, table, origin=cpd.origin)
        out[v.name] = cpd
    return out


def _compose(net: TwoSliceTBN, parents: tuple[str, ...], table: np.ndarray, resolved: dict, field: str, child: str):
    """(feature parents, table over them) of a table whose parents may be resolved auxiliary nodes."""
    features = []
    for p in parents:
        for q in resolved[p][0] if p in resolved else (p,):
            if q not in features:
                features.append(q)
    cards = [net.node_variable(q).card for q in features]
    rows = math.prod(cards)
    if rows * table.shape[-1] > MAX_TABLE_ENTRIES:
        raise DomainError(
            field, f"a CPD of {child!r} without auxiliary nodes of at most {MAX_TABLE_ENTRIES:,} numbers", f"{rows * table.shape[-1]:,}"
        )
    grid = np.indices(cards).reshape(len(cards), -1) if features else np.zeros((0, 1), dtype=np.int64)
    index = []
    for p in parents:
        if p in resolved:
            sub, values = resolved[p]
            index.append(values[tuple(grid[features.index(q)] for q in sub)] if sub else np.full(grid.shape[1], int(values)))
        else:
            index.append(grid[features.index(p)])
    composed = table[tuple(index)] if parents else np.broadcast_to(table, (grid.shape[1], table.shape[-1]))
    return tuple(features), composed.reshape(*cards, table.shape[-1])


def _term_tree(mdp: StructuredMDP, term: RewardTerm, sign: float) -> str:
    scope = [(mdp.space.variables[i].name, mdp.space.variables[i].states) for i in term.scope]
    return _tree(scope, lambda a: f"({_number(sign * (term.table[a] if scope else term.table))})")
