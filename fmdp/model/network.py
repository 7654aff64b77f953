"""The two-slice temporal Bayesian network (2-TBN) of one action (paper §2.5, eq. 2).

Nodes: every state feature in slice t (``"x"``), every state feature in slice t+1 (``"x'"``)
and the action's deterministic auxiliary nodes (bare names; they live between the slices and
are computed from their parents).  Each slice t+1 node and each auxiliary node has exactly one
:class:`~fmdp.model.cpd.CPD`; arcs may run from slice t to slice t+1, within slice t+1 (acyclic), and
through auxiliary nodes.  Slice t nodes are roots: the network conditions on the current state.

Because auxiliary nodes are deterministic, eq. 2 keeps its product form:
``P(s' | s, a) = Π_i Prob(s'_i | Parents(s'_i, a))`` with the auxiliary values computed from
(s, s') in topological order.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType

import networkx as nx

from fmdp.model.cpd import CPD
from fmdp.errors import DomainErrors, Problem, did_you_mean
from fmdp.model.variables import StateSpace, Variable

__all__ = ["TwoSliceTBN", "next_name", "is_next"]


def next_name(name: str) -> str:
    """The slice t+1 reference of feature ``name`` (``x`` → ``x'``)."""
    return name + "'"


def is_next(ref: str) -> bool:
    return ref.endswith("'")


@dataclass(frozen=True, eq=False)
class TwoSliceTBN:
    """One action's 2-TBN over a state space, strictly validated on construction.

    Columns of a *transition vector* (used by the compiled face): slice t features
    ``0..M-1``, slice t+1 features ``M..2M-1``, auxiliary nodes ``2M..2M+K-1``.
    """

    action: str
    space: StateSpace
    cpds: Mapping[str, CPD]
    auxiliary: tuple[Variable, ...] = ()
    _columns: Mapping[str, int] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "auxiliary", tuple(self.auxiliary))
        object.__setattr__(self, "cpds", MappingProxyType(dict(self.cpds)))
        m = len(self.space)
        columns = {v.name: i for i, v in enumerate(self.space)}
        columns.update({next_name(v.name): m + i for i, v in enumerate(self.space)})
        columns.update({a.name: 2 * m + k for k, a in enumerate(self.auxiliary)})
        object.__setattr__(self, "_columns", columns)
        problems = self._problems()
        if problems:
            raise DomainErrors(problems)

    # --- validation ------------------------------------------------------------------------
    def _problems(self) -> list[Problem]:
        where = f"action {self.action!r}"
        problems: list[Problem] = []
        feature_names = set(self.space.names)
        aux_names = {a.name for a in self.auxiliary}
        clash = feature_names & aux_names
        if clash:
            problems.append(Problem(f"{where}: auxiliary", "names distinct from the state variables", f"{sorted(clash)}"))
        children = [v.name for v in self.space] + [a.name for a in self.auxiliary]
        for child in children:
            if child not in self.cpds:
                problems.append(Problem(f"{where}: cpds", f"a CPD for {child!r}", "none"))
        for child, cpd in self.cpds.items():
            if child not in children:
                problems.append(Problem(f"{where}: cpds", f"CPDs for {children}", repr(child), did_you_mean(child, children)))
                continue
            problems.extend(self._cpd_problems(child, cpd, aux_names))
        if not problems:
            cycle = self._cycle()
            if cycle:
                problems.append(Problem(f"{where}: arcs", "acyclic arcs within slice t+1", "the cycle " + " -> ".join(cycle)))
        return problems

    def _cpd_problems(self, child: str, cpd: CPD, aux_names: set[str]) -> list[Problem]:
        field_ = f"action {self.action!r}: {cpd.origin or 'CPD'} of {child!r}"
        problems: list[Problem] = []
        if cpd.child != child:
            problems.append(Problem(field_, f"a CPD whose child is {child!r}", repr(cpd.child)))
        cards = []
        for ref in cpd.parents:
            base = ref[:-1] if is_next(ref) else ref
            if is_next(ref) and base in aux_names:
                problems.append(Problem(f"{field_}: parents", f"auxiliary node {base!r} named bare", repr(ref)))
            elif ref not in self._columns:
                known = [r for r in self._columns]
                problems.append(
                    Problem(f"{field_}: parents", "a variable, a primed variable or an auxiliary node", repr(ref), did_you_mean(ref, known))
                )
            else:
                cards.append(self.node_variable(ref).card)
        if len(cards) == len(cpd.parents):
            expected = (*cards, self.node_variable(child if child in aux_names else next_name(child)).card)
            if cpd.table.shape != expected:
                problems.append(
                    Problem(f"{field_}: table", f"shape {list(expected)} ([*parents, child])", f"shape {list(cpd.table.shape)}")
                )
        if child in aux_names and not cpd.is_deterministic:
            problems.append(
                Problem(
                    f"{field_}: table",
                    "a deterministic table (auxiliary nodes are functions of their parents)",
                    "a row with no entry equal to 1",
                )
            )
        return problems

    def _cycle(self) -> list[str] | None:
        try:
            cycle = nx.find_cycle(self.graph)
        except nx.NetworkXNoCycle:
            return None
        return [u for u, _ in cycle] + [cycle[0][0]]

    # --- structure -------------------------------------------------------------------------
    def node_variable(self, ref: str) -> Variable:
        """The variable behind a node reference (``x``, ``x'`` or an auxiliary name)."""
        col = self._columns[ref]
        m = len(self.space)
        return self.space.variables[col % m] if col < 2 * m else self.auxiliary[col - 2 * m]

    def column(self, ref: str) -> int:
        return self._columns[ref]

    def node(self, child: str) -> str:
        """The node reference of a CPD child: ``x'`` for a feature, the bare name for an auxiliary."""
        return child if child in {a.name for a in self.auxiliary} else next_name(child)

    @cached_property
    def graph(self) -> nx.DiGraph:
        """The 2-TBN as a networkx DiGraph over node references (slice t nodes included)."""
        g = nx.DiGraph()
        g.add_nodes_from(self._columns)
        for child, cpd in self.cpds.items():
            g.add_edges_from((p, self.node(child)) for p in cpd.parents)
        return g

    @cached_property
    def order(self) -> tuple[str, ...]:
        """CPD children in a topological order of slice t+1 and auxiliary nodes (stable)."""
        rank = {self.node(c): i for i, c in enumerate(self.cpds)}
        sub = self.graph.subgraph(rank)
        nodes = nx.lexicographical_topological_sort(sub, key=lambda n: rank[n])
        back = {self.node(c): c for c in self.cpds}
        return tuple(back[n] for n in nodes)

    def parents(self, feature: str) -> tuple[str, ...]:
        """Parents(s'_feature, a) as node references."""
        return self.cpds[feature].parents

    @property
    def n_columns(self) -> int:
        return 2 * len(self.space) + len(self.auxiliary)
