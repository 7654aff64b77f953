"""Monte-Carlo returns of a policy through the environment: ``fmdp simulate``.

Episodes run through :class:`fmdp.env.vector.FactoredMDPVectorEnv`, up to 4,096 at once; episode
k is the single environment seeded with ``seed + k`` whatever the batch size, so the same seed gives
the same returns.  An episode's return is Σ_t γ^t r_t over its steps until it terminates, or for
``steps`` steps: the domain's horizon (the policy's, when it was solved for another), or, when
discounted without a horizon, until γ^t falls below 1e-6 (what is left is at most 1e-6 · max|R| /
(1 − γ)).  The agents:

- a :class:`fmdp.solve.policy.Policy` (``fmdp solve --policy``): its action for the step and state;
- ``"random"``: uniform over the actions ψ admits (the random policy ``fmdp solve`` evaluates);
- ``"noop"``: always the action named ``noop``.

The mean return comes with a 95% Student-t interval over the episodes, to be read against V*(s0).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import stats

from fmdp.errors import DomainError
from fmdp.env.steplog import StepLog
from fmdp.env.vector import FactoredMDPVectorEnv
from fmdp.model.mdp import StructuredMDP
from fmdp.solve.policy import Policy

__all__ = ["Returns", "simulate", "AGENTS", "BATCH"]

AGENTS = ("random", "noop")
BATCH = 4096
TAIL = 1e-6  # discounted without a horizon: stop when γ^t falls below this


@dataclass(frozen=True)
class Returns:
    """The discounted return of each episode, and their mean with its 95% interval."""

    returns: np.ndarray
    steps: int
    discount: float

    @property
    def mean(self) -> float:
        return float(self.returns.mean())

    @property
    def interval(self) -> tuple[float, float]:
        """The 95% Student-t interval of the mean (the mean itself for one episode)."""
        n = len(self.returns)
        if n < 2:
            return self.mean, self.mean
        half = float(stats.t.ppf(0.975, n - 1) * self.returns.std(ddof=1) / math.sqrt(n))
        return self.mean - half, self.mean + half


def episode_steps(mdp: StructuredMDP, horizon: int | None, discount: float) -> int:
    """How many steps an episode runs (module docstring)."""
    if horizon is not None:
        return int(horizon)
    if discount < 1:
        return max(1, math.ceil(math.log(TAIL) / math.log(discount))) if discount > 0 else 1
    raise DomainError(f"simulate {mdp.name}", "a horizon, or a discount below 1", f"discount {discount} and no horizon")


def _chooser(mdp: StructuredMDP, agent: Policy | str, rng: np.random.Generator) -> Callable[[np.ndarray, np.ndarray, int], np.ndarray]:
    """(observations, masks, t) -> actions."""
    if isinstance(agent, Policy):
        agent.matches(mdp)
        return lambda obs, masks, t: agent.act(obs, t).astype(np.int64)
    if agent == "noop":
        noop = mdp.action_index("noop") if "noop" in mdp.actions else None
        if noop is None:
            raise DomainError("--agent", f"an agent this domain has ({mdp.name} has no action named 'noop')", "'noop'")
        return lambda obs, masks, t: np.full(len(obs), noop, dtype=np.int64)
    if agent == "random":

        def uniform_admitted(obs, masks, t):
            counts = masks.sum(axis=1)
            pick = (rng.random(len(masks)) * counts).astype(np.int64)  # the pick-th admitted action
            return np.argmax(np.cumsum(masks, axis=1) > pick[:, None], axis=1).astype(np.int64)

        return uniform_admitted
    raise DomainError("--agent", f"one of {', '.join(AGENTS)}, or a policy file", repr(agent))


def simulate(
    mdp: StructuredMDP,
    agent: Policy | str,
    episodes: int,
    seed: int = 0,
    steps: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    log: StepLog | None = None,
) -> Returns:
    """``episodes`` returns of ``agent`` on ``mdp`` (module docstring); ``progress(done, total)`` after
    each batch; ``log``: every step's row (:mod:`fmdp.env.steplog`), flushed after each batch."""
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise DomainError("--episodes", "a whole number of episodes >= 1", repr(episodes))
    policy = agent if isinstance(agent, Policy) else None
    discount = policy.discount if policy is not None else float(mdp.discount)
    horizon = policy.horizon if policy is not None else mdp.horizon
    steps = episode_steps(mdp, horizon, discount) if steps is None else int(steps)
    choose = _chooser(mdp, agent, np.random.default_rng(seed))
    returns = np.zeros(episodes)
    for start in range(0, episodes, BATCH):
        n = min(BATCH, episodes - start)
        env = FactoredMDPVectorEnv(n, mdp, flat=policy is not None, horizon=steps)
        obs, info = env.reset(seed=seed + start)
        alive, total, weight = np.ones(n, dtype=bool), np.zeros(n), 1.0
        for t in range(steps):
            actions = choose(obs, info["action_mask"], t)
            before = (mdp.space.decode(obs) if policy is not None else obs) if log is not None else None
            obs, reward, terminated, truncated, info = env.step(actions)
            if log is not None:
                rows = np.flatnonzero(alive)
                invalid = info.get("invalid_action", np.zeros(n, dtype=bool))
                log.write(start + rows, t, before[rows], actions[rows], reward[rows], terminated[rows], truncated[rows], invalid[rows])
            total += np.where(alive, weight * reward, 0.0)
            alive &= ~(terminated | truncated)
            weight *= discount
            if not alive.any():
                break
        returns[start : start + n] = total
        if log is not None:
            log.flush()
        if progress is not None:
            progress(start + n, episodes)
    return Returns(returns, steps, discount)
