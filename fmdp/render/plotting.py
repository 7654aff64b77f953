"""Drawing 2-TBNs and their pointer structure (matplotlib), for notebooks and reports.

:func:`network_layout` is the pure part (tested): slice t on the left, slice t+1 on the right,
auxiliary nodes between them, each feature on its own row.  :func:`draw_network` draws one
action's 2-TBN with it; intra-slice arcs are drawn curved so that they stand out.
"""

from __future__ import annotations

from collections.abc import Mapping

from fmdp.model.network import TwoSliceTBN, is_next, next_name

__all__ = ["network_layout", "node_kind", "draw_network"]

KIND_COLORS = {"slice t": "#c6dbef", "slice t+1": "#6baed6", "auxiliary": "#fdd0a2"}


def node_kind(network: TwoSliceTBN, ref: str) -> str:
    if is_next(ref):
        return "slice t+1"
    return "slice t" if ref in network.space.names else "auxiliary"


def network_layout(network: TwoSliceTBN) -> dict[str, tuple[float, float]]:
    """(x, y) of every node: x = 0 for slice t, 2 for slice t+1, 1 for auxiliary nodes."""
    pos: dict[str, tuple[float, float]] = {}
    m = len(network.space)
    for i, v in enumerate(network.space):
        pos[v.name] = (0.0, -float(i))
        pos[next_name(v.name)] = (2.0, -float(i))
    aux = [a.name for a in network.auxiliary]
    for k, name in enumerate(aux):
        pos[name] = (1.0, -(k + 0.5) * (m - 1) / max(len(aux), 1))
    return pos


def draw_network(network: TwoSliceTBN, ax=None, colors: Mapping[str, str] | None = None, title: str | None = None):
    """Draw ``network`` on ``ax`` (a new figure if None); ``colors`` may override node colours."""
    import matplotlib.pyplot as plt
    import networkx as nx

    if ax is None:
        _, ax = plt.subplots(figsize=(6, 0.5 * len(network.space) + 2))
    pos = network_layout(network)
    graph = network.graph
    node_colors = [(colors or {}).get(n, KIND_COLORS[node_kind(network, n)]) for n in graph.nodes]
    straight = [(u, v) for u, v in graph.edges if not (is_next(u) and is_next(v))]
    intra = [(u, v) for u, v in graph.edges if is_next(u) and is_next(v)]
    nx.draw_networkx_nodes(graph, pos, ax=ax, node_color=node_colors, node_size=900, edgecolors="#555555")
    nx.draw_networkx_labels(graph, pos, ax=ax, font_size=9)
    nx.draw_networkx_edges(graph, pos, edgelist=straight, ax=ax, arrows=True, arrowsize=12, edge_color="#777777", node_size=900)
    nx.draw_networkx_edges(
        graph, pos, edgelist=intra, ax=ax, arrows=True, arrowsize=12, edge_color="tab:red", connectionstyle="arc3,rad=0.4", node_size=900
    )
    ax.set_title(title or f"2-TBN of action {network.action!r} (red: arcs within slice t+1)")
    ax.set_axis_off()
    return ax
