"""The Binder protocol: who decides how the pointers are bound (paper §3.2, §4).

fmdp defines the contract; :mod:`inference` implements it (a Bayesian binder that infers
bindings from transitions with eq. 3, an instructed binder that takes a teacher's word).
An agent asks its binder for the binding of the current state before it acts, and tells it
every transition it observes.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from fmdp.deixis.schema import Binding

__all__ = ["Binder"]


@runtime_checkable
class Binder(Protocol):
    """Chooses, in each world state, one admissible configuration per pointer."""

    def binding(self, state: np.ndarray) -> Binding:
        """The binding (configuration index per pointer, in the schema's order) to use in ``state``."""
        ...

    def observe(self, state: np.ndarray, action: int, next_state: np.ndarray) -> None:
        """Take in one world transition (s, a, s')."""
        ...

    def reset(self) -> None:
        """Forget everything learnt about the bindings (e.g. when the roles are redrawn)."""
        ...
