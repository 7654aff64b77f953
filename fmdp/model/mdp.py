"""The structured MDP ⟨S, A, ψ, P, R⟩ of paper §2.5, with P given by one 2-TBN per action.

:class:`StructuredMDP` is the immutable model that a declaration compiles to.  Its transition
function is eq. 2, evaluated on the compiled tables; argument order mirrors the probability
(``probability(next_state, state, action)``, the pomdp-py convention).  States may be given as
assignments ``{"x": "state", ...}`` or as value vectors; batched methods take value matrices
(B, M) and action indices (B,) or one action for the whole batch.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import Any

import numpy as np

from fmdp.errors import DomainError, did_you_mean
from fmdp.model.compiled import CompiledModel
from fmdp.model.flat import FlatMDP, flatten
from fmdp.model.network import TwoSliceTBN
from fmdp.model.variables import StateSpace

__all__ = [
    "Condition",
    "Predicate",
    "InitialFactor",
    "RewardTerm",
    "Marker",
    "StructuredMDP",
    "FlatMDP",
    "FLAT_LIMIT_BYTES",
]  # FlatMDP: from fmdp.model.flat

#: Default ceiling on the memory of :meth:`StructuredMDP.to_flat` (P[A,S,S] plus R[S,A]).
FLAT_LIMIT_BYTES = 2 * 1024**3

State = Mapping[str, "str | int"] | Sequence[int] | np.ndarray
Action = str | int


@dataclass(frozen=True)
class Condition:
    """A conjunction ``var ∈ allowed`` over state features (positions and allowed indices)."""

    requirements: tuple[tuple[int, frozenset[int]], ...]

    def holds(self, values: np.ndarray) -> np.ndarray:
        """Boolean per row of ``values`` (B, M)."""
        ok = np.ones(len(values), dtype=bool)
        for position, allowed in self.requirements:
            ok &= np.isin(values[:, position], list(allowed))
        return ok


@dataclass(frozen=True, eq=False)
class Predicate:
    """Any condition over a few state features: ``table[s[scope]]``, a boolean table over their
    states (what a conjunction of :class:`Condition` cannot say, e.g. an RDDL precondition)."""

    scope: tuple[int, ...]
    table: np.ndarray

    def __post_init__(self) -> None:
        table = np.array(self.table, dtype=bool)
        if table.ndim != len(self.scope):
            raise DomainError("predicate", f"a boolean table with one axis per feature of {list(self.scope)}", f"shape {list(table.shape)}")
        table.setflags(write=False)
        object.__setattr__(self, "scope", tuple(int(i) for i in self.scope))
        object.__setattr__(self, "table", table)

    def holds(self, values: np.ndarray) -> np.ndarray:
        """Boolean per row of ``values`` (B, M)."""
        if not self.scope:
            return np.full(len(values), bool(self.table))
        return self.table[tuple(values[:, i] for i in self.scope)]


@dataclass(frozen=True, eq=False)
class RewardTerm:
    """One additive term of R(s, a, s'): ``table[(s, s')[scope]]`` for the actions it applies to.

    ``scope`` holds positions in the transition (s, s'): i < M is feature i of s, M + i feature
    i of s'.  ``actions`` is None for every action.  R is the sum of the terms that apply to a.
    """

    scope: tuple[int, ...]
    table: np.ndarray
    actions: frozenset[int] | None = None

    def __post_init__(self) -> None:
        table = np.array(self.table, dtype=np.float64)
        table.setflags(write=False)
        object.__setattr__(self, "table", table)

    def reads_next_state(self, n_features: int) -> bool:
        return any(i >= n_features for i in self.scope)

    def values(self, transitions: np.ndarray) -> np.ndarray:
        """The term for each row of ``transitions`` ((B, M) states, or (B, 2M) states and next states)."""
        if not self.scope:
            return np.full(len(transitions), float(self.table))
        return self.table[tuple(transitions[:, i] for i in self.scope)]


@dataclass(frozen=True)
class Marker:
    """A thing a picture draws on a grid: at column ``state[x]``, row ``state[y]`` (feature positions),
    labelled ``label`` (a domain file's ``[[picture]]`` entries; no effect on the model)."""

    x: int
    y: int
    label: str


@dataclass(frozen=True, eq=False)
class InitialFactor:
    """One factor of the initial distribution: a joint table over the features at ``scope``.

    The initial distribution is the product of its factors, whose scopes partition the features.
    """

    scope: tuple[int, ...]
    table: np.ndarray

    def __post_init__(self) -> None:
        table = np.array(self.table, dtype=np.float64)
        table.setflags(write=False)
        object.__setattr__(self, "scope", tuple(self.scope))
        object.__setattr__(self, "table", table)

    def probability(self, states: np.ndarray) -> np.ndarray:
        return self.table[tuple(states[:, i] for i in self.scope)]

    def sample(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """(size, len(scope)) draws."""
        flat = rng.choice(self.table.size, size=size, p=self.table.reshape(-1))
        return np.stack(np.unravel_index(flat, self.table.shape), axis=1)


@dataclass(frozen=True, eq=False)
class StructuredMDP:
    """⟨S, A, ψ, P, R⟩ with per-action 2-TBNs; build one with :func:`fmdp.load` or directly."""

    name: str
    space: StateSpace
    actions: tuple[str, ...]
    networks: Mapping[str, TwoSliceTBN]
    rewards: tuple[RewardTerm, ...] = ()
    admissible: Mapping[str, tuple[Condition | Predicate, ...]] = field(default_factory=dict)
    initial: tuple[InitialFactor, ...] | None = None  # None: uniform over S
    terminal: tuple[Condition, ...] = ()
    discount: float = 1.0
    horizon: int | None = None
    parameters: Mapping[str, Any] = field(default_factory=dict)
    source: str = ""
    schemas: Mapping[str, Any] = field(default_factory=dict)  # name -> DeicticOptionSchema over this world
    picture: tuple[Marker, ...] = ()  # where pictures draw things on a grid (fmdp.render.state_picture)

    def __post_init__(self) -> None:
        """The invariants every reader's model meets, checked here once (TOML, SPUDD and RDDL models
        all come through this constructor): distinct actions with a 2-TBN each over the state space,
        a discount in [0, 1], a horizon of whole steps >= 1, finite rewards, and initial factors that
        are distributions over every feature once (CPD rows are distributions by
        :class:`~fmdp.model.cpd.CPD`'s own check).  A model with no horizon and discount 1 is a
        model (its probabilities, samples and environment are defined); what needs a finite
        objective refuses it — :func:`fmdp.solve.exact.solve` asks for a horizon or a discount below 1."""
        object.__setattr__(self, "actions", tuple(self.actions))
        for name in ("networks", "admissible", "parameters", "schemas"):
            object.__setattr__(self, name, MappingProxyType(dict(getattr(self, name))))
        fail = lambda what, expected, found: DomainError(what, expected, found, source=self.source or None)  # noqa: E731
        if len(set(self.actions)) != len(self.actions):
            dup = next(a for a in self.actions if self.actions.count(a) > 1)
            raise fail("actions", "distinct action names", f"{dup!r} twice")
        missing = [a for a in self.actions if a not in self.networks]
        if missing:
            raise fail("networks", "a 2-TBN for every action", f"none for {missing}")
        foreign = [a for a, net in self.networks.items() if net.space != self.space]
        if foreign:
            raise fail("networks", "2-TBNs over the MDP's state space", f"another state space for {foreign}")
        if (
            isinstance(self.discount, bool)
            or not isinstance(self.discount, (int, float, np.floating, np.integer))
            or not 0.0 <= self.discount <= 1.0
        ):
            raise fail("discount", "a number in [0, 1]", repr(self.discount))  # NaN fails too
        if self.horizon is not None and (
            isinstance(self.horizon, bool) or not isinstance(self.horizon, (int, np.integer)) or self.horizon < 1
        ):
            raise fail("horizon", "a whole number of steps >= 1", repr(self.horizon))
        for term in self.rewards:
            if not np.isfinite(term.table).all():
                raise fail("reward", "finite rewards", "NaN or infinity")
        object.__setattr__(self, "picture", tuple(self.picture))
        for marker in self.picture:
            if not (0 <= marker.x < len(self.space) and 0 <= marker.y < len(self.space)):
                raise fail("picture", f"feature positions in 0..{len(self.space) - 1}", f"({marker.x}, {marker.y})")
        if self.initial is None:
            object.__setattr__(self, "initial", tuple(InitialFactor((i,), np.full(v.card, 1.0 / v.card)) for i, v in enumerate(self.space)))
        covered = sorted(i for f in self.initial for i in f.scope)
        if covered != list(range(len(self.space))):
            raise fail("initial", "factors whose scopes cover every feature exactly once", f"positions {covered}")
        for f in self.initial:
            names = [self.space.variables[i].name for i in f.scope]
            shape = tuple(int(self.space.cards[i]) for i in f.scope)
            if f.table.shape != shape or not np.isfinite(f.table).all() or (f.table < 0).any() or abs(f.table.sum() - 1.0) > 1e-12:
                raise fail(
                    f"initial {names}",
                    f"a distribution of shape {list(shape)} summing to 1",
                    f"shape {list(f.table.shape)} summing to {float(f.table.sum())!r}",
                )

    # --- names and indices ------------------------------------------------------------------
    def action_index(self, action: Action) -> int:
        if isinstance(action, (int, np.integer)) and not isinstance(action, bool):
            if 0 <= action < len(self.actions):
                return int(action)
            raise DomainError("action", f"an index in 0..{len(self.actions) - 1}", str(action))
        try:
            return self.actions.index(action)
        except ValueError:
            raise DomainError("action", f"one of {list(self.actions)}", repr(action), did_you_mean(str(action), self.actions)) from None

    def values(self, state: State, what: str = "state", needed: Sequence[str] | None = None) -> np.ndarray:
        """Value vector of a state given as an assignment or a value vector (``needed``: the
        variables a partial assignment must give; ``what`` names it in errors)."""
        if isinstance(state, Mapping):
            return self.space.values(state, what, needed)
        if isinstance(state, str):
            raise DomainError(what, "an assignment {variable: state} or a vector of state indices", repr(state))
        try:
            return self.space.check_values(np.asarray(state))
        except DomainError as error:
            raise DomainError(what, error.problems[0].expected, error.problems[0].found) from None

    def read_by(self, action: Action, features: Iterable[str]) -> tuple[str, ...]:
        """The next-slice features the product over ``features`` reads: J and its next-slice
        ancestors in ``action``'s 2-TBN (auxiliary nodes looked through), in space order."""
        import networkx as nx

        graph = self.networks[self.actions[self.action_index(action)]].graph
        read = set(features)
        for j in features:
            read |= {node[:-1] for node in nx.ancestors(graph, f"{j}'") if node.endswith("'")}
        return tuple(n for n in self.space.names if n in read)

    def features(self, names: Iterable[str] | None) -> frozenset[str] | None:
        if names is None:
            return None
        names = frozenset(names)
        for n in names:
            self.space.position(n)
        return names

    # --- compiled face ---------------------------------------------------------------------
    @cached_property
    def compiled(self) -> tuple[CompiledModel, ...]:
        """The compiled face: one model for all actions (the action as one more root), or,
        when the actions' arcs together are cyclic, one model per action (in action order)."""
        networks = [self.networks[a] for a in self.actions]
        cache: dict = {}
        merged = CompiledModel.build(networks, cache)
        if merged is not None:
            return (merged,)
        return tuple(CompiledModel.build([net], cache) for net in networks)

    def table_bytes(self) -> int:
        """Bytes of all compiled tables, each shared table counted once."""
        arrays = {
            id(arr): arr.nbytes
            for model in self.compiled
            for node in model.nodes
            for arr in (node.prob, node.log_prob, node.cumulative, node.argmax)
        }
        return sum(arrays.values())

    def unique_cpds(self) -> int:
        return len({id(cpd) for net in self.networks.values() for cpd in net.cpds.values()})

    def _action_array(self, actions: Action | np.ndarray, n: int) -> np.ndarray | int:
        """One action index, or an int64 array of n indices, after checking them."""
        if np.ndim(actions) == 0:
            return self.action_index(actions.item() if isinstance(actions, np.ndarray) else actions)
        acts = np.asarray(actions)
        if acts.shape != (n,):
            raise DomainError("actions", f"one action or {n} action indices", f"shape {acts.shape}")
        if not np.issubdtype(acts.dtype, np.integer):
            acts = np.array([self.action_index(a) for a in acts.tolist()], dtype=np.int64)
        if n and (acts.min() < 0 or acts.max() >= len(self.actions)):
            raise DomainError("actions", f"indices in 0..{len(self.actions) - 1}", f"{acts.min()}..{acts.max()}")
        return acts.astype(np.int64, copy=False)

    def _run(self, method: str, actions: np.ndarray | int, n: int, *arrays, **kwargs) -> np.ndarray:
        """Call a compiled-model method on the rows of each model's actions."""
        models = self.compiled
        if len(models) == 1:
            return getattr(models[0], method)(*arrays, actions, **kwargs)
        if np.ndim(actions) == 0:
            return getattr(models[actions], method)(*arrays, 0, **kwargs)
        out = None  # allocated from the first part, whose shape and dtype the method decides
        for a in np.unique(actions).tolist():
            rows = np.flatnonzero(actions == a)
            part = getattr(models[a], method)(*(arr[rows] for arr in arrays), 0, **kwargs)
            if out is None:
                out = np.empty((n, *part.shape[1:]), dtype=part.dtype)
            out[rows] = part
        return out if out is not None else np.empty(0)

    # --- eq. 2 ------------------------------------------------------------------------------
    def _one(self, next_state: State, state: State, action: Action, features: Iterable[str] | None, log: bool) -> float:
        a = self.action_index(action)
        features = self.features(features)
        s = self.values(state, "state").tolist()
        s_next = self.values(next_state, "next state", None if features is None else self.read_by(a, sorted(features))).tolist()
        models = self.compiled
        model, a = (models[0], a) if len(models) == 1 else (models[a], 0)
        return model.transition(s, s_next, a, features, log)

    # The states are keyword-only, so that P(s' | s, a) cannot be asked the wrong way round.
    def probability(self, *, next_state: State, state: State, action: Action, features: Iterable[str] | None = None) -> float:
        """P(s' | s, a) = Π_i Prob(s'_i | Parents(s'_i, a)) (eq. 2) — or, with ``features`` J, the
        projected product Π_{j∈J} Prob(s'_j | Parents(s'_j, a)) of eq. 3, for which ``next_state``
        needs only J and the next-slice features their CPDs read (:meth:`read_by`)."""
        return self._one(next_state, state, action, features, log=False)

    def log_probability(self, *, next_state: State, state: State, action: Action, features: Iterable[str] | None = None) -> float:
        """log P(s' | s, a) (or its projection on ``features``) as a sum of log CPD entries (-inf when impossible)."""
        return self._one(next_state, state, action, features, log=True)

    def projected_probability(self, *, next_state: State, state: State, action: Action, features: Iterable[str]) -> float:
        """Π_{j∈J} Prob(s'_j | Parents(s'_j, a)): the projected product used in eq. 3."""
        return self.probability(next_state=next_state, state=state, action=action, features=features)

    def _batch(self, method: str, next_states, states, actions, features) -> np.ndarray:
        states = self.space.check_values(np.atleast_2d(states))
        next_states = self.space.check_values(np.atleast_2d(next_states))
        if next_states.shape != states.shape:
            raise DomainError("next_states", f"shape {states.shape} like states", f"shape {next_states.shape}")
        acts = self._action_array(actions, len(states))
        return self._run(method, acts, len(states), states, next_states, features=self.features(features))

    def probability_batch(self, *, next_states, states, actions, features: Iterable[str] | None = None) -> np.ndarray:
        """P(s' | s, a) by eq. 2 (or its projection on ``features``) for B transitions at once.

        ``next_states`` and ``states`` are (B, M) value matrices; ``actions`` one action or B indices.
        """
        return self._batch("probability", next_states, states, actions, features)

    def log_probability_batch(self, *, next_states, states, actions, features: Iterable[str] | None = None) -> np.ndarray:
        """log of :meth:`probability_batch`, summed from log CPD entries."""
        return self._batch("log_probability", next_states, states, actions, features)

    # --- sampling ---------------------------------------------------------------------------
    def sample(self, state: State, action: Action, rng: np.random.Generator) -> np.ndarray:
        """A next-state value vector drawn from the compiled 2-TBN of ``action``: one state index per
        feature, in ``space`` order; ``mdp.space.assignment(v)`` names them ({"lane": "mid", ...})."""
        return self.sample_batch(self.values(state)[None], self.action_index(action), rng)[0]

    def sample_batch(self, states: np.ndarray, actions, rng: np.random.Generator) -> np.ndarray:
        """One next state per row of ``states`` (B, M); ``actions`` one action or (B,) indices.
        Rows are value vectors (see :meth:`sample`)."""
        states = self.space.check_values(np.atleast_2d(states))
        return self._run("sample", self._action_array(actions, len(states)), len(states), states, rng=rng)

    def sample_initial(self, rng: np.random.Generator, size: int | None = None) -> np.ndarray:
        """Initial state(s) drawn from the product of the per-feature initial distributions, as value
        vectors (see :meth:`sample`): (M,) without ``size``, else (size, M)."""
        n = 1 if size is None else size
        out = np.empty((n, len(self.space)), dtype=np.int64)
        for factor in self.initial:
            out[:, list(factor.scope)] = factor.sample(rng, n)
        return out[0] if size is None else out

    # --- ψ, R, terminal, initial ------------------------------------------------------------
    def _applies(self, actions: np.ndarray | int, chosen: frozenset[int] | None, n: int) -> np.ndarray:
        """Rows whose action is in ``chosen`` (None: every action)."""
        if chosen is None:
            return np.ones(n, dtype=bool)
        if np.ndim(actions) == 0:
            return np.full(n, actions in chosen)
        return np.isin(actions, list(chosen))

    @property
    def reward_reads_next_state(self) -> bool:
        """True when some reward term reads s' (then R needs the next state, or an expectation)."""
        return any(t.reads_next_state(len(self.space)) for t in self.rewards)

    def reward_batch(self, states: np.ndarray, actions, next_states: np.ndarray | None = None) -> np.ndarray:
        """R(s, a, s'): the sum of the reward terms that apply to each row's action.

        ``next_states`` is needed only when a term reads the next state.
        """
        states = self.space.check_values(np.atleast_2d(states))
        acts = self._action_array(actions, len(states))
        rows = states
        if self.reward_reads_next_state:
            if next_states is None:
                raise DomainError("reward", "next states (a reward term reads x')", "none")
            rows = np.hstack([states, self.space.check_values(np.atleast_2d(next_states))])
        out = np.zeros(len(states))
        for term in self.rewards:
            out += np.where(self._applies(acts, term.actions, len(states)), term.values(rows), 0.0)
        return out

    def reward(self, state: State, action: Action, next_state: State | None = None) -> float:
        """R(s, a) or, when the reward reads the next state, R(s, a, s'): the terms that apply to
        ``a``, added in order (the same sum as :meth:`reward_batch`, without its per-call arrays)."""
        a = self.action_index(action)
        row = self.values(state)
        if self.reward_reads_next_state:
            if next_state is None:
                raise DomainError("reward", "next states (a reward term reads x')", "none")
            row = np.concatenate([row, self.values(next_state)])
        total = 0.0
        for term in self._terms_by_action[a]:
            total += float(term.table[tuple(int(row[i]) for i in term.scope)]) if term.scope else float(term.table)
        return total

    @cached_property
    def _terms_by_action(self) -> tuple[tuple[RewardTerm, ...], ...]:
        return tuple(tuple(t for t in self.rewards if t.actions is None or a in t.actions) for a in range(len(self.actions)))

    def admissible_batch(self, states: np.ndarray, actions) -> np.ndarray:
        """(s, a) ∈ ψ for each row: every condition declared for the row's action holds."""
        states = self.space.check_values(np.atleast_2d(states))
        acts = self._action_array(actions, len(states))
        out = np.ones(len(states), dtype=bool)
        for a, conditions in self._conditions_by_action:
            rows = (
                (np.arange(len(states)) if acts == a else np.zeros(0, dtype=np.int64)) if np.ndim(acts) == 0 else np.flatnonzero(acts == a)
            )
            if len(rows):
                of_a = states[rows]  # each condition on its own action's rows only
                for cond in conditions:
                    out[rows] &= cond.holds(of_a)
        return out

    @cached_property
    def _conditions_by_action(self) -> tuple[tuple[int, tuple], ...]:
        return tuple((self.actions.index(name), conditions) for name, conditions in self.admissible.items() if conditions)

    def is_admissible(self, state: State, action: Action) -> bool:
        return bool(self.admissible_batch(self.values(state)[None], self.action_index(action))[0])

    def constrained_actions(self) -> tuple[str, ...]:
        """The actions ψ forbids in some state (those with admissibility conditions); () when ψ admits every pair."""
        return tuple(self.actions[a] for a, _ in self._conditions_by_action)

    def terminal_batch(self, states: np.ndarray) -> np.ndarray:
        states = self.space.check_values(np.atleast_2d(states))
        out = np.zeros(len(states), dtype=bool)
        for cond in self.terminal:
            out |= cond.holds(states)
        return out

    def is_terminal(self, state: State) -> bool:
        return bool(self.terminal_batch(self.values(state)[None])[0])

    def initial_probability(self, state: State) -> float:
        v = self.values(state)[None]
        return float(np.prod([f.probability(v)[0] for f in self.initial]))

    # --- the other faces --------------------------------------------------------------------
    def flat_bytes(self) -> int:
        s, a = self.space.size, len(self.actions)
        return 8 * (a * s * s + s * a)

    def to_flat(self, max_bytes: int = FLAT_LIMIT_BYTES) -> FlatMDP:
        """Explicit P[A, S, S] and R[S, A]; refuses (naming the size) past ``max_bytes``."""
        need = self.flat_bytes()
        if need > max_bytes:
            raise DomainError(
                "to_flat",
                f"at most {max_bytes:,} bytes for P[A,S,S] and R[S,A] (raise max_bytes to allow more)",
                f"{len(self.actions)} actions x {self.space.size:,} states need {need:,} bytes",
            )
        return flatten(self)

    def to_pgmpy(self, action: Action):
        """The pgmpy ``DiscreteBayesianNetwork`` of ``action``'s 2-TBN (built on first use)."""
        from fmdp.model.pgmpy_face import to_pgmpy

        name = self.actions[self.action_index(action)]
        if name not in self._pgmpy_models:
            self._pgmpy_models[name] = to_pgmpy(self.networks[name])
        return self._pgmpy_models[name]

    @cached_property
    def _pgmpy_models(self) -> dict[str, Any]:
        return {}
