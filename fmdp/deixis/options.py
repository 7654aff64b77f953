"""Options, Markov sub-goal options and relativized options (paper §2.5 Definition 1, §3.1).

An :class:`Option` ⟨I, π, β⟩ is invoked in its initiation set I, follows π and stops with
probability β(s).  A :class:`SubgoalOption` is the Markov special case the paper uses: π depends
on the current state only and β is 1 exactly on the sub-goal states, which are the terminal
states of its *option MDP* (the sub-MDP over the option's domain).  A
:class:`RelativizedOption` ⟨h, μ_O, I, β⟩ (Ravindran & Barto) is defined over an option MDP μ_O
and used in a world MDP through a :class:`Transformation` h = (f, {g_s}): f maps world states to
option states, g_s maps option actions back to world actions.

States are value vectors (numpy int arrays); policies receive the option's own
``numpy.random.Generator`` where they need randomness — never a global one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fmdp.errors import DomainError
from fmdp.model.mdp import StructuredMDP

__all__ = ["Option", "SubgoalOption", "Transformation", "RelativizedOption"]

StateVector = np.ndarray
Policy = Callable[[StateVector, np.random.Generator], int]


@dataclass(frozen=True, eq=False)
class Option:
    """⟨I, π, β⟩: ``initiation(s) -> bool``, ``policy(s, rng) -> action``, ``termination(s) -> prob``."""

    initiation: Callable[[StateVector], bool]
    policy: Policy
    termination: Callable[[StateVector], float]

    def can_start(self, state: StateVector) -> bool:
        return bool(self.initiation(state))

    def act(self, state: StateVector, rng: np.random.Generator) -> int:
        """π(s): called once per step."""
        return int(self.policy(state, rng))

    def stops(self, state: StateVector, rng: np.random.Generator) -> bool:
        """Draw the termination event with probability β(s)."""
        beta = float(self.termination(state))
        return beta >= 1.0 or (beta > 0.0 and rng.random() < beta)


@dataclass(frozen=True, eq=False)
class SubgoalOption(Option):
    """A Markov sub-goal option over an option MDP: β = 1 on its terminal states, 0 elsewhere,
    and I = the non-terminal states."""

    mdp: StructuredMDP = None  # type: ignore[assignment]

    @staticmethod
    def over(mdp: StructuredMDP, policy: Policy) -> SubgoalOption:
        """The sub-goal option whose sub-goals are the terminal states of ``mdp``."""
        if not mdp.terminal:
            raise DomainError(f"{mdp.name}: terminal", "sub-goal (terminal) states for a sub-goal option", "none")

        def terminal(state: StateVector) -> bool:
            return mdp.is_terminal(state)

        return SubgoalOption(
            initiation=lambda s: not terminal(s),
            policy=policy,
            termination=lambda s: 1.0 if terminal(s) else 0.0,
            mdp=mdp,
        )


@dataclass(frozen=True, eq=False)
class Transformation:
    """h = (f, {g_s}) as index arrays: option feature j takes world feature ``features[j]``;
    option action k lifts to world action ``actions[k]`` (the same in every state)."""

    features: np.ndarray  # (M_option,) world feature positions
    actions: np.ndarray  # (A_option,) world action indices

    def __post_init__(self) -> None:
        for name in ("features", "actions"):
            arr = np.array(getattr(self, name), dtype=np.int64)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def f(self, world_states: np.ndarray) -> np.ndarray:
        """Project world value vectors (..., M_world) onto the option MDP (..., M_option)."""
        return np.asarray(world_states)[..., self.features]

    def g(self, option_action: int) -> int:
        """Lift an option action to the world action it stands for."""
        return int(self.actions[option_action])


@dataclass(frozen=True, eq=False)
class RelativizedOption:
    """⟨h, μ_O, I, β⟩: an option defined on ``option_mdp`` and used in the world through ``h``.

    I and β are given on option states (they are read through f); by default I is every
    non-terminal option state and β is 1 on the option MDP's terminal states.
    """

    transformation: Transformation
    option_mdp: StructuredMDP
    initiation: Callable[[StateVector], bool] | None = None
    termination: Callable[[StateVector], float] | None = None

    def can_start(self, world_state: StateVector) -> bool:
        s = self.transformation.f(world_state)
        return bool(self.initiation(s)) if self.initiation else not self.option_mdp.is_terminal(s)

    def beta(self, world_state: StateVector) -> float:
        s = self.transformation.f(world_state)
        if self.termination is not None:
            return float(self.termination(s))
        return 1.0 if self.option_mdp.is_terminal(s) else 0.0
