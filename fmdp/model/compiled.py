"""The compiled face of a set of 2-TBNs: frozen numpy tables and one topological order (docs/design.md, "One declaration, three faces").

The per-action networks of an MDP are compiled together as one network in which the action is
one more root: for each slice t+1 (or auxiliary) node, the distinct CPDs that the actions use are
broadcast onto the union of their parents and stacked, and a small map sends each action to its
CPD's block.  A batch whose rows have different actions is then evaluated by the same few numpy
operations per node as a single-action batch, without sorting rows by action.  When the union
of the actions' arcs is cyclic, or broadcasting would blow a table up, the MDP compiles one such
model per action instead (see :meth:`CompiledModel.build`).

Work arrays are column-major: a *transition* is a column of an int64 array with one row per
network column (slice t features, slice t+1 features, auxiliary nodes; see
:class:`~fmdp.model.network.TwoSliceTBN`), so that every feature is a contiguous vector.

Batches are processed in chunks of :data:`CHUNK` transitions.  Sampling draws, chunk by chunk
and for each slice t+1 node in topological order, one uniform ``u`` per transition from the
caller's ``numpy.random.Generator`` and returns the first state whose cumulative probability
exceeds ``u``; auxiliary nodes consume no randomness.  The same seed and batch give the same
samples.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import networkx as nx
import numpy as np

from fmdp.model.cpd import CPD
from fmdp.model.network import TwoSliceTBN

__all__ = ["CompiledNode", "CompiledModel"]

#: A merged table may hold at most this many times the entries of the CPDs it stacks, or
#: :data:`MERGE_SMALL_ENTRIES` entries, whichever is more (small tables always merge).
MERGE_GROWTH_LIMIT = 4
MERGE_SMALL_ENTRIES = 2**18

#: Transitions per chunk: small enough that a chunk's work arrays stay in cache (measured best
#: between 8k and 16k on these machines; whole 400k batches run at half the speed).
CHUNK = 16_384


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr = np.ascontiguousarray(arr)
    arr.setflags(write=False)
    return arr


def _cumulative(rows: np.ndarray) -> np.ndarray:
    """P(child <= k | row) for k < card-1, exactly 1 past each row's last non-zero entry.

    The exact 1 means rounding in the sum can never let a uniform draw in [0, 1) land on a
    zero-probability trailing state.
    """
    card = rows.shape[1]
    cumulative = np.cumsum(rows, axis=1)[:, :-1]
    last_nonzero = card - 1 - np.argmax(rows[:, ::-1] > 0, axis=1)
    return np.where(np.arange(card - 1)[None, :] >= last_nonzero[:, None], 1.0, cumulative)


def _broadcast(cpd: CPD, union: Sequence[str], cards: Sequence[int]) -> np.ndarray:
    """``cpd.table`` with axes ``[*union, child]``, constant along the parents it lacks."""
    order = [cpd.parents.index(p) for p in union if p in cpd.parents] + [len(cpd.parents)]
    table = np.transpose(cpd.table, order)
    shape = [cards[i] if p in cpd.parents else 1 for i, p in enumerate(union)] + [cpd.table.shape[-1]]
    return np.broadcast_to(table.reshape(shape), (*cards, cpd.table.shape[-1]))


@dataclass(frozen=True, eq=False)
class CompiledNode:
    """One slice t+1 or auxiliary node with its stacked table.

    Entry of transition x under action a: ``block[a] * block_size + Σ_j x[parents[j]] *
    strides[j] + x[column]`` in the flat tables (``strides`` already count the child axis).
    """

    name: str
    column: int
    auxiliary: bool
    card: int
    parents: np.ndarray  # (n_parents,) network columns
    strides: np.ndarray  # (n_parents,) entry strides of the parent axes
    block: np.ndarray  # (n_actions,) which stacked CPD each action uses
    block_size: int
    prob: np.ndarray  # (blocks * block_size,) P(child | parents)
    log_prob: np.ndarray  # same, log P (-inf where P = 0)
    cumulative: np.ndarray  # (blocks * block_size / card, card - 1)
    argmax: np.ndarray  # (rows,) child state of each row (used for deterministic nodes)
    cpds: tuple[CPD, ...]  # the stacked CPDs, in block order

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.prob, self.log_prob, self.cumulative, self.argmax))

    @cached_property
    def parents_list(self) -> list[int]:
        return self.parents.tolist()

    @cached_property
    def strides_list(self) -> list[int]:
        return self.strides.tolist()

    def offsets(self, x: np.ndarray, actions: np.ndarray | int) -> np.ndarray:
        """Entry offset of each transition's row (without the child's own value)."""
        if self.prob.size == self.block_size:  # one block: no per-action gather
            offset = np.zeros(x.shape[1], dtype=np.int64)
        elif np.ndim(actions) == 0:
            offset = np.full(x.shape[1], self.block[actions] * self.block_size, dtype=np.int64)
        else:
            offset = self.block[actions] * self.block_size
        for column, stride in zip(self.parents_list, self.strides_list):
            offset += x[column] * stride
        return offset


@dataclass(frozen=True, eq=False)
class CompiledModel:
    """The networks of some actions compiled into one model whose extra root is the action."""

    actions: tuple[str, ...]
    n_features: int
    n_columns: int
    nodes: tuple[CompiledNode, ...]  # topological order valid for every action

    @staticmethod
    def build(networks: Sequence[TwoSliceTBN], cache: dict | None = None) -> CompiledModel | None:
        """Compile ``networks`` (same state space and auxiliary nodes) together.

        Returns None when their arcs together are cyclic or a stacked table would exceed both
        :data:`MERGE_GROWTH_LIMIT` times the entries of its CPDs and :data:`MERGE_SMALL_ENTRIES`;
        one network always compiles.
        ``cache`` (keyed by CPD identity) lets models that share a CPD share its tables.
        """
        first = networks[0]
        union = nx.DiGraph()
        for net in networks:
            union.add_nodes_from(net.graph.nodes)
            union.add_edges_from(net.graph.edges)
        if not nx.is_directed_acyclic_graph(union):
            return None
        rank = {first.node(c): i for i, c in enumerate(first.cpds)}
        order = [n for n in nx.lexicographical_topological_sort(union.subgraph(rank), key=lambda n: rank[n])]
        back = {first.node(c): c for c in first.cpds}
        nodes = []
        for node_ref in order:
            node = _compile_node(back[node_ref], networks, {} if cache is None else cache)
            if node is None:
                return None
            nodes.append(node)
        return CompiledModel(tuple(n.action for n in networks), len(first.space), first.n_columns, tuple(nodes))

    @property
    def nbytes(self) -> int:
        return sum(n.nbytes for n in self.nodes)

    # --- work arrays ------------------------------------------------------------------------
    def columns(self, states: np.ndarray, next_states: np.ndarray | None = None) -> np.ndarray:
        """A column-major (columns, B) work array with slice t (and slice t+1 if given) filled."""
        m = self.n_features
        x = np.empty((self.n_columns, len(states)), dtype=np.int64)
        x[:m] = states.T
        if next_states is not None:
            x[m : 2 * m] = next_states.T
        return x

    def _fill_auxiliary(self, x: np.ndarray, actions) -> None:
        for node in self.nodes:
            if node.auxiliary:
                x[node.column] = node.argmax[node.offsets(x, actions) // node.card]

    # --- eq. 2 ------------------------------------------------------------------------------
    def _product(self, x: np.ndarray, actions, features: frozenset[str] | None, log: bool) -> np.ndarray:
        self._fill_auxiliary(x, actions)
        total = np.zeros(x.shape[1]) if log else np.ones(x.shape[1])
        for node in self.nodes:
            if node.auxiliary or (features is not None and node.name not in features):
                continue
            entry = node.offsets(x, actions)
            entry += x[node.column]
            if log:
                total += node.log_prob[entry]
            else:
                total *= node.prob[entry]
        return total

    def transition(self, state: Sequence[int], next_state: Sequence[int], action: int, features: frozenset[str] | None, log: bool) -> float:
        """Eq. 2 (or its projection) for one transition, in plain Python (no per-call array work)."""
        x = [*state, *next_state] + [0] * (self.n_columns - 2 * self.n_features)
        total = 0.0 if log else 1.0
        for node in self.nodes:
            entry = int(node.block[action]) * node.block_size
            for column, stride in zip(node.parents_list, node.strides_list):
                entry += x[column] * stride
            if node.auxiliary:
                x[node.column] = int(node.argmax[entry // node.card])
            elif features is None or node.name in features:
                entry += x[node.column]
                total = total + float(node.log_prob[entry]) if log else total * float(node.prob[entry])
        return total

    def _chunked(self, states, next_states, actions, features, log: bool) -> np.ndarray:
        out = np.empty(len(states))
        for lo in range(0, len(states), CHUNK):
            hi = lo + CHUNK
            acts = actions if np.ndim(actions) == 0 else actions[lo:hi]
            out[lo:hi] = self._product(self.columns(states[lo:hi], next_states[lo:hi]), acts, features, log)
        return out

    def probability(self, states, next_states, actions, features: frozenset[str] | None = None) -> np.ndarray:
        """Π_{i∈features} Prob(s'_i | Parents(s'_i, a)) per transition (eq. 2 when features is None).

        ``actions`` holds indices into :attr:`actions` (one per row, or one for the batch).
        """
        return self._chunked(states, next_states, actions, features, log=False)

    def log_probability(self, states, next_states, actions, features: frozenset[str] | None = None) -> np.ndarray:
        """The log of :meth:`probability`, summed from log CPD entries (no underflow)."""
        return self._chunked(states, next_states, actions, features, log=True)

    # --- sampling ---------------------------------------------------------------------------
    def _sample_chunk(self, states: np.ndarray, actions, rng: np.random.Generator) -> np.ndarray:
        x = self.columns(states)
        for node in self.nodes:
            row = node.offsets(x, actions) // node.card
            if node.auxiliary:
                x[node.column] = node.argmax[row]
                continue
            u = rng.random(x.shape[1])
            if node.card == 2:
                x[node.column] = u >= node.cumulative[row, 0]
            else:
                x[node.column] = (u[:, None] >= node.cumulative[row]).sum(axis=1)
        m = self.n_features
        return x[m : 2 * m].T

    def sample(self, states: np.ndarray, actions, rng: np.random.Generator) -> np.ndarray:
        """One next state per row of ``states`` (B, M), drawn node by node in topological order."""
        out = np.empty_like(states)
        for lo in range(0, len(states), CHUNK):
            hi = lo + CHUNK
            acts = actions if np.ndim(actions) == 0 else actions[lo:hi]
            out[lo:hi] = self._sample_chunk(states[lo:hi], acts, rng)
        return out


def _tables(rows: np.ndarray) -> dict[str, np.ndarray]:
    with np.errstate(divide="ignore"):
        log_rows = np.log(rows)
    return {
        "prob": _frozen(rows.reshape(-1)),
        "log_prob": _frozen(log_rows.reshape(-1)),
        "cumulative": _frozen(_cumulative(rows)),
        "argmax": _frozen(rows.argmax(axis=1).astype(np.int64)),
    }


def _compile_node(child: str, networks: Sequence[TwoSliceTBN], cache: dict) -> CompiledNode | None:
    """Stack the distinct CPDs of ``child`` across ``networks`` onto their union of parents."""
    first = networks[0]
    cpds: list[CPD] = []
    block = []
    for net in networks:
        cpd = net.cpds[child]
        if not any(cpd is c for c in cpds):
            cpds.append(cpd)
        block.append(next(i for i, c in enumerate(cpds) if c is cpd))
    union: list[str] = []
    for cpd in cpds:
        union.extend(p for p in cpd.parents if p not in union)
    cards = [first.node_variable(p).card for p in union]
    card = cpds[0].table.shape[-1]
    block_size = int(np.prod(cards, dtype=np.int64)) * card
    if len(cpds) > 1 and block_size * len(cpds) > max(MERGE_GROWTH_LIMIT * sum(c.table.size for c in cpds), MERGE_SMALL_ENTRIES):
        return None
    if len(cpds) == 1:
        if id(cpds[0]) not in cache:
            cache[id(cpds[0])] = _tables(cpds[0].table.reshape(-1, card))
        tables = cache[id(cpds[0])]
    else:
        tables = _tables(np.stack([_broadcast(c, union, cards) for c in cpds]).reshape(-1, card))
    strides = np.ones(len(cards), dtype=np.int64) * card
    for i in range(len(cards) - 2, -1, -1):
        strides[i] = strides[i + 1] * cards[i + 1]
    node_ref = first.node(child)
    return CompiledNode(
        name=child,
        column=first.column(node_ref),
        auxiliary=node_ref == child,
        card=card,
        parents=_frozen(np.array([first.column(p) for p in union], dtype=np.int64)),
        strides=_frozen(strides),
        block=_frozen(np.array(block, dtype=np.int64)),
        block_size=block_size,
        cpds=tuple(cpds),
        **tables,
    )
