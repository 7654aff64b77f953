"""Independent oracles the tests check fmdp against: pgmpy's exact inference on a model's pgmpy face."""

from __future__ import annotations

import warnings

import numpy as np

from fmdp.model.mdp import StructuredMDP
from fmdp.model.network import next_name
from fmdp.model.pgmpy_face import pgmpy_node

__all__ = ["pgmpy_conditional", "pgmpy_local_conditional"]


def pgmpy_conditional(mdp: StructuredMDP, state: np.ndarray, action: int) -> np.ndarray:
    """P(· | s, a) over all next states (flat-index order) by pgmpy VariableElimination."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        from pgmpy.inference import VariableElimination
    net = mdp.networks[mdp.actions[action]]
    model = mdp.to_pgmpy(action)
    evidence = {pgmpy_node(net, v.name): v.states[int(x)] for v, x in zip(mdp.space, state)}
    targets = [pgmpy_node(net, next_name(v.name)) for v in mdp.space]
    factor = VariableElimination(model).query(targets, evidence=evidence, show_progress=False)
    # reorder the factor's axes to the state space's variable order
    axes = [factor.variables.index(t) for t in targets]
    values = np.transpose(factor.values, axes)
    for t, v in zip(targets, mdp.space):
        assert factor.state_names[t] == list(v.states)
    return values.reshape(-1)


def pgmpy_local_conditional(mdp, action, state, next_state, feature):
    """pgmpy's P(f' | slice t, every next-slice feature that is not a descendant of f').

    By the local Markov property this is the CPD entry Prob(f' | Parents(f')) — computed by
    VariableElimination on the pgmpy model, auxiliary nodes summed out.
    """
    import networkx as nx

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        from pgmpy.inference import VariableElimination
    net = mdp.networks[mdp.actions[action]]
    model = mdp.to_pgmpy(action)
    target = pgmpy_node(net, next_name(feature))
    descendants = nx.descendants(nx.DiGraph(model.edges), target)
    evidence = {pgmpy_node(net, v.name): v.states[int(x)] for v, x in zip(mdp.space, state)}
    for v, x in zip(mdp.space, next_state):
        node = pgmpy_node(net, next_name(v.name))
        if node != target and node not in descendants:
            evidence[node] = v.states[int(x)]
    factor = VariableElimination(model).query([target], evidence=evidence, show_progress=False)
    return float(factor.values[int(next_state[mdp.space.position(feature)])])
