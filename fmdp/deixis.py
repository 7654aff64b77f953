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
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np

from .errors import DomainError, DomainErrors, Problem, did_you_mean
from .mdp import StructuredMDP
from .options import RelativizedOption, Transformation
from .variables import StateSpace

if TYPE_CHECKING:
    from .dependencies import WeightComponent

__all__ = ["Pointer", "DeicticOptionSchema", "Binding"]

Binding = tuple[int, ...]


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

    def __post_init__(self) -> None:
        object.__setattr__(self, "slots", tuple(self.slots))
        object.__setattr__(self, "configurations", tuple(tuple(c) for c in self.configurations))
        if not self.slots:
            raise DomainError(f"pointer {self.name!r}: slots", "at least one option feature", "none")
        if not self.configurations:
            raise DomainError(f"pointer {self.name!r}: configurations", "at least one admissible configuration", "none")
        for k, config in enumerate(self.configurations):
            if len(config) != len(self.slots):
                raise DomainError(f"pointer {self.name!r}: configurations[{k}]", f"{len(self.slots)} world features (one per slot {list(self.slots)})", f"{list(config)}")
        if len(set(self.configurations)) != len(self.configurations):
            raise DomainError(f"pointer {self.name!r}: configurations", "distinct configurations", "a repeated one")
        labels = tuple(self.labels) or tuple("+".join(c) for c in self.configurations)
        if len(labels) != len(self.configurations):
            raise DomainError(f"pointer {self.name!r}: labels", f"{len(self.configurations)} labels", str(len(labels)))
        object.__setattr__(self, "labels", labels)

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
                    out.append(Problem(f"{where}: pointer {p.name!r}: slots", "option features filled once", f"{slot!r} also filled by {owners[slot]}"))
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
                out.append(Problem(f"{where}: actions", f"an option action ({', '.join(self.option_mdp.actions)})", repr(opt), did_you_mean(opt, self.option_mdp.actions)))
            if world not in self.world_actions:
                out.append(Problem(f"{where}: actions.{opt}", f"a world action ({', '.join(self.world_actions)})", repr(world), did_you_mean(world, self.world_actions)))
        missing = [a for a in self.option_mdp.actions if a not in self.action_map]
        if missing:
            out.append(Problem(f"{where}: actions", "a world action for every option action", f"none for {missing}"))
        lifted = list(self.action_map.values())
        if len(set(lifted)) != len(lifted):
            out.append(Problem(f"{where}: actions", "distinct world actions (so that a world action names one option action)", str(lifted)))
        for feature in self.subproblem:
            if feature not in world_names:
                out.append(Problem(f"{where}: subproblem", "a world feature", repr(feature), did_you_mean(feature, world_names)))
        return out

    def _pair_problems(self, field_: str, option_feature: str, world_feature: str) -> list[Problem]:
        option_names, world_names = self.option_mdp.space.names, self.world_space.names
        if option_feature not in option_names:
            return [Problem(field_, f"an option feature ({', '.join(option_names)})", repr(option_feature), did_you_mean(option_feature, option_names))]
        if world_feature not in world_names:
            return [Problem(field_, "a world feature", repr(world_feature), did_you_mean(world_feature, world_names))]
        o, w = self.option_mdp.space.variable(option_feature), self.world_space.variable(world_feature)
        if o.states != w.states:
            return [Problem(field_, f"world feature {world_feature!r} with the states of {option_feature!r} {list(o.states)}", str(list(w.states)))]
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
            raise DomainError(f"pointer {pointer!r}", f"a configuration among {list(p.labels)}", repr(label), did_you_mean(str(label), p.labels))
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

    # --- structure ---------------------------------------------------------------------------
    @cached_property
    def components(self) -> tuple[WeightComponent, ...]:
        """The weight components read off the option MDP's 2-TBNs (see :mod:`fmdp.dependencies`)."""
        from .dependencies import weight_components

        return weight_components(self.option_mdp, {p.name: p.slots for p in self.pointers})
