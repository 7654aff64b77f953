"""Step logs: every step of an environment or of ``fmdp simulate`` as a row of a tidy CSV file.

One row per step, written as it happens (each episode's rows are flushed when it ends, so an
interruption loses at most the episode under way): ``episode`` (from 0), ``step`` (from 0), then
the state the step started from, one column per feature holding its state's name (the observation
as the agent saw it: in the deictic game, adversaries relabelled), then ``action`` (its name),
``reward``, ``terminated``, ``truncated`` and ``invalid`` (an action ψ forbids, stepped as the
environment's ``invalid_action`` rule says).  A simulation writes the rows of each batch of
episodes step by step (every episode's first step, then every episode's second, ...).  CSV, not Parquet: it needs no library beyond
Python's, and pandas, polars or a spreadsheet read it as it is.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from fmdp.model.mdp import StructuredMDP

__all__ = ["StepLog", "COLUMNS"]

COLUMNS = ("episode", "step", "action", "reward", "terminated", "truncated", "invalid")


class StepLog:
    """A CSV step log for one model's states and actions (module docstring)."""

    def __init__(self, path: str | Path, mdp: StructuredMDP) -> None:
        self.path = Path(path)
        self.mdp = mdp
        self._names = [np.array(v.states, dtype=object) for v in mdp.space]
        self._actions = np.array([*mdp.actions, "(no joint action)"], dtype=object)  # the last: a named action no joint action sets
        self._file = open(self.path, "w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file)
        self._writer.writerow(["episode", "step", *mdp.space.names, *COLUMNS[2:]])

    def write(self, episode, step, states: np.ndarray, actions, rewards, terminated, truncated, invalid) -> None:
        """Rows for a batch of steps: ``states`` (B, features) values, the rest (B,) arrays or scalars."""
        states = np.atleast_2d(states)
        n = len(states)
        columns = [np.broadcast_to(np.asarray(c), (n,)) for c in (episode, step)]
        names = [self._names[j][states[:, j]] for j in range(states.shape[1])]
        tail = [self._actions[np.broadcast_to(np.asarray(actions), (n,))], np.broadcast_to(np.asarray(rewards, dtype=float), (n,))]
        flags = [np.broadcast_to(np.asarray(f, dtype=bool), (n,)) for f in (terminated, truncated, invalid)]
        self._writer.writerows(zip(*(c.tolist() for c in columns), *names, *(t.tolist() for t in tail), *(f.tolist() for f in flags)))

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()
