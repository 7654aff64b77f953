"""A solved policy as data: what :func:`fmdp.solve.solve` computes, written to a file and read back.

A :class:`Policy` maps a state's flat index (``StateSpace.encode`` order) to an action index: one
table per step for a finite horizon (``table[t]`` is the greedy action with ``horizon - t`` steps
to go, the backward induction's own argmax), or one stationary table when discounted.  Where ψ
forbids actions the table holds an admitted one (the argmax is over admitted actions only); in a
terminal state, or one where ψ admits nothing, it holds action 0 (never played: the episode is over).
Ties go to the first action in declaration order.

Files are ``.npz`` archives of plain arrays, read with ``allow_pickle=False``: a policy file holds
no code.  Beside the table it keeps the domain's name, its features' names and cardinalities and
its actions' names, so that loading it for another domain is refused in one line, and V*(s0), the
horizon and the discount it was solved for.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmdp.errors import DomainError
from fmdp.files import atomic_path

__all__ = ["Policy", "MAX_POLICY_ENTRIES"]

#: Largest table ``solve(..., policy=True)`` keeps: steps × states entries (1 or 2 bytes each).
MAX_POLICY_ENTRIES = 2**30

_FIELDS = ("domain", "features", "cards", "actions", "table", "horizon", "discount", "value")


@dataclass(frozen=True, eq=False)
class Policy:
    """Greedy actions by flat state index (module docstring); ``horizon`` None: stationary."""

    domain: str
    features: tuple[str, ...]
    cards: tuple[int, ...]
    actions: tuple[str, ...]
    table: np.ndarray  # (horizon, S) or (S,) action indices
    horizon: int | None
    discount: float
    value: float  # V*(s0): the expectation over the initial distribution

    def __post_init__(self) -> None:
        table = np.array(self.table)
        size = int(np.prod(self.cards, dtype=object))
        shape = (size,) if self.horizon is None else (self.horizon, size)
        if table.shape != shape or not np.issubdtype(table.dtype, np.integer):
            raise DomainError("policy table", f"integers of shape {list(shape)}", f"{table.dtype} of shape {list(table.shape)}")
        if table.size and (table.min() < 0 or table.max() >= len(self.actions)):
            raise DomainError("policy table", f"action indices in 0..{len(self.actions) - 1}", f"{int(table.min())}..{int(table.max())}")
        table.setflags(write=False)
        object.__setattr__(self, "table", table)

    @staticmethod
    def action_dtype(n_actions: int) -> np.dtype:
        return np.dtype(np.uint8 if n_actions <= 256 else np.uint16 if n_actions <= 65536 else np.int64)

    def act(self, index, t: int = 0) -> np.ndarray:
        """The action index of each flat state ``index`` at step ``t`` (0 for the first)."""
        table = self.table if self.horizon is None else self.table[min(t, self.horizon - 1)]
        return table[index]

    def matches(self, mdp) -> None:
        """Refuse, in one line, a policy solved for another domain than ``mdp``."""
        if (
            self.features != tuple(mdp.space.names)
            or self.cards != tuple(int(c) for c in mdp.space.cards)
            or self.actions != tuple(mdp.actions)
        ):
            raise DomainError(
                "policy",
                f"a policy for {mdp.name} ({len(mdp.space)} features, {len(mdp.actions)} actions)",
                f"one for {self.domain} ({len(self.features)} features, {len(self.actions)} actions)",
            )

    # --- files ---------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the policy as an ``.npz`` archive (atomically: an interrupted write leaves no half file)."""
        path = Path(path)
        arrays = {
            "domain": np.array(self.domain),
            "features": np.array(self.features),
            "cards": np.array(self.cards, dtype=np.int64),
            "actions": np.array(self.actions),
            "table": self.table,
            "horizon": np.array(-1 if self.horizon is None else self.horizon),
            "discount": np.array(self.discount),
            "value": np.array(self.value),
        }
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as handle:
                np.savez_compressed(handle, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Policy:
        """Read a policy file; a file that is not one is refused in one line naming it."""
        source = str(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                missing = [f for f in _FIELDS if f not in data.files]
                if missing:
                    raise DomainError("policy file", f"the arrays {', '.join(_FIELDS)}", f"no {', '.join(missing)}", source=source)
                fields = {f: data[f] for f in _FIELDS}
        except DomainError:
            raise
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
            raise DomainError(
                "policy file",
                "an .npz policy written by fmdp solve --policy",
                f"{type(error).__name__}: {error}".splitlines()[0],
                source=source,
            ) from None
        horizon = int(fields["horizon"])
        try:
            return cls(
                str(fields["domain"]),
                tuple(str(f) for f in fields["features"]),
                tuple(int(c) for c in fields["cards"]),
                tuple(str(a) for a in fields["actions"]),
                fields["table"],
                None if horizon < 0 else horizon,
                float(fields["discount"]),
                float(fields["value"]),
            )
        except DomainError as error:
            raise error.located(source) from None
