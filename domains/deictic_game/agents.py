"""DOS, IF and IFgreedy in the deictic game (paper §4, Algorithms 1 and 2; DESIGN §6).

The agent loops are compiled (numba) and made of the library's pieces: the world is sampled
from its compiled 2-TBN (:mod:`fmdp.jit`), rewards are the declared R(s, a, s'), the Q update is
:func:`fmdp.learning.q_learning`, and the weight update is eq. 3 with P^l_O evaluated on the
option MDP's compiled tables over each component's features J (the CPDs of ``dx, dy`` for the
delayer, of ``rx, ry`` for the retriever — as :mod:`fmdp.dependencies` found them).

- **DOS** (Algorithm 1): ``NLEARN`` episodes of ε-greedy Q-learning in the option MDP, then the
  game world: project with the current binding, act greedily on the option policy, lift, update
  the weights; no Q update.
- **IF** (Algorithm 2): no learning phase. In an instructed episode (probability
  ``instruction_prob``, drawn uniformly) the teacher names the delayer and the retriever, the
  projection uses them and no weights are updated; otherwise the weights identify them. Q is
  learnt on the projected game world: not at all before the delayer is identified, at α/2 until
  the retriever is, at α after.
- **IFgreedy**: every ``greedy_every``-th IF episode acts greedily with no instruction and no
  learning (its weights still identify the roles); its returns are the IFgreedy curve.

Identification (DESIGN §5): a pointer is identified when its weight reaches ``threshold`` or by
domain knowledge — the one adversary on the agent's cell when it is caught is the delayer, the
one on its cell when the diamond is taken is the retriever (which overrides a binding the
weights chose). An identified pointer keeps its binding, and its weights stop (unless
``keep_updating``), until the roles are redrawn (every ``ROLE_BLOCK`` episodes; the agent knows
the block length, as the paper's agent does). An instruction identifies both for the rest of its
block. The number of eq. 3 updates before identification is counted per block.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np

import fmdp
from fmdp.jit import (FastRandom, _next_uniform, _reset, _step_rng, _terminal, flat_episodes, flat_model,
                      flatten_rewards, projected_probability, transition_reward)
from fmdp.learning import greedy_action, q_learning

from .env import role_permutation

__all__ = ["AgentConfig", "GameKernels", "run_dos", "run_if"]

DELAYER, RETRIEVER = 0, 1


@dataclass(frozen=True)
class AgentConfig:
    """Every setting of the agents, with the defaults of DESIGN §5–6."""

    episodes: int = 2000  # game-world episodes per run
    nlearn: int = 60_000  # DOS's learning phase in the option MDP
    alpha: float = 0.2
    epsilon: float = 0.1
    instruction_prob: float = 0.1
    greedy_every: int = 10  # IFgreedy: every k-th IF episode
    keep_updating: bool = False  # go on updating a pointer's weights once its weight reached the threshold
    nu: float | None = None  # default: the world's NU
    threshold: float | None = None  # default: the world's IDENTIFY_AT

    def __post_init__(self) -> None:
        checks = [("episodes", self.episodes >= 1), ("nlearn", self.nlearn >= 0), ("alpha", 0 < self.alpha <= 1),
                  ("epsilon", 0 <= self.epsilon <= 1), ("instruction_prob", 0 <= self.instruction_prob <= 1),
                  ("greedy_every", self.greedy_every >= 1)]
        for name, ok in checks:
            if not ok:
                raise fmdp.DomainError(name, "a value in its range (see AgentConfig)", repr(getattr(self, name)))


class GameKernels:
    """The world, the option MDP and their flat arrays, built once per process and shared by runs."""

    def __init__(self, world_parameters: dict | None = None) -> None:
        self.world = fmdp.make("deictic_game", **{**(world_parameters or {}), "DELAYER": 1, "RETRIEVER": 2})
        schema = self.world.schemas["fetch"]
        self.option = schema.option_mdp
        self.n_adversaries = int(self.world.parameters["N_ADVERSARIES"])
        self.step_limit = int(self.world.parameters["STEP_LIMIT"])
        self.role_block = int(self.world.parameters["ROLE_BLOCK"])
        self.gamma = float(self.world.discount)
        self.nu = float(self.world.parameters["NU"])
        self.threshold = float(self.world.parameters["IDENTIFY_AT"])
        self.world_flat, self.option_flat = flat_model(self.world), flat_model(self.option)
        self.world_episodes, self.option_episodes = flat_episodes(self.world), flat_episodes(self.option)
        self.world_rewards, self.option_rewards = flatten_rewards(self.world), flatten_rewards(self.option)
        delayer, retriever = schema.components
        model = self.option.compiled[0]
        self.delayer_mask = self.option_flat.node_mask(model, delayer.features)
        self.retriever_mask = self.option_flat.node_mask(model, retriever.features)
        self.option_strides = np.array(self.option.space.strides, dtype=np.int64)
        if self.option.space.names != ("ax", "ay", "held", "has", "dx", "dy", "rx", "ry"):
            raise fmdp.DomainError("option MDP", "features ax, ay, held, has, dx, dy, rx, ry", str(self.option.space.names))
        if self.world.actions != self.option.actions:
            raise fmdp.DomainError("actions", f"the option MDP's actions {self.option.actions}", str(self.world.actions))

    def new_q(self) -> np.ndarray:
        return np.zeros((self.option.space.size, len(self.option.actions)), dtype=np.float32)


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


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _option_learning(n_episodes, q, alpha, gamma, epsilon, step_limit, rng_state, strides, n_columns, model, episodes, rewards, returns):  # pragma: no cover
    """DOS's learning phase: ε-greedy Q-learning episodes in the option MDP; returns per episode."""
    meta, block, parents, cumulative, argmax, first = model
    scope_start, scope, stride, table_start, table, applies = rewards
    m = len(strides)
    n_uniform = 0
    for i in range(meta.shape[0]):
        n_uniform += 1 - meta[i, 1]
    uniforms = np.empty(n_uniform)
    x = np.zeros(n_columns, dtype=np.int64)
    for e in range(n_episodes):
        _reset(x, rng_state, episodes[0], episodes[1], episodes[2], episodes[3], episodes[4])
        s = _index(x, 0, strides)
        total = 0.0
        for t in range(step_limit):
            a = _epsilon_greedy(q[s], epsilon, rng_state)
            _step_rng(x, a, rng_state, uniforms, meta, block, parents, cumulative, argmax, first)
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


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _project(xw, offset, order, d, r, n_adv, xo, o_offset):  # pragma: no cover - compiled
    """ρ_J: write the option features of the world slice at xw[offset:] into xo[o_offset:]."""
    for j in range(4):  # ax, ay, held, has: the background
        xo[o_offset + j] = xw[offset + j]
    xo[o_offset + 4] = xw[offset + 4 + order[d]]
    xo[o_offset + 5] = xw[offset + 4 + n_adv + order[d]]
    xo[o_offset + 6] = xw[offset + 4 + order[r]]
    xo[o_offset + 7] = xw[offset + 4 + n_adv + order[r]]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _argmax(v):  # pragma: no cover - compiled
    best = 0
    for i in range(1, len(v)):
        if v[i] > v[best]:
            best = i
    return best


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _weights_step(pointer, xw, mw, order, d, r, n_adv, action, xo, mo, mask, option_model, log_w, nu):  # pragma: no cover
    """Eq. 3 for one component: every candidate's P^l_O of the transition in xw, floored, normalised."""
    meta, block, parents, argmax, prob = option_model
    for c in range(n_adv):
        dd = c if pointer == 0 else d
        rr = c if pointer == 1 else r
        _project(xw, 0, order, dd, rr, n_adv, xo, 0)
        _project(xw, mw, order, dd, rr, n_adv, xo, mo)
        p = projected_probability(xo, action, mask, meta, block, parents, argmax, prob)
        log_w[pointer, c] += np.log(max(nu, p))
    top = log_w[pointer].max()
    total = 0.0
    for c in range(n_adv):
        total += np.exp(log_w[pointer, c] - top)
    shift = top + np.log(total)
    for c in range(n_adv):
        log_w[pointer, c] -= shift


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _alone_on_agent(xw, offset, n_adv, order):  # pragma: no cover - compiled
    """The observed adversary alone on the agent's cell in the slice at xw[offset:], or -1."""
    found = -1
    for k in range(n_adv):
        c = order[k]
        if xw[offset + 4 + c] == xw[offset] and xw[offset + 4 + n_adv + c] == xw[offset + 1]:
            if found >= 0:
                return -1
            found = k
    return found


THRESHOLD, KNOWLEDGE, INSTRUCTION = 0, 1, 2  # how a pointer came to be identified


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _identify(p, config, cause, identified, how, confirmed):  # pragma: no cover - compiled
    if identified[p] < 0:
        identified[p] = config
        how[p] = cause
    if cause != THRESHOLD:
        confirmed[p] = config


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _game_episode(q, order, identified, how, confirmed, updates, log_w, learn, schedule, greedy, keep_updating, alpha, gamma, epsilon, nu, threshold,
                  step_limit, rng_state, n_adv, option_strides, mw, world_columns, option_columns, world_model, world_episodes,
                  world_rewards, option_model, delayer_mask, retriever_mask, stats):  # pragma: no cover
    """One game-world episode of the deictic agent (mw world features). ``stats`` gets (return, steps).

    Per pointer p: ``confirmed[p]`` fixes its binding (domain knowledge, instruction), else the
    binding is the argmax of its weights; ``identified[p]`` is set the first time the weight
    reaches the threshold or a confirmation comes, with ``how[p]`` the cause and ``updates[p]``
    counting the eq. 3 updates until then. The weights stop at identification (the paper's
    reading) unless ``keep_updating``; domain knowledge can still correct the binding.
    """
    meta, block, parents, cumulative, argmax, first = world_model
    scope_start, scope, stride, table_start, table, applies = world_rewards
    mo = len(option_strides)
    masks = (delayer_mask, retriever_mask)
    n_uniform = 0
    for i in range(meta.shape[0]):
        n_uniform += 1 - meta[i, 1]
    uniforms = np.empty(n_uniform)
    xw = np.zeros(world_columns, dtype=np.int64)
    xo = np.zeros(option_columns, dtype=np.int64)
    _reset(xw, rng_state, world_episodes[0], world_episodes[1], world_episodes[2], world_episodes[3], world_episodes[4])
    total = 0.0
    steps = 0
    for t in range(step_limit):
        d = confirmed[0] if confirmed[0] >= 0 else _argmax(log_w[0])
        r = confirmed[1] if confirmed[1] >= 0 else _argmax(log_w[1])
        _project(xw, 0, order, d, r, n_adv, xo, 0)
        s = _index(xo, 0, option_strides)
        a = greedy_action(q[s], _next_uniform(rng_state)) if greedy else _epsilon_greedy(q[s], epsilon, rng_state)
        _step_rng(xw, a, rng_state, uniforms, meta, block, parents, cumulative, argmax, first)
        reward = transition_reward(xw, a, scope_start, scope, stride, table_start, table, applies)
        done = _terminal(xw[mw:], world_episodes[5], world_episodes[6], world_episodes[7], world_episodes[8])
        for p in range(2):
            if confirmed[p] < 0 and (keep_updating or identified[p] < 0):
                _weights_step(p, xw, mw, order, d, r, n_adv, a, xo, mo, masks[p], option_model, log_w, nu)
                if identified[p] < 0:
                    updates[p] += 1
                    if np.exp(log_w[p].max()) >= threshold:
                        _identify(p, _argmax(log_w[p]), THRESHOLD, identified, how, confirmed)
        # domain knowledge: the adversary alone on the agent's cell when it is caught / robbed
        if confirmed[0] < 0 and xw[2] == 0 and xw[mw + 2] == 1:
            k = _alone_on_agent(xw, mw, n_adv, order)
            if k >= 0:
                _identify(0, k, KNOWLEDGE, identified, how, confirmed)
        if confirmed[1] < 0 and xw[3] == 1 and xw[mw + 3] == 0:
            k = _alone_on_agent(xw, mw, n_adv, order)
            if k >= 0:
                _identify(1, k, KNOWLEDGE, identified, how, confirmed)
        if learn:
            rate = alpha
            if schedule:
                rate = 0.0 if identified[0] < 0 else (alpha / 2 if identified[1] < 0 else alpha)
            if rate > 0.0:
                _project(xw, mw, order, d, r, n_adv, xo, mo)
                s_next = _index(xo, mo, option_strides)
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
@dataclass
class _Block:
    """Role-block state of a run: roles, weights, identification, counters."""

    order: np.ndarray
    truth: tuple[int, int]
    log_w: np.ndarray
    identified: np.ndarray = field(default_factory=lambda: np.full(2, -1, dtype=np.int64))
    how: np.ndarray = field(default_factory=lambda: np.full(2, -1, dtype=np.int64))
    confirmed: np.ndarray = field(default_factory=lambda: np.full(2, -1, dtype=np.int64))
    updates: np.ndarray = field(default_factory=lambda: np.zeros(2, dtype=np.int64))


def _new_block(kernels: GameKernels, rng: np.random.Generator) -> _Block:
    n = kernels.n_adversaries
    delayer, retriever = (int(v) for v in rng.choice(n, size=2, replace=False))
    return _Block(order=role_permutation(n, delayer, retriever), truth=(delayer, retriever), log_w=np.full((2, n), -np.log(n)))


def _game_phase(kernels: GameKernels, config: AgentConfig, q: np.ndarray, rng: np.random.Generator, fast: FastRandom,
                learn: bool, schedule: bool, instruct: bool, greedy_every: int | None) -> dict[str, np.ndarray]:
    """The game-world episodes of one run.

    Per episode: return, steps, instructed, greedy. Per role block and pointer: the eq. 3 updates
    before identification (-1 if never), whether the identified adversary was the true one, and
    how it was identified (0 weight threshold, 1 domain knowledge, 2 instruction).
    """
    nu = kernels.nu if config.nu is None else config.nu
    threshold = kernels.threshold if config.threshold is None else config.threshold
    n_blocks = -(-config.episodes // kernels.role_block)
    out = {
        "returns": np.zeros(config.episodes), "steps": np.zeros(config.episodes, dtype=np.int64),
        "instructed": np.zeros(config.episodes, dtype=bool), "greedy": np.zeros(config.episodes, dtype=bool),
    }
    for name in ("delayer", "retriever"):
        out[f"{name}_updates"] = np.full(n_blocks, -1, dtype=np.int64)
        out[f"{name}_correct"] = np.zeros(n_blocks, dtype=bool)
        out[f"{name}_how"] = np.full(n_blocks, -1, dtype=np.int64)
    stats = np.zeros(2)
    world_model, option_model = kernels.world_flat.arrays, kernels.option_flat.probability_arrays
    world_episodes = kernels.world_episodes.arrays
    block = None
    for e in range(config.episodes):
        b = e // kernels.role_block
        if e % kernels.role_block == 0:
            block = _new_block(kernels, rng)
        greedy = greedy_every is not None and (e + 1) % greedy_every == 0
        instructed = instruct and not greedy and rng.random() < config.instruction_prob
        if instructed:  # the teacher names both; they hold for the rest of the block
            for p in range(2):
                if block.identified[p] < 0:
                    block.identified[p], block.how[p] = block.truth[p], INSTRUCTION
                block.confirmed[p] = block.truth[p]
        _game_episode(q, block.order, block.identified, block.how, block.confirmed, block.updates, block.log_w,
                      learn and not greedy, schedule, greedy or not learn, config.keep_updating, config.alpha, kernels.gamma, config.epsilon, nu, threshold,
                      kernels.step_limit, fast.state, kernels.n_adversaries, kernels.option_strides, kernels.world_flat.n_features,
                      kernels.world_flat.n_columns, kernels.option_flat.n_columns, world_model, world_episodes,
                      kernels.world_rewards.arrays, option_model, kernels.delayer_mask, kernels.retriever_mask, stats)
        out["returns"][e], out["steps"][e] = stats[0], int(stats[1])
        out["instructed"][e], out["greedy"][e] = instructed, greedy
        for p, name in ((0, "delayer"), (1, "retriever")):
            if block.identified[p] >= 0 and out[f"{name}_how"][b] < 0:
                out[f"{name}_updates"][b] = block.updates[p]
                out[f"{name}_correct"][b] = block.identified[p] == block.truth[p]
                out[f"{name}_how"][b] = block.how[p]
    return out


def run_dos(kernels: GameKernels, config: AgentConfig, seed: int) -> dict[str, np.ndarray]:
    """Algorithm 1: the learning phase in the option MDP, then the game world without Q updates."""
    rng = np.random.default_rng(seed)
    fast = FastRandom(rng)
    q = kernels.new_q()
    learning = np.zeros(config.nlearn)
    _option_learning(config.nlearn, q, config.alpha, kernels.gamma, config.epsilon, kernels.step_limit, fast.state,
                     kernels.option_strides, kernels.option_flat.n_columns, kernels.option_flat.arrays,
                     kernels.option_episodes.arrays, kernels.option_rewards.arrays, learning)
    out = _game_phase(kernels, config, q, rng, fast, learn=False, schedule=False, instruct=False, greedy_every=None)
    out["learning_returns"] = learning
    return out


def run_if(kernels: GameKernels, config: AgentConfig, seed: int) -> dict[str, np.ndarray]:
    """Algorithm 2 with IFgreedy episodes interleaved (``greedy`` marks them)."""
    rng = np.random.default_rng(seed)
    fast = FastRandom(rng)
    return _game_phase(kernels, config, kernels.new_q(), rng, fast, learn=True, schedule=True, instruct=True, greedy_every=config.greedy_every)
