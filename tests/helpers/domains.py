"""Domains for tests: random 2-TBNs with intra-slice arcs and shared CPDs, and the vendored data folders."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fmdp.model.cpd import CPD
from fmdp.model.mdp import StructuredMDP
from fmdp.model.network import TwoSliceTBN, next_name
from fmdp.model.variables import StateSpace, Variable

__all__ = ["DATA", "SPUDD_DATA", "random_mdp"]

#: Files the tests read, each with its provenance (tests/data/README.md).
DATA = Path(__file__).resolve().parents[1] / "data"
#: The IPPC 2011 and classic SPUDD files, vendored with their provenance (tests/data/spudd/README.md).
SPUDD_DATA = DATA / "spudd"


def random_mdp(
    seed: int, n_features: int = 3, max_card: int = 3, n_aux: int = 1, n_actions: int = 2, intra: float = 0.5, max_parents: int = 3
) -> StructuredMDP:
    """A random structured MDP with intra-slice arcs, deterministic auxiliary nodes and shared CPDs.

    Each action orders its slice t+1 and auxiliary nodes at random; a node's parents are drawn
    from slice t and from the nodes before it in that order, so the network is acyclic.
    """
    rng = np.random.default_rng(seed)
    space = StateSpace(tuple(Variable(f"x{i}", tuple(f"v{k}" for k in range(rng.integers(2, max_card + 1)))) for i in range(n_features)))
    aux = tuple(Variable(f"a{k}", tuple(f"w{j}" for j in range(rng.integers(2, max_card + 1)))) for k in range(n_aux))
    shared: dict[str, CPD] = {}
    networks = {}
    for a in range(n_actions):
        children = [v.name for v in space] + [x.name for x in aux]
        order = [str(c) for c in rng.permutation(children)]
        cpds = {}
        for pos, child in enumerate(order):
            if (
                child in shared
                and rng.random() < 0.5
                and all((p in space.names) or (p.rstrip("'") in order[:pos]) or (p in order[:pos]) for p in shared[child].parents)
            ):
                cpds[child] = shared[child]  # the same object under two actions
                continue
            earlier = [c if c.startswith("a") else next_name(c) for c in order[:pos]]
            pool = list(space.names) + [e for e in earlier if rng.random() < intra]
            k = int(rng.integers(0, min(max_parents, len(pool)) + 1))
            parents = tuple(str(p) for p in rng.choice(pool, size=k, replace=False)) if k else ()
            card_of = lambda ref: (aux[[x.name for x in aux].index(ref)] if ref.startswith("a") else space.variable(ref.rstrip("'"))).card
            shape = (*(card_of(p) for p in parents), card_of(child if child.startswith("a") else child))
            if child.startswith("a"):
                table = np.eye(shape[-1])[rng.integers(0, shape[-1], size=shape[:-1])]
            else:
                table = rng.dirichlet(np.full(shape[-1], 0.7), size=shape[:-1])
                table[rng.random(shape[:-1]) < 0.2] = np.eye(shape[-1])[0]  # some deterministic rows
            cpds[child] = CPD(child, parents, table, origin=f"random[{a}].{child}")
            shared.setdefault(child, cpds[child])
        networks[f"act{a}"] = TwoSliceTBN(f"act{a}", space, cpds, aux)
    return StructuredMDP(name=f"random{seed}", space=space, actions=tuple(networks), networks=networks)
