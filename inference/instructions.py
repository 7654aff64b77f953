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
- The salient-feature kind ("the delayer will hold you") is not built yet.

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
from fmdp.model.variables import StateSpace

from .weights import FactoredPosterior

__all__ = ["Condition", "IndexInstruction", "PeriodInstruction", "UniformSchedule", "EpisodeSchedule", "EventSchedule", "Teacher",
           "InstructedPosterior"]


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
                    raise DomainError(f"{field_name}.{ref}", f"a state of {name!r} ({', '.join(variable.states)})", repr(label),
                                      did_you_mean(label, variable.states))
            offset = len(names) if ref.endswith("'") else 0
            out.append((offset + space.position(name), frozenset(variable.states.index(label) for label in labels)))
        return Condition(tuple(out))

    def holds(self, state: np.ndarray, next_state: np.ndarray) -> bool:
        values = np.concatenate([np.asarray(state), np.asarray(next_state)])
        return all(int(values[position]) in allowed for position, allowed in self.requirements)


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

    def __init__(self, instruction: IndexInstruction | PeriodInstruction, schedule, rng: np.random.Generator) -> None:
        self.instruction, self.schedule, self.rng = instruction, schedule, rng
        self._spoken = False

    def episode(self, number: int) -> IndexInstruction | PeriodInstruction | None:
        self._spoken = False
        return self.instruction if self.schedule.at_episode(number, self.rng) else None

    def transition(self, state: np.ndarray, next_state: np.ndarray) -> IndexInstruction | PeriodInstruction | None:
        if self._spoken or not self.schedule.at_transition(state, next_state):
            return None
        self._spoken = True
        return self.instruction


class InstructedPosterior:
    """A binder over a :class:`FactoredPosterior` that takes instructions as they come: index
    instructions bind (and freeze) their pointers, period instructions gate their pointer's
    updates; both hold until :meth:`reset` (a new role block)."""

    def __init__(self, posterior: FactoredPosterior) -> None:
        self.posterior = posterior
        self.index: dict[str, int | str] = {}
        self.periods: dict[str, Condition] = {}

    def instruct(self, instruction: IndexInstruction | PeriodInstruction) -> None:
        schema = self.posterior.schema
        if isinstance(instruction, IndexInstruction):
            for pointer, config in instruction.pointers.items():
                schema.configuration_index(pointer, config)  # unknown pointer or configuration: one located error
                self.index[pointer] = config
        elif isinstance(instruction, PeriodInstruction):
            schema.pointer_index(instruction.pointer)
            self.periods[instruction.pointer] = Condition.of(schema.world_space, instruction.during, f"instruction {instruction.pointer!r}.during")
        else:
            raise DomainError("instruction", "an IndexInstruction or a PeriodInstruction", type(instruction).__name__)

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
