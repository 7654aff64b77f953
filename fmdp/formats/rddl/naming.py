"""How fmdp names an RDDL problem's ground fluents and joint actions, and pyRDDLGym's names for them.

fmdp's names follow rddlsim's SPUDD translations of the IPPC domains, so that an imported RDDL
instance and its SPUDD translation name the same features and actions: ``running__c1``,
``obstacle_at__x1_y2`` (``-`` written ``_``), ``reboot__c1``, ``a___b`` for two action fluents,
``noop`` for none.  :class:`Grounding` maps them to pyRDDLGym's state and action dictionaries.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

__all__ = ["feature_name", "action_name", "identifier", "Grounding"]


def feature_name(name: str, objects: Iterable[str]) -> str:
    """rddlsim's SPUDD name of a ground fluent: ``running__c1``, ``obstacle_at__x1_y2``."""
    base = identifier(name)
    objects = [identifier(o) for o in objects]
    return f"{base}__{'_'.join(objects)}" if objects else base


def action_name(fluents_on: Iterable[str]) -> str:
    names = sorted(fluents_on)
    return "___".join(names) if names else "noop"


def identifier(text: str) -> str:
    """``text`` as a Python identifier (``-`` and other signs written ``_``)."""
    out = re.sub(r"\W", "_", text.replace("-", "_"))
    return out if out and not out[0].isdigit() else f"_{out}"


@dataclass(frozen=True)
class Grounding:
    """How the model's features and actions name pyRDDLGym's ground fluents.

    ``features[i]`` is feature i's pyRDDLGym name (``running___c1``; a random intermediate
    fluent's name too) and ``values[i]`` the RDDL value of each of its states (False/True, an
    integer, an object name); ``hidden`` the features pyRDDLGym's state does not hold (random
    intermediate fluents); ``actions[label]`` the non-default action fluents of a joint action.
    """

    features: tuple[str, ...]
    values: tuple[tuple, ...]
    hidden: frozenset[str]
    actions: dict[str, dict[str, object]]

    def state(self, observation) -> np.ndarray:
        """The value vector of a pyRDDLGym state dictionary (hidden features at index 0)."""
        out = np.zeros(len(self.features), dtype=np.int64)
        for i, (name, values) in enumerate(zip(self.features, self.values)):
            if name in self.hidden:
                continue
            value = observation[name]
            value = value.item() if hasattr(value, "item") else value
            value = value[1:] if isinstance(value, str) and value.startswith("@") else value
            out[i] = values.index(value)
        return out

    def action(self, label: str) -> dict[str, object]:
        """pyRDDLGym's action dictionary of a joint action."""
        return dict(self.actions[label])
