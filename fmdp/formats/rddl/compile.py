"""A ground RDDL problem compiled into a :class:`~fmdp.model.mdp.StructuredMDP` (one 2-TBN per joint action).

The reading, piece by piece (docs/rddl.md has it in full):

- **State features**: every ground state fluent of range bool (states ``true, false``), an enum or
  object type (its objects) or int (the values reachable from the initial state under the CPFs,
  at most :data:`MAX_INT_VALUES`; more is refused as unbounded).  Names follow rddlsim's SPUDD
  translations: ``running__c1``, ``obstacle_at__x1_y2`` (``-`` becomes ``_``).
- **Actions**: the joint actions — every set of at most ``max-nondef-actions`` boolean action
  fluents set to their non-default value, named by those fluents (``reboot__c1``, ``a___b``,
  ``noop`` for none) — minus those that an action-only precondition forbids.
- **CPDs**: each ground CPF evaluated exactly (:mod:`fmdp.formats.rddl.evaluate`) on every
  assignment of the fluents it reads once the joint action is fixed; the fluents the result
  does not depend on are dropped, and identical tables are one shared CPD.  A primed fluent is
  an intra-slice parent.  A deterministic intermediate or derived fluent is an auxiliary node; a
  random one becomes a state feature that only slice t+1 reads (its slice t value is never
  used), so that every fluent reading it sees the same draw.
- **Reward**: the additive terms of the reward (``+``, ``-``, ``sum``, a constant factor), each
  a table over the features it reads — next-state ones included — and, when it reads actions,
  one term per group of joint actions with the same table.  A random reward is refused.
- **ψ**: each conjunct of each precondition, with the joint action fixed: constant true is
  dropped, constant false removes the joint action, anything else is a :class:`Predicate`.
- **Terminal states**: the terminations, as a disjunction of conjunctions over the features.
- discount, horizon and the initial state (the instance's ``init-state`` over the defaults).

Refused, each in one line naming the construct and its file and line: POMDPs (observation
fluents), real-valued state fluents, non-boolean action fluents, continuous or unbounded
distributions, unbounded integers, and tables past :data:`MAX_TABLE_ENTRIES`.
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass

import networkx as nx
import numpy as np

from fmdp.errors import DomainError
from fmdp.formats.rddl.actions import TooMany, search
from fmdp.formats.rddl.evaluate import RDDLValueError, evaluate, fluents, specialize
from fmdp.formats.rddl.ground import BadExpression, Grounder, UnsupportedConstruct
from fmdp.formats.rddl.naming import Grounding, action_name, feature_name, identifier
from fmdp.formats.rddl.source import Problem
from fmdp.formats.rddl.values import Values, column
from fmdp.model.cpd import CPD
from fmdp.model.mdp import Condition, InitialFactor, Predicate, RewardTerm, StructuredMDP
from fmdp.model.network import TwoSliceTBN
from fmdp.model.variables import StateSpace, Variable

__all__ = ["compile_problem", "compile_with_grounding", "MAX_JOINT_ACTIONS", "MAX_TABLE_ENTRIES", "MAX_INT_VALUES"]

MAX_JOINT_ACTIONS = 4096  # each joint action is one 2-TBN
MAX_TABLE_ENTRIES = 2**25  # (rows x values) of one evaluated CPF, reward term or condition
MAX_INT_VALUES = 1024  # values of one integer state fluent
MAX_INT_ROUNDS = 64  # rounds of the reachable-values closure of integer fluents
MAX_DEPTH = 20_000  # Python frames for grounding and evaluating one expression
TRUE_FIRST = np.array([1.0, 0.0])  # a boolean's values in state order: true, false (as rddlsim's SPUDD files list them)

Key = tuple  # (fluent name, objects); the name is primed for slice t+1


def compile_problem(problem: Problem) -> StructuredMDP:
    """The StructuredMDP of a parsed RDDL problem (see the module docstring for the reading)."""
    return compile_with_grounding(problem)[0]


def compile_with_grounding(problem: Problem) -> tuple[StructuredMDP, Grounding]:
    """The StructuredMDP and how its features and actions name pyRDDLGym's fluents."""
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, MAX_DEPTH))  # ground expressions of the big IPPC instances nest deeply
    try:
        with np.errstate(all="ignore"):  # a NaN or infinity is refused in one located line instead (evaluate_on)
            build = _Builder(problem)
            mdp = build.mdp()
        return mdp, build.grounding
    except RecursionError:
        raise DomainError(
            "cpfs", f"expressions nested less than about {MAX_DEPTH // 2:,} levels deep", "deeper nesting", source=problem.shown_source
        ) from None
    finally:
        sys.setrecursionlimit(limit)


@dataclass
class _Node:
    """A CPF: a next-state fluent, an intermediate or a derived fluent."""

    key: Key  # the fluent it defines (primed for a next-state fluent)
    expr: object  # its ground expression
    name: str  # the fmdp name of what it defines
    kind: str  # "next", "aux" or "hidden" (a random intermediate fluent: a state feature)
    domain: np.ndarray | None = None  # its values (sorted)
    results: dict | None = None  # action projection -> (parents, Values)
    actions: tuple = ()  # the action keys it reads


class _Builder:
    """One problem's compilation: its ground fluents and their values, then the model."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.model = model = problem.model
        self.grounder = Grounder(model)
        self._refuse_unsupported()
        g = self.grounder
        self.state_keys = [(n, o) for n in model.state_fluents for o in g.groundings(n)]
        self.action_keys = [(n, o) for n in model.action_fluents for o in g.groundings(n)]
        self.interm_keys = [(n, o) for n in list(model.interm_fluents) + list(model.derived_fluents) for o in g.groundings(n)]
        self.names = {k: feature_name(*k) for k in self.state_keys + self.action_keys + self.interm_keys}
        self._check_names()
        self.domains: dict[Key, np.ndarray] = {}
        self.hidden: set[Key] = set()  # random intermediate fluents (state features)
        for key in self.state_keys:
            self.domains[key] = self._declared_domain(key)

    # --- errors -------------------------------------------------------------------------------
    def error(self, what: str, pattern: str | None, expected: str, found: str) -> DomainError:
        source, field = self.problem.where(what, pattern)
        return DomainError(field, expected, found, source=source)

    def cpf_error(self, key: Key, expected: str, found: str) -> DomainError:
        name = key[0]
        pattern = rf"{re.escape(name)}\s*(\([^)]*\))?\s*="
        return self.error(f"cpf {_show(key)}", pattern, expected, found)

    def _refuse_unsupported(self) -> None:
        m = self.model
        if m.observ_fluents:
            name = next(iter(m.observ_fluents))
            raise self.error(
                f"pvariable {name}",
                rf"\b{re.escape(name)}\s*(\([^)]*\))?\s*:",
                "an MDP (fmdp reads no POMDPs)",
                f"the observation fluent {name!r}",
            )
        for name, prange in m.state_ranges.items():
            if prange == "real":
                raise self.error(
                    f"pvariable {name}",
                    rf"\b{re.escape(name)}\s*(\([^)]*\))?\s*:",
                    "a state fluent of range bool, int or an enumerated type",
                    f"the real-valued state fluent {name!r}",
                )
        for name, prange in m.action_ranges.items():
            if prange != "bool" and prange not in self.grounder.objects:
                raise self.error(
                    f"pvariable {name}",
                    rf"\b{re.escape(name)}\s*(\([^)]*\))?\s*:",
                    "boolean or enum-valued action fluents",
                    f"the {prange}-valued action fluent {name!r}",
                )

    def _check_names(self) -> None:
        seen: dict[str, Key] = {}
        for key, name in self.names.items():
            if name in seen and seen[name] != key:
                raise self.error(
                    "pvariables",
                    None,
                    "ground fluents with distinct names once '-' is written '_'",
                    f"{_show(seen[name])} and {_show(key)} both named {name!r}",
                )
            seen[name] = key

    def _declared_domain(self, key: Key) -> np.ndarray:
        """A state fluent's values in state order: bool ``true, false`` (rddlsim's SPUDD order), an
        enum's objects, an integer's initial value (the closure adds the rest)."""
        prange = self.model.state_ranges[key[0]]
        if prange == "bool":
            return TRUE_FIRST.copy()
        if prange == "int":
            return np.array([self.initial_value(key)])
        return np.arange(len(self.grounder.objects[prange]), dtype=np.float64)

    def initial_value(self, key: Key) -> float:
        return self.grounder.value_of(self.model.state_fluents, key)

    # --- joint actions ------------------------------------------------------------------------
    def joint_actions(self, action_only: list, state_dependent: list) -> list[dict[Key, float]]:
        """Every assignment of the action fluents with at most max-nondef-actions off their default
        that the action-only preconditions allow (:func:`fmdp.formats.rddl.actions.search`)."""
        keys = self.action_keys
        defaults = [self._action_default(k) for k in keys]
        choices = [self._declared_action_values(k) for k in keys]
        limit = min(int(self.model.max_allowed_actions), len(keys))
        state_bounds = {
            k: (float(d.min()), float(d.max()))
            for k, d in self.domains.items()  # an integer's range is not known yet
            if self.model.state_ranges[k[0]] != "int"
        }
        try:
            return search(
                keys,
                choices,
                defaults,
                limit,
                [e for e, _ in action_only],
                [e for e, _ in state_dependent],
                state_bounds,
                MAX_JOINT_ACTIONS,
            )
        except TooMany:
            raise self.error(
                "max-nondef-actions",
                r"max-nondef-actions",
                f"at most {MAX_JOINT_ACTIONS:,} joint actions (one 2-TBN each)",
                f"more ({len(keys)} action fluents, max-nondef-actions {limit})",
            ) from None
        except RDDLValueError as exc:
            raise self.error(
                "action-preconditions", r"action-preconditions", "preconditions with a meaning on every joint action", str(exc)
            ) from None

    def _declared_action_values(self, key: Key) -> np.ndarray:
        prange = self.model.action_ranges[key[0]]
        if prange == "bool":
            return np.array([0.0, 1.0])
        return np.arange(len(self.grounder.objects[prange]), dtype=np.float64)

    def _action_default(self, key: Key) -> float:
        return self.grounder.value_of(self.model.action_fluents, key)

    def _changed(self, assignment: dict[Key, float]) -> int:
        return sum(v != self._action_default(k) for k, v in assignment.items())

    def action_label(self, assignment: dict[Key, float]) -> str:
        """``reboot__c1`` for a boolean fluent set true, ``move=up`` for an enum one off its default."""
        on = []
        for k, v in assignment.items():
            if v == self._action_default(k):
                continue
            prange = self.model.action_ranges[k[0]]
            on.append(self.names[k] if prange == "bool" else f"{self.names[k]}={self.grounder.objects[prange][int(v)]}")
        return action_name(on)

    # --- grounding ----------------------------------------------------------------------------
    def cpf(self, key: Key):
        """The ground expression defining a fluent key (a next-state key is primed)."""
        params, expr = self.model.cpfs[key[0]]
        sub = {var: obj for (var, _), obj in zip(params, key[1])}
        try:
            return self.grounder.ground(expr, sub)
        except UnsupportedConstruct as exc:
            raise self.cpf_error(key, "a finite discrete construct", str(exc)) from None
        except BadExpression as exc:
            raise self.cpf_error(key, exc.expected, exc.found) from None
        except RDDLValueError as exc:
            raise self.cpf_error(key, "an expression with a meaning", str(exc)) from None

    # --- evaluation ---------------------------------------------------------------------------
    def evaluate_on(self, expr, parents: list[Key], what: str, node_key: Key | None = None, pattern: str | None = None) -> Values:
        """``expr`` on every assignment of ``parents`` (last parent fastest); errors name the CPF of
        ``node_key``, or ``what`` at the line ``pattern`` finds."""
        fail = (
            (lambda expected, found: self.cpf_error(node_key, expected, found))
            if node_key is not None
            else (lambda expected, found: self.error(what, pattern, expected, found))
        )
        cards = [len(self.domains[p]) for p in parents]
        rows = math.prod(cards)
        if rows * max(2, len(parents)) > MAX_TABLE_ENTRIES:  # the parents' assignments, before any value
            raise fail(
                f"at most {MAX_TABLE_ENTRIES:,} numbers for the assignments of the fluents it reads",
                f"{rows:,} assignments of {len(parents)} fluents",
            )
        grid = np.indices(cards).reshape(len(cards), -1) if parents else np.zeros((0, 1), dtype=np.int64)
        env = {p: column(self.domains[p][grid[i]], "") for i, p in enumerate(parents)}
        try:
            value = evaluate(expr, env)
        except RDDLValueError as exc:
            raise fail("an expression with a meaning on every assignment of the fluents it reads", str(exc)) from None
        if not np.isfinite(value.values).all():  # numpy's warnings are silenced (compile_with_grounding): this line says it
            raise fail(
                "finite values on every assignment of the fluents it reads",
                "NaN or infinity (sqrt, ln, pow or a division outside its domain, or an overflow)",
            )
        if value.values.size > MAX_TABLE_ENTRIES:
            raise fail(f"a table of at most {MAX_TABLE_ENTRIES:,} entries", f"{value.values.size:,}")
        if value.rows == 1 and rows > 1:
            value = Values(np.repeat(value.values, rows, axis=0), np.repeat(value.probs, rows, axis=0), value.kind)
        return value

    def mdp(self) -> StructuredMDP:
        model = self.model
        pre_action, pre_state = self._preconditions()
        joint = self.joint_actions(pre_action, pre_state)
        nodes = self._nodes()
        self._settle(nodes, joint)
        features = self.state_keys + [n.key for n in nodes if n.kind == "hidden"]
        space = StateSpace(tuple(self._variable(k) for k in features))
        position = {k: i for i, k in enumerate(features)}
        self.ref = self._references(nodes)
        networks, admissible, kept = self._networks(nodes, joint, space, pre_state, position)
        labels = list(networks)
        rewards = self._rewards(kept, position, len(features))
        terminal = self._terminal(position)
        initial = tuple(InitialFactor((position[k],), self._one_hot(k)) for k in features)
        self.grounding = self._grounding(features, dict(zip(labels, kept)))
        horizon = int(model.horizon) if model.horizon and model.horizon > 0 else None
        parameters = {"max_nondef_actions": int(model.max_allowed_actions), "rddl": self.problem.name}
        name = identifier(self.problem.name.replace("/", "_inst_"))
        return StructuredMDP(
            name=name,
            space=space,
            actions=tuple(labels),
            networks=networks,
            rewards=tuple(rewards),
            admissible=admissible,
            initial=initial,
            terminal=tuple(terminal),
            discount=float(model.discount),
            horizon=horizon,
            parameters=parameters,
            source=self.problem.source,
        )

    def _settle(self, nodes: list[_Node], joint: list[dict]) -> None:
        """Evaluate every CPF until the integer fluents' reachable values stop growing."""
        for _ in range(MAX_INT_ROUNDS):
            grown = self._evaluate_nodes(nodes, joint)
            if not grown:
                return
        domain = self.domains[grown[0]]
        raise self.cpf_error(
            (grown[0][0] + "'", grown[0][1]),
            f"an integer fluent bounded by its CPF (its reachable values settling within {MAX_INT_ROUNDS} steps)",
            f"values {domain.min():g}..{domain.max():g} still growing (an unbounded integer)",
        )

    def _networks(self, nodes: list[_Node], joint: list[dict], space: StateSpace, pre_state: list, position: dict):
        """({label: 2-TBN}, ψ, the kept joint actions' assignments), fewer non-default fluents first;
        a joint action some precondition forbids in every state is left out."""
        aux_vars = tuple(Variable(n.name, self._state_names(n.key, n.domain)) for n in nodes if n.kind == "aux")
        networks, admissible, kept = {}, {}, []
        shared: dict = {}
        for assignment in sorted(joint, key=lambda a: (self._changed(a), self.action_label(a))):
            conditions = self._admissible(pre_state, assignment, position)
            if conditions is None:
                continue
            label = self.action_label(assignment)
            cpds = {n.name: self._cpd(n, *n.results[_projection(assignment, n.actions)], shared) for n in nodes}
            networks[label] = TwoSliceTBN(label, space, cpds, aux_vars)
            if conditions:
                admissible[label] = tuple(conditions)
            kept.append(assignment)
        if not networks:
            raise self.error("action-preconditions", r"action-preconditions", "at least one joint action some state admits", "none")
        return networks, admissible, kept

    def _grounding(self, features: list[Key], joint: dict[str, dict]) -> Grounding:
        from pyRDDLGym.core.compiler.model import RDDLPlanningModel

        ground = lambda key: RDDLPlanningModel.ground_var(key[0], key[1])  # noqa: E731
        values = []
        for key in features:
            prange = self.model.variable_ranges[key[0]]
            domain = self.domains[key]
            if prange == "bool":
                values.append(tuple(bool(v) for v in domain))
            elif prange in self.grounder.objects:
                values.append(tuple(self.grounder.objects[prange][int(v)] for v in domain))
            else:
                values.append(tuple(int(v) if float(v).is_integer() else float(v) for v in domain))
        actions = {}
        for label, assignment in joint.items():
            on = {}
            for k, v in assignment.items():
                if v != self._action_default(k):
                    prange = self.model.action_ranges[k[0]]
                    on[ground(k)] = bool(v) if prange == "bool" else self.grounder.objects[prange][int(v)]
            actions[label] = on
        return Grounding(tuple(ground(k) for k in features), tuple(values), frozenset(ground(k) for k in self.hidden), actions)

    # --- nodes --------------------------------------------------------------------------------
    def _nodes(self) -> list[_Node]:
        nodes = {}
        for key in self.state_keys:
            nkey = (key[0] + "'", key[1])
            nodes[nkey] = _Node(nkey, self.cpf(nkey), self.names[key], "next")
        for key in self.interm_keys:
            nodes[key] = _Node(key, self.cpf(key), self.names[key], "aux")
        graph = nx.DiGraph()
        graph.add_nodes_from(nodes)
        for key, node in nodes.items():
            reads = fluents(node.expr)
            graph.add_edges_from((r, key) for r in reads if r in nodes)
            node.actions = tuple(k for k in self.action_keys if k in reads)
        try:
            order = list(nx.topological_sort(graph))
        except nx.NetworkXUnfeasible:
            cycle = [u for u, _ in nx.find_cycle(graph)]
            raise self.error("cpfs", None, "CPFs without cyclic dependencies", " -> ".join(_show(k) for k in cycle)) from None
        return [nodes[k] for k in order]

    def _evaluate_nodes(self, nodes: list[_Node], joint: list[dict]) -> list[Key]:
        """Evaluate every CPF on every action projection; the integer fluents whose reachable values
        grew (evaluate again when there are any)."""
        grew = []
        for node in nodes:
            node.results = {}
            supports = []
            for assignment in joint:
                proj = _projection(assignment, node.actions)
                if proj in node.results:
                    continue
                expr = specialize(node.expr, dict(zip(node.actions, proj)))
                parents = self._parents(expr)
                value = self.evaluate_on(expr, parents, f"cpf {_show(node.key)}", node.key)
                node.results[proj] = (parents, value)
                supports.append(np.unique(value.values[value.probs > 0]))
            support = np.unique(np.concatenate(supports)) if supports else np.zeros(0)
            if node.kind == "next":
                state = (node.key[0][:-1], node.key[1])
                domain = self.domains[state]
                outside = support[~np.isin(support, domain)]
                if len(outside):
                    if self.model.state_ranges[state[0]] != "int":
                        raise self.cpf_error(node.key, f"values of {_show(state)}'s range", f"{outside[0]!r}")
                    merged = np.union1d(domain, outside)
                    if len(merged) > MAX_INT_VALUES:
                        raise self.cpf_error(
                            node.key,
                            f"an integer fluent bounded by its CPF (at most {MAX_INT_VALUES} reachable values)",
                            "more (an unbounded integer)",
                        )
                    self.domains[state] = merged
                    grew.append(state)
                self.domains[node.key] = self.domains[state]
            else:
                random = any(not v.deterministic for _, v in node.results.values())
                node.kind = "hidden" if random else "aux"
                if random:
                    self.hidden.add(node.key)
                if self.model.variable_ranges[node.key[0]] == "bool" and len(support) == 2:
                    support = TRUE_FIRST.copy()
                node.domain = support if len(support) else np.zeros(1)
                self.domains[node.key] = node.domain
        return grew

    def _parents(self, expr) -> list[Key]:
        reads = fluents(expr)
        leftover = [k for k in reads if k not in self.domains]
        if leftover:
            raise AssertionError(f"fluents without a domain: {leftover}")
        order = {k: i for i, k in enumerate(self.domains)}
        return sorted(reads, key=order.__getitem__)

    def _references(self, nodes: list[_Node]) -> dict[Key, str]:
        """The 2-TBN node reference of every fluent key a CPD may read."""
        ref = {k: self.names[k] for k in self.state_keys}
        for n in nodes:
            ref[n.key] = n.name + "'" if n.kind in ("next", "hidden") else n.name
        return ref

    def _variable(self, key: Key) -> Variable:
        return Variable(self.names[key], self._state_names(key, self.domains[key]))

    def _state_names(self, key: Key, domain: np.ndarray) -> tuple[str, ...]:
        prange = self.model.variable_ranges[key[0].rstrip("'")]
        if prange == "bool":
            return tuple("true" if v else "false" for v in domain)
        if prange in self.grounder.objects:
            return tuple(self.grounder.objects[prange][int(v)] for v in domain)
        return tuple(_number_name(v) for v in domain)

    def _one_hot(self, key: Key) -> np.ndarray:
        """The initial state's value of a feature: the instance's (or the default); for a random
        intermediate fluent, never read at slice t, its default, else false, 0 or the first object."""
        domain = self.domains[key]
        if key in self.hidden:
            default = self.model.variable_defaults.get(key[0])
            value = self.grounder.number(default, "") if default is not None else 0.0
            value = value if value in domain else domain[0]
        else:
            value = self.initial_value(key)
        out = np.zeros(len(domain))
        out[_index_in(domain, np.array([value]))[0]] = 1.0
        return out

    def _cpd(self, node: _Node, parents: list[Key], value: Values, shared: dict) -> CPD:
        domain = self.domains[node.key]
        table = _table(value, domain)
        cards = [len(self.domains[p]) for p in parents]
        table = table.reshape(*cards, len(domain))
        table, parents = _drop_constant_axes(table, parents)
        refs = tuple(self.ref[p] for p in parents)
        signature = (node.name, refs, table.tobytes())
        if signature not in shared:
            shared[signature] = CPD(node.name, refs, table, origin=f"cpf {_show(node.key)}")
        return shared[signature]

    # --- reward ---------------------------------------------------------------------------------
    def _inline(self, key: Key):
        """A deterministic intermediate or derived fluent read through its definition (None: a random
        one, read as its state feature's slice t+1 value)."""
        if key in self.hidden:
            return None
        params, expr = self.model.cpfs[key[0]]
        sub = {var: obj for (var, _), obj in zip(params, key[1])}
        return self.grounder._ground(expr, sub, self._inline)

    def _ground_inline(self, expr, what: str, pattern: str | None):
        try:
            return self.grounder.ground(expr, {}, self._inline)
        except UnsupportedConstruct as exc:
            raise self.error(what, pattern, "a finite discrete construct", str(exc)) from None
        except BadExpression as exc:
            raise self.error(what, pattern, exc.expected, exc.found) from None
        except RDDLValueError as exc:
            raise self.error(what, pattern, "an expression with a meaning", str(exc)) from None

    def _rewards(self, joint: list[dict], position: dict[Key, int], m: int) -> list[RewardTerm]:
        expr = self._ground_inline(self.model.reward, "reward", r"\breward\s*=")
        terms = []
        for term, scale in _additive_terms(expr):
            terms.extend(self._reward_term(term, scale, joint, position, m))
        return terms

    def _reward_position(self, key: Key, position: dict, m: int) -> int:
        if key in self.hidden:  # a random intermediate fluent: its slice t+1 value
            return m + position[key]
        if key in position:
            return position[key]
        state = (key[0].rstrip("'"), key[1])
        if key[0].endswith("'") and state in position:
            return m + position[state]
        raise self.error("reward", r"\breward\s*=", "a reward over state, next-state and action fluents", f"{_show(key)}")

    def _reward_term(self, expr, scale: float, joint: list[dict], position: dict, m: int) -> list[RewardTerm]:
        actions = tuple(k for k in self.action_keys if k in fluents(expr))
        groups: dict[tuple, list[int]] = {}
        for a, assignment in enumerate(joint):
            groups.setdefault(_projection(assignment, actions), []).append(a)
        out = []
        for proj, members in groups.items():
            fixed = specialize(expr, dict(zip(actions, proj)))
            parents = self._parents(fixed)
            value = self.evaluate_on(fixed, parents, "reward", pattern=r"\breward\s*=")
            if not value.deterministic:
                raise self.error("reward", r"\breward\s*=", "a deterministic reward", "a random one")
            table = value.values[:, 0].reshape([len(self.domains[p]) for p in parents]) * scale
            table, parents = _drop_constant_axes(table[..., None], parents)
            table = table[..., 0]
            if not np.any(table):
                continue
            scope = tuple(self._reward_position(p, position, m) for p in parents)
            out.append(RewardTerm(scope, table if scope else float(table), None if not actions else frozenset(members)))
        return out

    # --- ψ and terminal states ------------------------------------------------------------------
    def _preconditions(self) -> tuple[list, list]:
        action_only, state = [], []
        for i, pre in enumerate(self.model.preconditions):
            label = f"action-preconditions[{i + 1}]"
            expr = self._ground_inline(pre, label, r"action-preconditions|state-action-constraints")
            for conjunct in _conjuncts(expr):
                reads = fluents(conjunct)
                if all(k in self.action_keys for k in reads):
                    action_only.append((conjunct, label))
                else:
                    state.append((conjunct, label))
        return action_only, state

    def _admissible(self, pre_state: list, assignment: dict, position: dict) -> list | None:
        conditions = []
        for expr, label in pre_state:
            actions = tuple(k for k in self.action_keys if k in fluents(expr))
            fixed = specialize(expr, dict(zip(actions, _projection(assignment, actions))))
            if fixed[0] == "c":
                if fixed[1] == 0:
                    return None
                continue
            parents = self._parents(fixed)
            self._current_only(parents, label)
            value = self.evaluate_on(fixed, parents, label, pattern=r"action-preconditions|state-action-constraints")
            holds = (value.probability_true() > 0.5).reshape([len(self.domains[p]) for p in parents])
            if not holds.any():
                return None
            if not holds.all():
                conditions.append(Predicate(tuple(position[p] for p in parents), holds))
        return conditions

    def _current_only(self, parents: list[Key], label: str) -> None:
        for p in parents:
            if p not in self.state_keys:
                raise self.error(label, None, "a condition over current-state and action fluents", f"{_show(p)}")

    def _terminal(self, position: dict) -> list[Condition]:
        out = []
        for i, term in enumerate(self.model.terminations):
            label = f"termination[{i + 1}]"
            expr = self._ground_inline(term, label, r"termination")
            parents = self._parents(expr)
            for p in parents:
                if p not in self.state_keys:
                    raise self.error(label, r"termination", "a termination over current-state fluents", f"{_show(p)}")
            if expr[0] == "c":
                if expr[1] != 0:
                    out.append(Condition(()))
                continue
            value = self.evaluate_on(expr, parents, label, pattern=r"termination")
            holds = (value.probability_true() > 0.5).reshape([len(self.domains[p]) for p in parents])
            out.extend(Condition(tuple(r)) for r in _disjunction(holds, [position[p] for p in parents]))
        return out


def _show(key: Key) -> str:
    name, objs = key
    return f"{name}({', '.join(objs)})" if objs else name


def _projection(assignment: dict, keys: tuple) -> tuple:
    return tuple(assignment[k] for k in keys)


def _number_name(v: float) -> str:
    return str(int(v)) if float(v).is_integer() else repr(float(v))


def _index_in(domain: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The state index of each value in ``domain`` (any order; a value not in it gets a wrong index,
    which :func:`_table` checks)."""
    order = np.argsort(domain, kind="stable")
    return order[np.clip(np.searchsorted(domain[order], values), 0, len(domain) - 1)]


def _table(value: Values, domain: np.ndarray) -> np.ndarray:
    """(R, |domain|) probabilities of each row's values."""
    rows = value.rows
    index = _index_in(domain, value.values)
    live = value.probs > 0
    if np.any(live & (domain[index] != value.values)):
        raise AssertionError("a value outside the node's domain")
    table = np.zeros((rows, len(domain)))
    r, k = np.nonzero(live)
    np.add.at(table, (r, index[r, k]), value.probs[r, k])
    return table


def _drop_constant_axes(table: np.ndarray, parents: list[Key]) -> tuple[np.ndarray, list[Key]]:
    """The table without the parent axes along which it does not change."""
    keep = []
    for axis in range(len(parents)):
        first = np.take(table, [0], axis=axis)
        if not np.array_equal(table, np.broadcast_to(first, table.shape)):
            keep.append(axis)
    for axis in sorted(set(range(len(parents))) - set(keep), reverse=True):
        table = np.take(table, 0, axis=axis)
    return np.ascontiguousarray(table), [parents[a] for a in keep]


def _additive_terms(expr, scale: float = 1.0) -> list[tuple[object, float]]:
    """A reward as (term, factor) pairs whose sum it is: through +, -, sum, negation and constant factors."""
    tag = expr[0]
    if tag == "agg" and expr[1] == "sum" or tag == "op" and expr[1] == "+":
        return [t for part in expr[2] for t in _additive_terms(part, scale)]
    if tag == "op" and expr[1] == "-" and len(expr[2]) == 2:
        return _additive_terms(expr[2][0], scale) + _additive_terms(expr[2][1], -scale)
    if tag == "op" and expr[1] == "neg":
        return _additive_terms(expr[2][0], -scale)
    if tag == "op" and expr[1] == "*" and len(expr[2]) == 2:
        a, b = expr[2]
        if a[0] == "c":
            return _additive_terms(b, scale * a[1])
        if b[0] == "c":
            return _additive_terms(a, scale * b[1])
    if tag == "c" and expr[1] == 0:
        return []
    return [(expr, scale)]


def _conjuncts(expr) -> list:
    if expr[0] == "agg" and expr[1] == "forall" or expr[0] == "op" and expr[1] == "^":
        return [c for part in expr[2] for c in _conjuncts(part)]
    return [expr]


def _disjunction(holds: np.ndarray, positions: list[int]) -> list[list[tuple[int, frozenset[int]]]]:
    """Conjunctions (position, allowed values) whose disjunction is ``holds`` (a Shannon expansion
    that merges the values of a variable with the same sub-expansion)."""
    if holds.all():
        return [[]]
    if not holds.any():
        return []
    first, rest = positions[0], positions[1:]
    by_sub: dict[tuple, list[int]] = {}
    subs: dict[tuple, list] = {}
    for value in range(holds.shape[0]):
        sub = _disjunction(holds[value], rest)
        key = tuple(tuple(sorted((p, tuple(sorted(a))) for p, a in c)) for c in sub)
        by_sub.setdefault(key, []).append(value)
        subs[key] = sub
    out = []
    for key, values in by_sub.items():
        for conj in subs[key]:
            out.append([(first, frozenset(values))] + conj if len(values) < holds.shape[0] else conj)
    return out
