"""Named spaces: observations and actions as dictionaries, as pyRDDLGym's environments give them.

``observation="dict"`` makes the observation a ``Dict`` of one ``Discrete`` per feature. For a
TOML or SPUDD domain the keys are the features' names and the values their state indices
(``mdp.space`` names the states). For an RDDL problem the keys are pyRDDLGym's ground-fluent names
(``running___c1``) and the values follow pyRDDLGym's dictionaries: **a boolean fluent is 1 when
true and 0 when false** (fmdp's own state order for booleans is rddlsim's, ``true`` first, so the
named view recodes it), an integer fluent is its integer (its range starting at 0) or its position
in its range, an object fluent the position of its object in the type's declaration.

``action="dict"`` (RDDL problems, single environment) makes the action a ``Dict`` of one
``Discrete`` per action fluent: 0 leaves the fluent at its default (false), 1.. set it (1 is true
for a boolean; for another type, its non-default values in the order the problem's joint actions
use them). The dictionary is mapped onto the joint action that sets exactly those fluents; one that
sets more fluents than ``max-nondef-actions`` allows, or a combination no joint action has, is a
forbidden action, as one ψ forbids: the environment's ``invalid_action`` rule applies to both
(by default a no-op step with ``info["invalid_action"]``, so that a sampled dictionary steps;
``"raise"`` refuses it in one line saying why).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from fmdp.errors import DomainError
from fmdp.model.mdp import StructuredMDP

__all__ = ["NamedSpaces", "named_spaces", "OBSERVATIONS", "ACTIONS"]

OBSERVATIONS = ("vector", "index", "dict")
ACTIONS = ("index", "dict")


def _recode(values: tuple) -> np.ndarray:
    """fmdp state index -> named index for one RDDL feature whose states have the RDDL ``values``."""
    if all(isinstance(v, (bool, np.bool_)) for v in values):
        return np.array([int(bool(v)) for v in values], dtype=np.int64)
    if all(isinstance(v, (int, np.integer)) for v in values):  # its integer when the range is 0..k-1, else its rank
        order = sorted(values)
        return np.array([order.index(v) for v in values], dtype=np.int64)
    return np.arange(len(values), dtype=np.int64)  # objects: in the type's declaration order, as fmdp declares them


@dataclass(frozen=True, eq=False)
class NamedSpaces:
    """The names and recodings of one model's named observation (and, for RDDL, action) spaces."""

    keys: tuple[str, ...]
    recode: tuple[np.ndarray, ...]  # per feature: fmdp state index -> named value
    action_keys: tuple[str, ...]  # () when the model has no named actions
    action_values: tuple[tuple, ...]  # per action fluent: its values by named index (index 0: the default)
    joint: dict  # frozenset of (fluent, value) set -> joint action index
    max_set: int  # the most fluents a joint action sets

    @property
    def observation_space(self) -> spaces.Dict:
        return spaces.Dict({k: spaces.Discrete(len(r)) for k, r in zip(self.keys, self.recode)})

    @property
    def action_space(self) -> spaces.Dict:
        return spaces.Dict({k: spaces.Discrete(len(v)) for k, v in zip(self.action_keys, self.action_values)})

    def observe(self, obs: np.ndarray) -> dict[str, np.int64]:
        """One observation vector as the named dictionary."""
        return {k: r[v] for k, r, v in zip(self.keys, self.recode, obs.tolist())}

    def values_of(self, named: dict) -> np.ndarray:
        """The model's value vector of a named observation (the inverse of :meth:`observe`)."""
        return np.array([int(np.flatnonzero(r == named[k])[0]) for k, r in zip(self.keys, self.recode)], dtype=np.int64)

    def observe_batch(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """(copies, features) observations as a dictionary of arrays (a vector environment's)."""
        return {k: r[obs[:, j]] for j, (k, r) in enumerate(zip(self.keys, self.recode))}

    def action(self, named) -> tuple[int, DomainError | None]:
        """(the joint action a named action dictionary sets, None), or (-1, the error saying why no joint
        action sets it: too many fluents, or a combination no joint action has; raised only under
        ``invalid_action="raise"``). A dictionary that is not one of the space's is refused in one line."""
        if not isinstance(named, dict) or set(named) - set(self.action_keys):
            unknown = sorted(set(named) - set(self.action_keys)) if isinstance(named, dict) else None
            raise DomainError(
                "action",
                f"a dictionary of the action fluents {', '.join(self.action_keys)}",
                f"unknown {unknown}" if unknown else repr(named),
            )
        chosen = []
        for key, values in zip(self.action_keys, self.action_values):
            value = named.get(key, 0)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or not 0 <= value < len(values):
                raise DomainError(f"action[{key!r}]", f"an index in 0..{len(values) - 1}", repr(value))
            if value:
                chosen.append((key, values[int(value)]))
        if len(chosen) > self.max_set:
            return -1, DomainError(
                "action",
                f"at most {self.max_set} action fluent(s) set (the problem's max-nondef-actions)",
                f"{len(chosen)}: {', '.join(k for k, _ in chosen)}",
            )
        index = self.joint.get(frozenset(chosen))
        if index is None:
            return -1, DomainError(
                "action", "a combination of action fluents one of the problem's joint actions sets", ", ".join(k for k, _ in chosen)
            )
        return index, None


def named_spaces(mdp: StructuredMDP, grounding=None) -> NamedSpaces:
    """The named spaces of ``mdp`` (with an RDDL problem's grounding: pyRDDLGym's names and values)."""
    if grounding is None:
        return NamedSpaces(tuple(mdp.space.names), tuple(np.arange(c, dtype=np.int64) for c in mdp.space.cards), (), (), {}, 0)
    fluents: dict[str, list] = {}
    for setting in grounding.actions.values():
        for key, value in setting.items():
            values = fluents.setdefault(key, [False])
            if value not in values:
                values.append(value)
    joint = {frozenset(grounding.actions[label].items()): mdp.actions.index(label) for label in mdp.actions}
    return NamedSpaces(
        tuple(grounding.features),
        tuple(_recode(v) for v in grounding.values),
        tuple(sorted(fluents)),
        tuple(tuple(fluents[k]) for k in sorted(fluents)),
        joint,
        max((len(s) for s in grounding.actions.values()), default=0),
    )
