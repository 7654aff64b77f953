"""The pgmpy face: an action's 2-TBN as a pgmpy ``DiscreteBayesianNetwork`` (docs/design.md: the node names and pgmpy's traps).

Nodes are named ``<x>_t`` (slice t), ``<x>_tp1`` (slice t+1) and ``<a>_aux`` (auxiliary).  We use
a plain Bayesian network with explicit slices rather than pgmpy's DynamicBayesianNetwork, whose
``check_model`` passes without CPDs and which mirrors same-slice edges into slice 0.  Slice t
nodes are roots and get uniform priors so that the model is complete; conditional queries given
all of slice t do not depend on them.  pgmpy is imported here only, on first use: it costs about
two seconds to import and is the oracle for the compiled face, never its hot path.
"""

from __future__ import annotations

import warnings

import numpy as np

from fmdp.errors import DomainError
from fmdp.model.network import TwoSliceTBN, is_next

__all__ = ["to_pgmpy", "pgmpy_node"]


def pgmpy_node(network: TwoSliceTBN, ref: str) -> str:
    """pgmpy node name of a node reference (``x`` → ``x_t``, ``x'`` → ``x_tp1``, aux → ``a_aux``)."""
    if is_next(ref):
        return ref[:-1] + "_tp1"
    if ref in network.space.names:
        return ref + "_t"
    return ref + "_aux"


def _import_pgmpy():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        from pgmpy.factors.discrete import TabularCPD
        from pgmpy.models import DiscreteBayesianNetwork
    return DiscreteBayesianNetwork, TabularCPD


def to_pgmpy(network: TwoSliceTBN):
    """Build and check the pgmpy model of ``network``; raises DomainError if pgmpy rejects it."""
    DiscreteBayesianNetwork, TabularCPD = _import_pgmpy()
    model = DiscreteBayesianNetwork()
    model.add_nodes_from(pgmpy_node(network, v.name) for v in network.space)
    cpds = []
    for v in network.space:
        cpds.append(TabularCPD(v.name + "_t", v.card, np.full((v.card, 1), 1.0 / v.card), state_names={v.name + "_t": list(v.states)}))
    for child in network.order:
        cpd = network.cpds[child]
        node = pgmpy_node(network, network.node(child))
        parents = [pgmpy_node(network, p) for p in cpd.parents]
        model.add_node(node)
        model.add_edges_from((p, node) for p in parents)
        child_var = network.node_variable(network.node(child))
        parent_vars = [network.node_variable(p) for p in cpd.parents]
        card = child_var.card
        values = cpd.table.reshape(-1, card).T  # (card, prod(parent cards)), last parent fastest
        state_names = {node: list(child_var.states)}
        state_names.update({p: list(v.states) for p, v in zip(parents, parent_vars)})
        cpds.append(
            TabularCPD(
                node,
                card,
                values,
                evidence=parents or None,
                evidence_card=[v.card for v in parent_vars] or None,
                state_names=state_names,
            )
        )
    model.add_cpds(*cpds)
    try:
        model.check_model()
    except ValueError as exc:  # pgmpy reports structural problems as ValueError
        raise DomainError(f"action {network.action!r}: pgmpy model", "a model pgmpy accepts", str(exc).splitlines()[0]) from None
    return model
