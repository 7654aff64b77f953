"""Deictic option schemas ⟨D, O⟩ (paper §3.1, Definition 2; Ravindran, Barto & Mathew 2007).

A schema names an option MDP μ_O and the pointers that bind world features to it.  Pointer i
fills some option features (its *slots*, e.g. the delayer's x and y) and has admissible
configurations D_i: for each configuration, the world features it projects onto the slots (e.g.
adversary k's x and y).  *Background* option features (the agent's own position, diamond
possession) are projected from fixed world features whatever the binding.  A *binding* picks one
configuration per pointer; it defines the transformation h of the relativized option:
f = ρ_J, the projection of the world state onto the features J it selects, and g, the lift of
option actions to world actions.  H, the candidate set, is the product of the D_i.

Bindings are tuples of configuration indices, one per pointer, in pointer order.

Three declarations refine how bindings are inferred (paper §4; the README's "Identification"):

- **distinct bindings** (``distinct``, default on): two pointers never bind configurations that
  share a world feature — derived from the configurations, nothing else is declared.  A pointer's
  candidates exclude the configurations that conflict with the pointers bound before it (those
  identified or instructed, then the others in weight-component order: a dependent pointer is
  conditioned on the binding of the pointer it depends on).
- a pointer's **confirming event** (:class:`Event`): domain knowledge that identifies the pointer
  when it happens on the cell of exactly one candidate (the delayer: the agent is caught on its
  cell; the retriever: the diamond is taken on its cell).
- a **reference model** (``reference``): a second option MDP (usually the same file with other
  parameters, e.g. a benign walk) whose CPDs over J divide P^l_O in the *ratio* likelihood.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np

from fmdp.errors import DomainError, DomainErrors, Problem, did_you_mean
from fmdp.model.mdp import StructuredMDP
from fmdp.deixis.options import RelativizedOption, Transformation
from fmdp.model.variables import StateSpace

if TYPE_CHECKING:
    from fmdp.deixis.dependencies import WeightComponent

__all__ = ["Event", "Pointer", "DeicticOptionSchema", "Binding"]

Binding = tuple[int, ...]


@dataclass(frozen=True)
class Event:
    """A pointer's confirming event, read on the option transition (f(s), f(s')) a candidate projects.

    It happens when every ``when`` requirement holds (an option feature, primed for slice t+1,
    and the state names it may take) and the two option features of each ``same`` pair have the
    same state (by name: one feature's states must extend the other's, like a room's x within the
    map's x).  The features are the schema's background and the pointer's own slots, so that the
    event can be told apart candidate by candidate.  Validated against the option MDP by the
    schema that holds the pointer.
    """

    when: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    same: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "when", MappingProxyType({k: tuple(v) for k, v in dict(self.when).items()}))
        object.__setattr__(self, "same", tuple(tuple(pair) for pair in self.same))
        for pair in self.same:
            if len(pair) != 2:
                raise DomainError("confirm.same", "pairs of option features", str(list(pair)))
        if not self.when and not self.same:
            raise DomainError("confirm", "a 'when' condition or 'same' pairs", "neither")

    def features(self) -> set[str]:
        """The option features it reads (unprimed)."""
        refs = list(self.when) + [f for pair in self.same for f in pair]
        return {r[:-1] if r.endswith("'") else r for r in refs}

    def describe(self) -> str:
        when = [f"{k} in {{{', '.join(v)}}}" for k, v in self.when.items()]
        same = [f"{a} = {b}" for a, b in self.same]
        return " and ".join(when + same)


@dataclass(frozen=True)
class Pointer:
    """A deictic pointer: the option features it fills and its admissible configurations D_i.

    ``configurations[c]`` lists, slot by slot, the world features configuration c projects;
    ``labels[c]`` names it (by default its world features joined with '+').
    """

    name: str
    slots: tuple[str, ...]
    configurations: tuple[tuple[str, ...], ...]
    labels: tuple[str, ...] = ()
    confirm: Event | None = None  # the domain knowledge that identifies it, if any
    truth: str | None = None  # the label of the true configuration, when the world declares it (a teacher's, and the scores')

    def __post_init__(self) -> None:
        object.__setattr__(self, "slots", tuple(self.slots))
        object.__setattr__(self, "configurations", tuple(tuple(c) for c in self.configurations))
        if not self.slots:
            raise DomainError(f"pointer {self.name!r}: slots", "at least one option feature", "none")
        if not self.configurations:
            raise DomainError(f"pointer {self.name!r}: configurations", "at least one admissible configuration", "none")
        for k, config in enumerate(self.configurations):
            if len(config) != len(self.slots):
                raise DomainError(
                    f"pointer {self.name!r}: configurations[{k}]",
                    f"{len(self.slots)} world features (one per slot {list(self.slots)})",
                    f"{list(config)}",
                )
        if len(set(self.configurations)) != len(self.configurations):
            raise DomainError(f"pointer {self.name!r}: configurations", "distinct configurations", "a repeated one")
        labels = tuple(self.labels) or tuple("+".join(c) for c in self.configurations)
        if len(labels) != len(self.configurations):
            raise DomainError(f"pointer {self.name!r}: labels", f"{len(self.configurations)} labels", str(len(labels)))
        object.__setattr__(self, "labels", labels)
        if self.truth is not None and self.truth not in labels:
            raise DomainError(
                f"pointer {self.name!r}: truth",
                "the label of one of its configurations",
                repr(self.truth),
                did_you_mean(self.truth, labels),
            )

    def __len__(self) -> int:
        return len(self.configurations)


@dataclass(frozen=True, eq=False)
class DeicticOptionSchema:
    """⟨D, O⟩ over a world state space: pointers, background, option MDP and action lift."""

    name: str
    option_mdp: StructuredMDP
    world_space: StateSpace
    world_actions: tuple[str, ...]
    pointers: tuple[Pointer, ...]
    background: Mapping[str, str]  # option feature -> world feature, projected in every binding
    action_map: Mapping[str, str] = field(default_factory=dict)  # option action -> world action (default: same name)
    subproblem: tuple[str, ...] = ()  # world features whose values index the weight vectors: ψ(s)
    distinct: bool = True  # pointers never bind configurations that share a world feature
    reference: StructuredMDP | None = None  # the background model of the ratio likelihood

    def __post_init__(self) -> None:
        object.__setattr__(self, "pointers", tuple(self.pointers))
        object.__setattr__(self, "background", MappingProxyType(dict(self.background)))
        action_map = dict(self.action_map) or {a: a for a in self.option_mdp.actions}
        object.__setattr__(self, "action_map", MappingProxyType(action_map))
        object.__setattr__(self, "subproblem", tuple(self.subproblem))
        problems = self._problems()
        if problems:
            raise DomainErrors(problems)

    # --- validation ------------------------------------------------------------------------
    def _problems(self) -> list[Problem]:
        where = f"schema {self.name!r}"
        out: list[Problem] = []
        option_names, world_names = self.option_mdp.space.names, self.world_space.names
        owners: dict[str, str] = {}
        for opt, world in self.background.items():
            owners.setdefault(opt, "background")
            out += self._pair_problems(f"{where}: background.{opt}", opt, world)
        for p in self.pointers:
            for slot in p.slots:
                if slot in owners:
                    out.append(
                        Problem(
                            f"{where}: pointer {p.name!r}: slots", "option features filled once", f"{slot!r} also filled by {owners[slot]}"
                        )
                    )
                owners[slot] = f"pointer {p.name!r}"
            for k, config in enumerate(p.configurations):
                for slot, world in zip(p.slots, config):
                    out += self._pair_problems(f"{where}: pointer {p.name!r}: configurations[{k}]", slot, world)
        names = [p.name for p in self.pointers]
        if len(set(names)) != len(names):
            out.append(Problem(f"{where}: pointers", "distinct pointer names", str(names)))
        unfilled = [n for n in option_names if n not in owners]
        if unfilled:
            out.append(Problem(f"{where}", "every option feature filled by the background or a pointer", f"none for {unfilled}"))
        for opt, world in self.action_map.items():
            if opt not in self.option_mdp.actions:
                out.append(
                    Problem(
                        f"{where}: actions",
                        f"an option action ({', '.join(self.option_mdp.actions)})",
                        repr(opt),
                        did_you_mean(opt, self.option_mdp.actions),
                    )
                )
            if world not in self.world_actions:
                out.append(
                    Problem(
                        f"{where}: actions.{opt}",
                        f"a world action ({', '.join(self.world_actions)})",
                        repr(world),
                        did_you_mean(world, self.world_actions),
                    )
                )
        missing = [a for a in self.option_mdp.actions if a not in self.action_map]
        if missing:
            out.append(Problem(f"{where}: actions", "a world action for every option action", f"none for {missing}"))
        lifted = list(self.action_map.values())
        if len(set(lifted)) != len(lifted):
            out.append(Problem(f"{where}: actions", "distinct world actions (so that a world action names one option action)", str(lifted)))
        for feature in self.subproblem:
            if feature not in world_names:
                out.append(Problem(f"{where}: subproblem", "a world feature", repr(feature), did_you_mean(feature, world_names)))
        for p in self.pointers:
            if p.confirm is not None:
                out += self._event_problems(f"{where}: pointer {p.name!r}: confirm", p)
        if self.reference is not None:
            ref, option = self.reference, self.option_mdp
            if [(v.name, v.states) for v in ref.space] != [(v.name, v.states) for v in option.space] or ref.actions != option.actions:
                out.append(
                    Problem(
                        f"{where}: reference",
                        f"a model with the option MDP's features and actions ({', '.join(option_names)}; {', '.join(option.actions)})",
                        f"{', '.join(ref.space.names)}; {', '.join(ref.actions)}",
                    )
                )
        return out

    def _event_problems(self, field_: str, pointer: Pointer) -> list[Problem]:
        allowed = set(self.background) | set(pointer.slots)
        space = self.option_mdp.space
        out: list[Problem] = []
        for ref in [*pointer.confirm.when, *(f for pair in pointer.confirm.same for f in pair)]:
            base = ref[:-1] if ref.endswith("'") else ref
            if base not in allowed:
                out.append(
                    Problem(
                        field_,
                        f"an option feature of the background or of the pointer's slots ({', '.join(sorted(allowed))}), primed for slice t+1",
                        repr(ref),
                        did_you_mean(base, allowed),
                    )
                )
        if out:
            return out
        for ref, states in pointer.confirm.when.items():
            var = space.variable(ref.rstrip("'"))
            for state in states:
                if state not in var.states:
                    out.append(
                        Problem(
                            f"{field_}.when.{ref}",
                            f"a state of {var.name!r} ({', '.join(var.states)})",
                            repr(state),
                            did_you_mean(state, var.states),
                        )
                    )
        for a, b in pointer.confirm.same:  # equal values = equal state names: one state list must extend the other
            va, vb = space.variable(a.rstrip("'")), space.variable(b.rstrip("'"))
            n = min(va.card, vb.card)
            if va.states[:n] != vb.states[:n]:
                out.append(
                    Problem(
                        f"{field_}.same",
                        f"two features whose state names agree where both have one ({a}: {', '.join(va.states[:3])}, ...)",
                        f"{b}: {', '.join(vb.states[:3])}, ...",
                    )
                )
        if not pointer.confirm.features() & set(pointer.slots):
            out.append(
                Problem(
                    field_,
                    f"an event that reads the pointer's own slots ({', '.join(pointer.slots)}), so that it tells the candidates apart",
                    "none of them",
                )
            )
        return out

    def _pair_problems(self, field_: str, option_feature: str, world_feature: str) -> list[Problem]:
        option_names, world_names = self.option_mdp.space.names, self.world_space.names
        if option_feature not in option_names:
            return [
                Problem(
                    field_,
                    f"an option feature ({', '.join(option_names)})",
                    repr(option_feature),
                    did_you_mean(option_feature, option_names),
                )
            ]
        if world_feature not in world_names:
            return [Problem(field_, "a world feature", repr(world_feature), did_you_mean(world_feature, world_names))]
        o, w = self.option_mdp.space.variable(option_feature), self.world_space.variable(world_feature)
        if o.states != w.states:
            return [
                Problem(
                    field_, f"world feature {world_feature!r} with the states of {option_feature!r} {list(o.states)}", str(list(w.states))
                )
            ]
        return []

    # --- the candidate set H -----------------------------------------------------------------
    @property
    def n_candidates(self) -> int:
        """|H| = Π_i |D_i|."""
        return int(np.prod([len(p) for p in self.pointers]))

    def bindings(self) -> Iterator[Binding]:
        """Every binding in H, in lexicographic order of configuration indices."""
        return itertools.product(*(range(len(p)) for p in self.pointers))

    def pointer_index(self, name: str) -> int:
        names = [p.name for p in self.pointers]
        if name not in names:
            raise DomainError(f"schema {self.name!r}: pointer", f"one of {names}", repr(name), did_you_mean(name, names))
        return names.index(name)

    def configuration_index(self, pointer: str, label: str | int) -> int:
        """Index of a configuration given by label (or already an index)."""
        p = self.pointers[self.pointer_index(pointer)]
        if isinstance(label, (int, np.integer)) and not isinstance(label, bool):
            if 0 <= label < len(p):
                return int(label)
            raise DomainError(f"pointer {pointer!r}", f"a configuration index in 0..{len(p) - 1}", str(label))
        if label not in p.labels:
            raise DomainError(
                f"pointer {pointer!r}", f"a configuration among {list(p.labels)}", repr(label), did_you_mean(str(label), p.labels)
            )
        return p.labels.index(label)

    # --- projection ρ_J and lift -------------------------------------------------------------
    @cached_property
    def background_index(self) -> np.ndarray:
        """(M_option,) world positions of background features, -1 in pointer slots."""
        index = np.full(len(self.option_mdp.space), -1, dtype=np.int64)
        for opt, world in self.background.items():
            index[self.option_mdp.space.position(opt)] = self.world_space.position(world)
        return index

    @cached_property
    def slot_positions(self) -> tuple[np.ndarray, ...]:
        """Per pointer, the option positions of its slots."""
        return tuple(np.array([self.option_mdp.space.position(s) for s in p.slots], dtype=np.int64) for p in self.pointers)

    @cached_property
    def configuration_positions(self) -> tuple[np.ndarray, ...]:
        """Per pointer, a (|D_i|, n_slots) array of world positions."""
        return tuple(np.array([[self.world_space.position(w) for w in c] for c in p.configurations], dtype=np.int64) for p in self.pointers)

    def projection_index(self, binding: Binding) -> np.ndarray:
        """World position of each option feature under ``binding``: the J of ρ_J, in option order."""
        if len(binding) != len(self.pointers):
            raise DomainError(f"schema {self.name!r}: binding", f"one configuration per pointer ({len(self.pointers)})", str(binding))
        index = self.background_index.copy()
        for i, config in enumerate(binding):
            index[self.slot_positions[i]] = self.configuration_positions[i][config]
        return index

    def project(self, world_states: np.ndarray, binding: Binding) -> np.ndarray:
        """ρ_J: world value vectors (..., M_world) onto the option MDP (..., M_option)."""
        return np.asarray(world_states)[..., self.projection_index(binding)]

    @cached_property
    def lift_index(self) -> np.ndarray:
        """(A_option,) world action index of each option action (the g of h)."""
        return np.array([self.world_actions.index(self.action_map[a]) for a in self.option_mdp.actions], dtype=np.int64)

    @cached_property
    def option_action_of(self) -> np.ndarray:
        """(A_world,) option action each world action stands for, -1 where none does."""
        inverse = np.full(len(self.world_actions), -1, dtype=np.int64)
        inverse[self.lift_index] = np.arange(len(self.lift_index))
        return inverse

    def transformation(self, binding: Binding) -> Transformation:
        return Transformation(self.projection_index(binding), self.lift_index)

    def relativized_option(self, binding: Binding) -> RelativizedOption:
        """O = ⟨h, μ_O, I, β⟩ with h given by ``binding``."""
        return RelativizedOption(self.transformation(binding), self.option_mdp)

    def subproblem_key(self, world_state: np.ndarray) -> tuple[int, ...]:
        """ψ(s): the values of the subproblem features (one weight vector per value)."""
        return tuple(int(world_state[self.world_space.position(f)]) for f in self.subproblem)

    # --- distinct bindings and events ------------------------------------------------------------
    @cached_property
    def _conflicts(self) -> dict[tuple[int, int], np.ndarray]:
        out = {}
        for i, p in enumerate(self.pointers):
            for j, q in enumerate(self.pointers):
                if i == j or not self.distinct:
                    m = np.zeros((len(p), len(q)), dtype=bool)
                else:
                    m = np.array([[bool(set(a) & set(b)) for b in q.configurations] for a in p.configurations], dtype=bool)
                m.setflags(write=False)
                out[i, j] = m
        return out

    def conflicts(self, i: int, j: int) -> np.ndarray:
        """(|D_i|, |D_j|) bool: configuration a of pointer i and b of pointer j share a world feature
        (always False for i == j, or when the schema does not ask for distinct bindings)."""
        return self._conflicts[i, j]

    def event_requirements(self, pointer: int) -> tuple[list[tuple[int, frozenset[int]]], list[tuple[int, int]]]:
        """The confirming event of a pointer as positions in the option transition (s, s'):
        ([(position, allowed state indices)], [(position, position) that must be equal]); position
        i < M is option feature i in slice t, M + i the same in slice t+1."""
        event = self.pointers[pointer].confirm
        if event is None:
            return [], []
        space, m = self.option_mdp.space, len(self.option_mdp.space)

        def position(ref: str) -> int:
            return space.position(ref.rstrip("'")) + (m if ref.endswith("'") else 0)

        when = [
            (position(ref), frozenset(space.variable(ref.rstrip("'")).states.index(s) for s in states))
            for ref, states in event.when.items()
        ]
        return when, [(position(a), position(b)) for a, b in event.same]

    def event_holds(self, pointer: int, states: np.ndarray, next_states: np.ndarray) -> np.ndarray:
        """(T, |D_i|) bool: does the pointer's event happen under each of its configurations, for
        world transitions (T, M) -> (T, M)? All False for a pointer with no event."""
        states, next_states = np.atleast_2d(states), np.atleast_2d(next_states)
        n, d = len(states), len(self.pointers[pointer])
        when, same = self.event_requirements(pointer)
        if self.pointers[pointer].confirm is None:
            return np.zeros((n, d), dtype=bool)
        binding = [0] * len(self.pointers)
        index = np.tile(self.projection_index(tuple(binding)), (d, 1))
        index[:, self.slot_positions[pointer]] = self.configuration_positions[pointer]
        transition = np.concatenate([states[:, index], next_states[:, index]], axis=2)  # (T, d, 2 M_option)
        ok = np.ones((n, d), dtype=bool)
        for position, allowed in when:
            ok &= np.isin(transition[:, :, position], list(allowed))
        for a, b in same:
            ok &= transition[:, :, a] == transition[:, :, b]
        return ok

    # --- structure ---------------------------------------------------------------------------
    @cached_property
    def components(self) -> tuple[WeightComponent, ...]:
        """The weight components read off the option MDP's 2-TBNs (see :mod:`fmdp.deixis.dependencies`)."""
        from fmdp.deixis.dependencies import weight_components

        return weight_components(self.option_mdp, {p.name: p.slots for p in self.pointers})
