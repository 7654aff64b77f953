"""Heterogeneous objects: a world whose objects — the configurations a schema's pointers range over,
the game's adversaries — each have their own value of declared parameters (paper §7: "the CHASE
and HOLD parameters of all 8 adversaries").

The agents play a canonical world (the role players at fixed objects) seen through a relabelling
(:mod:`inference.agents`): object i of the observation is the world's object ``order[i]``.  With
per-object values θ_i, the world's object ``order[i]`` must behave with θ_i, so its CPDs change
with the role draw.  :class:`ObjectParameters` finds the nodes each parameter governs (their tables
differ between the world declared at 0 and at 1), attributes each to the object it belongs to (its
feature is one of the object's, or it reads exactly one object's features through auxiliary
nodes: the game's ``held`` is the delayer's, by its ``meet``), loads the world once per object with
that object's values, and gives per role draw the sampler's tables — the canonical world's, with
each governed node's rows taken from its object's world.  Every table is the declaration's at some
values: nothing is interpolated (a move's P(y' | x', ...) is not affine in CHASE, its joint is).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from fmdp.compile.jit import Meta, flatten_model
from fmdp.errors import DomainError
from fmdp.model.mdp import StructuredMDP

from .parameters import governed_nodes

__all__ = ["ObjectParameters"]


class ObjectParameters:
    """Per-object values of world parameters (``values[name][i]``: observed object i's), as the
    sampler's tables per role draw (:meth:`arrays`).  ``make_world(**overrides)`` loads the
    canonical world; ``schema``: the schema whose first pointer's configurations are the objects."""

    def __init__(self, make_world: Callable[..., StructuredMDP], schema: str, values: Mapping[str, Sequence[float]]) -> None:
        world = make_world()
        configurations = world.schemas[schema].configuration_positions[0]  # (K, slots) world positions
        self.n_objects = len(configurations)
        self.values = {name: np.asarray(v, dtype=float) for name, v in values.items()}
        for name, v in self.values.items():
            if name not in world.parameters:
                raise DomainError("objects", f"one of the world's parameters ({', '.join(sorted(world.parameters))})", repr(name))
            if v.shape != (self.n_objects,) or not (np.all(v > 0) and np.all(v < 1)):
                raise DomainError(f"objects.{name}", f"{self.n_objects} values in (0, 1), one per object", repr(v.tolist()))
        self.model = world.compiled[0]
        self.base = flatten_model(self.model)
        self.governed = self._governed(make_world, {int(p): k for k, row in enumerate(configurations) for p in row})
        self.rows = {
            i: self._slices(flatten_model(make_world(**{n: float(v[i]) for n, v in self.values.items()}).compiled[0]))
            for i in range(self.n_objects)
        }
        self.cumulative = self.base.cumulative.copy()  # rewritten per role draw

    def _governed(self, make_world, object_of: dict[int, int]) -> dict[int, int]:
        """node index -> the world object it belongs to, for every node some parameter governs."""
        nodes, columns = self.model.nodes, {n.column: i for i, n in enumerate(self.model.nodes)}
        m = self.model.n_features
        out: dict[int, int] = {}
        for name in self.values:
            for i in governed_nodes(make_world(**{name: 0.0}), make_world(**{name: 1.0})):
                node = nodes[i]
                owners = {object_of[node.column - m]} if node.column - m in object_of else self._read_objects(i, columns, object_of, m)
                if len(owners) != 1:
                    raise DomainError(
                        f"objects.{name}",
                        "nodes that belong to one object (its feature, or reading one object's features)",
                        f"{node.name} reads objects {sorted(owners)}",
                    )
                out[i] = owners.pop()
        return out

    def _read_objects(self, i: int, columns: dict[int, int], object_of: dict[int, int], m: int) -> set[int]:
        """The objects whose features (slice t or t+1) node i reads, directly or through auxiliary nodes."""
        found, stack, seen = set(), [i], set()
        while stack:
            for column in self.model.nodes[stack.pop()].parents.tolist():
                feature = column if column < m else column - m if column < 2 * m else None
                if feature in object_of:
                    found.add(object_of[feature])
                parent = columns.get(column)
                if parent is not None and self.model.nodes[parent].auxiliary and parent not in seen:
                    seen.add(parent)
                    stack.append(parent)
        return found

    def _slices(self, flat) -> dict[int, np.ndarray]:
        """The governed nodes' sampling rows in ``flat`` (same support windows as the canonical world's)."""
        if not (np.array_equal(flat.meta[:, Meta.WIDTH], self.base.meta[:, Meta.WIDTH]) and np.array_equal(flat.first, self.base.first)):
            raise DomainError("objects", "values that keep every CPD's support (strictly between 0 and 1)", "a narrower support")
        return {i: flat.cumulative[self._range(i)].copy() for i in self.governed}

    def _range(self, i: int) -> slice:
        meta = self.base.meta
        end = int(meta[i + 1, Meta.CUMULATIVE_START]) if i + 1 < len(meta) else len(self.base.cumulative)
        return slice(int(meta[i, Meta.CUMULATIVE_START]), end)

    def arrays(self, order: np.ndarray) -> tuple:
        """The sampler's arrays (:attr:`fmdp.compile.jit.FlatModel.arrays`) when observed object i is the world's ``order[i]``."""
        observed = np.empty(self.n_objects, dtype=np.int64)
        observed[np.asarray(order)] = np.arange(self.n_objects)
        for i, w in self.governed.items():
            self.cumulative[self._range(i)] = self.rows[int(observed[w])][i]
        b = self.base
        return (b.meta, b.block, b.parents, self.cumulative, b.argmax, b.first)
