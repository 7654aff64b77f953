"""Pointer dependency types read off the option MDP's 2-TBNs (paper §3.2; docs/design.md, "Deixis and the weights").

The likelihood that pointer i is bound right multiplies the option MDP's CPD entries of the
features i fills.  To evaluate those entries we need the values of their parents.  A parent that
is a state feature (in slice t or t+1) is observed through the projection; a parent that is an
auxiliary node is not observed, and is computed from *its* parents, so the walk goes on through
it (through any chain of auxiliary nodes).  The features so reached, in any action's network,
are what pointer i's likelihood *needs*.

- i is **independent** when what it needs lies within its own features and the background;
- i is **dependent** on the pointers j whose features it needs, when none of them needs i's
  (directly or through other pointers);
- pointers that need each other, directly or round a longer cycle, are **mutually dependent**
  and share one weight component: a strongly connected component of the "needs" graph.

One weight component per independent pointer, per dependent pointer and per mutually dependent
set (L of them).  Component l's feature set J is the union of its pointers' slots, and P^l_O is
the product of the option MDP's CPDs of J, per action.  Components come out in an order where
every component follows those it depends on.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import networkx as nx

from fmdp.model.cpd import CPD
from fmdp.model.mdp import StructuredMDP
from fmdp.model.network import TwoSliceTBN, is_next

__all__ = ["Dependency", "WeightComponent", "needed_features", "pointer_needs", "weight_components"]


class Dependency(enum.Enum):
    """The three pointer types of Ravindran, Barto & Mathew (2007)."""

    INDEPENDENT = "independent"
    DEPENDENT = "dependent"
    MUTUALLY_DEPENDENT = "mutually dependent"


@dataclass(frozen=True)
class WeightComponent:
    """One component of the factored weight vector.

    ``pointers`` is one pointer, or a mutually dependent set; ``depends_on`` the pointers outside
    it whose bindings its likelihood needs; ``features`` the option features J; ``cpds[action]``
    the CPDs whose product is P^l_O under that option action.
    """

    pointers: tuple[str, ...]
    kind: Dependency
    depends_on: tuple[str, ...]
    features: tuple[str, ...]
    cpds: Mapping[str, tuple[CPD, ...]]

    def describe(self) -> str:
        who = " + ".join(self.pointers)
        on = f" on {', '.join(self.depends_on)}" if self.depends_on else ""
        return f"{who}: {self.kind.value}{on}; J = {{{', '.join(self.features)}}}"


def needed_features(network: TwoSliceTBN, feature: str) -> set[str]:
    """State features whose values Prob(feature' | Parents) needs, walking through auxiliary nodes."""
    aux = {a.name for a in network.auxiliary}
    needed: set[str] = set()
    stack, seen = list(network.cpds[feature].parents), set()
    while stack:
        ref = stack.pop()
        if ref in seen:
            continue
        seen.add(ref)
        if ref in aux:
            stack.extend(network.cpds[ref].parents)
        else:
            needed.add(ref[:-1] if is_next(ref) else ref)
    return needed


def pointer_needs(option_mdp: StructuredMDP, pointers: Mapping[str, Sequence[str]]) -> dict[str, set[str]]:
    """For each pointer, the other pointers whose features its likelihood needs (in any action)."""
    owner = {slot: name for name, slots in pointers.items() for slot in slots}
    needs: dict[str, set[str]] = {name: set() for name in pointers}
    for name, slots in pointers.items():
        for network in option_mdp.networks.values():
            for slot in slots:
                for f in needed_features(network, slot):
                    if owner.get(f, name) != name:
                        needs[name].add(owner[f])
    return needs


def weight_components(option_mdp: StructuredMDP, pointers: Mapping[str, Sequence[str]]) -> tuple[WeightComponent, ...]:
    """The L weight components, dependencies first (see the module docstring)."""
    needs = pointer_needs(option_mdp, pointers)
    graph = nx.DiGraph()
    graph.add_nodes_from(pointers)
    graph.add_edges_from((p, q) for p, qs in needs.items() for q in qs)
    condensed = nx.condensation(graph)
    order = list(pointers)
    components = []
    first_member = {c: min(order.index(p) for p in condensed.nodes[c]["members"]) for c in condensed}
    # an edge p -> q means p needs q: sort the reversed condensation so that q's component comes first
    for c in nx.lexicographical_topological_sort(condensed.reverse(), key=first_member.__getitem__):
        members = tuple(sorted(condensed.nodes[c]["members"], key=order.index))
        outside = sorted({q for p in members for q in needs[p]} - set(members), key=order.index)
        if len(members) > 1:
            kind = Dependency.MUTUALLY_DEPENDENT
        else:
            kind = Dependency.DEPENDENT if outside else Dependency.INDEPENDENT
        features = tuple(slot for p in members for slot in pointers[p])
        cpds = {a: tuple(net.cpds[f] for f in features) for a, net in option_mdp.networks.items()}
        components.append(WeightComponent(members, kind, tuple(outside), features, MappingProxyType(cpds)))
    return tuple(components)
