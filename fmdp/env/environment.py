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
  environment truncates itself at ``horizon`` steps — the domain's unless given — or never without one);
- ``reset(seed=...)`` seeds its one ``numpy.random.Generator``; ``render_mode="ansi"`` gives
  ``var=state`` text, ``render_mode="rgb_array"`` a picture of the state (one row per feature, its
  name and value beside a swatch: :mod:`fmdp.render.state_picture`; Gymnasium's ``RecordVideo``
  records it); ``render()`` without a mode warns, as Gymnasium's environments do.

``step_log="steps.csv"`` writes every step as a row of a tidy CSV file (:mod:`fmdp.env.steplog`).

Every step is one call of the compiled step (:mod:`fmdp.env.kernel`: sampling, reward, termination,
truncation and the ψ mask together), the call :class:`fmdp.env.vector.FactoredMDPVectorEnv` makes for
N copies — so copy i of a vector environment seeded with ``seed`` is this environment seeded with
``seed + i``.  The single environment's kernel draws with the table-driven sampler (one compiled
function for every domain: a new domain costs no compilation, and a step's time is Python's), the
vector environment's with the domain's generated one; both give the same next states from the same
stream (:mod:`fmdp.compile.codegen`).  Nothing is allocated per step but the returned observation and info; the mask is
computed in the step only for domains whose ψ forbids something, and not at all with
``info_mask=False`` (then :meth:`FactoredMDPEnv.action_mask` computes it when asked).  Initial
states, transitions and role draws come from one xorshift stream seeded from the generator.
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
from fmdp.env.kernel import INVALID_RULES, NO_OBJECTS, Engine, Objects
from fmdp.env.named import ACTIONS, OBSERVATIONS, NamedSpaces, named_spaces
from fmdp.env.steplog import StepLog
from fmdp.env.registration import GENERIC_ID

__all__ = [
    "FactoredMDPEnv",
    "GENERIC_ID",
    "open_model",
    "check_steps",
    "check_options",
    "observation_space",
    "action_index",
    "warn_no_render_mode",
]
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

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        domain: str | Path | StructuredMDP,
        flat: bool = False,
        render_mode: str | None = None,
        invalid_action: str = "noop",
        invalid_penalty: float = -1.0,
        info_mask: bool = True,
        horizon: int | None = None,
        objects: Objects = NO_OBJECTS,
        observation: str | None = None,
        action: str = "index",
        step_log: str | Path | None = None,
        **parameters: Any,
    ) -> None:
        check_options(render_mode, self.metadata["render_modes"], invalid_action, invalid_penalty, horizon)
        self.invalid_action, self.invalid_penalty, self.info_mask = invalid_action, float(invalid_penalty), bool(info_mask)
        self.observation = observation_kind(observation, flat)
        self.mdp, self.named = open_named(domain, self.observation, action, **parameters)
        self.render_mode, self.flat, self.action_kind = render_mode, self.observation == "index", action
        self.observation_space = self.named.observation_space if self.observation == "dict" else observation_space(self.mdp, self.flat)
        self.action_space = self.named.action_space if action == "dict" else spaces.Discrete(len(self.mdp.actions))
        self.horizon = self.mdp.horizon if horizon is None else int(horizon)
        self._engine = Engine(
            self.mdp,
            1,
            self.horizon,
            invalid_action,
            self.invalid_penalty,
            objects,
            want_mask=self.info_mask,
            generated=False,
            flat=self.flat,
        )
        self._copies = self._engine.copies
        self._ones = np.ones(len(self.mdp.actions), dtype=np.int8)
        self._ones.setflags(write=False)
        self._constrained = self._engine.model.rules.constrained
        self._started = False
        self._log = StepLog(step_log, self.mdp) if step_log is not None else None
        self._episode = -1

    # --- the Gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or not self._started:
            self._engine.seed(0, self.np_random)
        self._engine.reset(0)
        self._started = True
        self._episode += 1
        if self._log is not None:
            self._log.flush()
        return self._observation(), self._info()

    def step(self, action):
        if not self._started:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        before = self._engine.obs[0].copy() if self._log is not None else None
        why = None
        if self.action_kind == "dict":
            a, why = self.named.action(action)
            a = len(self.mdp.actions) if a < 0 else a  # no joint action: a forbidden step
        else:
            a = action_index(action, self.action_space, self.mdp.actions)
        if not self._engine.step(a):
            if why is not None:
                raise why
            raise DomainError("action", "an action ψ admits in this state (info['action_mask'])", repr(self.mdp.actions[a]))
        c = self._copies
        info = self._info()
        if c.invalid[0]:
            info["invalid_action"] = True
        if self._log is not None:
            self._log.write(self._episode, c.t[0] - 1, before, a, c.reward[0], c.terminated[0], c.truncated[0], c.invalid[0])
        return self._observation(), float(c.reward[0]), bool(c.terminated[0]), bool(c.truncated[0]), info

    def close(self) -> None:
        if self._log is not None:
            self._log.close()
        super().close()

    @property
    def state(self) -> np.ndarray:
        """The current state's values, in the declaration's order (a copy; for domains with hidden
        roles, in the model's own order, not the observation's)."""
        return self._copies.state[0].copy()

    @state.setter
    def state(self, values) -> None:
        self._copies.state[0] = self.mdp.space.check_values(values)
        self._engine.observe(0)

    @property
    def elapsed_steps(self) -> int:
        """Steps taken in the current episode (forbidden ones included)."""
        return int(self._copies.t[0])

    def action_mask(self) -> np.ndarray:
        """1 for each action ψ admits in the current state (int8, Gymnasium's mask convention)."""
        if not self._constrained:
            return self._ones.copy()
        if not self.info_mask:
            self._engine.mask(0)
        return self._copies.mask[0].copy()

    def action_masks(self) -> np.ndarray:
        """True for each action ψ admits in the current state (the masked-action learners' method)."""
        return self.action_mask().astype(bool)

    def decode(self, observation) -> dict[str, str]:
        """The observation as ``{variable: state name}``."""
        if self.observation == "dict":
            values = self.named.values_of(observation)
        else:
            values = self.mdp.space.decode(int(observation)) if self.flat else np.asarray(observation)
        return self.mdp.space.assignment(values)

    def _observation(self):
        if self.observation == "dict":
            return self.named.observe(self._engine.obs[0])
        return int(self._copies.index[0]) if self.flat else self._engine.obs[0].copy()

    def _info(self) -> dict[str, Any]:
        if not self.info_mask:
            return {}
        return {"action_mask": (self._copies.mask[0] if self._constrained else self._ones).copy()}

    # --- rendering ------------------------------------------------------------------------------------
    def render(self):
        if self.render_mode == "ansi":
            names = self.mdp.space.assignment(self._engine.obs[0])
            return f"t={self.elapsed_steps} " + " ".join(f"{k}={v}" for k, v in names.items()) + "\n"
        if self.render_mode == "rgb_array":
            from fmdp.render.state_picture import state_picture

            return state_picture(self.mdp, self._engine.obs[0], self.mdp.name)
        warn_no_render_mode(f'gymnasium.make("{GENERIC_ID}", domain=..., render_mode="rgb_array")')
        return None


def check_steps(field: str, steps) -> None:
    """A step limit: a whole number >= 1, or None."""
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1):
        raise DomainError(field, "a whole number of steps >= 1, or None for the domain's", repr(steps))


def check_options(render_mode, render_modes, invalid_action, invalid_penalty, horizon) -> None:
    """The constructor options every fmdp environment shares, checked in one line each."""
    check_steps("horizon", horizon)
    if render_mode is not None and render_mode not in render_modes:
        raise DomainError("render_mode", f"one of {render_modes} or None", repr(render_mode))
    if invalid_action not in INVALID_RULES:
        raise DomainError("invalid_action", f"one of {', '.join(map(repr, INVALID_RULES))}", repr(invalid_action))
    if isinstance(invalid_penalty, bool) or not isinstance(invalid_penalty, (int, float)) or not np.isfinite(invalid_penalty):
        raise DomainError("invalid_penalty", "a finite number", repr(invalid_penalty))


def observation_kind(observation: str | None, flat: bool) -> str:
    """``"vector"`` (MultiDiscrete, the default), ``"index"`` (``flat=True``) or ``"dict"``, checked."""
    if observation is None:
        return "index" if flat else "vector"
    if observation not in OBSERVATIONS:
        raise DomainError("observation", f"one of {', '.join(map(repr, OBSERVATIONS))}", repr(observation))
    if flat and observation != "index":
        raise DomainError("flat", "flat=True only with observation='index' (or none)", repr(observation))
    return observation


def open_named(domain, observation: str, action: str, **parameters) -> tuple[StructuredMDP, NamedSpaces]:
    """The model and its named spaces; an RDDL problem named by its spec is imported with its grounding
    (pyRDDLGym's names), which ``action="dict"`` needs."""
    from fmdp.formats.rddl import import_rddl, is_rddl_spec

    if action not in ACTIONS:
        raise DomainError("action", f"one of {', '.join(map(repr, ACTIONS))}", repr(action))
    rddl = isinstance(domain, (str, Path)) and is_rddl_spec(str(domain)) and (observation == "dict" or action == "dict")
    if rddl:
        if parameters:
            raise DomainError("parameters", "no parameter overrides for an RDDL problem", ", ".join(parameters))
        mdp, _, grounding = import_rddl(str(domain))
    else:
        mdp, grounding = open_model(domain, **parameters), None
    if action == "dict" and grounding is None:
        raise DomainError(
            "action",
            "'dict' for an RDDL problem given by its spec (domain='rddl:NAME/INSTANCE' or .rddl files)",
            f"{mdp.name}, whose actions are plain names",
        )
    return mdp, named_spaces(mdp, grounding)


def observation_space(mdp: StructuredMDP, flat: bool) -> spaces.Space:
    """``MultiDiscrete`` over the features' cardinalities, or one ``Discrete`` index (``flat``)."""
    if not flat:
        return spaces.MultiDiscrete(np.array(mdp.space.cards, dtype=np.int64))
    if mdp.space.size > MAX_FLAT_STATES:
        raise DomainError("flat", "a domain of at most 2^62 states for a Discrete observation", f"{mdp.space.size:,} states")
    return spaces.Discrete(int(mdp.space.size))


def action_index(action, space: spaces.Discrete, names) -> int:
    """An action as an index into ``names``, refused in one line when it is not one."""
    if type(action) is int or isinstance(action, np.integer):
        if 0 <= action < space.n:
            return int(action)
    elif space.contains(action):
        return int(action)
    raise DomainError("action", f"an action in 0..{space.n - 1} ({', '.join(names)})", repr(action))


def warn_no_render_mode(example: str) -> None:
    """The warning Gymnasium's own environments give when render() is called without a render mode."""
    gymnasium.logger.warn(
        f"You are calling render method without specifying any render mode. You can specify the render_mode at initialization, e.g. {example}"
    )
