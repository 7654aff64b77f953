"""A teacher's instructions as declared objects, when they come, and a binder that takes them (paper §4).

The paper lists three kinds of instruction and implements the last:

- :class:`IndexInstruction` — "the delayer is adversary 3": pointers bound as told for the rest
  of the role block; their weights stop, the other pointers are conditioned on them (the IF of
  Algorithm 2, and of :mod:`inference.agents`).
- :class:`PeriodInstruction` — an important period, "watch the retriever from now" given at the
  pickup: the pointer's weights move only on transitions whose world state meets the period's
  condition (``during = {"has": ["yes"]}``); outside it the pointer keeps its binding and its
  component is held — the retriever's moves before the pickup, when it walks like a benign
  adversary, no longer dilute the evidence.
- :class:`SalientFeatureInstruction` — the salient feature, "the delayer will hold you", "the
  retriever will take the diamond": which states of the option MDP matter and how much, as a
  potential Φ over them (``{"held": ["yes"]}`` worth −1: being held is bad; ``{"has": ["yes"]}``
  worth +1: the diamond is what is at stake).  The learner takes it as a prior over Q,
  Q₀(s, a) = Σ Φ(s), which by Wiewiora (2003) is the same learner as one shaped by the
  potential-based reward γΦ(s') − Φ(s) of Ng, Harada & Russell (1999): Q-learning still converges
  to the option MDP's Q*, so the instruction can only change how fast, never what, the agent
  learns.  That is how we read the paper's kind (§4: told the salient feature, the agent no longer
  has to find out that the delayer and the retriever are to be avoided) — knowledge of *what* to
  avoid, not a policy.
  The alternatives were weighed and left: a restricted feature set would drop the adversaries'
  coordinates, which are exactly what the agent needs to avoid them; a reward term that is not a
  potential difference would change the optimal policy (the agent would give up the diamond to
  dodge a hold that costs less); a shaping term in the loop is, for Q-learning, the prior again,
  at a cost per step.

A :class:`Schedule` says when the teacher speaks: :class:`UniformSchedule` (each episode with a
probability, the paper's), :class:`EpisodeSchedule` (listed episodes, or every k-th) and
:class:`EventSchedule` (at the first transition of an episode that meets a declared condition on
(s, s'), e.g. the pickup ``{"has": ["no"], "has'": ["yes"]}``).  A :class:`Teacher` pairs an
instruction with its schedule; :class:`InstructedPosterior` is the :class:`fmdp.deixis.binder.Binder`
that consumes whatever instructions it is given.  Conditions name world features (primed for
slice t+1) and their state labels, checked against the world with the near name on a typo.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from fmdp.deixis.schema import Binding
from fmdp.errors import DomainError, did_you_mean
from fmdp.model.mdp import StructuredMDP
from fmdp.model.variables import StateSpace

from .weights import FactoredPosterior

__all__ = [
    "Condition",
    "IndexInstruction",
    "PeriodInstruction",
    "SalientFeatureInstruction",
    "UniformSchedule",
    "EpisodeSchedule",
    "EventSchedule",
    "Teacher",
    "InstructedPosterior",
    "parse_when",
    "salient_instructions",
    "period_instructions",
    "q_prior",
]


@dataclass(frozen=True)
class Condition:
    """Requirements on a transition (s, s'): each named feature (``x`` in s, ``x'`` in s') in one of
    the listed states.  Empty: always true."""

    requirements: tuple[tuple[int, frozenset[int]], ...]

    @staticmethod
    def of(space: StateSpace, when: Mapping[str, Sequence[str]], field_name: str) -> Condition:
        out = []
        names = list(space.names)
        for ref, states in dict(when).items():
            name = ref.rstrip("'")
            if name not in names:
                raise DomainError(f"{field_name}.{ref}", "a world feature (primed for slice t+1)", repr(ref), did_you_mean(name, names))
            variable = space.variable(name)
            labels = [states] if isinstance(states, str) else list(states)
            for label in labels:
                if label not in variable.states:
                    raise DomainError(
                        f"{field_name}.{ref}",
                        f"a state of {name!r} ({', '.join(variable.states)})",
                        repr(label),
                        did_you_mean(label, variable.states),
                    )
            offset = len(names) if ref.endswith("'") else 0
            out.append((offset + space.position(name), frozenset(variable.states.index(label) for label in labels)))
        return Condition(tuple(out))

    def holds(self, state: np.ndarray, next_state: np.ndarray) -> bool:
        values = np.concatenate([np.asarray(state), np.asarray(next_state)])
        return all(int(values[position]) in allowed for position, allowed in self.requirements)

    def holds_on_space(self, space: StateSpace) -> np.ndarray:
        """Boolean per state of ``space`` (flat index order), for a condition on slice t only."""
        index = np.arange(space.size, dtype=np.int64)
        out = np.ones(space.size, dtype=bool)
        for position, allowed in self.requirements:
            out &= np.isin(index // space.strides[position] % space.cards[position], sorted(allowed))
        return out


def parse_when(text: str, field_name: str) -> dict[str, list[str]]:
    """A condition written on one line, ``"has=no,has'=yes"``: each feature (primed for slice t+1)
    in one of its ``|``-separated states, as :meth:`Condition.of` takes it."""
    when: dict[str, list[str]] = {}
    for piece in str(text).split(","):
        name, sep, states = piece.strip().partition("=")
        if not sep or not name.strip() or not states.strip():
            raise DomainError(field_name, "FEATURE=STATE[|STATE],... (primed for slice t+1)", repr(piece.strip()))
        when[name.strip()] = [v.strip() for v in states.split("|")]
    return when


@dataclass(frozen=True)
class IndexInstruction:
    """Pointers bound as told: ``{"delayer": "adversary3"}`` (a label or a configuration index)."""

    pointers: Mapping[str, int | str]

    def __post_init__(self) -> None:
        if not self.pointers:
            raise DomainError("instruction.pointers", "at least one pointer and its configuration", "none")
        object.__setattr__(self, "pointers", MappingProxyType(dict(self.pointers)))


@dataclass(frozen=True)
class PeriodInstruction:
    """``pointer``'s weights move only on transitions that meet ``during`` (module docstring)."""

    pointer: str
    during: Mapping[str, Sequence[str]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.during:
            raise DomainError(f"instruction {self.pointer!r}.during", "a condition on the world's features", "none")
        object.__setattr__(self, "during", MappingProxyType(dict(self.during)))


@dataclass(frozen=True)
class SalientFeatureInstruction:
    """What matters: the option-MDP states that meet ``when`` (slice t only) are worth ``value``
    more (a potential Φ; module docstring).  ``value`` None: minus the option MDP's largest
    |reward| — "avoid these states as you would lose the largest reward"."""

    when: Mapping[str, Sequence[str]]
    value: float | None = None

    def __post_init__(self) -> None:
        if not self.when:
            raise DomainError("salient", "a condition on the option MDP's features", "none")
        if self.value is not None and not np.isfinite(self.value):
            raise DomainError("salient.value", "a finite number", repr(self.value))
        object.__setattr__(self, "when", MappingProxyType(dict(self.when)))

    def potential(self, option: StructuredMDP) -> np.ndarray:
        """Φ(s) over the option MDP's states (flat index order)."""
        return np.where(self.condition(option).holds_on_space(option.space), self.value_in(option), 0.0)

    def condition(self, option: StructuredMDP) -> Condition:
        """The states it names, checked against the option MDP (slice t only: a potential is over states)."""
        primed = [ref for ref in self.when if ref.endswith("'")]
        if primed:
            raise DomainError(f"salient.{primed[0]}", "features of the state (slice t: a potential over states)", repr(primed[0]))
        return Condition.of(option.space, self.when, "salient")

    def value_in(self, option: StructuredMDP) -> float:
        """Φ on the states it names: ``value``, or minus the option MDP's largest |reward|."""
        if self.value is not None:
            return float(self.value)
        scale = max((float(np.abs(term.table).max()) for term in option.rewards), default=0.0)
        if scale == 0.0:
            raise DomainError("salient.value", "a value (the option MDP has no nonzero reward to scale it by)", "none")
        return -scale


def q_prior(option: StructuredMDP, salient: Sequence[SalientFeatureInstruction]) -> np.ndarray:
    """Q₀(s, a) = Σ Φ(s) over the salient-feature instructions, (S, A) float32 (zeros with none)."""
    potential = np.zeros(option.space.size)
    for instruction in salient:
        potential += instruction.potential(option)
    return np.repeat(potential.astype(np.float32)[:, None], len(option.actions), axis=1)


def _terms(text: str | None) -> list[str]:
    """The ``;``-separated terms of a one-line declaration (none for None)."""
    return [] if text is None else [term.strip() for term in str(text).split(";")]


def salient_instructions(text: str | None, field_name: str = "salient") -> tuple[SalientFeatureInstruction, ...]:
    """``"held=yes;has=yes:+1"``: ``;``-separated conditions, each with an optional ``:VALUE``."""
    out = []
    for term in _terms(text):
        when, _, value = term.partition(":")
        try:
            number = None if not value.strip() else float(value)
        except ValueError:
            raise DomainError(f"{field_name}.value", "a number after ':'", repr(value.strip())) from None
        out.append(SalientFeatureInstruction(parse_when(when, field_name), number))
    return tuple(out)


def period_instructions(text: str | None, field_name: str = "watch") -> tuple[PeriodInstruction, ...]:
    """``"retriever:has=yes"``: ``;``-separated POINTER:CONDITION, the condition on the world's transition."""
    out = []
    for term in _terms(text):
        pointer, sep, when = term.partition(":")
        if not sep or not pointer.strip() or not when.strip():
            raise DomainError(field_name, "POINTER:FEATURE=STATE[|STATE],...", repr(term))
        out.append(PeriodInstruction(pointer.strip(), parse_when(when, field_name)))
    return tuple(out)


@dataclass(frozen=True)
class UniformSchedule:
    """Each episode instructed with probability ``probability`` (the paper's IF: 0.1)."""

    probability: float

    def __post_init__(self) -> None:
        if not 0.0 <= self.probability <= 1.0:
            raise DomainError("schedule.probability", "a probability in [0, 1]", repr(self.probability))

    def at_episode(self, episode: int, rng: np.random.Generator) -> bool:
        return bool(rng.random() < self.probability)

    def at_transition(self, state: np.ndarray, next_state: np.ndarray) -> bool:
        return False


@dataclass(frozen=True)
class EpisodeSchedule:
    """The listed episodes (0-based), and every ``every``-th one (episodes every-1, 2·every-1, ...)."""

    episodes: frozenset[int] = frozenset()
    every: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "episodes", frozenset(int(e) for e in self.episodes))
        if self.every is not None and self.every < 1:
            raise DomainError("schedule.every", "an integer >= 1", repr(self.every))
        if any(e < 0 for e in self.episodes):
            raise DomainError("schedule.episodes", "episode numbers >= 0", repr(sorted(self.episodes)))
        if not self.episodes and self.every is None:
            raise DomainError("schedule", "episodes to instruct, or every", "neither")

    def at_episode(self, episode: int, rng: np.random.Generator) -> bool:
        return episode in self.episodes or (self.every is not None and (episode + 1) % self.every == 0)

    def at_transition(self, state: np.ndarray, next_state: np.ndarray) -> bool:
        return False


@dataclass(frozen=True)
class EventSchedule:
    """At the transitions that meet ``condition`` (e.g. the pickup); :class:`Teacher` speaks at the first of an episode."""

    condition: Condition

    @staticmethod
    def of(space: StateSpace, when: Mapping[str, Sequence[str]]) -> EventSchedule:
        if not when:
            raise DomainError("schedule.when", "a condition on (s, s')", "none")
        return EventSchedule(Condition.of(space, when, "schedule.when"))

    def at_episode(self, episode: int, rng: np.random.Generator) -> bool:
        return False

    def at_transition(self, state: np.ndarray, next_state: np.ndarray) -> bool:
        return self.condition.holds(state, next_state)


class Teacher:
    """An instruction and when it is given: call :meth:`episode` at each episode's start and
    :meth:`transition` after each step; each returns the instruction when it is given, else None."""

    def __init__(
        self, instruction: IndexInstruction | PeriodInstruction | SalientFeatureInstruction, schedule, rng: np.random.Generator
    ) -> None:
        self.instruction, self.schedule, self.rng = instruction, schedule, rng
        self._spoken = False

    def episode(self, number: int) -> IndexInstruction | PeriodInstruction | SalientFeatureInstruction | None:
        self._spoken = False
        return self.instruction if self.schedule.at_episode(number, self.rng) else None

    def transition(
        self, state: np.ndarray, next_state: np.ndarray
    ) -> IndexInstruction | PeriodInstruction | SalientFeatureInstruction | None:
        if self._spoken or not self.schedule.at_transition(state, next_state):
            return None
        self._spoken = True
        return self.instruction


class InstructedPosterior:
    """A binder over a :class:`FactoredPosterior` that takes instructions as they come: index
    instructions bind (and freeze) their pointers, period instructions gate their pointer's
    updates; both hold until :meth:`reset` (a new role block).  A salient-feature instruction is
    the learner's (:func:`q_prior`), not the binder's: it is kept in :attr:`salient` and changes no weight."""

    def __init__(self, posterior: FactoredPosterior) -> None:
        self.posterior = posterior
        self.index: dict[str, int | str] = {}
        self.periods: dict[str, Condition] = {}
        self.salient: list[SalientFeatureInstruction] = []

    def instruct(self, instruction: IndexInstruction | PeriodInstruction | SalientFeatureInstruction) -> None:
        schema = self.posterior.schema
        if isinstance(instruction, IndexInstruction):
            for pointer, config in instruction.pointers.items():
                schema.configuration_index(pointer, config)  # unknown pointer or configuration: one located error
                self.index[pointer] = config
        elif isinstance(instruction, PeriodInstruction):
            schema.pointer_index(instruction.pointer)
            self.periods[instruction.pointer] = Condition.of(
                schema.world_space, instruction.during, f"instruction {instruction.pointer!r}.during"
            )
        elif isinstance(instruction, SalientFeatureInstruction):
            instruction.condition(schema.option_mdp), instruction.value_in(schema.option_mdp)  # unreadable: one located error now
            self.salient.append(instruction)
        else:
            raise DomainError(
                "instruction", "an IndexInstruction, a PeriodInstruction or a SalientFeatureInstruction", type(instruction).__name__
            )

    def binding(self, state: np.ndarray) -> Binding:
        return self.posterior.binding(state, fixed=self.index)

    def observe(self, state: np.ndarray, action: int, next_state: np.ndarray) -> None:
        """eq. 3 on the transition, the instructed pointers fixed and the pointers outside their
        period held at their current binding (their components are not updated)."""
        fixed: dict[str | int, int | str] = dict(self.index)
        outside = [p for p, condition in self.periods.items() if p not in fixed and not condition.holds(state, next_state)]
        if outside:
            current = self.binding(state)
            for p in outside:
                fixed[p] = int(current[self.posterior.schema.pointer_index(p)])
        if len(fixed) < len(self.posterior.schema.pointers):
            self.posterior.update(state, action, next_state, fixed=fixed)

    def reset(self) -> None:
        self.posterior.reset()
        self.index.clear()
        self.periods.clear()
