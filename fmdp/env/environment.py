"""Any declared domain as a Gymnasium environment: ``gymnasium.make("fmdp/FactoredMDP-v0", domain=...)``.

The environment steps the domain's compiled 2-TBNs (eq. 2 sampling), so a TOML domain, a
registered name or a SPUDD file is an environment as soon as it loads:

- observation: the factored state as a ``MultiDiscrete`` over the variables' cardinalities, in
  the declaration's order (``flat=True``: one ``Discrete`` index, :meth:`StateSpace.encode`
  order, for domains of at most 2^62 states); :meth:`FactoredMDPEnv.decode` names the states;
- actions: ``Discrete`` in the declaration's order. The actions ψ admits in the current state are
  ``info["action_mask"]`` (int8, Gymnasium's convention: ``action_space.sample(mask=...)``) and
  :meth:`FactoredMDPEnv.action_masks` (bool, the convention of masked-action learners such as
  MaskablePPO). What a forbidden action does is ``invalid_action``:

  - ``"noop"`` (the default, so that Gymnasium's checkers and random-action loops run): nothing
    happens — the state stays, the reward is 0, the step counts toward truncation — and
    ``info["invalid_action"]`` is True;
  - ``"penalty"``: the same, with reward ``invalid_penalty`` (default -1.0);
  - ``"raise"``: refused with one line naming the action (the strict reading of ψ);
- reward R(s, a, s'); ``terminated`` when s' is terminal; ``truncated`` at the domain's horizon
  (the per-domain ids ``fmdp/NAME-v0`` carry it as ``max_episode_steps``; made directly, the
  environment truncates itself at ``horizon`` steps, or never without one);
- ``reset(seed=...)`` seeds its one ``numpy.random.Generator``; ``render_mode="ansi"`` gives
  ``var=state`` text; ``render()`` without a mode warns, as Gymnasium's environments do.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from fmdp.errors import DomainError
from fmdp.model.mdp import StructuredMDP
from fmdp.formats.catalog import open_domain
from fmdp.env.registration import GENERIC_ID

__all__ = ["FactoredMDPEnv", "GENERIC_ID", "open_model", "warn_no_render_mode"]
MAX_FLAT_STATES = 2**62
INVALID_ACTIONS = ("noop", "penalty", "raise")


def open_model(domain: str | Path | StructuredMDP, **parameters: Any) -> StructuredMDP:
    """A model from a StructuredMDP, a domain file (TOML or SPUDD) or a registered name."""
    if isinstance(domain, StructuredMDP):
        if parameters:
            raise DomainError("parameters", "no parameter overrides with an already loaded model", ", ".join(parameters))
        return domain
    return open_domain(domain, **parameters)


class FactoredMDPEnv(gymnasium.Env):
    """A structured MDP ⟨S, A, ψ, P, R⟩ stepped from its 2-TBNs (module docstring)."""

    metadata = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(self, domain: str | Path | StructuredMDP, flat: bool = False, render_mode: str | None = None,
                 invalid_action: str = "noop", invalid_penalty: float = -1.0, **parameters: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise DomainError("render_mode", f"one of {self.metadata['render_modes']} or None", repr(render_mode))
        if invalid_action not in INVALID_ACTIONS:
            raise DomainError("invalid_action", f"one of {', '.join(map(repr, INVALID_ACTIONS))}", repr(invalid_action))
        if not isinstance(invalid_penalty, (int, float)) or not np.isfinite(invalid_penalty):
            raise DomainError("invalid_penalty", "a finite number", repr(invalid_penalty))
        self.invalid_action, self.invalid_penalty = invalid_action, float(invalid_penalty)
        self.mdp = open_model(domain, **parameters)
        self._constrained = bool(self.mdp.constrained_actions())  # does ψ forbid anything anywhere?
        self.render_mode, self.flat = render_mode, flat
        space = self.mdp.space
        if flat:
            if space.size > MAX_FLAT_STATES:
                raise DomainError("flat", f"a domain of at most 2^62 states for a Discrete observation", f"{space.size:,} states")
            self.observation_space = spaces.Discrete(int(space.size))
        else:
            self.observation_space = spaces.MultiDiscrete(np.array(space.cards, dtype=np.int64))
        self.action_space = spaces.Discrete(len(self.mdp.actions))
        self.horizon = self.mdp.horizon
        self._state: np.ndarray | None = None
        self._t = 0

    # --- the Gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._state = self.mdp.sample_initial(self.np_random)
        self._t = 0
        return self._observe(self._state), self._info()

    def step(self, action):
        if self._state is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        if not self.action_space.contains(action):
            raise DomainError("action", f"an action in 0..{self.action_space.n - 1} ({', '.join(self.mdp.actions)})", repr(action))
        a = int(action)
        if self._constrained and not self.mdp.is_admissible(self._state, a):
            return self._forbidden(a)
        s_next = self.mdp.sample(self._state, a, self.np_random)
        reward = float(self.mdp.reward(self._state, a, s_next))
        self._state = s_next
        terminated = bool(self.mdp.is_terminal(s_next))
        truncated = self._tick() and not terminated
        return self._observe(s_next), reward, terminated, truncated, self._info()

    def _tick(self) -> bool:
        """One more step taken: whether it reaches the horizon (truncation)."""
        self._t += 1
        return self.horizon is not None and self._t >= self.horizon

    def _forbidden(self, a: int):
        """A step with an action ψ forbids here, as ``invalid_action`` says (module docstring)."""
        if self.invalid_action == "raise":
            raise DomainError("action", "an action ψ admits in this state (info['action_mask'])", repr(self.mdp.actions[a]))
        truncated = self._tick()
        reward = self.invalid_penalty if self.invalid_action == "penalty" else 0.0
        return self._observe(self._state), reward, False, truncated, {**self._info(), "invalid_action": True}

    def action_mask(self) -> np.ndarray:
        """1 for each action ψ admits in the current state (int8, Gymnasium's mask convention)."""
        if not self._constrained:
            return np.ones(len(self.mdp.actions), dtype=np.int8)
        states = np.repeat(self._state[None], len(self.mdp.actions), axis=0)
        return self.mdp.admissible_batch(states, np.arange(len(self.mdp.actions))).astype(np.int8)

    def action_masks(self) -> np.ndarray:
        """True for each action ψ admits in the current state (the masked-action learners' method)."""
        return self.action_mask().astype(bool)

    def decode(self, observation) -> dict[str, str]:
        """The observation as ``{variable: state name}``."""
        values = self.mdp.space.decode(int(observation)) if self.flat else np.asarray(observation)
        return self.mdp.space.assignment(values)

    def _observe(self, state: np.ndarray):
        return int(self.mdp.space.encode(state)) if self.flat else state.astype(np.int64)

    def _info(self) -> dict[str, Any]:
        return {"action_mask": self.action_mask()}

    # --- rendering ------------------------------------------------------------------------------------
    def render(self):
        if self.render_mode == "ansi":
            names = self.mdp.space.assignment(self._state)
            return f"t={self._t} " + " ".join(f"{k}={v}" for k, v in names.items()) + "\n"
        warn_no_render_mode(f'gymnasium.make("{GENERIC_ID}", domain=..., render_mode="ansi")')
        return None


def warn_no_render_mode(example: str) -> None:
    """The warning Gymnasium's own environments give when render() is called without a render mode."""
    gymnasium.logger.warn(f"You are calling render method without specifying any render mode. You can specify the render_mode at initialization, e.g. {example}")
