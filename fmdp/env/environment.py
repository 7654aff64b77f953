"""Any declared domain as a Gymnasium environment: ``gymnasium.make("fmdp/FactoredMDP-v0", domain=...)``.

The environment steps the domain's compiled 2-TBNs (eq. 2 sampling), so a TOML domain, a
registered name or a SPUDD file is an environment as soon as it loads:

- observation: the factored state as a ``MultiDiscrete`` over the variables' cardinalities, in
  the declaration's order (``flat=True``: one ``Discrete`` index, :meth:`StateSpace.encode`
  order, for domains of at most 2^62 states); :meth:`FactoredMDPEnv.decode` names the states;
- actions: ``Discrete`` in the declaration's order; ``info["action_mask"]`` marks the actions ψ
  admits in the current state, and stepping one it does not is refused with one located line;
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

__all__ = ["FactoredMDPEnv", "GENERIC_ID", "open_model", "warn_no_render_mode"]

GENERIC_ID = "fmdp/FactoredMDP-v0"
MAX_FLAT_STATES = 2**62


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

    def __init__(self, domain: str | Path | StructuredMDP, flat: bool = False, render_mode: str | None = None, **parameters: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise DomainError("render_mode", f"one of {self.metadata['render_modes']} or None", repr(render_mode))
        self.mdp = open_model(domain, **parameters)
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
        if not self.mdp.is_admissible(self._state, a):
            raise DomainError("action", "an action ψ admits in this state (info['action_mask'])", repr(self.mdp.actions[a]))
        s_next = self.mdp.sample(self._state, a, self.np_random)
        reward = float(self.mdp.reward(self._state, a, s_next))
        self._state, self._t = s_next, self._t + 1
        terminated = bool(self.mdp.is_terminal(s_next))
        truncated = not terminated and self.horizon is not None and self._t >= self.horizon
        return self._observe(s_next), reward, terminated, truncated, self._info()

    def action_mask(self) -> np.ndarray:
        """1 for each action ψ admits in the current state (int8, Gymnasium's mask convention)."""
        states = np.repeat(self._state[None], len(self.mdp.actions), axis=0)
        return self.mdp.admissible_batch(states, np.arange(len(self.mdp.actions))).astype(np.int8)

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


def register_environments(domains: dict[str, Path]) -> None:
    """``fmdp/FactoredMDP-v0`` and one ``fmdp/NAME-v0`` per registered domain (its horizon as max_episode_steps)."""
    import tomllib

    if GENERIC_ID not in gymnasium.registry:
        gymnasium.register(id=GENERIC_ID, entry_point="fmdp.env.environment:FactoredMDPEnv")
    for name, path in domains.items():
        env_id = f"fmdp/{name}-v0"
        if env_id in gymnasium.registry:
            continue
        data = tomllib.loads(path.read_text())
        horizon = data.get("domain", {}).get("horizon")
        horizon = data.get("parameters", {}).get(horizon, horizon) if isinstance(horizon, str) else horizon
        gymnasium.register(id=env_id, entry_point="fmdp.env.environment:FactoredMDPEnv", kwargs={"domain": name},
                           max_episode_steps=horizon if isinstance(horizon, int) else None)
