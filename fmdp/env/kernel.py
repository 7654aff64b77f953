"""The environments' compiled step: one numba call steps one copy or N copies of a domain.

Both :class:`fmdp.env.environment.FactoredMDPEnv` and :class:`fmdp.env.vector.FactoredMDPVectorEnv`
step through this module, so a single environment and a vector environment seeded alike give the
same transitions.  A step is, per copy: ψ checked for the chosen action (what a forbidden action does
is the environment's ``invalid_action`` rule), slice t+1 drawn by the domain's generated step (eq. 2,
:mod:`fmdp.compile.codegen`), R(s, a, s') from the reward terms, the terminal conditions, the
horizon's truncation, the observation (relabelled, for domains with hidden roles) and, when asked
for, the ψ mask of the next state.  Nothing is allocated per step: every output lands in the
copies' buffers (:class:`Copies`).

Two loops do it.  The one-copy loop (:func:`_steps_template`) steps copies one after another with
the one-copy step (generated, or the table-driven one for a single environment, which then costs a
new domain no compilation).  The many-copy loop (:func:`_lanes_template`, what a vector
environment's ``step`` runs) puts the copies that move into lanes, :data:`LANE_CHUNK` at a time,
and steps them with the domain's generated many-copy step, one node after another over the lanes: a copy's own work is a chain
of dependent table reads and draws, and interleaving 256 independent chains is what lets the
processor overlap them (on the game, 210–254 against the one-copy loop's 259–371 ns per step, measured alternately).  Each copy draws
from its own stream in the same order either way, so the two loops give the same transitions
(tested across chunks).

What the compiled loops take are named records (``typing.NamedTuple``: numba passes them like
tuples, with attribute access), gathered in :class:`EnvModel` (the domain, read only) and
:class:`Copies` (the per-copy state and outputs), and held together by one :class:`EnvCore` — a
numba ``structref``, so that a call unboxes one object, not the thirty arrays inside it (about 1 µs
against 10 µs per call: what makes a single environment's step cheap).

Randomness: each copy owns a xorshift64* state (:func:`fmdp.compile.jit.next_uniform`), seeded from
the environment's ``numpy.random.Generator``; initial states, role draws and transitions all come from
it, in a fixed order, so the same seed gives the same episode whatever the number of copies.

Hidden roles (:class:`Objects`): in a deictic domain the observation shows K interchangeable objects
and the model is declared with the objects' roles at fixed positions (the deictic game's delayer and
retriever are adversaries 1 and 2).  Every ``block`` episodes a copy draws which shown object plays
each of the first ``roles`` canonical objects (uniformly, without replacement; the others keep their
order), and the observation shows canonical object ``order[k]`` as object k — exactly the domain
declared with those roles, without recompiling it.
"""

from __future__ import annotations

import weakref
from typing import NamedTuple

import numba
import numpy as np
from numba.core import types
from numba.experimental import structref

from fmdp.compile.jit import (
    next_uniform,
    sample_initial_state,
    terminal_at,
    flat_episodes,
    flat_model,
    flatten_rewards,
    table_step,
    transition_reward_at,
)
from fmdp.compile.codegen import generated_batch_step, world_step
from fmdp.compile.specialize import specialized
from fmdp.errors import DomainError

__all__ = [
    "Transition",
    "Rewards",
    "Initial",
    "Terminal",
    "Admissible",
    "Objects",
    "Rules",
    "EnvModel",
    "Copies",
    "EnvCore",
    "INVALID_RULES",
    "env_model",
    "new_copies",
    "NO_OBJECTS",
    "Engine",
]

#: What a forbidden action does (the environments' ``invalid_action``), as the kernels' codes.
INVALID_RULES = {"noop": 0, "penalty": 1, "raise": 2}
NO_HORIZON = -1
#: Copies the many-copy step takes at a time (their work vectors stay in the core's L2 cache).
LANE_CHUNK = 256


class Transition(NamedTuple):
    """The flat model's sampler arrays (:class:`fmdp.compile.jit.FlatModel`: its ``arrays``, then its ``bases``)."""

    meta: np.ndarray
    block: np.ndarray
    parents: np.ndarray
    cumulative: np.ndarray
    argmax: np.ndarray
    first: np.ndarray
    bases: np.ndarray  # (nodes, actions): node i's first row under action a (what the many-copy step reads)


class Rewards(NamedTuple):
    """The additive reward terms (:class:`fmdp.compile.jit.FlatRewards`)."""

    scope_start: np.ndarray
    scope: np.ndarray
    stride: np.ndarray
    table_start: np.ndarray
    table: np.ndarray
    applies: np.ndarray


class Initial(NamedTuple):
    """The initial distribution's factors (:class:`fmdp.compile.jit.FlatEpisodes`)."""

    scope_start: np.ndarray
    scope: np.ndarray
    cards: np.ndarray
    table_start: np.ndarray
    cumulative: np.ndarray


class Terminal(NamedTuple):
    """The terminal conditions, a CSR of ``feature ∈ allowed`` requirements (FlatEpisodes)."""

    start: np.ndarray
    position: np.ndarray
    mask_start: np.ndarray
    mask: np.ndarray


class Admissible(NamedTuple):
    """ψ: action a is admitted where every predicate ``action_start[a] .. action_start[a+1]`` holds;
    predicate p reads ``table[table_start[p] + Σ x[scope[j]] · stride[j]]`` over its scope."""

    action_start: np.ndarray  # (actions + 1,)
    scope_start: np.ndarray  # (predicates + 1,)
    scope: np.ndarray
    stride: np.ndarray
    table_start: np.ndarray
    table: np.ndarray  # int8, 1 where admitted


class Objects(NamedTuple):
    """Interchangeable objects with hidden roles (module docstring); no objects when K = 0."""

    columns: np.ndarray  # (K, F): object k's features
    roles: int  # the first ``roles`` canonical objects carry the roles
    block: int  # episodes between role draws


NO_OBJECTS = Objects(np.zeros((0, 0), dtype=np.int64), 0, 1)


class Rules(NamedTuple):
    """The episode's rules and the shapes the loops need."""

    n_features: int
    n_columns: int
    n_actions: int
    horizon: int  # steps before truncation, NO_HORIZON for none
    invalid: int  # INVALID_RULES
    penalty: float
    constrained: bool  # does ψ forbid anything anywhere?
    want_mask: bool  # compute the ψ mask after every reset and step
    strides: np.ndarray  # flat observation index weights (empty when no flat index is wanted)


class EnvModel(NamedTuple):
    """Everything a step reads about the domain (read only)."""

    transition: Transition
    rewards: Rewards
    initial: Initial
    terminal: Terminal
    admissible: Admissible
    objects: Objects
    rules: Rules


class Copies(NamedTuple):
    """The state and the last outputs of N copies (written by the kernels in place)."""

    state: np.ndarray  # (N, features) the model's states (objects in declared order)
    t: np.ndarray  # (N,) steps into the episode
    rng: np.ndarray  # (N,) uint64 xorshift states
    episodes: np.ndarray  # (N,) episodes begun since seeding
    order: np.ndarray  # (N, K) canonical object shown as object k
    source: np.ndarray  # (N, features) the model's column observation column j shows (``order`` spelled out per column)
    index: np.ndarray  # (N,) their flat indices (when the space has at most 2^62 states)
    reward: np.ndarray  # (N,)
    terminated: np.ndarray  # (N,) bool
    truncated: np.ndarray  # (N,) bool
    invalid: np.ndarray  # (N,) bool: the action was one ψ forbids
    mask: np.ndarray  # (N, actions) int8 ψ masks (ones where the domain is unconstrained)
    work: np.ndarray  # (columns,) scratch: the transition being computed (slice t, slice t+1, auxiliary)
    stream: np.ndarray  # (1,) uint64 scratch: the xorshift state of the copy being stepped
    lanes: np.ndarray  # (chunk, columns) scratch: the work vectors of a chunk of copies (the many-copy step)
    lane_cells: np.ndarray  # lanes as one flat vector (the same memory), which the leaves read at an offset
    lane_copy: np.ndarray  # (chunk,) the copy in each lane
    lane_actions: np.ndarray  # (chunk,) its action
    lane_streams: np.ndarray  # (chunk,) uint64: its xorshift state, while it steps


# --- building the records ----------------------------------------------------------------------------
_TABLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _tables(mdp) -> tuple[Rewards, Admissible]:
    """The model's reward and ψ records, built once per model (a SyncVectorEnv of thousands of
    copies of one model builds them once)."""
    if mdp not in _TABLES:
        _TABLES[mdp] = (Rewards(*flatten_rewards(mdp).arrays), _admissible(mdp))
    return _TABLES[mdp]


def _admissible(mdp) -> Admissible:
    """ψ as predicate tables: a :class:`~fmdp.model.mdp.Condition`'s requirements one per feature,
    a :class:`~fmdp.model.mdp.Predicate` as its own table."""
    cards = mdp.space.cards
    action_start, scope_start, scope, stride, table_start, tables = [0], [0], [], [], [], []
    for name in mdp.actions:
        for condition in mdp.admissible.get(name, ()):
            if hasattr(condition, "requirements"):
                pieces = [
                    ((position,), np.isin(np.arange(cards[position]), sorted(allowed))) for position, allowed in condition.requirements
                ]
            else:
                pieces = [(condition.scope, condition.table)]
            for positions, table in pieces:
                shape = table.shape
                weights = np.cumprod((1,) + shape[::-1])[:-1][::-1] if shape else np.zeros(0, dtype=np.int64)
                scope.extend(positions)
                stride.extend(int(w) for w in weights)
                scope_start.append(len(scope))
                table_start.append(sum(t.size for t in tables))
                tables.append(np.asarray(table, dtype=np.int8).reshape(-1))
        action_start.append(len(table_start))
    ints = lambda values: np.array(values, dtype=np.int64)  # noqa: E731
    return Admissible(
        ints(action_start),
        ints(scope_start),
        ints(scope),
        ints(stride),
        ints(table_start),
        np.concatenate(tables) if tables else np.zeros(0, dtype=np.int8),
    )


def env_model(
    mdp,
    horizon: int | None,
    invalid: str = "noop",
    penalty: float = 0.0,
    objects: Objects = NO_OBJECTS,
    want_mask: bool = True,
    flat: bool = False,
) -> EnvModel:
    """The records of ``mdp``'s environment (a model whose actions compile into one network)."""
    if len(mdp.compiled) != 1:
        raise DomainError(
            "environment",
            "actions whose 2-TBNs merge into one network (their intra-slice arcs together acyclic)",
            f"{mdp.name}: arcs that are cyclic across actions",
            source=mdp.source or None,
        )
    flat = flat_model(mdp)
    episodes = flat_episodes(mdp)
    rewards, admissible = _tables(mdp)
    space = mdp.space
    strides = np.array(space.strides, dtype=np.int64) if flat and space.size <= 2**62 else np.zeros(0, dtype=np.int64)
    rules = Rules(
        flat.n_features,
        flat.n_columns,
        len(mdp.actions),
        NO_HORIZON if horizon is None else int(horizon),
        INVALID_RULES[invalid],
        float(penalty),
        bool(mdp.constrained_actions()),
        bool(want_mask),
        strides,
    )
    return EnvModel(
        Transition(*flat.arrays, bases=flat.bases),
        rewards,
        Initial(episodes.init_scope_start, episodes.init_scope, episodes.init_cards, episodes.init_table_start, episodes.init_cumulative),
        Terminal(episodes.term_start, episodes.term_position, episodes.term_mask_start, episodes.term_mask),
        admissible,
        Objects(np.ascontiguousarray(objects.columns, dtype=np.int64), int(objects.roles), max(1, int(objects.block))),
        rules,
    )


def new_copies(model: EnvModel, n: int) -> Copies:
    """Buffers for ``n`` copies (states zero until their first reset)."""
    lanes = np.zeros((min(n, LANE_CHUNK), model.rules.n_columns), dtype=np.int64)
    r, features = model.rules, (n, model.rules.n_features)
    flags = lambda: np.zeros(n, dtype=bool)  # noqa: E731
    return Copies(
        state=np.zeros(features, dtype=np.int64),
        t=np.zeros(n, dtype=np.int64),
        rng=np.ones(n, dtype=np.uint64),
        episodes=np.zeros(n, dtype=np.int64),
        order=np.tile(np.arange(len(model.objects.columns), dtype=np.int64), (n, 1)),
        source=np.tile(np.arange(r.n_features, dtype=np.int64), (n, 1)),
        index=np.zeros(n, dtype=np.int64),
        reward=np.zeros(n),
        terminated=flags(),
        truncated=flags(),
        invalid=flags(),
        mask=np.ones((n, r.n_actions), dtype=np.int8),
        work=np.zeros(r.n_columns, dtype=np.int64),
        stream=np.ones(1, dtype=np.uint64),
        lanes=lanes,
        lane_cells=lanes.reshape(-1),
        lane_copy=np.zeros(len(lanes), dtype=np.int64),
        lane_actions=np.zeros(len(lanes), dtype=np.int64),
        lane_streams=np.ones(len(lanes), dtype=np.uint64),
    )


@structref.register
class EnvCoreType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(t)) for name, t in fields)


class EnvCore(structref.StructRefProxy):
    """A domain's :class:`EnvModel`, its :class:`Copies` and the (N, features) buffer the
    observations are written to, passed to a kernel as one object.  The buffer alone can be
    replaced (:func:`set_observations`): a vector environment hands each step's buffer to its
    caller and gives the kernel a new one, instead of copying it."""

    def __new__(cls, model: EnvModel, copies: Copies, obs: np.ndarray):
        return _new_core(model, copies, obs)  # compiled once and cached (numba's own constructor is not)


structref.define_proxy(EnvCore, EnvCoreType, ["model", "copies", "obs"])


@numba.njit(cache=True)
def _new_core(model, copies, obs):  # pragma: no cover - compiled
    return EnvCore(model, copies, obs)


@numba.njit(cache=True)
def set_observations(core, obs):  # pragma: no cover - compiled
    """The buffer the kernels write observations to from now on (same shape and dtype)."""
    core.obs = obs


# --- the kernels --------------------------------------------------------------------------------------
# The entry kernels (the functions taking ``core``) read every array they need out of the records once,
# at the top, and the per-copy loop calls leaf functions with arrays only: a record read inside a loop
# or passed to a function that branches costs reference counting on each of its arrays (numba's
# pruning leaves those pairs in place), which made a step ten times slower.  Copies are stepped in
# scratch buffers (``work``, or a chunk of ``lanes``) that the leaves read at an offset, so no array
# view is made per copy, and the leaves are inlined (numba's ``inline="always"``): a call passing
# seven arrays cost more than the leaf's own work.
@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _admits(x, base, action, action_start, scope_start, scope, stride, table_start, table):  # pragma: no cover - compiled
    """(s, a) ∈ ψ for the state at ``x[base:]``: every predicate of the action holds (:class:`Admissible`)."""
    for k in range(action_start[action], action_start[action + 1]):
        index = table_start[k]
        for j in range(scope_start[k], scope_start[k + 1]):
            index += x[base + scope[j]] * stride[j]
        if table[index] == 0:
            return False
    return True


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _write_mask(mask, i, x, base, action_start, scope_start, scope, stride, table_start, table):  # pragma: no cover - compiled
    """Row i of ``mask``: ψ of the state at ``x[base:]``, for every action."""
    for a in range(mask.shape[1]):
        mask[i, a] = 1 if _admits(x, base, a, action_start, scope_start, scope, stride, table_start, table) else 0


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _observe(obs, index, i, x, base, source, strides):  # pragma: no cover - compiled
    """Row i of ``obs`` from the state at ``x[base:]`` (column j shows the model's column
    ``source[i, j]``) and its flat index."""
    for j in range(obs.shape[1]):
        obs[i, j] = x[base + source[i, j]]
    flat = 0
    for j in range(len(strides)):  # only when a flat index is wanted
        flat += obs[i, j] * strides[j]
    index[i] = flat


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _forbidden_step(i, t, reward, terminated, truncated, invalid, rule, penalty, horizon):  # pragma: no cover - compiled
    """Copy i's step under an action ψ forbids (or no joint action): the state stays, the step counts."""
    t[i] += 1
    invalid[i] = True
    reward[i] = penalty if rule == 1 else 0.0
    terminated[i] = False
    truncated[i] = horizon != NO_HORIZON and t[i] >= horizon


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _draw_roles(order, source, i, columns, roles, stream):  # pragma: no cover - compiled
    """Which shown object plays each of the first ``roles`` canonical objects (without replacement),
    and the columns the observation shows: shown object k's features are canonical object ``order[i, k]``'s."""
    n = order.shape[1]
    for k in range(n):
        order[i, k] = -1
    for role in range(roles):
        pick = int(next_uniform(stream) * (n - role))
        for k in range(n):  # the pick-th free slot
            if order[i, k] < 0:
                if pick == 0:
                    order[i, k] = role
                    break
                pick -= 1
    rest = roles
    for k in range(n):
        if order[i, k] < 0:
            order[i, k] = rest
            rest += 1
    for k in range(n):
        for f in range(columns.shape[1]):
            source[i, columns[k, f]] = columns[order[i, k], f]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def reset_copy(core, i):  # pragma: no cover - compiled
    """Begin copy i's next episode: roles every ``block`` episodes, then the initial state."""
    model, copies = core.model, core.copies
    start, objects, p = model.initial, model.objects, model.admissible
    want_mask = model.rules.constrained and model.rules.want_mask
    x, stream, state = copies.work, copies.stream, copies.state
    stream[0] = copies.rng[i]
    if objects.roles > 0 and copies.episodes[i] % objects.block == 0:
        _draw_roles(copies.order, copies.source, i, objects.columns, objects.roles, stream)
    copies.episodes[i] += 1
    sample_initial_state(x, stream, start.scope_start, start.scope, start.cards, start.table_start, start.cumulative)
    for j in range(state.shape[1]):
        state[i, j] = x[j]
    copies.rng[i] = stream[0]
    copies.t[i] = 0
    copies.reward[i] = 0.0
    copies.terminated[i] = False
    copies.truncated[i] = False
    copies.invalid[i] = False
    _observe(core.obs, copies.index, i, x, 0, copies.source, model.rules.strides)
    if want_mask:
        _write_mask(copies.mask, i, x, 0, p.action_start, p.scope_start, p.scope, p.stride, p.table_start, p.table)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def first_refused(core, actions, autoreset):  # pragma: no cover - compiled
    """-1, or the first copy whose action ψ forbids (or that names no joint action) when the rule is
    ``invalid = "raise"`` — checked before any copy moves, so that nothing changes then.  A copy
    whose episode ended and that autoreset will reset is not checked."""
    model, copies = core.model, core.copies
    action_start, scope_start, scope, stride, table_start, table = model.admissible
    if model.rules.invalid != 2:
        return -1
    state, x, terminated, truncated = copies.state, copies.work, copies.terminated, copies.truncated
    for i in range(len(actions)):
        if autoreset and (terminated[i] or truncated[i]):
            continue
        for j in range(state.shape[1]):
            x[j] = state[i, j]
        if actions[i] >= model.rules.n_actions or (
            model.rules.constrained and not _admits(x, 0, actions[i], action_start, scope_start, scope, stride, table_start, table)
        ):
            return i
    return -1


def _steps_template(core, actions, autoreset):  # pragma: no cover - compiled
    """Every copy one step, one copy after another.  With ``autoreset`` (the vector environment:
    Gymnasium's next-step autoreset) a copy whose episode ended resets and ignores its action.  The
    action ``n_actions`` stands for "no joint action" (a named action no joint action sets):
    forbidden, like one ψ forbids.  Returns -1, or :func:`first_refused`'s copy (nothing moved).  A
    template: :func:`fmdp.compile.specialize.specialized` binds ``step``."""
    refused = first_refused(core, actions, autoreset)
    if refused >= 0:
        return refused
    model, copies = core.model, core.copies
    sampler = model.transition
    meta, block, parents, cumulative = sampler.meta, sampler.block, sampler.parents, sampler.cumulative
    argmax, first = sampler.argmax, sampler.first
    w_start, w_scope, w_stride, w_table_start, w_table, w_applies = model.rewards
    e_start, e_position, e_mask_start, e_mask = model.terminal
    action_start, scope_start, scope, stride, table_start, table = model.admissible
    m, horizon, rule, penalty = model.rules.n_features, model.rules.horizon, model.rules.invalid, model.rules.penalty
    n_actions, constrained, strides = model.rules.n_actions, model.rules.constrained, model.rules.strides
    want_mask = constrained and model.rules.want_mask
    state, t, rng, source = copies.state, copies.t, copies.rng, copies.source
    obs, index, reward, terminated, truncated = core.obs, copies.index, copies.reward, copies.terminated, copies.truncated
    invalid, mask, x, stream = copies.invalid, copies.mask, copies.work, copies.stream
    for i in range(len(t)):
        if autoreset and (terminated[i] or truncated[i]):
            reset_copy(core, i)
            continue
        a = actions[i]
        for j in range(m):
            x[j] = state[i, j]
        if a >= n_actions or constrained and not _admits(x, 0, a, action_start, scope_start, scope, stride, table_start, table):
            _forbidden_step(i, t, reward, terminated, truncated, invalid, rule, penalty, horizon)
            _observe(obs, index, i, x, 0, source, strides)  # unchanged, but every row is written (a new buffer)
            continue
        stream[0] = rng[i]
        step(x, a, stream, meta, block, parents, cumulative, argmax, first)  # noqa: F821 - bound by specialized
        rng[i] = stream[0]
        reward[i] = transition_reward_at(x, 0, a, w_start, w_scope, w_stride, w_table_start, w_table, w_applies)
        for j in range(m):
            state[i, j] = x[m + j]
        t[i] += 1
        invalid[i] = False
        terminated[i] = terminal_at(x, m, e_start, e_position, e_mask_start, e_mask)
        truncated[i] = not terminated[i] and horizon != NO_HORIZON and t[i] >= horizon
        _observe(obs, index, i, x, m, source, strides)
        if want_mask:
            _write_mask(mask, i, x, m, action_start, scope_start, scope, stride, table_start, table)
    return -1


def _lanes_template(core, actions, autoreset):  # pragma: no cover - compiled
    """:func:`_steps_template`'s step (the same transitions, draw for draw), with the world stepped
    by the domain's generated many-copy step (:func:`fmdp.compile.codegen.batch_step_source`: node by
    node over a chunk of copies, so their independent work overlaps).  Copies are taken in order; one
    whose episode ended resets and one whose action is forbidden stays, there and then, and the
    others fill the chunk's lanes, :data:`LANE_CHUNK` at a time, each with its own stream.  A
    template: :func:`fmdp.compile.specialize.specialized` binds ``batch_step``."""
    refused = first_refused(core, actions, autoreset)
    if refused >= 0:
        return refused
    model, copies = core.model, core.copies
    sampler = model.transition
    bases, cumulative, argmax, first = sampler.bases, sampler.cumulative, sampler.argmax, sampler.first
    w_start, w_scope, w_stride, w_table_start, w_table, w_applies = model.rewards
    e_start, e_position, e_mask_start, e_mask = model.terminal
    action_start, scope_start, scope, stride, table_start, table = model.admissible
    m, columns, horizon, rule, penalty = (
        model.rules.n_features,
        model.rules.n_columns,
        model.rules.horizon,
        model.rules.invalid,
        model.rules.penalty,
    )
    n_actions, constrained, strides = model.rules.n_actions, model.rules.constrained, model.rules.strides
    want_mask = constrained and model.rules.want_mask
    state, t, rng, source = copies.state, copies.t, copies.rng, copies.source
    obs, index, reward, terminated, truncated = core.obs, copies.index, copies.reward, copies.terminated, copies.truncated
    invalid, mask = copies.invalid, copies.mask
    lanes, cells, lane_copy, lane_actions, lane_streams = (
        copies.lanes,
        copies.lane_cells,
        copies.lane_copy,
        copies.lane_actions,
        copies.lane_streams,
    )
    n, chunk, i = len(t), lanes.shape[0], 0
    while i < n:
        width = 0  # fill the lanes with copies that move
        while width < chunk and i < n:
            a, base = actions[i], width * columns
            if autoreset and (terminated[i] or truncated[i]):
                reset_copy(core, i)
            else:
                for j in range(m):
                    lanes[width, j] = state[i, j]
                if (
                    a >= n_actions
                    or constrained
                    and not _admits(cells, base, a, action_start, scope_start, scope, stride, table_start, table)
                ):
                    _forbidden_step(i, t, reward, terminated, truncated, invalid, rule, penalty, horizon)
                    _observe(obs, index, i, cells, base, source, strides)  # unchanged, but every row is written (a new buffer)
                else:
                    lane_copy[width], lane_actions[width], lane_streams[width] = i, a, rng[i]
                    width += 1
            i += 1
        batch_step(lanes, lane_actions, lane_streams, width, bases, cumulative, argmax, first)  # noqa: F821 - bound by specialized
        for k in range(width):
            c, base, a = lane_copy[k], k * columns, lane_actions[k]
            rng[c] = lane_streams[k]
            reward[c] = transition_reward_at(cells, base, a, w_start, w_scope, w_stride, w_table_start, w_table, w_applies)
            for j in range(m):
                state[c, j] = lanes[k, m + j]
            t[c] += 1
            invalid[c] = False
            terminated[c] = terminal_at(cells, base + m, e_start, e_position, e_mask_start, e_mask)
            truncated[c] = not terminated[c] and horizon != NO_HORIZON and t[c] >= horizon
            _observe(obs, index, c, cells, base + m, source, strides)
            if want_mask:
                _write_mask(mask, c, cells, base + m, action_start, scope_start, scope, stride, table_start, table)
    return -1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def observe_copy(core, i):  # pragma: no cover - compiled
    """Copy i's outputs recomputed from its state (after the state was set from outside)."""
    model, copies = core.model, core.copies
    p = model.admissible
    x, state = copies.work, copies.state
    for j in range(state.shape[1]):
        x[j] = state[i, j]
    _observe(core.obs, copies.index, i, x, 0, copies.source, model.rules.strides)
    if model.rules.constrained:
        _write_mask(copies.mask, i, x, 0, p.action_start, p.scope_start, p.scope, p.stride, p.table_start, p.table)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def mask_copy(core, i):  # pragma: no cover - compiled
    """Copy i's ψ mask, computed now (for environments that do not compute it every step)."""
    p, copies = core.model.admissible, core.copies
    x, state = copies.work, copies.state
    for j in range(state.shape[1]):
        x[j] = state[i, j]
    _write_mask(copies.mask, i, x, 0, p.action_start, p.scope_start, p.scope, p.stride, p.table_start, p.table)


class Engine:
    """The compiled step of one domain for N copies: records, buffers and the kernel bound to its
    generated step (one compiled function per domain structure, cached on disk) or, with
    ``generated=False``, to the table-driven step (one compiled function for every domain)."""

    def __init__(
        self,
        mdp,
        n: int,
        horizon: int | None,
        invalid: str = "noop",
        penalty: float = 0.0,
        objects: Objects = NO_OBJECTS,
        want_mask: bool = True,
        generated: bool = True,
        flat: bool = False,
    ) -> None:
        self.model = env_model(mdp, horizon, invalid, penalty, objects, want_mask, flat)
        self.copies = new_copies(self.model, n)
        self.obs = np.zeros((n, self.model.rules.n_features), dtype=np.int64)  # the observations (see :meth:`renew_observations`)
        self.core = EnvCore(self.model, self.copies, self.obs)
        # the generated step (fastest per step, compiled once per model structure) or the table-driven one
        # (compiled once for every model; the same draws and next states): a single environment's step
        # is dominated by Python, so it takes the table-driven one and a new domain costs no compilation
        flat_tables = flat_model(mdp)
        self._steps = specialized(_steps_template, step=world_step(flat_tables) if generated else table_step)
        # N copies at once: the generated many-copy step where the model is small enough to generate
        lanes = generated_batch_step(flat_tables) if generated else None
        self._all = self._steps if lanes is None else specialized(_lanes_template, batch_step=lanes)
        self._one = np.zeros(1, dtype=np.int64)

    def seed(self, i: int, rng: np.random.Generator) -> None:
        """Copy i's stream from ``rng`` (the draw :class:`fmdp.compile.jit.FastRandom` makes), its episode count to 0."""
        self.copies.rng[i] = rng.integers(1, 2**63, dtype=np.uint64)
        self.copies.episodes[i] = 0

    def reset(self, i: int) -> None:
        reset_copy(self.core, i)

    def step(self, action: int) -> bool:
        """One step of copy 0, the single environment's (no autoreset); False: refused under ``"raise"``, nothing changed."""
        self._one[0] = action
        return self._steps(self.core, self._one, False) < 0

    def step_all(self, actions: np.ndarray, autoreset: bool = True) -> int:
        """One step of every copy; -1, or the first copy refused under ``"raise"`` (nothing changed then)."""
        return self._all(self.core, actions, autoreset)

    def renew_observations(self) -> np.ndarray:
        """Give the kernels a new observation buffer, to be filled by the next step (which writes every
        copy's row); the previous one, returned, is never written again (its holder keeps it)."""
        previous, self.obs = self.obs, np.empty_like(self.obs)
        set_observations(self.core, self.obs)
        return previous

    def restore_observations(self, previous: np.ndarray) -> None:
        """Undo :meth:`renew_observations` (a step refused before any copy moved wrote nothing)."""
        self.obs = previous
        set_observations(self.core, previous)

    def mask(self, i: int) -> None:
        mask_copy(self.core, i)

    def observe(self, i: int) -> None:
        observe_copy(self.core, i)
