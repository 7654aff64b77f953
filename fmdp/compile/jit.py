"""A numba-compiled sampler over a :class:`~fmdp.model.compiled.CompiledModel` (docs/design.md).

The compiled model's nodes, parents, strides and tables are flattened into a few contiguous
arrays (:class:`FlatModel`) and one step is a loop over the nodes in topological order, exactly
as :meth:`CompiledModel.sample` does for a batch: the next state is drawn from the same tables,
with no second copy of the dynamics.  The pure-numpy path stays the reference: fed the same
uniforms, :func:`step_with_uniforms` returns what ``CompiledModel.sample`` returns (tested).
Compiled loops take their step as an argument: :func:`fmdp.compile.codegen.world_step` gives the model's generated
step (:mod:`fmdp.compile.codegen`, several times faster) or :func:`table_step`, which draw the same
stream in the same order.

Randomness: a :class:`FastRandom` holds a xorshift64* state seeded from the owner's
``numpy.random.Generator``, so the same seed gives the same numbers; the generator runs inside
the compiled loop (numpy's generators cost about three times as much there; docs/design.md, "Speed").
"""

from __future__ import annotations

import functools
import weakref
from dataclasses import dataclass
from enum import IntEnum

import numba
import numpy as np

from fmdp.errors import DomainError
from fmdp.model.compiled import CompiledModel
from fmdp.compile.specialize import specialized

__all__ = [
    "FlatModel",
    "Meta",
    "STRUCTURE_META",
    "FastRandom",
    "flatten_model",
    "flat_model",
    "flat_episodes",
    "step_with_uniforms",
    "step",
    "table_step",
    "candidates_log_probability",
    "no_candidates",
    "log_probability_batch",
    "probability_batch",
]


class Meta(IntEnum):
    """The columns of :attr:`FlatModel.meta`, one row per node in topological order (numba reads
    the members as integer constants, so a kernel indexes ``meta[i, Meta.FIRST_PARENT]`` at no cost)."""

    COLUMN = 0  # the node's column in the work vector x
    AUXILIARY = 1  # 1 for a deterministic auxiliary node
    WIDTH = 2  # the width of its rows' support window
    FIRST_PARENT = 3  # its parents are parents[FIRST_PARENT:END_PARENT]
    END_PARENT = 4
    BLOCK_ROWS = 5  # rows per CPD block (block[i, a] * BLOCK_ROWS: action a's first row)
    CUMULATIVE_START = 6  # where its window's cumulative table starts
    ROW_START = 7  # where its per-row arrays (argmax, first) start
    CARD = 8  # its number of states
    LOG_PROB_START = 9  # where its (rows, card) log-probability table starts


#: The :class:`Meta` columns of a model's structure: all but its rows' support windows (WIDTH,
#: CUMULATIVE_START), which its probabilities decide — what the log-probability kernels read.
STRUCTURE_META = (
    Meta.COLUMN,
    Meta.AUXILIARY,
    Meta.FIRST_PARENT,
    Meta.END_PARENT,
    Meta.BLOCK_ROWS,
    Meta.ROW_START,
    Meta.CARD,
    Meta.LOG_PROB_START,
)


@dataclass(frozen=True, eq=False)
class FlatModel:
    """A compiled model as flat arrays for compiled loops.

    ``meta[i]`` holds node i's :class:`Meta` columns, nodes in topological order;
    ``block[i, a]`` is the block of action a's CPD; ``parents[j]`` = (column, row stride): strides
    count rows, not entries, since sampling only needs the row.  A row's states with non-zero
    probability lie in ``first[row] .. first[row] + width``; the cumulative table covers only that
    window (the sums are the same floats as over the whole row, since the states before it add
    exact zeros), which keeps the tables of a grid world small enough for the cache.
    """

    n_features: int
    n_columns: int
    meta: np.ndarray  # (nodes, 10) int64
    block: np.ndarray  # (nodes, actions) int64
    parents: np.ndarray  # (parents, 2) int64
    cumulative: np.ndarray  # every node's (rows, width) cumulative table over its support, flat
    log_prob: np.ndarray  # every node's (rows, card) table of log probabilities (-inf where 0), flat
    argmax: np.ndarray  # per row: the state of a deterministic row (int16)
    first: np.ndarray  # per row: the first state with non-zero probability (int16)

    @property
    def n_stochastic(self) -> int:
        """Uniforms one step consumes: one per slice t+1 node."""
        return int((self.meta[:, Meta.AUXILIARY] == 0).sum())

    @property
    def arrays(self) -> tuple:
        """The sampler's arrays, in the order the kernels take them."""
        return (self.meta, self.block, self.parents, self.cumulative, self.argmax, self.first)

    @functools.cached_property
    def bases(self) -> np.ndarray:
        """(nodes, actions): the first row of each node's table under each action (its CPD's block)."""
        return self.block * self.meta[:, Meta.BLOCK_ROWS, None]

    def node_list(self, model: CompiledModel, features) -> np.ndarray:
        """The nodes (topological order) that log P over ``features`` needs: theirs and the
        auxiliary nodes their parents reach through auxiliary nodes (see :meth:`node_mask`)."""
        return np.flatnonzero(self.node_mask(model, features)).astype(np.int64)

    def node_mask(self, model: CompiledModel, features) -> np.ndarray:
        """1 for the nodes of ``features`` (next-slice features), 2 for the auxiliary nodes their
        parents reach through auxiliary nodes (computed, not multiplied), 0 elsewhere."""
        features = set(features)
        by_column = {n.column: n for n in model.nodes}
        needed, stack = set(), [n for n in model.nodes if n.name in features and not n.auxiliary]
        while stack:
            for column in stack.pop().parents.tolist():
                parent = by_column.get(column)
                if parent is not None and parent.auxiliary and parent.name not in needed:
                    needed.add(parent.name)
                    stack.append(parent)
        return np.array(
            [1 if n.name in features and not n.auxiliary else 2 if n.name in needed else 0 for n in model.nodes], dtype=np.int64
        )


def _support_window(node) -> tuple[np.ndarray, np.ndarray, int]:
    """(first, cumulative over the window, width): each row's non-zero states lie in first..first+width."""
    rows = node.prob.reshape(-1, node.card)
    nonzero = rows > 0
    first = np.argmax(nonzero, axis=1)
    last = node.card - 1 - np.argmax(nonzero[:, ::-1], axis=1)
    width = int((last - first).max()) + 1
    full = np.concatenate([node.cumulative, np.ones((len(rows), width))], axis=1)  # pad past the last state
    index = first[:, None] + np.arange(width - 1)[None, :]
    return first, np.take_along_axis(full, index, axis=1), width


def flatten_model(model: CompiledModel) -> FlatModel:
    nodes = model.nodes
    windows = [_support_window(n) for n in nodes]
    parent_end = np.cumsum([len(n.parents) for n in nodes])
    cumulative_sizes = [w[1].size for w in windows]
    row_sizes = [len(n.argmax) for n in nodes]
    columns = {
        Meta.COLUMN: [n.column for n in nodes],
        Meta.AUXILIARY: [int(n.auxiliary) for n in nodes],
        Meta.WIDTH: [w[2] for w in windows],
        Meta.FIRST_PARENT: np.concatenate([[0], parent_end[:-1]]),
        Meta.END_PARENT: parent_end,
        Meta.BLOCK_ROWS: [n.block_size // n.card for n in nodes],
        Meta.CUMULATIVE_START: np.cumsum([0] + cumulative_sizes[:-1]),
        Meta.ROW_START: np.cumsum([0] + row_sizes[:-1]),
        Meta.CARD: [n.card for n in nodes],
        Meta.LOG_PROB_START: np.cumsum([0] + [n.prob.size for n in nodes][:-1]),
    }
    meta = np.stack([columns[c] for c in Meta], axis=1).astype(np.int64)  # filled by name, laid out in Meta's order
    parents = np.stack([np.concatenate([n.parents for n in nodes]), np.concatenate([n.strides // n.card for n in nodes])], axis=1).astype(
        np.int64
    )
    return FlatModel(
        n_features=model.n_features,
        n_columns=model.n_columns,
        meta=np.ascontiguousarray(meta),
        block=np.stack([n.block for n in nodes]).astype(np.int64),
        parents=np.ascontiguousarray(parents),
        cumulative=np.concatenate([w[1].reshape(-1) for w in windows]),
        log_prob=np.concatenate([n.log_prob for n in nodes]),
        argmax=np.concatenate([n.argmax for n in nodes]).astype(np.int16),
        first=np.concatenate([w[0] for w in windows]).astype(np.int16),
    )


@numba.njit(cache=True, nogil=True, error_model="numpy")
def candidates_log_probability(
    k, x, values, n_candidates, action, floor, sign, out, groups, meta, bases, parents, argmax, log_prob
):  # pragma: no cover - compiled
    """``out[0, c] += sign · max(floor, log P_k)`` for every candidate c of node group k: log P_k is
    the sum of log Prob(x[node] | parents) over the group's nodes (auxiliary ones computed on the
    way), with candidate c's values in the group's slots (``values[c, s]`` = its slice t and t+1
    values of slot s).  The nodes before ``counts[k, 0]`` read no slot and are evaluated once.

    ``groups`` = (nodes (K, N) node indices in topological order, counts (K, 3) = (context nodes,
    nodes, slots), columns (K, S, 2) = each slot's columns in slices t and t+1); ``bases[i, a]``
    the first row of node i's table under action a.  The projected likelihoods of a schema's weight
    components (eq. 3) are such groups; :func:`fmdp.compile.codegen.candidates_kernel` generates
    the same computation, term for term, as straight-line code."""
    nodes, counts, columns = groups
    shared = nodes_log_probability(x, nodes, k, 0, counts[k, 0], action, meta, bases, parents, argmax, log_prob)
    for c in range(n_candidates):
        for s in range(counts[k, 2]):
            x[columns[k, s, 0]] = values[c, s, 0]
            x[columns[k, s, 1]] = values[c, s, 1]
        total = nodes_log_probability(x, nodes, k, counts[k, 0], counts[k, 1], action, meta, bases, parents, argmax, log_prob)
        out[0, c] += sign * max(floor, shared + total)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def no_candidates(
    k, x, values, n_candidates, action, floor, sign, out, groups, meta, bases, parents, argmax, log_prob
):  # pragma: no cover - compiled
    """A candidates kernel that adds nothing (where a loop takes a second kernel it does not need)."""


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def nodes_log_probability(x, nodes, k, start, stop, action, meta, bases, parents, argmax, log_prob):  # pragma: no cover - compiled
    """Σ log Prob(x[node] | parents) over the nodes ``nodes[k, start:stop]`` (topological order)
    of the transition in ``x`` (slices t and t+1 filled) under ``action``, auxiliary ones computed
    on the way, not summed: log eq. 2 or its projection (-inf if a factor is 0).
    :meth:`FlatModel.node_list` gives the nodes a feature set needs.  Inlined into its callers
    (a loop per call: inlining a function per node costs several times as much)."""
    total = 0.0
    for q in range(start, stop):
        i = nodes[k, q]
        row = bases[i, action]
        for j in range(meta[i, Meta.FIRST_PARENT], meta[i, Meta.END_PARENT]):
            row += x[parents[j, 0]] * parents[j, 1]
        if meta[i, Meta.AUXILIARY]:
            x[meta[i, Meta.COLUMN]] = argmax[meta[i, Meta.ROW_START] + row]
        else:
            total += log_prob[meta[i, Meta.LOG_PROB_START] + row * meta[i, Meta.CARD] + x[meta[i, Meta.COLUMN]]]
    return total


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _nodes_step(x, action, uniforms, rng_state, meta, block, parents, cumulative, argmax, first):  # pragma: no cover - compiled
    """Fill slice t+1 and the auxiliary columns of ``x`` (slice t given), node by node in
    topological order; each t+1 node takes the next of ``uniforms``, or, when ``uniforms`` is
    empty, the next of the xorshift stream in ``rng_state``.  The same arithmetic as CompiledModel.sample."""
    k = 0
    given = len(uniforms) > 0
    for i in range(meta.shape[0]):
        row = block[i, action] * meta[i, Meta.BLOCK_ROWS]
        for j in range(meta[i, Meta.FIRST_PARENT], meta[i, Meta.END_PARENT]):
            row += x[parents[j, 0]] * parents[j, 1]
        if meta[i, Meta.AUXILIARY]:
            x[meta[i, Meta.COLUMN]] = argmax[meta[i, Meta.ROW_START] + row]
            continue
        if given:
            u = uniforms[k]
            k += 1
        else:
            u = next_uniform(rng_state)
        width = meta[i, Meta.WIDTH] - 1
        base = meta[i, Meta.CUMULATIVE_START] + row * width
        step = 0
        for c in range(width):  # cumulative is non-decreasing: count the entries u passes, branch-free
            step += u >= cumulative[base + c]
        x[meta[i, Meta.COLUMN]] = first[meta[i, Meta.ROW_START] + row] + step


_STREAM = np.zeros(0)  # no given uniforms: draw from the stream


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _step(x, action, uniforms, meta, block, parents, cumulative, argmax, first):  # pragma: no cover - compiled
    """:func:`_nodes_step` on given uniforms, one per slice t+1 node in topological order."""
    _nodes_step(x, action, uniforms, np.zeros(1, dtype=np.uint64), meta, block, parents, cumulative, argmax, first)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def table_step(x, action, rng_state, meta, block, parents, cumulative, argmax, first):  # pragma: no cover - compiled
    """:func:`_nodes_step` drawing its uniforms from the xorshift stream, one per slice t+1 node in
    topological order (the order :func:`_step` consumes ``uniforms`` in).  The step the compiled
    loops take when :mod:`fmdp.compile.codegen` has no generated one; the same signature as that."""
    _nodes_step(x, action, _STREAM, rng_state, meta, block, parents, cumulative, argmax, first)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def next_uniform(rng_state):  # pragma: no cover - compiled
    """xorshift64* (Vigna 2016): the top 53 bits as a double in [0, 1)."""
    s = rng_state[0]
    s ^= s >> numba.uint64(12)
    s ^= s << numba.uint64(25)
    s ^= s >> numba.uint64(27)
    rng_state[0] = s
    return ((s * numba.uint64(2685821657736338717)) >> numba.uint64(11)) * (1.0 / 9007199254740992.0)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _fill_uniforms(uniforms, rng_state):  # pragma: no cover - compiled
    for k in range(len(uniforms)):
        uniforms[k] = next_uniform(rng_state)


class FastRandom:
    """A xorshift64* stream for compiled loops, seeded from a ``numpy.random.Generator``."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.state = np.array([rng.integers(1, 2**63, dtype=np.uint64)], dtype=np.uint64)

    def uniforms(self, n: int) -> np.ndarray:
        out = np.empty(n)
        _fill_uniforms(out, self.state)
        return out


def step_with_uniforms(flat: FlatModel, state: np.ndarray, action: int, uniforms: np.ndarray) -> np.ndarray:
    """The next state of ``state`` under ``action``, the t+1 nodes consuming ``uniforms`` in order."""
    x = np.zeros(flat.n_columns, dtype=np.int64)
    m = flat.n_features
    x[:m] = state
    _step(x, int(action), np.asarray(uniforms, dtype=np.float64), *flat.arrays)
    return x[m : 2 * m].copy()


def step(flat: FlatModel, state: np.ndarray, action: int, rng: FastRandom) -> np.ndarray:
    """One next state drawn with the compiled kernel (the same draws as ``rng.uniforms`` would give)."""
    x = np.zeros(flat.n_columns, dtype=np.int64)
    m = flat.n_features
    x[:m] = state
    table_step(x, int(action), rng.state, *flat.arrays)
    return x[m : 2 * m].copy()


# --- compiled rollouts (for simulators and benchmarks) -------------------------------------------
@dataclass(frozen=True, eq=False)
class FlatEpisodes:
    """Initial factors and terminal conditions of an MDP as flat arrays."""

    init_scope_start: np.ndarray  # (factors + 1,)
    init_scope: np.ndarray  # feature positions
    init_cards: np.ndarray  # cards, aligned with init_scope
    init_table_start: np.ndarray  # (factors,)
    init_cumulative: np.ndarray  # cumulative of each factor's flat table
    term_start: np.ndarray  # (conditions + 1,) CSR into term_position / term_mask_start
    term_position: np.ndarray
    term_mask_start: np.ndarray
    term_mask: np.ndarray  # 1 where the state is allowed

    @property
    def arrays(self) -> tuple:
        """The arrays the compiled loops take, in their order."""
        return (
            self.init_scope_start,
            self.init_scope,
            self.init_cards,
            self.init_table_start,
            self.init_cumulative,
            self.term_start,
            self.term_position,
            self.term_mask_start,
            self.term_mask,
        )


def flatten_episodes(mdp) -> FlatEpisodes:
    scope_start, scope, cards, table_start, cumul = [0], [], [], [], []
    offset = 0
    for f in mdp.initial:
        scope.extend(f.scope)
        cards.extend(int(mdp.space.cards[i]) for i in f.scope)
        scope_start.append(len(scope))
        table_start.append(offset)
        c = np.cumsum(f.table.reshape(-1))
        c[np.flatnonzero(f.table.reshape(-1) > 0).max() :] = 1.0  # exactly 1 past the last possible state
        cumul.append(c)
        offset += len(c)
    term_start, term_position, mask_start, masks = [0], [], [], []
    offset = 0
    for cond in mdp.terminal:
        for position, allowed in cond.requirements:
            term_position.append(position)
            mask_start.append(offset)
            mask = np.zeros(int(mdp.space.cards[position]), dtype=np.int64)
            mask[list(allowed)] = 1
            masks.append(mask)
            offset += len(mask)
        term_start.append(len(term_position))
    as_int = lambda a: np.array(a, dtype=np.int64)
    return FlatEpisodes(
        as_int(scope_start),
        as_int(scope),
        as_int(cards),
        as_int(table_start),
        np.concatenate(cumul),
        as_int(term_start),
        as_int(term_position),
        as_int(mask_start),
        np.concatenate(masks).astype(np.int64) if masks else np.zeros(0, dtype=np.int64),
    )


@numba.njit(cache=True, nogil=True, error_model="numpy")
def sample_initial_state(x, rng_state, init_scope_start, init_scope, init_cards, init_table_start, init_cumulative):  # pragma: no cover
    for f in range(len(init_table_start)):
        u = next_uniform(rng_state)
        flat = 0
        while u >= init_cumulative[init_table_start[f] + flat]:
            flat += 1
        for j in range(init_scope_start[f + 1] - 1, init_scope_start[f] - 1, -1):
            x[init_scope[j]] = flat % init_cards[j]
            flat //= init_cards[j]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def terminal_at(x, offset, term_start, term_position, term_mask_start, term_mask):  # pragma: no cover
    """Does the state at ``x[offset:]`` meet a terminal condition? (An offset, not a slice: a view
    costs reference counts on every call.)"""
    for c in range(len(term_start) - 1):
        holds = True
        for j in range(term_start[c], term_start[c + 1]):
            if term_mask[term_mask_start[j] + x[offset + term_position[j]]] == 0:
                holds = False
                break
        if holds:
            return True
    return False


def rollout_kernel(step):
    """The compiled loop of :func:`_random_rollout_loop` for a model's ``step`` (cached on disk: :mod:`fmdp.compile.specialize`)."""
    return specialized(_random_rollout_loop, step=step)


def _random_rollout_loop(n_steps, n_actions, step_limit, rng_state, m, n_columns, model, episodes):  # pragma: no cover
    """Random actions for n_steps world steps, resetting at terminal states and the step limit.
    Returns the number of episodes finished. (A template of :func:`rollout_kernel`, which binds ``step``.)"""
    meta, block, parents, cumulative, argmax, first = model
    (init_scope_start, init_scope, init_cards, init_table_start, init_cumulative, term_start, term_position, term_mask_start, term_mask) = (
        episodes
    )
    x = np.zeros(n_columns, dtype=np.int64)
    sample_initial_state(x, rng_state, init_scope_start, init_scope, init_cards, init_table_start, init_cumulative)
    finished = 0
    t = 0
    for _ in range(n_steps):
        action = int(next_uniform(rng_state) * n_actions)
        step(x, action, rng_state, meta, block, parents, cumulative, argmax, first)
        for j in range(m):
            x[j] = x[m + j]
        t += 1
        if t >= step_limit or terminal_at(x, 0, term_start, term_position, term_mask_start, term_mask):
            finished += 1
            t = 0
            sample_initial_state(x, rng_state, init_scope_start, init_scope, init_cards, init_table_start, init_cumulative)
    return finished


_FLAT_MODELS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_FLAT_EPISODES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def flat_model(mdp) -> FlatModel:
    """The flat kernel arrays of an MDP's compiled model (built once per MDP)."""
    if mdp not in _FLAT_MODELS:
        _FLAT_MODELS[mdp] = flatten_model(_single_model(mdp))
    return _FLAT_MODELS[mdp]


def flat_episodes(mdp) -> FlatEpisodes:
    if mdp not in _FLAT_EPISODES:
        _FLAT_EPISODES[mdp] = flatten_episodes(mdp)
    return _FLAT_EPISODES[mdp]


def _single_model(mdp) -> CompiledModel:
    if len(mdp.compiled) != 1:
        raise ValueError(f"{mdp.name}: the compiled kernel needs the actions' arcs to merge into one model")
    return mdp.compiled[0]


# --- rewards as flat arrays ------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class FlatRewards:
    """An MDP's reward terms: R = Σ_terms applies[term, a] · table[Σ x[scope] · stride], with x
    the transition work vector (slice t features, then slice t+1 features)."""

    scope_start: np.ndarray  # (terms + 1,)
    scope: np.ndarray  # positions in the transition
    stride: np.ndarray
    table_start: np.ndarray  # (terms,)
    table: np.ndarray
    applies: np.ndarray  # (terms, actions) 0/1

    @property
    def arrays(self) -> tuple:
        return (self.scope_start, self.scope, self.stride, self.table_start, self.table, self.applies)


def flatten_rewards(mdp) -> FlatRewards:
    scope_start, scope, stride, table_start, tables, applies = [0], [], [], [], [], []
    for term in mdp.rewards:
        shape = term.table.shape
        strides = np.cumprod((1,) + shape[::-1])[:-1][::-1] if shape else np.zeros(0, dtype=np.int64)
        scope.extend(term.scope)
        stride.extend(int(v) for v in strides)
        scope_start.append(len(scope))
        table_start.append(sum(t.size for t in tables))
        tables.append(term.table.reshape(-1))
        applies.append([int(term.actions is None or a in term.actions) for a in range(len(mdp.actions))])
    as_int = lambda a: np.array(a, dtype=np.int64)
    return FlatRewards(
        as_int(scope_start),
        as_int(scope),
        as_int(stride),
        as_int(table_start),
        np.concatenate(tables) if tables else np.zeros(0),
        as_int(applies).reshape(len(mdp.rewards), len(mdp.actions)),
    )


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def transition_reward(x, action, scope_start, scope, stride, table_start, table, applies):  # pragma: no cover - compiled
    """R(s, a, s') of the transition in the work vector ``x``."""
    return transition_reward_at(x, 0, action, scope_start, scope, stride, table_start, table, applies)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def transition_reward_at(x, base, action, scope_start, scope, stride, table_start, table, applies):  # pragma: no cover - compiled
    """R(s, a, s') of the transition whose work vector starts at ``x[base]`` (an offset, not a view:
    a view costs reference counts on every call)."""
    total = 0.0
    for t in range(len(table_start)):
        if applies[t, action]:
            index = 0
            for j in range(scope_start[t], scope_start[t + 1]):
                index += x[base + scope[j]] * stride[j]
            total += table[table_start[t] + index]
    return total


# --- eq. 2 for batches, compiled ---------------------------------------------------------------
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _log_probability_batch(states, actions, next_states, n_columns, meta, bases, parents, argmax, log_prob, out):  # pragma: no cover
    """log P(s'_b | s_b, a_b) for every row b: :func:`nodes_log_probability` over every node."""
    m, n = states.shape[1], meta.shape[0]
    nodes = np.arange(n).reshape(1, n)
    x = np.zeros(n_columns, dtype=np.int64)
    for b in range(states.shape[0]):
        for j in range(m):
            x[j] = states[b, j]
            x[m + j] = next_states[b, j]
        out[b] = nodes_log_probability(x, nodes, 0, 0, n, actions[b], meta, bases, parents, argmax, log_prob)


def batch_arguments(mdp, next_states, states, actions, check_range: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(states, next_states, actions) of a batch as C-contiguous int64 arrays, one action per row;
    shapes and dtypes checked, value and action ranges too unless the caller's compiled pass does it."""
    arrays = []
    for values in (states, next_states):
        arr = np.atleast_2d(np.asarray(values))
        if check_range or arr.ndim != 2 or arr.shape[1] != len(mdp.space) or not np.issubdtype(arr.dtype, np.integer):
            arr = mdp.space.check_values(arr)
        arrays.append(np.ascontiguousarray(arr, dtype=np.int64))
    states, next_states = arrays
    if len(next_states) != len(states):
        raise DomainError("next_states", f"{len(states)} rows, one per state", f"{len(next_states)}")
    actions = np.ascontiguousarray(np.broadcast_to(np.asarray(actions, dtype=np.int64), (len(states),)))
    if check_range and actions.size and (actions.min() < 0 or actions.max() >= len(mdp.actions)):
        bad = int(np.flatnonzero((actions < 0) | (actions >= len(mdp.actions)))[0])
        raise DomainError("actions", f"action indices in 0..{len(mdp.actions) - 1}", f"{actions[bad]} (row {bad})")
    return states, next_states, actions


def log_probability_batch(mdp, next_states: np.ndarray, states: np.ndarray, actions) -> np.ndarray:
    """log eq. 2 for a batch in one table-driven compiled loop: the numbers of
    ``mdp.log_probability_batch`` (the same log CPD entries, summed in the same topological order),
    for models whose actions compile into one network. ``actions``: one action index or one per row."""
    flat = flat_model(mdp)
    states, next_states, actions = batch_arguments(mdp, next_states, states, actions)
    out = np.empty(len(states))
    _log_probability_batch(
        states, actions, next_states, flat.n_columns, flat.meta, flat.bases, flat.parents, flat.argmax, flat.log_prob, out
    )
    return out


def probability_batch(mdp, next_states: np.ndarray, states: np.ndarray, actions) -> np.ndarray:
    """eq. 2 for a batch in one compiled loop: ``exp`` of :func:`log_probability_batch`."""
    return np.exp(log_probability_batch(mdp, next_states, states, actions))
