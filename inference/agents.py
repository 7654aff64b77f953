"""DOS, IF, IFgreedy and plain Q-learning for any world with a deictic option schema (paper §4,
Algorithms 1 and 2; Ravindran, Barto & Mathew 2007).

The agents are compiled loops (numba) made of the library's pieces and nothing of any domain:
the world and the option MDP are sampled from their compiled 2-TBNs (:mod:`fmdp.compile.jit`, the
generated step of :mod:`fmdp.compile.codegen` where it fits), rewards are the declared R(s, a, s'), the
Q update is :func:`fmdp.solve.learning.q_learning`, the option acts through the schema's projection
ρ_J and lift g_s, and the pointers are bound, weighed and identified by the compiled posterior of
:mod:`inference.compiled` — the schema's distinct bindings, its declared confirming events,
eq. 3 or the ratio over each component's J (the option MDP's CPDs, evaluated exactly as
:class:`inference.FactoredPosterior` does), forgetting.

- **DOS** (Algorithm 1): ``nlearn`` episodes of ε-greedy Q-learning in the option MDP, then
  ``episodes`` in the world: project with the current binding, act greedily on the option
  policy, lift, update the weights; no Q update.
- **IF** (Algorithm 2): no learning phase; ``nlearn + episodes`` world episodes, so that its
  episode axis is DOS's (the paper's Figure 2c).  In an instructed episode (probability
  ``instruction_prob``, drawn uniformly) the teacher names every pointer's true object and no
  weights are updated; otherwise the posterior binds.  How long the names hold is
  ``instruction_scope``: ``"episode"`` (the default, Algorithm 2's if/else per episode: the next
  uninstructed episode binds from the weights again, which the instructed episode left as they
  were) or ``"block"`` (they hold for the rest of the role block, an extension).  When the teacher speaks is a schedule: each episode with probability
  ``instruction_prob`` (the paper's), every ``instruction_every``-th episode, or at the first
  transition of an episode that meets ``instruction_at`` (e.g. ``"has=no,has'=yes"``, the pickup;
  the names then hold from the next step).  Two more kinds of instruction (:mod:`inference.instructions`)
  apply to DOS and IF alike: ``salient`` features start Q at their potential (a prior over Q,
  equivalent to potential-based shaping), and ``watch`` periods (``"retriever:has=yes"``) let a
  pointer's weights move only on the transitions that meet its period (outside, it is held at
  its binding for the update, as an instructed pointer is).  Q is learnt on the projected world at a rate set by what is known: nothing
  while an *independent* pointer is unknown, α/2 while a dependent one is (the paper's "half
  the rate until the retriever is identified"), α after.
- **IFgreedy** (paper §5: at regular intervals IF acts greedily on what it knows, with no
  instruction, and spends time identifying the roles): after every ``greedy_every``-th IF episode,
  one *evaluation episode* — IF's current Q played greedily (no learning, no instruction), the
  roles drawn afresh for it and its identification started from the prior (no name, weight or
  identification carried in from IF's episodes), the time it spends identifying inside its
  return.  Its position is therefore no place in IF's role block, and IF's own episodes are the
  same with or without it (its draws come from a generator spawned from the run's, which IF's
  never touch).  Returns in ``greedy_returns`` (steps ``greedy_steps``) at the IF episode numbers
  ``greedy_at``; they are the IFgreedy curve.
- **Q**: plain ε-greedy Q-learning on the world's own flat state, ``nlearn + episodes``
  episodes: the baseline that uses no schema (refused when the world's Q-table would pass
  :data:`MAX_Q_ENTRIES`).

``binder="oracle"`` gives DOS and IF the true binding from the first step of every block (an
upper bound: what perfect identification buys). The truth is the schema's declared ``truth``
per pointer (a configuration label, e.g. ``truth = "adversary{DELAYER}"``).

**Roles.** With ``role_block = k`` the roles are redrawn every k episodes, as in the paper's
game: the pointers' true objects are drawn uniformly (distinct) among the configurations they
share, and the agent sees the world through a relabelling of those objects — object i of the
observation is the world's object ``order[i]`` — which is the world declared with the drawn
truths when the other objects are exchangeable (same dynamics, same initial distribution), as
the game's benign adversaries are.  Without ``role_block`` the declared truth holds throughout
and the run is one block.  The agent knows the block length and resets its weights with it.

Per role block and pointer a run records (``{pointer}_{stat}``, :data:`STATS`): the eq. 3 updates
until identification (one per world step while the pointer is unidentified; -1 if never), what
identified it (0 weights, 1 event, 2 instruction), the object it bound and whether that was the
truth, the weights' own top when the first confirming event came, the truth, the updates after
which the truth's weight (among admissible candidates) stayed at 0.9 or more for good, the
block's updates, the events ``confirm-top`` refused, the updates made when the first instruction
came while it was unidentified (-1 if none: the count *censored at the instruction*), and the
updates through the end of the identifying episode (the updates before that episode plus its
steps, as if the weights were updated to the episode's end: the episode-granularity count; -1 if
never identified by weights or event).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numba
import numpy as np

from fmdp.deixis.schema import DeicticOptionSchema
from fmdp.errors import DomainError
from fmdp.compile.codegen import world_step
from fmdp.compile.specialize import specialized
from fmdp.compile.jit import (
    FastRandom,
    next_uniform,
    sample_initial_state,
    terminal_at,
    flat_episodes,
    flat_model,
    flatten_rewards,
    transition_reward,
)
from fmdp.solve.learning import greedy_in_row, q_learning, row_max
from fmdp.model.mdp import StructuredMDP

from .objects import ObjectParameters
from .unknown import UnknownParameter, parse_unknown, unknown_parameters
from .instructions import Condition, parse_when, period_instructions, q_prior, salient_instructions
from .compiled import (
    CHOSEN,
    IDENTIFIED,
    INSTRUCTED,
    SLOT_END,
    SLOT_START,
    UPDATES,
    CompiledPosterior,
    PosteriorState,
    bind_core,
    identify_core,
    update_core,
    update_core_unknown,
)
from .weights import FactoredPosterior, Identification, Likelihood

__all__ = [
    "AgentConfig",
    "AgentKernels",
    "AGENTS",
    "BINDERS",
    "SCOPES",
    "STATS",
    "MAX_Q_ENTRIES",
    "LATER_FIELDS",
    "run_agent",
    "run_dos",
    "run_if",
    "run_q",
    "relabelling",
    "instruction_event",
    "watch_arrays",
    "check_instructions",
    "TransitionBuffer",
]

#: Per role block and pointer, what a run records (see the module docstring).
STATS = (
    "updates",
    "how",
    "identified",
    "correct",
    "top_at_event",
    "truth",
    "for_good",
    "block_updates",
    "refused",
    "told_after",
    "through_episode",
)
AGENTS = ("dos", "if", "ifgreedy", "q")
BINDERS = ("bayes", "oracle")
SCOPES = ("episode", "block")  # how long a teacher's names hold: Algorithm 2's episode, or the rest of the role block
INSTRUCTION = 2  # inference.Cause.INSTRUCTION
GOOD = 0.9  # the weight the truth must keep, until the weights stop, for the "for good" count
MAX_Q_ENTRIES = 2**26  # states × actions of the plain Q baseline's table (256 MiB of float32)


@dataclass(frozen=True)
class AgentConfig:
    """Every setting of the agents (the paper's where it gives them; our defaults otherwise)."""

    episodes: int = 2000  # world episodes after DOS's learning phase (IF and Q run nlearn + episodes)
    nlearn: int = 60_000  # DOS's learning phase in the option MDP
    alpha: float = 0.2  # the paper's
    epsilon: float = 0.1
    instruction_prob: float = 0.1
    instruction_scope: str = "episode"  # IF: the names hold for their episode (Algorithm 2) or the rest of the role block
    greedy_every: int = 20  # IFgreedy: an evaluation episode after every k-th IF episode (4,000 in an 80,000-episode run)
    identify: str = "confirm-top"  # confirm-top (the weights nominate, the event confirms) | knowledge | threshold | none
    likelihood: str = "projected"  # projected | ratio
    forgetting: float = 0.0
    nu: float = 0.01
    threshold: float = 0.9
    step_limit: int = 1000  # truncation of every episode (bootstrapped, not terminal)
    role_block: int | None = None  # redraw the roles every k episodes (None: the declared truth throughout)
    binder: str = "bayes"  # bayes | oracle
    instruction_every: int | None = None  # IF: instruct every k-th episode (a fixed schedule, in place of the uniform draws)
    instruction_at: str | None = None  # IF: instruct at an event, e.g. "has=no,has'=yes" (the pickup), in place of the uniform draws
    salient: str | None = None  # DOS, IF: salient features as a prior over Q, e.g. "held=yes;has=yes:+1" (inference.instructions)
    watch: str | None = (
        None  # DOS, IF: period instructions, e.g. "retriever:has=yes" (its weights move only while the agent has the diamond)
    )
    unknown: str | None = None  # option-MDP parameters integrated out per candidate, e.g. "OPTION_CHASE,OPTION_HOLD" (inference.unknown)

    def __post_init__(self) -> None:
        modes = [m.value for m in Identification]  # "none": the weights never stop (a benchmark's and a tracker's reading)
        checks = [
            ("episodes", self.episodes >= 1, "an integer >= 1"),
            ("nlearn", self.nlearn >= 0, "an integer >= 0"),
            ("alpha", 0 < self.alpha <= 1, "a rate in (0, 1]"),
            ("epsilon", 0 <= self.epsilon <= 1, "a probability in [0, 1]"),
            ("instruction_prob", 0 <= self.instruction_prob <= 1, "a probability in [0, 1]"),
            ("instruction_scope", self.instruction_scope in SCOPES, f"one of {list(SCOPES)}"),
            ("greedy_every", self.greedy_every >= 1, "an integer >= 1"),
            ("forgetting", 0 <= self.forgetting < 1, "a rate in [0, 1)"),
            ("identify", self.identify in modes, f"one of {modes}"),
            ("likelihood", self.likelihood in [m.value for m in Likelihood], f"one of {[m.value for m in Likelihood]}"),
            ("nu", 0 < self.nu <= 1, "a floor in (0, 1]"),
            ("threshold", 0 < self.threshold <= 1, "a weight in (0, 1]"),
            ("step_limit", self.step_limit >= 1, "an integer >= 1"),
            ("role_block", self.role_block is None or self.role_block >= 1, "None or an integer >= 1"),
            ("binder", self.binder in BINDERS, f"one of {list(BINDERS)}"),
            ("instruction_every", self.instruction_every is None or self.instruction_every >= 1, "None or an integer >= 1"),
            (
                "instruction_at",
                self.instruction_at is None or (isinstance(self.instruction_at, str) and self.instruction_at.strip()),
                "None or a condition FEATURE=STATE[|STATE],... (primed for slice t+1)",
            ),
            (
                "salient",
                self.salient is None or (isinstance(self.salient, str) and self.salient.strip()),
                "None or salient features FEATURE=STATE[|STATE],...[:VALUE];...",
            ),
            ("watch", self.watch is None or (isinstance(self.watch, str) and self.watch.strip()), "None or periods POINTER:CONDITION;..."),
            (
                "unknown",
                self.unknown is None or (isinstance(self.unknown, str) and self.unknown.strip()),
                "None or world parameters NAME[,NAME...]",
            ),
        ]
        for name, ok, expected in checks:
            if not ok:
                raise DomainError(name, expected, repr(getattr(self, name)))
        if self.instruction_every is not None and self.instruction_at is not None:
            raise DomainError("instruction_every", "one instruction schedule (instruction_every or instruction_at)", "both")

    def settings(self) -> dict:
        """The fields as a run's settings (its key and ``settings.json``): the fields added after
        run files existed (:data:`LATER_FIELDS`) only when set, so that earlier run files keep their keys."""
        return {k: v for k, v in asdict(self).items() if not (k in LATER_FIELDS and v is None)}


#: AgentConfig fields recorded in settings only when set (see :meth:`AgentConfig.settings`).
LATER_FIELDS = ("instruction_every", "instruction_at", "salient", "watch", "unknown")


def instruction_event(space, condition: str | None) -> tuple[np.ndarray, np.ndarray]:
    """An instruction event (``"has=no,has'=yes"``: each world feature, primed for slice t+1, in one
    of the ``|``-separated states) as arrays for the compiled loop: per requirement its position in
    the observed transition (slice t, then t+1) and a 0/1 mask over the feature's states. None: no event."""
    if condition is None:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 1), dtype=np.uint8)
    return _requirement_arrays(space, Condition.of(space, parse_when(condition, "instruction_at"), "instruction_at"))


def _requirement_arrays(space, condition: Condition) -> tuple[np.ndarray, np.ndarray]:
    """A condition's requirements as (positions in the observed transition, 0/1 masks over states)."""
    masks = np.zeros((len(condition.requirements), int(space.cards.max())), dtype=np.uint8)
    for r, (_, allowed) in enumerate(condition.requirements):
        masks[r, list(allowed)] = 1
    return np.array([position for position, _ in condition.requirements], dtype=np.int64), masks


def watch_arrays(schema: DeicticOptionSchema, order: np.ndarray, text: str | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Period instructions (``"retriever:has=yes"``) as arrays for the compiled loop: per component
    (``order``: its pointer's schema index) the range of its requirements (2, L), empty for a
    pointer with no period, then the requirements' positions and masks (:func:`instruction_event`)."""
    space = schema.world_space
    spans = np.zeros((2, len(order)), dtype=np.int64)
    positions, masks = [np.zeros(0, dtype=np.int64)], [np.zeros((0, int(space.cards.max())), dtype=np.uint8)]
    count = 0
    for period in period_instructions(text):
        l = int(np.flatnonzero(order == schema.pointer_index(period.pointer))[0])
        if spans[1, l] > spans[0, l]:
            raise DomainError(f"watch.{period.pointer}", "one period per pointer", "two")
        at, mask = _requirement_arrays(space, Condition.of(space, period.during, f"watch.{period.pointer}"))
        spans[:, l] = count, count + len(at)
        positions.append(at)
        masks.append(mask)
        count += len(at)
    return spans, np.concatenate(positions), np.concatenate(masks)


def check_instructions(schema: DeicticOptionSchema, config: AgentConfig) -> None:
    """Refuse, in one located line, an event, a period or a salient feature the schema's world or
    option MDP cannot read (before any run: nothing is compiled)."""
    instruction_event(schema.world_space, config.instruction_at)
    watch_arrays(schema, np.arange(len(schema.pointers)), config.watch)
    for salient in salient_instructions(config.salient):
        salient.condition(schema.option_mdp), salient.value_in(schema.option_mdp)


def relabelling(schema: DeicticOptionSchema, order: np.ndarray) -> np.ndarray:
    """Where each observed world feature is in the world's own state: object i of the observation
    is the world's object ``order[i]``, objects being the configurations the pointers share."""
    configurations = schema.configuration_positions[0]  # (K, slots) world positions of each object's features
    out = np.arange(len(schema.world_space))
    out[configurations.reshape(-1)] = configurations[order].reshape(-1)
    return out


class AgentKernels:
    """A world, its schema and option MDP as flat arrays and compiled steps, built once per process
    and shared by runs (a compiled posterior per reading, cached).  ``make_world(**overrides)``
    reloads the world with other parameters: the readings with unknown parameters need it."""

    def __init__(self, world: StructuredMDP, schema: str | None = None, make_world: Callable[..., StructuredMDP] | None = None) -> None:
        if not world.schemas:
            raise DomainError(f"world {world.name!r}", "a world with a deictic option schema ([[schemas]])", "none")
        name = schema if schema is not None else next(iter(world.schemas))
        if name not in world.schemas:
            raise DomainError("schema", f"one of {', '.join(world.schemas)}", repr(name))
        self.world, self.schema, self.make_world = world, world.schemas[name], make_world
        self.option = self.schema.option_mdp
        if any(len(c.pointers) > 1 for c in self.schema.components):
            raise DomainError(f"schema {name!r}", "weight components of one pointer each (the compiled agents)", "a mutually dependent set")
        self.world_flat, self.option_flat = flat_model(world), flat_model(self.option)
        self.world_step, self.option_step = world_step(self.world_flat), world_step(self.option_flat)
        self.world_episodes, self.option_episodes = flat_episodes(world), flat_episodes(self.option)
        self.world_rewards, self.option_rewards = flatten_rewards(world), flatten_rewards(self.option)
        self.option_strides = np.array(self.option.space.strides, dtype=np.int64)
        self.lift = self.schema.lift_index
        self._posteriors: dict[tuple, CompiledPosterior] = {}
        self._priors: dict[str, np.ndarray] = {}

    @property
    def declared_truth(self) -> np.ndarray:
        """The declared true configuration of each pointer (schema order), -1 where none is declared."""
        return np.array([p.labels.index(p.truth) if p.truth is not None else -1 for p in self.schema.pointers], dtype=np.int64)

    @property
    def truth(self) -> np.ndarray:
        """:attr:`declared_truth`, refused unless every pointer declares one."""
        missing = [p.name for p in self.schema.pointers if p.truth is None]
        if missing:
            raise DomainError(
                f"schema {self.schema.name!r}: pointers {', '.join(missing)}",
                'a declared truth (truth = "LABEL"): the teacher and the scores need it',
                "none",
            )
        return self.declared_truth

    def check_roles(self) -> None:
        """Role redraws relabel objects: every pointer must range over the same configurations."""
        first = self.schema.pointers[0].configurations
        if any(p.configurations != first for p in self.schema.pointers) or len(first) < len(self.schema.pointers):
            raise DomainError(
                f"schema {self.schema.name!r}",
                "pointers that share their configurations (the objects roles are drawn among)",
                "different configurations",
            )

    def check_q(self) -> None:
        """The plain Q baseline tabulates the world's own states: refuse a table past :data:`MAX_Q_ENTRIES`."""
        entries = self.world.space.size * len(self.world.actions)
        if entries > MAX_Q_ENTRIES:
            raise DomainError(
                f"agent q on {self.world.name!r}",
                f"a world Q-table of at most {MAX_Q_ENTRIES:,} entries (states x actions)",
                f"{entries:,}",
            )

    def check_instructions(self, config: AgentConfig) -> None:
        """:func:`check_instructions` on this world's schema."""
        check_instructions(self.schema, config)

    def trigger(self, condition: str | None) -> tuple[np.ndarray, np.ndarray]:
        """:func:`instruction_event` on this world."""
        return instruction_event(self.world.space, condition)

    def new_q(self, salient: str | None = None) -> np.ndarray:
        """The option MDP's Q-table at its start: zeros, or the prior of the salient features (:func:`inference.instructions.q_prior`)."""
        if salient is None:
            return np.zeros((self.option.space.size, len(self.option.actions)), dtype=np.float32)
        if salient not in self._priors:
            self._priors = {salient: q_prior(self.option, salient_instructions(salient))}  # one kept: a table is S x A
        return self._priors[salient].copy()

    def watch(self, compiled: CompiledPosterior, text: str | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`watch_arrays` for ``compiled``'s component order."""
        return watch_arrays(self.schema, compiled.schema.pointer, text)

    def posterior(self, config: AgentConfig) -> CompiledPosterior:
        """The compiled posterior of ``config``'s reading."""
        key = (config.nu, config.threshold, config.identify, config.likelihood, config.forgetting, config.unknown)
        if key not in self._posteriors:
            posterior = FactoredPosterior(
                self.schema,
                nu=config.nu,
                threshold=config.threshold,
                identification=config.identify,
                likelihood=config.likelihood,
                forgetting=config.forgetting,
            )
            self._posteriors[key] = CompiledPosterior(posterior, self.unknown(config.unknown))
        return self._posteriors[key]

    def unknown(self, text: str | None) -> tuple[UnknownParameter, ...]:
        """:func:`inference.unknown.unknown_parameters` of ``text`` on this world (refused without ``make_world``)."""
        names = parse_unknown(text)
        if names and self.make_world is None:
            raise DomainError("unknown", "agent kernels built with make_world (the option MDP is reloaded at 0 and 1)", "none")
        return unknown_parameters(self.make_world, self.schema.name, names) if names else ()

    def ranks(self, compiled: CompiledPosterior) -> np.ndarray:
        """Per component: 0 for an independent pointer (no learning while it is unknown), 1 for a dependent one (α/2)."""
        return np.array([0 if not self.schema.components[l].depends_on else 1 for l in range(compiled.schema.n_pointers)], dtype=np.int64)


# --- compiled loops ---------------------------------------------------------------------------------
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _epsilon_greedy(q, s, epsilon, rng_state):  # pragma: no cover - compiled
    """ε-greedy on row s of Q (in place: no row view)."""
    if next_uniform(rng_state) < epsilon:
        return int(next_uniform(rng_state) * q.shape[1])
    return greedy_in_row(q, s, next_uniform(rng_state))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _index(x, start, strides):  # pragma: no cover - compiled
    i = 0
    for j in range(len(strides)):
        i += x[start + j] * strides[j]
    return i


def _q_episodes(step):
    """The compiled Q-learning loop of :func:`_q_episodes_loop` for a model's ``step`` (cached on disk: :mod:`fmdp.compile.specialize`)."""
    return specialized(_q_episodes_loop, step=step)


def _q_episodes_loop(
    n_episodes, q, alpha, gamma, epsilon, step_limit, rng_state, strides, n_columns, model, episodes, rewards, lift, returns, steps
):  # pragma: no cover
    """ε-greedy Q-learning episodes on a model's own flat state (DOS's learning phase; the Q baseline); a
    template of :func:`_q_episodes`, which binds ``step``."""
    meta, block, parents, cumulative, argmax, first = model
    scope_start, scope, stride, table_start, table, applies = rewards
    m = len(strides)
    x = np.zeros(n_columns, dtype=np.int64)
    for e in range(n_episodes):
        sample_initial_state(x, rng_state, episodes[0], episodes[1], episodes[2], episodes[3], episodes[4])
        s = _index(x, 0, strides)
        total = 0.0
        limit = 0 if terminal_at(x, 0, episodes[5], episodes[6], episodes[7], episodes[8]) else step_limit  # over before it starts
        t = 0
        while t < limit:
            a = _epsilon_greedy(q, s, epsilon, rng_state)
            step(x, lift[a], rng_state, meta, block, parents, cumulative, argmax, first)  # noqa: F821 - bound by specialized
            r = transition_reward(x, lift[a], scope_start, scope, stride, table_start, table, applies)
            s_next = _index(x, m, strides)
            done = terminal_at(x, m, episodes[5], episodes[6], episodes[7], episodes[8])
            q[s, a] = q_learning(q[s, a], r, 0.0 if done else gamma, row_max(q, s_next), alpha)
            total += r
            t += 1
            for j in range(m):
                x[j] = x[m + j]
            s = s_next
            if done:
                break
        returns[e] = total
        steps[e] = t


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
    truth's weight, among the admissible candidates, last rose to ``GOOD`` (-1 while it is below)."""
    for l in range(len(truth)):  # the update kept the admissible candidates' mass: work[1, l]
        if not updated >> l & 1 or truth[l] < 0:  # -1: no declared truth to follow
            continue
        w = 0.0 if excluded[l, truth[l]] else np.exp(log_w[l, truth[l]] - work[1, l])
        if w < GOOD:
            for_good[l] = -1
        elif for_good[l] < 0:
            for_good[l] = status[UPDATES, l]


def _world_episode(step, evidence_o, evidence_r, unknown: bool = False):
    """The compiled world episode of :func:`_world_episode_loop` for a world's ``step`` and a schema's two
    candidates kernels, with :func:`update_core_unknown` as its posterior update when some parameter
    is unknown (else :func:`update_core`): one compiled loop per domain and reading, kept in numba's
    disk cache (:mod:`fmdp.compile.specialize`)."""
    return specialized(
        _world_episode_loop, step=step, evidence_o=evidence_o, evidence_r=evidence_r, update=update_core_unknown if unknown else update_core
    )


def _world_episode_loop(
    trigger_at,
    trigger_mask,
    event_instruct,
    watch_span,
    watch_at,
    watch_mask,
    kept,
    kept_actions,
    kept_count,
    q,
    world_at,
    truth,
    acted,
    for_good,
    ranks,
    lift,
    learn,
    schedule,
    greedy,
    alpha,
    gamma,
    epsilon,
    step_limit,
    rng_state,
    option_strides,
    mw,
    world_columns,
    world_model,
    world_episodes,
    world_rewards,
    post,
    schema,
    settings,
    stats,
):  # pragma: no cover
    """One world episode of the deictic agent (mw world features); a template of :func:`_world_episode`, which binds
    ``step``, ``update``, ``evidence_o`` and ``evidence_r``. ``stats`` gets (return, steps).

    Each step: the posterior binds (``acted``), the agent acts on the projected option state and
    lifts its action, the world steps, the posterior updates and identifies from the transition
    while some pointer is unknown (the compiled posterior's cores, its arrays unpacked once), and
    Q learns at the rate the identification allows (``ranks``: 0 stops learning, 1 halves it).
    """
    meta, block, parents, cumulative, argmax, first = world_model
    scope_start, scope, stride, table_start, table, applies = world_rewards
    log_w, status, excluded, work, values, xo, xr, grid, scratch = post
    comp, bg, slot_option, config_world = schema.comp, schema.bg, schema.slot_option, schema.config_world
    conflict, events, event_mask, option_action_of = schema.conflict, schema.events, schema.event_mask, schema.option_action_of
    o, reference, log_unknown, theta = schema.option, schema.reference, schema.log_unknown, schema.theta
    groups_o, meta_o, bases_o, parents_o, argmax_o, log_o = o.groups, o.meta, o.bases, o.parents, o.argmax, o.log_prob
    unknown = (log_unknown, theta, grid, scratch)
    mo = len(xo) - meta_o.shape[0]
    threshold = settings.threshold
    n_pointers = len(acted)
    xw = np.zeros(world_columns, dtype=np.int64)
    sample_initial_state(xw, rng_state, world_episodes[0], world_episodes[1], world_episodes[2], world_episodes[3], world_episodes[4])
    total = 0.0
    steps = 0
    told = 0.0  # the teacher spoke at an event of this episode
    watching = False  # some pointer has a period
    for l in range(n_pointers):
        if watch_span[1, l] > watch_span[0, l]:
            watching = True
    keeping = kept.shape[0] > 0
    limit = 0 if terminal_at(xw, 0, world_episodes[5], world_episodes[6], world_episodes[7], world_episodes[8]) else step_limit
    for t in range(limit):  # an episode that starts in a terminal state is over before it starts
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
        a = greedy_in_row(q, s, next_uniform(rng_state)) if greedy else _epsilon_greedy(q, s, epsilon, rng_state)
        w = lift[a]
        step(xw, w, rng_state, meta, block, parents, cumulative, argmax, first)  # noqa: F821 - bound by specialized
        reward = transition_reward(xw, w, scope_start, scope, stride, table_start, table, applies)
        done = terminal_at(xw, mw, world_episodes[5], world_episodes[6], world_episodes[7], world_episodes[8])
        if (
            keeping and kept_count[0] < kept.shape[0] and _all_instructed(status)
        ):  # a transition whose roles the teacher named: kept for estimation
            for j in range(2 * mw):
                kept[kept_count[0], j] = xw[j]
            kept_actions[kept_count[0]] = w
            kept_count[0] += 1
        if weighing:
            held = 0  # pointers outside their period: held at their binding for this update
            for l in range(n_pointers if watching else 0):
                if (
                    watch_span[1, l] > watch_span[0, l]
                    and status[INSTRUCTED, l] < 0
                    and not _meets(xw, mw, world_at, watch_at, watch_mask, watch_span[0, l], watch_span[1, l])
                ):
                    status[INSTRUCTED, l] = status[CHOSEN, l]
                    held |= 1 << l
            updated = update(  # noqa: F821 - bound by specialized
                evidence_o,  # noqa: F821
                evidence_r,  # noqa: F821
                xw,
                world_at,
                option_action_of[w],
                log_w,
                status,
                excluded,
                work,
                values,
                xo,
                xr,
                unknown,
                comp,
                bg,
                slot_option,
                config_world,
                groups_o,
                meta_o,
                bases_o,
                parents_o,
                argmax_o,
                log_o,
                reference,
                settings,
            )
            for l in range(n_pointers if held else 0):
                if held >> l & 1:
                    status[INSTRUCTED, l] = -1
            identify_core(
                xw, mw, world_at, log_w, status, excluded, xo, comp, slot_option, config_world, conflict, events, event_mask, mo, threshold
            )
            _track_truth(log_w, status, excluded, work, truth, for_good, updated)
        if learn:
            rate = alpha
            if schedule:  # nothing while an independent pointer is unknown, α/2 while a dependent one is
                for l in range(n_pointers):
                    if status[IDENTIFIED, l] < 0 and status[INSTRUCTED, l] < 0:
                        rate = 0.0 if ranks[l] == 0 else alpha / 2
                        break
            if rate > 0.0:
                s_next = _option_index(xw, mw, world_at, acted, comp, bg, slot_option, config_world, option_strides)
                q[s, a] = q_learning(q[s, a], reward, 0.0 if done else gamma, row_max(q, s_next), rate)
        total += reward
        steps += 1
        if event_instruct and status[INSTRUCTED, 0] < 0 and _event_at(xw, mw, world_at, trigger_at, trigger_mask):
            for l in range(n_pointers):  # the teacher names every pointer after this transition (instruction_scope)
                status[INSTRUCTED, l] = truth[l]
            told = 1.0
        for j in range(mw):
            xw[j] = xw[mw + j]
        if done:
            break
    stats[0] = total
    stats[1] = steps
    stats[2] = told


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _all_instructed(status):  # pragma: no cover - compiled
    for l in range(status.shape[1]):
        if status[INSTRUCTED, l] < 0:
            return False
    return True


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _event_at(xw, mw, world_at, trigger_at, trigger_mask):  # pragma: no cover - compiled
    """Does the observed transition in ``xw`` meet the instruction event (:meth:`AgentKernels.trigger`)? Never if it has none."""
    return len(trigger_at) > 0 and _meets(xw, mw, world_at, trigger_at, trigger_mask, 0, len(trigger_at))


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _meets(xw, mw, world_at, at, mask, start, stop):  # pragma: no cover - compiled
    """Does the observed transition in ``xw`` meet requirements ``start:stop`` (positions ``at``, slice t then t+1; ``mask`` per state)?"""
    for r in range(start, stop):
        p = at[r]
        value = xw[world_at[p]] if p < mw else xw[mw + world_at[p - mw]]
        if mask[r, value] == 0:
            return False
    return True


# --- runs ---------------------------------------------------------------------------------------------
def _draw_roles(kernels: AgentKernels, canonical: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Distinct true objects for the pointers, uniformly, and the relabelling ``order`` that shows
    the world's canonical truths under them (the other objects keep their relative order)."""
    n = len(kernels.schema.pointers[0].configurations)
    drawn = np.array([int(v) for v in rng.choice(n, size=len(canonical), replace=False)], dtype=np.int64)
    order = np.empty(n, dtype=np.int64)
    order[drawn] = canonical
    rest_seen = np.array([i for i in range(n) if i not in set(drawn.tolist())], dtype=np.int64)
    rest_world = np.array([i for i in range(n) if i not in set(canonical.tolist())], dtype=np.int64)
    order[rest_seen] = rest_world
    return drawn, order


class TransitionBuffer:
    """World transitions whose roles the teacher had named (every pointer instructed), in the
    world's own labels, up to ``capacity``, with the objects that played the roles (observed
    labels, which per-object parameters follow): the evidence of :mod:`inference.estimation`."""

    def __init__(self, n_features: int, capacity: int) -> None:
        self.n_features = n_features
        self.rows = np.zeros((capacity, 2 * n_features), dtype=np.int64)  # (s, s') as the loop's work vector holds them
        self.actions = np.zeros(capacity, dtype=np.int64)
        self.counter = np.zeros(1, dtype=np.int64)
        self.roles = np.zeros((capacity, 0), dtype=np.int64)  # per row, each pointer's true object (observed labels, schema order)

    def record_roles(self, start: int, roles: np.ndarray) -> None:
        """The rows from ``start`` on were told under ``roles`` (one object per pointer)."""
        if self.roles.shape[1] != len(roles):
            self.roles = np.full((len(self.rows), len(roles)), -1, dtype=np.int64)
        self.roles[start : self.count] = roles

    @property
    def count(self) -> int:
        return int(self.counter[0])

    def transitions(self, start: int = 0, stop: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(states, actions, next states) of the kept transitions ``start:stop``."""
        rows = self.rows[start : self.count if stop is None else stop]
        return rows[:, : self.n_features], self.actions[start : self.count if stop is None else stop], rows[:, self.n_features :]


def _world_phase(
    kernels: AgentKernels,
    config: AgentConfig,
    episodes: int,
    q: np.ndarray,
    rng: np.random.Generator,
    fast: FastRandom,
    learn: bool,
    schedule: bool,
    instruct: bool,
    evaluation: Evaluation | None = None,
    told: TransitionBuffer | None = None,
    objects: ObjectParameters | None = None,
    prior: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """``episodes`` world episodes of one run: per episode return, steps, instructed; per role
    block and pointer the :data:`STATS` (see the module docstring). A pointer identified before an
    instruction came counts as identified by its cause.  With ``evaluation``, an IFgreedy
    evaluation episode after every ``config.greedy_every``-th episode (:class:`Evaluation`).  With
    ``told``, the transitions whose roles were named go into it, and ``told_count`` records its
    count after each episode.  ``objects``: per-object parameters (the world's tables follow each
    block's role draw); ``prior``: the unknown parameters' prior per component and candidate
    (:attr:`PosteriorState.prior`)."""
    compiled = kernels.posterior(config)
    names = [kernels.schema.pointers[int(i)].name for i in compiled.schema.pointer]
    block_length = config.role_block or episodes
    canonical = (
        kernels.truth if (instruct or config.binder == "oracle" or config.role_block) else kernels.declared_truth
    )  # DOS scores only what it can check
    if config.role_block:
        kernels.check_roles()
    n_blocks = -(-episodes // block_length)
    out = {
        "returns": np.zeros(episodes),
        "steps": np.zeros(episodes, dtype=np.int64),
        "instructed": np.zeros(episodes, dtype=bool),
        "role_block": np.array(block_length),
    }
    for name in names:
        for stat in STATS:
            out[f"{name}_{stat}"] = np.full(n_blocks, -1, dtype=np.int64) if stat != "correct" else np.zeros(n_blocks, dtype=bool)
    stats = np.zeros(3)
    acted = np.zeros(len(names), dtype=np.int64)
    trigger_at, trigger_mask = kernels.trigger(config.instruction_at)
    watch_span, watch_at, watch_mask = kernels.watch(compiled, config.watch)
    for_good = np.full(len(names), -1, dtype=np.int64)
    told_after, through = np.full(len(names), -1, dtype=np.int64), np.full(len(names), -1, dtype=np.int64)
    ranks, lift = kernels.ranks(compiled), kernels.lift
    state = compiled.new_state()
    if prior is not None:
        state.prior[:] = prior
    world_at = truth = None
    world_model = kernels.world_flat.arrays
    block_start = 0
    buffer = told if told is not None else TransitionBuffer(kernels.world_flat.n_features, 0)
    if told is not None:
        out["told_count"] = np.zeros(episodes, dtype=np.int64)
    episode = _world_episode(kernels.world_step, *compiled.schema.kernels, unknown=bool(compiled.schema.n_unknown))
    if evaluation is not None:
        evaluation.prepare(kernels, compiled, config, prior)
    for e in range(episodes):
        b = e // block_length
        if e % block_length == 0:
            if config.role_block:
                drawn, order = _draw_roles(kernels, canonical, rng)
                world_at = relabelling(kernels.schema, order)
            else:
                drawn, world_at, order = (
                    canonical,
                    np.arange(len(kernels.world.space)),
                    np.arange(len(kernels.schema.pointers[0].configurations)),
                )
            if objects is not None:
                world_model = objects.arrays(order)
            if told is not None:
                block_start = told.count
            truth = drawn[compiled.schema.pointer]
            state.reset()
            for_good[:] = -1
            told_after[:] = -1
            through[:] = -1
            if config.binder == "oracle":
                state.instructed[:] = truth
        elif config.instruction_scope == "episode" and config.binder != "oracle":
            state.instructed[:] = -1  # Algorithm 2: an instruction is for its episode
        if config.instruction_every is not None:  # a fixed schedule
            instructed = instruct and (e + 1) % config.instruction_every == 0
        elif config.instruction_at is not None:  # at the event, inside the episode
            instructed = False
        else:  # the paper's: each episode with probability instruction_prob
            instructed = instruct and rng.random() < config.instruction_prob
        if instructed:  # the teacher names every pointer, for this episode or the rest of the block (instruction_scope)
            _first_told(told_after, state)
            state.instructed[:] = truth
        before, known = state.updates.copy(), state.identified >= 0
        episode(
            trigger_at,
            trigger_mask,
            instruct and config.instruction_at is not None,
            watch_span,
            watch_at,
            watch_mask,
            buffer.rows,
            buffer.actions,
            buffer.counter,
            q,
            world_at,
            truth,
            acted,
            for_good,
            ranks,
            lift,
            learn,
            schedule,
            not learn,
            config.alpha,
            kernels.option.discount,
            config.epsilon,
            config.step_limit,
            fast.state,
            kernels.option_strides,
            kernels.world_flat.n_features,
            kernels.world_flat.n_columns,
            world_model,
            kernels.world_episodes.arrays,
            kernels.world_rewards.arrays,
            state.arrays,
            compiled.schema.arrays,
            compiled.settings,
            stats,
        )
        out["returns"][e], out["steps"][e] = stats[0], int(stats[1])
        out["instructed"][e] = instructed or stats[2] > 0
        if stats[2] > 0:  # told at an event inside the episode: no update came after it
            _first_told(told_after, state)
        found = (state.identified >= 0) & ~known
        through[found] = before[found] + int(stats[1])
        if told is not None:
            out["told_count"][e] = told.count
            told.record_roles(block_start, drawn)
        if (e + 1) % block_length == 0 or e + 1 == episodes:
            _record_block(out, b, names, state, truth, for_good, told_after, through)
        if evaluation is not None and (e + 1) % config.greedy_every == 0:
            evaluation.play(kernels, compiled, episode, q, config, canonical, objects, e + 1)
    if evaluation is not None:
        out.update(evaluation.take())
    return out


class Evaluation:
    """IFgreedy's evaluation episodes (module docstring): IF's Q played greedily, uninstructed and
    unlearning, on roles drawn for the episode, its identification started from the prior.  Its
    own generator (spawned from the run's, so that IF's draws are the same with or without it) and
    its own posterior state; ``offset`` places a later phase's episodes on the run's axis."""

    def __init__(self, rng: np.random.Generator, n_pointers: int) -> None:
        self.rng = rng.spawn(1)[0]
        self.n_pointers = n_pointers
        self.fast = FastRandom(self.rng)
        self.offset = 0
        self.returns: list[float] = []
        self.steps: list[int] = []
        self.at: list[int] = []
        self.updates: list[np.ndarray] = []  # per episode, each pointer's eq. 3 updates (schema order)
        self.told: list[bool] = []

    def prepare(self, kernels: AgentKernels, compiled: CompiledPosterior, config: AgentConfig, prior: np.ndarray | None) -> None:
        """A phase's posterior state (its prior, reset before each episode) and the arrays its episodes share."""
        self.state = compiled.new_state()
        if prior is not None:
            self.state.prior[:] = prior
        self.watch = kernels.watch(compiled, config.watch)
        self.trigger = kernels.trigger(None)
        self.ranks = kernels.ranks(compiled)
        self.none = TransitionBuffer(kernels.world_flat.n_features, 0)

    def play(
        self,
        kernels: AgentKernels,
        compiled: CompiledPosterior,
        episode,
        q: np.ndarray,
        config: AgentConfig,
        canonical: np.ndarray,
        objects: ObjectParameters | None,
        after: int,
    ) -> None:
        n = len(kernels.schema.pointers[0].configurations)
        if config.role_block:
            drawn, order = _draw_roles(kernels, canonical, self.rng)
            world_at = relabelling(kernels.schema, order)
        else:
            drawn, order, world_at = canonical, np.arange(n), np.arange(len(kernels.world.space))
        world_model = objects.arrays(order) if objects is not None else kernels.world_flat.arrays
        truth = drawn[compiled.schema.pointer]
        state, none, m, stats = self.state, self.none, len(truth), np.zeros(3)
        state.reset()  # from the prior: nothing carried in
        if config.binder == "oracle":
            state.instructed[:] = truth
        episode(
            *self.trigger,
            False,
            *self.watch,
            none.rows,
            none.actions,
            none.counter,
            q,
            world_at,
            truth,
            np.zeros(m, dtype=np.int64),
            np.full(m, -1, dtype=np.int64),
            self.ranks,
            kernels.lift,
            False,
            True,
            True,
            config.alpha,
            kernels.option.discount,
            config.epsilon,
            config.step_limit,
            self.fast.state,
            kernels.option_strides,
            kernels.world_flat.n_features,
            kernels.world_flat.n_columns,
            world_model,
            kernels.world_episodes.arrays,
            kernels.world_rewards.arrays,
            state.arrays,
            compiled.schema.arrays,
            compiled.settings,
            stats,
        )
        self.returns.append(float(stats[0]))
        self.steps.append(int(stats[1]))
        self.at.append(self.offset + after)
        self.updates.append(state.updates.copy())
        self.told.append(bool(stats[2] > 0))

    def take(self) -> dict[str, np.ndarray]:
        """The episodes played so far, as run arrays (and none kept: a later phase adds its own)."""
        out = {
            "greedy_returns": np.array(self.returns),
            "greedy_steps": np.array(self.steps, dtype=np.int64),
            "greedy_at": np.array(self.at, dtype=np.int64),
            "greedy_updates": np.array(self.updates, dtype=np.int64).reshape(-1, self.n_pointers),
            "greedy_told": np.array(self.told, dtype=bool),
        }
        self.returns, self.steps, self.at, self.updates, self.told = [], [], [], [], []
        return out


def _first_told(told_after: np.ndarray, state: PosteriorState) -> None:
    """The updates made when the teacher first spoke, for the pointers still unidentified and untold."""
    first = (told_after < 0) & (state.identified < 0)
    told_after[first] = state.updates[first]


def _record_block(
    out: dict,
    b: int,
    names: list[str],
    state: PosteriorState,
    truth: np.ndarray,
    for_good: np.ndarray,
    told_after: np.ndarray,
    through: np.ndarray,
) -> None:
    """A block's figures: an identification made by the weights or an event counts as itself, even
    after an instruction whose episode had ended (``instruction_scope="episode"``); a pointer never
    so identified but named by the teacher counts as instructed."""
    for l, name in enumerate(names):
        found = state.identified[l] >= 0
        told = (state.instructed[l] >= 0 or told_after[l] >= 0) and not found
        out[f"{name}_updates"][b] = state.identified_after[l] if found else -1
        out[f"{name}_how"][b] = state.cause[l] if found else (INSTRUCTION if told else -1)
        out[f"{name}_identified"][b] = state.identified[l] if found else (truth[l] if told else -1)
        out[f"{name}_correct"][b] = (state.identified[l] == truth[l]) if found else told
        out[f"{name}_told_after"][b] = told_after[l]
        out[f"{name}_through_episode"][b] = through[l]
        out[f"{name}_top_at_event"][b] = state.top_at_event[l]
        out[f"{name}_truth"][b] = truth[l]
        out[f"{name}_for_good"][b] = for_good[l]
        out[f"{name}_block_updates"][b] = state.updates[l]
        out[f"{name}_refused"][b] = state.refused[l]


def _learn(step, model_arrays, episodes_arrays, rewards_arrays, strides, n_columns, n_episodes, q, gamma, lift, config, fast):
    """``n_episodes`` of ε-greedy Q-learning on a model's own state (returns and steps per episode)."""
    returns, steps = np.zeros(n_episodes), np.zeros(n_episodes, dtype=np.int64)
    _q_episodes(step)(
        n_episodes,
        q,
        config.alpha,
        gamma,
        config.epsilon,
        config.step_limit,
        fast.state,
        strides,
        n_columns,
        model_arrays,
        episodes_arrays,
        rewards_arrays,
        lift,
        returns,
        steps,
    )
    return returns, steps


def run_dos(
    kernels: AgentKernels, config: AgentConfig, seed: int, q: np.ndarray | None = None, objects: ObjectParameters | None = None
) -> dict[str, np.ndarray]:
    """Algorithm 1: the learning phase in the option MDP, then the world without Q updates.
    ``q``: the option Q-table to start from (updated in place; default :meth:`AgentKernels.new_q`);
    ``objects``: per-object parameters of the world (:class:`inference.objects.ObjectParameters`)."""
    rng = np.random.default_rng(seed)
    fast = FastRandom(rng)
    q = kernels.new_q(config.salient) if q is None else _checked_q(kernels, q)
    identity = np.arange(len(kernels.option.actions), dtype=np.int64)
    learning, _ = _learn(
        kernels.option_step,
        kernels.option_flat.arrays,
        kernels.option_episodes.arrays,
        kernels.option_rewards.arrays,
        kernels.option_strides,
        kernels.option_flat.n_columns,
        config.nlearn,
        q,
        kernels.option.discount,
        identity,
        config,
        fast,
    )
    out = _world_phase(kernels, config, config.episodes, q, rng, fast, learn=False, schedule=False, instruct=False, objects=objects)
    out["learning_returns"] = learning
    return out


def run_if(
    kernels: AgentKernels, config: AgentConfig, seed: int, q: np.ndarray | None = None, objects: ObjectParameters | None = None
) -> dict[str, np.ndarray]:
    """Algorithm 2 over ``nlearn + episodes`` episodes (DOS's axis), with IFgreedy's evaluation episodes (:class:`Evaluation`).
    ``q``: the option Q-table to start from (updated in place; default :meth:`AgentKernels.new_q`);
    ``objects``: per-object parameters of the world (:class:`inference.objects.ObjectParameters`)."""
    rng = np.random.default_rng(seed)
    fast = FastRandom(rng)
    q = kernels.new_q(config.salient) if q is None else _checked_q(kernels, q)
    return _world_phase(
        kernels,
        config,
        config.nlearn + config.episodes,
        q,
        rng,
        fast,
        learn=True,
        schedule=True,
        instruct=True,
        evaluation=Evaluation(rng, len(kernels.schema.pointers)),
        objects=objects,
    )


def _checked_q(kernels: AgentKernels, q: np.ndarray) -> np.ndarray:
    shape = (kernels.option.space.size, len(kernels.option.actions))
    if not isinstance(q, np.ndarray) or q.shape != shape or q.dtype != np.float32 or not q.flags.c_contiguous:
        found = f"{q.dtype} {q.shape}" if isinstance(q, np.ndarray) else type(q).__name__
        raise DomainError("q", f"a C-contiguous float32 array of shape {shape} (option states x actions)", found)
    return q


def run_q(kernels: AgentKernels, config: AgentConfig, seed: int) -> dict[str, np.ndarray]:
    """Plain ε-greedy Q-learning on the world's own state over ``nlearn + episodes`` episodes (no schema, no roles)."""
    world = kernels.world
    kernels.check_q()
    rng = np.random.default_rng(seed)
    fast = FastRandom(rng)
    q = np.zeros((world.space.size, len(world.actions)), dtype=np.float32)
    strides = np.array(world.space.strides, dtype=np.int64)
    identity = np.arange(len(world.actions), dtype=np.int64)
    returns, steps = _learn(
        kernels.world_step,
        kernels.world_flat.arrays,
        kernels.world_episodes.arrays,
        kernels.world_rewards.arrays,
        strides,
        kernels.world_flat.n_columns,
        config.nlearn + config.episodes,
        q,
        world.discount,
        identity,
        config,
        fast,
    )
    return {"returns": returns, "steps": steps}


def run_agent(agent: str, kernels: AgentKernels, config: AgentConfig, seed: int) -> dict[str, np.ndarray]:
    """One seeded run of ``agent`` (dos, if — whose runs hold the IFgreedy episodes — or q)."""
    runs = {"dos": run_dos, "if": run_if, "ifgreedy": run_if, "q": run_q}
    if agent not in runs:
        raise DomainError("agent", f"one of {', '.join(AGENTS)}", repr(agent))
    return runs[agent](kernels, config, seed)
