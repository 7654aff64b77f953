"""DOS, IF and IFgreedy in the deictic game (paper §4, Algorithms 1 and 2).

The agent loops are compiled (numba) and made of the library's pieces: the world is sampled
from its compiled 2-TBN (:mod:`fmdp.jit`), rewards are the declared R(s, a, s'), the Q update is
:func:`fmdp.learning.q_learning`, and the pointers are bound, weighed and identified by the
compiled posterior of :mod:`inference.compiled` (the schema's distinct bindings, its declared
confirming events, eq. 3 or the ratio over each component's J, forgetting) — tested equal to
:class:`inference.FactoredPosterior` on the same transitions.

- **DOS** (Algorithm 1): ``NLEARN`` episodes of ε-greedy Q-learning in the option MDP, then
  ``episodes`` in the game world: project with the current binding, act greedily on the option
  policy, lift, update the weights; no Q update.
- **IF** (Algorithm 2): no learning phase; ``nlearn + episodes`` game-world episodes, so that its
  episode axis is DOS's (the paper's Figure 2c).  In an instructed episode (probability
  ``instruction_prob``, drawn uniformly) the teacher names the delayer and the retriever, the
  projection uses them and no weights are updated; otherwise the posterior binds them.  Q is
  learnt on the projected game world: not at all before the delayer is identified, at α/2 until
  the retriever is, at α after.
- **IFgreedy**: every ``greedy_every``-th IF episode acts greedily with no instruction and no
  learning (its weights still identify the roles); its returns are the IFgreedy curve.

Identification follows ``identify`` (knowledge, confirm-top, threshold; see :mod:`inference.weights`).
An identified pointer keeps its binding, and its weights stop (the paper: "once the delayer and
retriever are identified, the learning process resumes"), until the roles are redrawn (every
``ROLE_BLOCK`` episodes; the agent knows the block length, as the paper's agent does); an
instruction identifies both for the rest of its block.  Per role block and pointer a run
records the eq. 3 updates until identification (one per world step while
the pointer is unidentified), what identified it and whether it was the true adversary, the
weights' own top when the first confirming event came, and the updates after which the true
adversary's weight (among the admissible candidates) stayed at 0.9 or more for good — until
the weights stopped (at identification) or the block ended.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

import fmdp
from fmdp.jit import FastRandom, _next_uniform, _reset, _terminal, flat_episodes, flat_model, flatten_rewards, transition_reward, world_step
from fmdp.learning import greedy_action, q_learning
from inference import FactoredPosterior, Identification, Likelihood
from inference.compiled import (CHOSEN, IDENTIFIED, INSTRUCTED, SLOT_END, SLOT_START, UPDATES, CompiledPosterior, PosteriorState, bind_core,
                                identify_core, update_core)

from .env import role_permutation

__all__ = ["AgentConfig", "GameKernels", "run_dos", "run_if", "STATS"]

#: Per role block and pointer, what a run records (see the module docstring).
STATS = ("updates", "how", "identified", "correct", "top_at_event", "truth", "for_good", "block_updates", "refused")
INSTRUCTION = 2  # inference.Cause.INSTRUCTION
GOOD = 0.9  # the weight the true adversary must keep, until the weights stop, for the "for good" count


@dataclass(frozen=True)
class AgentConfig:
    """Every setting of the agents, with fmdp's defaults (REPRODUCTION.md, "Defaults we had to choose")."""

    episodes: int = 2000  # game-world episodes after DOS's learning phase (IF runs nlearn + episodes)
    nlearn: int = 60_000  # DOS's learning phase in the option MDP
    alpha: float = 0.2
    epsilon: float = 0.1
    instruction_prob: float = 0.1
    greedy_every: int = 10  # IFgreedy: every k-th IF episode
    identify: str = "knowledge"  # knowledge | confirm-top | threshold
    likelihood: str = "projected"  # projected | ratio
    forgetting: float = 0.0
    nu: float | None = None  # default: the world's NU
    threshold: float | None = None  # default: the world's IDENTIFY_AT

    def __post_init__(self) -> None:
        modes = [m.value for m in Identification if m is not Identification.NONE]
        checks = [("episodes", self.episodes >= 1, "an integer >= 1"), ("nlearn", self.nlearn >= 0, "an integer >= 0"),
                  ("alpha", 0 < self.alpha <= 1, "a rate in (0, 1]"), ("epsilon", 0 <= self.epsilon <= 1, "a probability in [0, 1]"),
                  ("instruction_prob", 0 <= self.instruction_prob <= 1, "a probability in [0, 1]"),
                  ("greedy_every", self.greedy_every >= 1, "an integer >= 1"), ("forgetting", 0 <= self.forgetting < 1, "a rate in [0, 1)"),
                  ("identify", self.identify in modes, f"one of {modes}"),
                  ("likelihood", self.likelihood in [m.value for m in Likelihood], f"one of {[m.value for m in Likelihood]}")]
        for name, ok, expected in checks:
            if not ok:
                raise fmdp.DomainError(name, expected, repr(getattr(self, name)))


class GameKernels:
    """The world, the option MDP and their flat arrays, built once per process and shared by runs."""

    def __init__(self, world_parameters: dict | None = None) -> None:
        self.world = fmdp.make("deictic_game", **{**(world_parameters or {}), "DELAYER": 1, "RETRIEVER": 2})
        self.schema = self.world.schemas["fetch"]
        self.option = self.schema.option_mdp
        self.n_adversaries = int(self.world.parameters["N_ADVERSARIES"])
        self.step_limit = int(self.world.parameters["STEP_LIMIT"])
        self.role_block = int(self.world.parameters["ROLE_BLOCK"])
        self.gamma = float(self.world.discount)
        self.nu = float(self.world.parameters["NU"])
        self.threshold = float(self.world.parameters["IDENTIFY_AT"])
        self.world_flat, self.option_flat = flat_model(self.world), flat_model(self.option)
        self.world_step, self.option_step = world_step(self.world_flat), world_step(self.option_flat)
        self.world_episodes, self.option_episodes = flat_episodes(self.world), flat_episodes(self.option)
        self.world_rewards, self.option_rewards = flatten_rewards(self.world), flatten_rewards(self.option)
        self.option_strides = np.array(self.option.space.strides, dtype=np.int64)
        names = self.world.space.names
        self._x = np.array([names.index(f"x{k}") for k in range(1, self.n_adversaries + 1)])
        self._y = np.array([names.index(f"y{k}") for k in range(1, self.n_adversaries + 1)])
        if self.world.actions != self.option.actions:
            raise fmdp.DomainError("actions", f"the option MDP's actions {self.option.actions}", str(self.world.actions))
        self._posteriors: dict[tuple, CompiledPosterior] = {}

    def new_q(self) -> np.ndarray:
        return np.zeros((self.option.space.size, len(self.option.actions)), dtype=np.float32)

    def posterior(self, config: AgentConfig) -> CompiledPosterior:
        """The compiled posterior of ``config``'s reading."""
        nu = self.nu if config.nu is None else config.nu
        threshold = self.threshold if config.threshold is None else config.threshold
        key = (nu, threshold, config.identify, config.likelihood, config.forgetting)
        if key not in self._posteriors:
            posterior = FactoredPosterior(self.schema, nu=nu, threshold=threshold, identification=config.identify,
                                          likelihood=config.likelihood, forgetting=config.forgetting)
            self._posteriors[key] = CompiledPosterior(posterior)
        return self._posteriors[key]

    def world_at(self, order: np.ndarray) -> np.ndarray:
        """Where each observed world feature is in the canonical work vector: adversary i of the
        observation is the canonical adversary ``order[i]`` (the environment's relabelling)."""
        out = np.arange(len(self.world.space))
        out[self._x] = self._x[order]
        out[self._y] = self._y[order]
        return out


# --- compiled loops ---------------------------------------------------------------------------------
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _epsilon_greedy(q_s, epsilon, rng_state):  # pragma: no cover - compiled
    if _next_uniform(rng_state) < epsilon:
        return int(_next_uniform(rng_state) * len(q_s))
    return greedy_action(q_s, _next_uniform(rng_state))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _index(x, start, strides):  # pragma: no cover - compiled
    i = 0
    for j in range(len(strides)):
        i += x[start + j] * strides[j]
    return i


@numba.njit(nogil=True, error_model="numpy")  # not cached: specialized to the ``step`` it is given
def _option_learning(step, n_episodes, q, alpha, gamma, epsilon, step_limit, rng_state, strides, n_columns, model, episodes, rewards, returns):  # pragma: no cover
    """DOS's learning phase: ε-greedy Q-learning episodes in the option MDP; returns per episode."""
    meta, block, parents, cumulative, argmax, first = model
    scope_start, scope, stride, table_start, table, applies = rewards
    m = len(strides)
    x = np.zeros(n_columns, dtype=np.int64)
    for e in range(n_episodes):
        _reset(x, rng_state, episodes[0], episodes[1], episodes[2], episodes[3], episodes[4])
        s = _index(x, 0, strides)
        total = 0.0
        for t in range(step_limit):
            a = _epsilon_greedy(q[s], epsilon, rng_state)
            step(x, a, rng_state, meta, block, parents, cumulative, argmax, first)
            r = transition_reward(x, a, scope_start, scope, stride, table_start, table, applies)
            s_next = _index(x, m, strides)
            done = _terminal(x[m:], episodes[5], episodes[6], episodes[7], episodes[8])
            q[s, a] = q_learning(q[s, a], r, 0.0 if done else gamma, q[s_next].max(), alpha)
            total += r
            for j in range(m):
                x[j] = x[m + j]
            s = s_next
            if done:
                break
        returns[e] = total


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _option_index(xw, offset, world_at, binding, comp, bg, slot_option, config_world, strides):  # pragma: no cover - compiled
    """The option state (flat index) that the world slice at ``xw[offset:]`` projects under ``binding`` (ρ_J)."""
    i = 0
    for b in range(bg.shape[1]):
        i += xw[offset + world_at[bg[1, b]]] * strides[bg[0, b]]
    for l in range(len(binding)):
        start = comp[SLOT_START, l]
        for s in range(start, comp[SLOT_END, l]):
            i += xw[offset + world_at[config_world[l, binding[l], s - start]]] * strides[slot_option[s]]
    return i


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _track_truth(log_w, status, excluded, work, truth, for_good, updated):  # pragma: no cover - compiled
    """After an update of the components in the bit mask ``updated``: the updates after which each
    true adversary's weight, among the admissible candidates, last rose to ``GOOD`` (-1 while it
    is below)."""
    for l in range(len(truth)):  # the update kept the admissible candidates' mass: work[1, l]
        if not updated >> l & 1:
            continue
        w = 0.0 if excluded[l, truth[l]] else np.exp(log_w[l, truth[l]] - work[1, l])
        if w < GOOD:
            for_good[l] = -1
        elif for_good[l] < 0:
            for_good[l] = status[UPDATES, l]


@numba.njit(nogil=True, error_model="numpy")  # not cached: specialized to the ``step`` it is given
def _game_episode(step, q, world_at, truth, acted, for_good, learn, schedule, greedy, alpha, gamma, epsilon, step_limit, rng_state, option_strides,
                  mw, world_columns, world_model, world_episodes, world_rewards, post, schema, settings, stats):  # pragma: no cover
    """One game-world episode of the deictic agent (mw world features). ``stats`` gets (return, steps).

    Each step: the posterior binds (``acted``), the agent acts on the projected option state,
    the world steps, the posterior updates and identifies from the transition while some pointer
    is unknown (the compiled posterior's cores, its arrays unpacked once), and Q learns at the
    rate the identification allows.
    """
    meta, block, parents, cumulative, argmax, first = world_model
    scope_start, scope, stride, table_start, table, applies = world_rewards
    log_w, status, excluded, work, base, xo, xr = post
    (comp, bg, slot_option, config_world, conflict, events, event_mask, option_action_of, nodes_o, nodes_r,
     meta_o, block_o, parents_o, argmax_o, log_o, meta_r, block_r, parents_r, argmax_r, log_r) = schema
    mo = len(xo) - meta_o.shape[0]
    threshold = settings[1]
    n_pointers = len(acted)
    xw = np.zeros(world_columns, dtype=np.int64)
    _reset(xw, rng_state, world_episodes[0], world_episodes[1], world_episodes[2], world_episodes[3], world_episodes[4])
    total = 0.0
    steps = 0
    for t in range(step_limit):
        weighing = False  # some pointer still unknown: the posterior binds and observes
        for l in range(n_pointers):
            if status[INSTRUCTED, l] < 0 and status[IDENTIFIED, l] < 0:
                weighing = True
        if weighing:
            bind_core(log_w, status, excluded, comp, conflict)
            for l in range(n_pointers):
                acted[l] = status[CHOSEN, l]
        else:
            for l in range(n_pointers):
                acted[l] = status[INSTRUCTED, l] if status[INSTRUCTED, l] >= 0 else status[IDENTIFIED, l]
        s = _option_index(xw, 0, world_at, acted, comp, bg, slot_option, config_world, option_strides)
        a = greedy_action(q[s], _next_uniform(rng_state)) if greedy else _epsilon_greedy(q[s], epsilon, rng_state)
        step(xw, a, rng_state, meta, block, parents, cumulative, argmax, first)
        reward = transition_reward(xw, a, scope_start, scope, stride, table_start, table, applies)
        done = _terminal(xw[mw:], world_episodes[5], world_episodes[6], world_episodes[7], world_episodes[8])
        if weighing:
            updated = update_core(xw, mw, world_at, a, log_w, status, excluded, work, base, xo, xr, comp, bg, slot_option, config_world,
                                  option_action_of, nodes_o, nodes_r, meta_o, block_o, parents_o, argmax_o, log_o,
                                  meta_r, block_r, parents_r, argmax_r, log_r, settings)
            identify_core(xw, mw, world_at, log_w, status, excluded, xo, comp, slot_option, config_world, conflict, events, event_mask,
                          mo, threshold)
            _track_truth(log_w, status, excluded, work, truth, for_good, updated)
        if learn:
            rate = alpha
            if schedule:  # nothing before the first pointer (the delayer) is known, α/2 until all are
                for l in range(n_pointers):
                    if status[IDENTIFIED, l] < 0 and status[INSTRUCTED, l] < 0:
                        rate = 0.0 if l == 0 else alpha / 2
                        break
            if rate > 0.0:
                s_next = _option_index(xw, mw, world_at, acted, comp, bg, slot_option, config_world, option_strides)
                q[s, a] = q_learning(q[s, a], reward, 0.0 if done else gamma, q[s_next].max(), rate)
        total += reward
        steps += 1
        for j in range(mw):
            xw[j] = xw[mw + j]
        if done:
            break
    stats[0] = total
    stats[1] = steps


# --- runs ---------------------------------------------------------------------------------------------
def _game_phase(kernels: GameKernels, config: AgentConfig, episodes: int, q: np.ndarray, rng: np.random.Generator, fast: FastRandom,
                learn: bool, schedule: bool, instruct: bool, greedy_every: int | None) -> dict[str, np.ndarray]:
    """``episodes`` game-world episodes of one run.

    Per episode: return, steps, instructed, greedy. Per role block and pointer (``{pointer}_{stat}``
    for the stats of :data:`STATS`): the eq. 3 updates until identification (-1 if never), what
    identified it (0 weights, 1 event, 2 instruction, -1 never), the adversary it bound, whether that was the true
    adversary, the weights' top when the first event came (-1 if none did), the true adversary, the
    updates after which it held weight 0.9 to the end (-1 if it did not), the block's updates,
    and the events confirm-top refused.  (A pointer identified before an instruction came
    counts as identified by its cause; the instruction then binds it, right, for the rest of the block.)
    """
    compiled = kernels.posterior(config)
    names = [kernels.schema.pointers[int(i)].name for i in compiled.schema.pointer]
    n_blocks = -(-episodes // kernels.role_block)
    out = {"returns": np.zeros(episodes), "steps": np.zeros(episodes, dtype=np.int64),
           "instructed": np.zeros(episodes, dtype=bool), "greedy": np.zeros(episodes, dtype=bool), "role_block": np.array(kernels.role_block)}
    for name in names:
        for stat in STATS:
            out[f"{name}_{stat}"] = np.full(n_blocks, -1, dtype=np.int64) if stat != "correct" else np.zeros(n_blocks, dtype=bool)
    stats = np.zeros(2)
    acted = np.zeros(len(names), dtype=np.int64)
    for_good = np.full(len(names), -1, dtype=np.int64)
    state = compiled.new_state()
    world_at = truth = None
    for e in range(episodes):
        b = e // kernels.role_block
        if e % kernels.role_block == 0:
            delayer, retriever = (int(v) for v in rng.choice(kernels.n_adversaries, size=2, replace=False))
            world_at = kernels.world_at(role_permutation(kernels.n_adversaries, delayer, retriever))
            truth = np.array([{"delayer": delayer, "retriever": retriever}[n] for n in names], dtype=np.int64)
            state.reset()
            for_good[:] = -1
        greedy = greedy_every is not None and (e + 1) % greedy_every == 0
        instructed = instruct and not greedy and rng.random() < config.instruction_prob
        if instructed:  # the teacher names both; they hold for the rest of the block
            state.instructed[:] = truth
        _game_episode(kernels.world_step, q, world_at, truth, acted, for_good, learn and not greedy, schedule, greedy or not learn, config.alpha, kernels.gamma,
                      config.epsilon, kernels.step_limit, fast.state, kernels.option_strides, kernels.world_flat.n_features,
                      kernels.world_flat.n_columns, kernels.world_flat.arrays, kernels.world_episodes.arrays, kernels.world_rewards.arrays,
                      state.arrays, compiled.schema.arrays, compiled.settings, stats)
        out["returns"][e], out["steps"][e] = stats[0], int(stats[1])
        out["instructed"][e], out["greedy"][e] = instructed, greedy
        if (e + 1) % kernels.role_block == 0 or e + 1 == episodes:
            _record_block(out, b, names, state, truth, for_good)
    return out


def _record_block(out: dict, b: int, names: list[str], state: PosteriorState, truth: np.ndarray, for_good: np.ndarray) -> None:
    """A block's figures: an identification made before an instruction came counts as itself."""
    for l, name in enumerate(names):
        found = state.identified[l] >= 0
        told = state.instructed[l] >= 0 and not found
        out[f"{name}_updates"][b] = state.identified_after[l] if found else -1
        out[f"{name}_how"][b] = state.cause[l] if found else (INSTRUCTION if told else -1)
        out[f"{name}_identified"][b] = state.identified[l] if found else (state.instructed[l] if told else -1)
        out[f"{name}_correct"][b] = (state.identified[l] if found else state.instructed[l]) == truth[l]
        out[f"{name}_top_at_event"][b] = state.top_at_event[l]
        out[f"{name}_truth"][b] = truth[l]
        out[f"{name}_for_good"][b] = for_good[l]
        out[f"{name}_block_updates"][b] = state.updates[l]
        out[f"{name}_refused"][b] = state.refused[l]


def run_dos(kernels: GameKernels, config: AgentConfig, seed: int) -> dict[str, np.ndarray]:
    """Algorithm 1: the learning phase in the option MDP, then the game world without Q updates."""
    rng = np.random.default_rng(seed)
    fast = FastRandom(rng)
    q = kernels.new_q()
    learning = np.zeros(config.nlearn)
    _option_learning(kernels.option_step, config.nlearn, q, config.alpha, kernels.gamma, config.epsilon, kernels.step_limit, fast.state,
                     kernels.option_strides, kernels.option_flat.n_columns, kernels.option_flat.arrays,
                     kernels.option_episodes.arrays, kernels.option_rewards.arrays, learning)
    out = _game_phase(kernels, config, config.episodes, q, rng, fast, learn=False, schedule=False, instruct=False, greedy_every=None)
    out["learning_returns"] = learning
    return out


def run_if(kernels: GameKernels, config: AgentConfig, seed: int) -> dict[str, np.ndarray]:
    """Algorithm 2 over ``nlearn + episodes`` episodes (DOS's axis), IFgreedy episodes interleaved (``greedy`` marks them)."""
    rng = np.random.default_rng(seed)
    fast = FastRandom(rng)
    return _game_phase(kernels, config, config.nlearn + config.episodes, kernels.new_q(), rng, fast, learn=True, schedule=True,
                       instruct=True, greedy_every=config.greedy_every)
