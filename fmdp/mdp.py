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
from typing import Any

import numpy as np

from .compiled import CompiledCPD, CompiledTBN
from .errors import DomainError, did_you_mean
from .network import TwoSliceTBN
from .variables import StateSpace

__all__ = ["Condition", "RewardTerm", "StructuredMDP", "FlatMDP", "FLAT_LIMIT_BYTES"]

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
class RewardTerm:
    """One additive term of R(s, a): ``table[s[scope]]`` for the actions it applies to.

    ``actions`` is None for every action.  R(s, a) is the sum of the terms that apply to a.
    """

    scope: tuple[int, ...]
    table: np.ndarray
    actions: frozenset[int] | None = None

    def __post_init__(self) -> None:
        table = np.array(self.table, dtype=np.float64)
        table.setflags(write=False)
        object.__setattr__(self, "table", table)

    def values(self, states: np.ndarray) -> np.ndarray:
        if not self.scope:
            return np.full(len(states), float(self.table))
        return self.table[tuple(states[:, i] for i in self.scope)]


@dataclass(frozen=True, eq=False)
class FlatMDP:
    """Explicit arrays of a small structured MDP.

    ``P[a, s, s']`` follows eq. 2 except that terminal states are absorbing (P[a, s, s] = 1,
    R[s, a] = 0); ``admissible[s, a]`` is ψ; states are flat indices of the state space.
    """

    P: np.ndarray
    R: np.ndarray
    admissible: np.ndarray
    terminal: np.ndarray
    initial: np.ndarray
    discount: float


@dataclass(frozen=True, eq=False)
class StructuredMDP:
    """⟨S, A, ψ, P, R⟩ with per-action 2-TBNs; build one with :func:`fmdp.load` or directly."""

    name: str
    space: StateSpace
    actions: tuple[str, ...]
    networks: Mapping[str, TwoSliceTBN]
    rewards: tuple[RewardTerm, ...] = ()
    admissible: Mapping[str, tuple[Condition, ...]] = field(default_factory=dict)
    initial: tuple[np.ndarray, ...] | None = None
    terminal: tuple[Condition, ...] = ()
    discount: float = 1.0
    horizon: int | None = None
    parameters: Mapping[str, Any] = field(default_factory=dict)
    source: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "actions", tuple(self.actions))
        if len(set(self.actions)) != len(self.actions):
            dup = next(a for a in self.actions if self.actions.count(a) > 1)
            raise DomainError("actions", "distinct action names", f"{dup!r} twice")
        missing = [a for a in self.actions if a not in self.networks]
        if missing:
            raise DomainError("networks", "a 2-TBN for every action", f"none for {missing}")
        if not 0.0 <= self.discount <= 1.0:
            raise DomainError("discount", "a number in [0, 1]", repr(self.discount))
        if self.initial is None:
            uniform = tuple(np.full(v.card, 1.0 / v.card) for v in self.space)
            object.__setattr__(self, "initial", uniform)
        for v, dist in zip(self.space, self.initial):
            if dist.shape != (v.card,) or abs(dist.sum() - 1.0) > 1e-12 or (dist < 0).any():
                raise DomainError(f"initial.{v.name}", f"a distribution over {v.card} states", str(dist.tolist()))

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

    def values(self, state: State) -> np.ndarray:
        """Value vector of a state given as an assignment or a value vector."""
        if isinstance(state, Mapping):
            return self.space.values(state)
        return self.space.check_values(np.asarray(state))

    def features(self, names: Iterable[str] | None) -> frozenset[str] | None:
        if names is None:
            return None
        names = frozenset(names)
        for n in names:
            self.space.position(n)
        return names

    # --- compiled face ---------------------------------------------------------------------
    @cached_property
    def _compiled_cpds(self) -> dict[int, CompiledCPD]:
        return {}

    @cached_property
    def compiled(self) -> tuple[CompiledTBN, ...]:
        """One compiled 2-TBN per action (in action order); shared CPDs compile once."""
        return tuple(CompiledTBN.build(self.networks[a], self._compiled_cpds) for a in self.actions)

    def table_bytes(self) -> int:
        """Bytes of all compiled tables, each shared CPD counted once."""
        self.compiled
        return sum(c.nbytes for c in self._compiled_cpds.values())

    def unique_cpds(self) -> int:
        return len({id(cpd) for net in self.networks.values() for cpd in net.cpds.values()})

    # --- eq. 2 ------------------------------------------------------------------------------
    def probability(self, next_state: State, state: State, action: Action, features: Iterable[str] | None = None) -> float:
        """P(s, a, s') = Π_i Prob(s'_i | Parents(s'_i, a)) (eq. 2); over ``features`` only if given."""
        a = self.action_index(action)
        p = self.compiled[a].probability(self.values(state)[None], self.values(next_state)[None], self.features(features))
        return float(p[0])

    def log_probability(self, next_state: State, state: State, action: Action, features: Iterable[str] | None = None) -> float:
        """log P(s, a, s') as a sum of log CPD entries (-inf when impossible)."""
        a = self.action_index(action)
        lp = self.compiled[a].log_probability(self.values(state)[None], self.values(next_state)[None], self.features(features))
        return float(lp[0])

    def projected_probability(self, next_state: State, state: State, action: Action, features: Iterable[str]) -> float:
        """Π_{j∈J} Prob(s'_j | Parents(s'_j, a)): the projected product used in eq. 3."""
        return self.probability(next_state, state, action, features)

    def _by_action(self, actions: Action | np.ndarray, n: int) -> list[tuple[int, np.ndarray | slice]]:
        if np.ndim(actions) == 0:
            return [(self.action_index(actions.item() if isinstance(actions, np.ndarray) else actions), slice(None))]
        acts = np.asarray(actions)
        if acts.shape != (n,):
            raise DomainError("actions", f"one action or {n} action indices", f"shape {acts.shape}")
        if not np.issubdtype(acts.dtype, np.integer):
            acts = np.array([self.action_index(a) for a in acts.tolist()])
        if n and (acts.min() < 0 or acts.max() >= len(self.actions)):
            raise DomainError("actions", f"indices in 0..{len(self.actions) - 1}", f"{acts.min()}..{acts.max()}")
        return [(int(a), np.flatnonzero(acts == a)) for a in np.unique(acts)]

    def _batch(self, method: str, next_states, states, actions, features) -> np.ndarray:
        states = self.space.check_values(np.atleast_2d(states))
        next_states = self.space.check_values(np.atleast_2d(next_states))
        if next_states.shape != states.shape:
            raise DomainError("next_states", f"shape {states.shape} like states", f"shape {next_states.shape}")
        feats = self.features(features)
        out = np.empty(len(states))
        for a, rows in self._by_action(actions, len(states)):
            out[rows] = getattr(self.compiled[a], method)(states[rows], next_states[rows], feats)
        return out

    def probability_batch(self, next_states, states, actions, features: Iterable[str] | None = None) -> np.ndarray:
        """Eq. 2 (or its projection on ``features``) for B transitions at once."""
        return self._batch("probability", next_states, states, actions, features)

    def log_probability_batch(self, next_states, states, actions, features: Iterable[str] | None = None) -> np.ndarray:
        return self._batch("log_probability", next_states, states, actions, features)

    # --- sampling ---------------------------------------------------------------------------
    def sample(self, state: State, action: Action, rng: np.random.Generator) -> np.ndarray:
        """A next-state value vector drawn from the compiled 2-TBN of ``action``."""
        return self.compiled[self.action_index(action)].sample(self.values(state)[None], rng)[0]

    def sample_batch(self, states: np.ndarray, actions, rng: np.random.Generator) -> np.ndarray:
        """One next state per row of ``states`` (B, M); ``actions`` one action or (B,) indices."""
        states = self.space.check_values(np.atleast_2d(states))
        out = np.empty_like(states)
        for a, rows in self._by_action(actions, len(states)):
            out[rows] = self.compiled[a].sample(states[rows], rng)
        return out

    def sample_initial(self, rng: np.random.Generator, size: int | None = None) -> np.ndarray:
        """Initial state(s) drawn from the product of the per-feature initial distributions."""
        n = 1 if size is None else size
        cols = [rng.choice(len(d), size=n, p=d) for d in self.initial]
        out = np.stack(cols, axis=1).astype(np.int64)
        return out[0] if size is None else out

    # --- ψ, R, terminal, initial ------------------------------------------------------------
    def reward_batch(self, states: np.ndarray, actions) -> np.ndarray:
        """R(s, a): the sum of the reward terms that apply to each action."""
        states = self.space.check_values(np.atleast_2d(states))
        out = np.zeros(len(states))
        for a, rows in self._by_action(actions, len(states)):
            for term in self.rewards:
                if term.actions is None or a in term.actions:
                    out[rows] += term.values(states[rows])
        return out

    def reward(self, state: State, action: Action) -> float:
        return float(self.reward_batch(self.values(state)[None], self.action_index(action))[0])

    def admissible_batch(self, states: np.ndarray, actions) -> np.ndarray:
        """(s, a) ∈ ψ for each row."""
        states = self.space.check_values(np.atleast_2d(states))
        out = np.ones(len(states), dtype=bool)
        for a, rows in self._by_action(actions, len(states)):
            for cond in self.admissible.get(self.actions[a], ()):
                out[rows] &= cond.holds(states[rows])
        return out

    def is_admissible(self, state: State, action: Action) -> bool:
        return bool(self.admissible_batch(self.values(state)[None], self.action_index(action))[0])

    def terminal_batch(self, states: np.ndarray) -> np.ndarray:
        states = self.space.check_values(np.atleast_2d(states))
        out = np.zeros(len(states), dtype=bool)
        for cond in self.terminal:
            out |= cond.holds(states)
        return out

    def is_terminal(self, state: State) -> bool:
        return bool(self.terminal_batch(self.values(state)[None])[0])

    def initial_probability(self, state: State) -> float:
        v = self.values(state)
        return float(np.prod([d[x] for d, x in zip(self.initial, v)]))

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
        from .flat import flatten

        return flatten(self)

    def to_pgmpy(self, action: Action):
        """The pgmpy ``DiscreteBayesianNetwork`` of ``action``'s 2-TBN (built on first use)."""
        from .pgmpy_face import to_pgmpy

        name = self.actions[self.action_index(action)]
        cache = self.__dict__.setdefault("_pgmpy_models", {})
        if name not in cache:
            cache[name] = to_pgmpy(self.networks[name])
        return cache[name]
