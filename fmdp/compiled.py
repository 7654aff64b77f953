"""The compiled face of a 2-TBN: frozen numpy tables and a topological order (DESIGN §3).

Each CPD compiles once into a :class:`CompiledCPD` (flat probability, log-probability and
cumulative tables, all read-only); a CPD shared by several actions compiles to one object.
A :class:`CompiledTBN` evaluates eq. 2 and samples for whole batches of transitions with a few
numpy operations per node, on *transition matrices* whose columns are laid out as in
:class:`~fmdp.network.TwoSliceTBN` (slice t, slice t+1, auxiliary nodes).

Sampling draws, for each sample and each slice t+1 node in topological order, one uniform
``u`` from the caller's ``numpy.random.Generator`` and returns the first state whose cumulative
probability exceeds ``u``; auxiliary nodes consume no randomness.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cpd import CPD
from .network import TwoSliceTBN

__all__ = ["CompiledCPD", "CompiledNode", "CompiledTBN", "compile_cpd"]


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr = np.ascontiguousarray(arr)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class CompiledCPD:
    """Flat tables of one CPD: row r (parents in C order) holds entries ``r*card .. r*card+card-1``."""

    card: int
    prob: np.ndarray  # (rows*card,) P(child | parents)
    log_prob: np.ndarray  # (rows*card,) log P, -inf where P = 0
    cumulative: np.ndarray  # (rows, card-1): P(child <= k | row), exactly 1 past the last non-zero
    argmax: np.ndarray  # (rows,) the child state of a deterministic row

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.prob, self.log_prob, self.cumulative, self.argmax))


def compile_cpd(cpd: CPD) -> CompiledCPD:
    """Compile one CPD's table (axes ``[*parents, child]``) into flat read-only tables."""
    card = cpd.table.shape[-1]
    rows = cpd.table.reshape(-1, card)
    with np.errstate(divide="ignore"):
        log_rows = np.log(rows)
    cumulative = np.cumsum(rows, axis=1)[:, :-1]
    # Past a row's last non-zero entry the cumulative is exactly 1, so rounding in the sum can
    # never let a uniform draw land on a zero-probability trailing state.
    last_nonzero = card - 1 - np.argmax(rows[:, ::-1] > 0, axis=1)
    cumulative = np.where(np.arange(card - 1)[None, :] >= last_nonzero[:, None], 1.0, cumulative)
    return CompiledCPD(
        card=card,
        prob=_frozen(rows.reshape(-1)),
        log_prob=_frozen(log_rows.reshape(-1)),
        cumulative=_frozen(cumulative),
        argmax=_frozen(rows.argmax(axis=1).astype(np.int64)),
    )


@dataclass(frozen=True, eq=False)
class CompiledNode:
    """One slice t+1 or auxiliary node: where its value goes and how to find its row."""

    name: str
    column: int
    parent_columns: np.ndarray  # (n_parents,) columns of the transition matrix
    row_strides: np.ndarray  # (n_parents,) C-order strides over the parent axes
    cpd: CompiledCPD
    auxiliary: bool

    def rows(self, transitions: np.ndarray) -> np.ndarray:
        """Row index of this node's table for each transition (B,)."""
        if len(self.parent_columns) == 0:
            return np.zeros(len(transitions), dtype=np.int64)
        return transitions[:, self.parent_columns] @ self.row_strides


@dataclass(frozen=True, eq=False)
class CompiledTBN:
    """An action's 2-TBN as compiled nodes in topological order."""

    action: str
    n_features: int
    n_columns: int
    nodes: tuple[CompiledNode, ...]

    @staticmethod
    def build(network: TwoSliceTBN, compiled: dict[int, CompiledCPD]) -> CompiledTBN:
        """Compile ``network``, reusing entries of ``compiled`` (keyed by CPD identity)."""
        nodes = []
        aux_names = {a.name for a in network.auxiliary}
        for child in network.order:
            cpd = network.cpds[child]
            if id(cpd) not in compiled:
                compiled[id(cpd)] = compile_cpd(cpd)
            cards = np.array(cpd.table.shape[:-1], dtype=np.int64)
            strides = np.ones(len(cards), dtype=np.int64)
            for i in range(len(cards) - 2, -1, -1):
                strides[i] = strides[i + 1] * cards[i + 1]
            nodes.append(
                CompiledNode(
                    name=child,
                    column=network.column(network.node(child)),
                    parent_columns=_frozen(np.array([network.column(p) for p in cpd.parents], dtype=np.int64)),
                    row_strides=_frozen(strides),
                    cpd=compiled[id(cpd)],
                    auxiliary=child in aux_names,
                )
            )
        return CompiledTBN(network.action, len(network.space), network.n_columns, tuple(nodes))

    # --- transition matrices ---------------------------------------------------------------
    def transitions(self, states: np.ndarray, next_states: np.ndarray | None = None) -> np.ndarray:
        """A (B, columns) matrix with slice t (and slice t+1 if given) filled in."""
        m = self.n_features
        out = np.zeros((len(states), self.n_columns), dtype=np.int64)
        out[:, :m] = states
        if next_states is not None:
            out[:, m : 2 * m] = next_states
        return out

    def _fill_auxiliary(self, transitions: np.ndarray) -> None:
        for node in self.nodes:
            if node.auxiliary:
                transitions[:, node.column] = node.cpd.argmax[node.rows(transitions)]

    # --- eq. 2 ------------------------------------------------------------------------------
    def log_probability(self, states: np.ndarray, next_states: np.ndarray, features: frozenset[str] | None = None) -> np.ndarray:
        """log Π_{i∈features} Prob(s'_i | Parents(s'_i, a)) per transition (all features if None)."""
        x = self.transitions(states, next_states)
        self._fill_auxiliary(x)
        total = np.zeros(len(x))
        for node in self.nodes:
            if node.auxiliary or (features is not None and node.name not in features):
                continue
            total += node.cpd.log_prob[node.rows(x) * node.cpd.card + x[:, node.column]]
        return total

    def probability(self, states: np.ndarray, next_states: np.ndarray, features: frozenset[str] | None = None) -> np.ndarray:
        """Π_{i∈features} Prob(s'_i | Parents(s'_i, a)) per transition: eq. 2, or its projection."""
        x = self.transitions(states, next_states)
        self._fill_auxiliary(x)
        total = np.ones(len(x))
        for node in self.nodes:
            if node.auxiliary or (features is not None and node.name not in features):
                continue
            total *= node.cpd.prob[node.rows(x) * node.cpd.card + x[:, node.column]]
        return total

    # --- sampling ---------------------------------------------------------------------------
    def sample(self, states: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One next state per row of ``states``, drawn node by node in topological order."""
        x = self.transitions(states)
        for node in self.nodes:
            rows = node.rows(x)
            if node.auxiliary:
                x[:, node.column] = node.cpd.argmax[rows]
                continue
            u = rng.random(len(x))
            cum = node.cpd.cumulative
            if cum.shape[1] == 1:
                x[:, node.column] = u >= cum[rows, 0]
            else:
                x[:, node.column] = (u[:, None] >= cum[rows]).sum(axis=1)
        m = self.n_features
        return x[:, m : 2 * m]
