"""N copies of a domain stepped in one compiled call: ``gymnasium.make_vec("fmdp/FactoredMDP-v0",
num_envs=N, domain=..., vectorization_mode="vector_entry_point")`` (and every fmdp id).

A :class:`gymnasium.vector.VectorEnv` whose ``step`` is one call of :mod:`fmdp.env.kernel`'s step
over all copies, with Gymnasium 1.x's next-step autoreset (``metadata["autoreset_mode"]``): the step
after a copy's episode ends resets that copy, ignores its action and returns its first observation
with reward 0 and both flags False.  Seeding follows Gymnasium's vector environments: ``reset(seed=s)``
seeds copy i with ``s + i`` (a list seeds each copy), so copy i is the single
:class:`fmdp.env.environment.FactoredMDPEnv` seeded with ``s + i``, transition for transition.
Copies truncate at the sooner of the domain's horizon (or ``horizon``) and ``max_episode_steps``
(what ``make_vec`` passes from an id's spec): where the single environment's own truncation and
Gymnasium's ``TimeLimit`` wrapper would.
Infos are Gymnasium's vector dictionaries: ``info["action_mask"]`` (N, actions) int8 with
``info["_action_mask"]``, and ``info["invalid_action"]`` where a copy stepped an action ψ forbids.
``reset(options={"reset_mask": mask})`` resets only the copies ``mask`` marks.  ``observation="dict"``
gives a dictionary of arrays, one per named feature (:mod:`fmdp.env.named`); actions stay indices.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from fmdp.errors import DomainError
from fmdp.env.environment import check_options, check_steps, observation_kind, observation_space, open_named
from fmdp.env.kernel import NO_OBJECTS, Engine, Objects
from fmdp.model.mdp import StructuredMDP

__all__ = ["FactoredMDPVectorEnv", "GENERATED_FROM"]

#: From this many copies on, a vector environment steps through the domain's generated many-copy
#: step (compiled once per domain structure, then cached on disk); fewer copies take the
#: table-driven one-copy loop, which costs a new domain no compilation — the same transitions.
GENERATED_FROM = 64


class FactoredMDPVectorEnv(VectorEnv):
    """``num_envs`` copies of a structured MDP in one compiled step (module docstring)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int,
        domain: str | Path | StructuredMDP,
        flat: bool = False,
        invalid_action: str = "noop",
        invalid_penalty: float = -1.0,
        info_mask: bool = True,
        horizon: int | None = None,
        max_episode_steps: int | None = None,
        objects: Objects = NO_OBJECTS,
        render_mode: str | None = None,
        observation: str | None = None,
        **parameters: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise DomainError("num_envs", "a whole number of copies >= 1", repr(num_envs))
        check_options(render_mode, self.metadata["render_modes"], invalid_action, invalid_penalty, horizon)
        check_steps("max_episode_steps", max_episode_steps)
        self.observation = observation_kind(observation, flat)
        self.mdp, self.named = open_named(domain, self.observation, "index", **parameters)
        self.num_envs, self.flat, self.info_mask, self.render_mode = (
            int(num_envs),
            self.observation == "index",
            bool(info_mask),
            render_mode,
        )
        self.invalid_action, self.invalid_penalty = invalid_action, float(invalid_penalty)
        limits = [int(h) for h in (self.mdp.horizon if horizon is None else horizon, max_episode_steps) if h is not None]
        self.horizon = min(limits) if limits else None  # the single environment's own, or the spec's TimeLimit if sooner
        self.single_observation_space = (
            self.named.observation_space if self.observation == "dict" else observation_space(self.mdp, self.flat)
        )
        self.single_action_space = spaces.Discrete(len(self.mdp.actions))
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._engine = Engine(
            self.mdp,
            self.num_envs,
            self.horizon,
            invalid_action,
            self.invalid_penalty,
            objects,
            want_mask=self.info_mask,
            flat=self.flat,
            generated=self.num_envs >= GENERATED_FROM,
        )
        self._copies = self._engine.copies
        self._constrained = self._engine.model.rules.constrained
        self._seeded = False

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        chosen = self._reset_mask(options)
        seeds = self._seeds(seed)
        self._engine.renew_observations()  # the caller keeps the last step's observations
        for i in range(self.num_envs):
            if not chosen[i]:
                self._engine.observe(i)
            else:
                if seeds[i] is not None or not self._seeded:
                    self._engine.seed(i, seeding.np_random(seeds[i])[0])
                self._engine.reset(i)
        self._seeded = True
        return self._observations(), self._infos()

    def step(self, actions):
        actions = self._actions(actions)
        previous = self._engine.renew_observations()  # this step's observations land in a new buffer, handed over whole
        refused = self._engine.step_all(actions)
        if refused >= 0:
            self._engine.restore_observations(previous)
            raise DomainError(
                "actions",
                "actions ψ admits in each copy's state (info['action_mask'])",
                f"{self.mdp.actions[int(actions[refused])]!r} in copy {refused}",
            )
        c = self._copies
        return self._observations(), c.reward.copy(), c.terminated.copy(), c.truncated.copy(), self._infos()

    def action_masks(self) -> np.ndarray:
        """(copies, actions): True where ψ admits the action in the copy's state."""
        if self._constrained and not self.info_mask:
            for i in range(self.num_envs):
                self._engine.mask(i)
        return self._copies.mask.astype(bool)

    # --- arguments and outputs -------------------------------------------------------------------------
    def _seeds(self, seed) -> list[int | None]:
        if seed is None or isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        if isinstance(seed, (list, tuple)) and len(seed) == self.num_envs:
            return list(seed)
        raise DomainError("seed", f"an int, None, or a list of {self.num_envs} seeds", repr(seed))

    def _reset_mask(self, options: dict | None) -> np.ndarray:
        mask = (options or {}).get("reset_mask")
        if mask is None:
            return np.ones(self.num_envs, dtype=bool)
        mask = np.asarray(mask)
        if mask.shape != (self.num_envs,) or mask.dtype != bool:
            raise DomainError("options['reset_mask']", f"a bool array of shape ({self.num_envs},)", f"{mask.dtype} of shape {mask.shape}")
        return mask

    def _actions(self, actions) -> np.ndarray:
        a = np.asarray(actions)
        if a.shape != (self.num_envs,) or not np.issubdtype(a.dtype, np.integer):
            raise DomainError("actions", f"{self.num_envs} integer actions, one per copy", f"{a.dtype} of shape {a.shape}")
        if a.min() < 0 or a.max() >= len(self.mdp.actions):
            bad = int(np.flatnonzero((a < 0) | (a >= len(self.mdp.actions)))[0])
            raise DomainError(
                "actions", f"actions in 0..{len(self.mdp.actions) - 1} ({', '.join(self.mdp.actions)})", f"{a[bad]} in copy {bad}"
            )
        return np.ascontiguousarray(a, dtype=np.int64)

    def _observations(self):
        """The observations just written: the kernel's buffer itself (it writes the next step's into a
        new one), the flat indices copied, or the named arrays."""
        if self.observation == "dict":
            return self.named.observe_batch(self._engine.obs)
        return self._copies.index.copy() if self.flat else self._engine.obs

    def _infos(self) -> dict[str, Any]:
        c, every = self._copies, np.ones(self.num_envs, dtype=bool)
        infos: dict[str, Any] = {}
        if self.info_mask:
            infos["action_mask"], infos["_action_mask"] = c.mask.copy(), every
        if c.invalid.any():
            infos["invalid_action"], infos["_invalid_action"] = c.invalid.copy(), every.copy()
        return infos
