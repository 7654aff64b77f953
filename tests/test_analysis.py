"""The notebook helpers: layouts, traces, entropy and evidence maps."""

import numpy as np
import pytest

import fmdp
from fmdp.render.plotting import draw_network, network_layout, node_kind
from inference.analysis import entropy, evidence_map, simulate, trace_posterior


def test_layout_puts_slices_and_auxiliary_nodes_in_columns():
    net = fmdp.make("deictic_game").networks["N"]
    pos = network_layout(net)
    assert pos["ax"] == (0.0, 0.0) and pos["ax'"] == (2.0, 0.0) and pos["has'"][0] == 2.0
    assert all(pos[a.name][0] == 1.0 for a in net.auxiliary)
    assert set(pos) == set(net.graph.nodes)
    assert node_kind(net, "ax'") == "slice t+1" and node_kind(net, "meet") == "auxiliary" and node_kind(net, "x1") == "slice t"


def test_draw_network_draws_every_node():
    import matplotlib

    matplotlib.use("Agg")
    ax = draw_network(fmdp.make("coffee_robot").networks["delc"])
    assert len(ax.texts) == 12  # 6 features in each slice


def test_entropy():
    assert entropy(np.full(8, 1 / 8)) == pytest.approx(3.0)
    assert entropy(np.eye(4)[1]) == pytest.approx(0.0, abs=1e-12)


def test_trace_and_evidence_map_on_pursuit():
    world = fmdp.make("pursuit")  # chaser o3, follower o1
    S, A, N = simulate(world, 500, np.random.default_rng(0))
    trace = trace_posterior(world.schemas["evade"], S, A, N)
    assert trace.weights(0).shape == (500, 4)
    np.testing.assert_allclose(trace.weights(0).sum(axis=1), 1.0)
    assert trace.weights(0)[-1].argmax() == 2 and 0 <= trace.identified_at[0] < 500
    heat = evidence_map(trace, 0, truth=2, x=0, y=None, shape=(1, 5))
    # summed over cells, the gains telescope to the true candidate's final log weight
    assert heat.sum() == pytest.approx(trace.log_weights[0][-1, 2] + np.log(4))
    instructed = trace_posterior(world.schemas["evade"], S, A, N, instructions={"chaser": "o3"})
    assert instructed.log_weights[0] is None and instructed.weights(1)[-1].argmax() == 0
