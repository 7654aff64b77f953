"""The factored posterior as compiled (numba) steps over flat arrays, for agents and long batches.

:class:`~inference.weights.FactoredPosterior` is the reference: readable numpy, every schema.
This module runs the same three steps — bind, update, identify (its module docstring) — for
schemas whose weight components are single pointers (independent and dependent ones; the
deictic game, pursuit), evaluating every candidate's log P^l_O of a component in one call of a
*candidates kernel* on the option MDP's compiled tables (and the reference model's, for the
ratio): the component's nodes as one group of :func:`fmdp.compile.jit.candidates_log_probability`,
generated as straight-line code per model by :func:`fmdp.compile.codegen.candidates_kernel` (the
table-driven kernel past its size limit).  Both are tested equal to ``FactoredPosterior.update``.

Arrays are in *component order* (dependencies first): row l is the pointer of component l.
The world transition is read from a work vector ``xw`` (slice t at ``xw[:M]``, slice t+1 at
``xw[M:2M]``) through a position map ``world_at`` (world feature k is at ``xw[world_at[k]]``),
which lets an agent read relabelled observations without copying them.

For speed the state and the schema are a few packed arrays, and a loop that steps the posterior
unpacks them once and calls the cores :func:`bind_core`, :func:`update_core` and
:func:`identify_core` (as :func:`_scan` and the agents do): every array taken out of a tuple
inside a loop costs a reference count per step.  :func:`bind` and
:meth:`CompiledPosterior.observe` wrap the cores for one call.  Per component, the nodes that do
not read the candidate's slots are evaluated once per step, not once per candidate.
:func:`update_core` takes its two candidates kernels as arguments: the agents' loops bind the
schema's generated ones (:attr:`CompiledSchema.kernels`, through :mod:`fmdp.compile.specialize`,
which keeps each such loop in numba's disk cache), :func:`_scan` and :meth:`CompiledPosterior.observe`
the table-driven one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from fmdp.deixis.schema import DeicticOptionSchema
from fmdp.compile.codegen import candidates_kernel
from fmdp.compile.jit import candidates_log_probability, flat_model, no_candidates

from .readings import Cause, Conditioning, Identification, Likelihood
from .subproblem import PosteriorSettings, Subproblem
from .unknown import NODES, UnknownParameter, quadrature, uniform_prior


__all__ = [
    "CompiledPosterior",
    "CompiledSchema",
    "SchemaArrays",
    "CandidateTables",
    "UpdateSettings",
    "PosteriorState",
    "bind",
    "bind_core",
    "update_core",
    "update_core_unknown",
    "identify_core",
    "THRESHOLD",
    "KNOWLEDGE",
    "CONFIRM_TOP",
    "NEVER",
]

#: Identification codes of the compiled steps (per pointer: a pointer with no event uses THRESHOLD).
THRESHOLD, KNOWLEDGE, CONFIRM_TOP, NEVER = 0, 1, 2, 3
_MODES = {Identification.THRESHOLD: THRESHOLD, Identification.KNOWLEDGE: KNOWLEDGE, Identification.CONFIRM_TOP: CONFIRM_TOP}

#: Rows of the schema's per-component table ``comp`` (L columns).
N_CONF, MODE, SLOT_START, SLOT_END, REQ_START, REQ_END, SAME_START, SAME_END = range(8)
#: Rows of the state's ``status`` table (L columns).
IDENTIFIED, CAUSE, INSTRUCTED, UPDATES, IDENTIFIED_AFTER, TOP_AT_EVENT, REFUSED, CHOSEN, PINNED = range(9)


class UpdateSettings(NamedTuple):
    """The posterior's readings as the compiled steps take them (numba passes a NamedTuple like a
    tuple, with attribute access)."""

    nu: float  # eq. 3's floor ν
    threshold: float  # the weight that identifies under the threshold rule
    forgetting: float  # the weights' forgetting factor
    keep_updating: bool  # an identified pointer's weights keep updating
    ratio: bool  # the likelihood is the ratio to the reference model
    model: bool  # some option parameter is unknown (:mod:`inference.unknown`)


class CandidateTables(NamedTuple):
    """What a candidates kernel reads of one model: the node groups of the schema's components,
    then the flat model's tables (:class:`fmdp.compile.jit.FlatModel`)."""

    groups: tuple  # the kernel's node groups (:func:`_node_groups`)
    meta: np.ndarray
    bases: np.ndarray
    parents: np.ndarray
    argmax: np.ndarray
    log_prob: np.ndarray

    @staticmethod
    def of(groups: tuple, flat) -> CandidateTables:
        return CandidateTables(groups, flat.meta, flat.bases, flat.parents, flat.argmax, flat.log_prob)


class SchemaArrays(NamedTuple):
    """A schema as the compiled steps read it (:class:`CompiledSchema`'s ``arrays``)."""

    comp: np.ndarray  # per component, the rows this module's constants name (N_CONF, MODE, ...)
    bg: np.ndarray  # (2, B): the background's option and world positions
    slot_option: np.ndarray  # the slots' option positions, component after component
    config_world: np.ndarray  # (L, D, S): each configuration's world position per slot
    conflict: np.ndarray  # (L, L, D, D): configurations two components may not both bind
    events: np.ndarray  # the confirming events' requirements, then their equal pairs
    event_mask: np.ndarray
    option_action_of: np.ndarray  # the option action each world action lifts to (-1: none)
    option: CandidateTables  # the option MDP's
    reference: CandidateTables  # the reference model's (the option MDP's when the likelihood is not the ratio)
    log_unknown: np.ndarray  # (P, 2, ·): the option model's log tables with parameter p at 0 and 1
    theta: np.ndarray  # the quadrature nodes of the per-candidate posteriors


@dataclass(frozen=True, eq=False)
class CompiledSchema:
    """A schema's projection, conflicts, events and likelihood tables as packed arrays (component order).

    ``arrays`` is a :class:`SchemaArrays`: ``comp`` holds per component the rows named by this
        module's constants; ``events`` the event requirements ``(position, mask offset, reads only the
        background)`` then the equal pairs ``(a, b, -1)``; ``option.groups`` and ``reference.groups``
        the node groups of the candidates kernels (one per component: the nodes of its log P^l, those
        that do not read the candidate's slots first).  ``kernels`` = the option and reference models'
        generated candidates kernels, for the agents' loops (:func:`fmdp.compile.jit.no_candidates` for
        the reference when the likelihood is not the ratio: never called).

        With P unknown parameters (:mod:`inference.unknown`), ``option.groups`` has after the L components'
        groups, per component l, the group of its features no unknown parameter governs (row
        L + l (P + 1)) and the group of those parameter p governs (row L + l (P + 1) + 1 + p);
        ``log_unknown[p, v]`` is the option model's log table with parameter p at v = 0, 1 (same layout),
        ``theta`` the quadrature nodes of the per-candidate posteriors.
    """

    n_pointers: int
    pointer: np.ndarray  # (L,) schema index of the pointer of component l
    arrays: SchemaArrays
    kernels: tuple
    option_columns: int
    reference_columns: int
    max_slots: int
    max_configurations: int
    n_unknown: int = 0

    @staticmethod
    def build(
        schema: DeicticOptionSchema, identification: Identification, ratio: bool, unknown: tuple[UnknownParameter, ...] = ()
    ) -> CompiledSchema:
        order = [schema.pointer_index(c.pointers[0]) for c in schema.components]
        n = len(order)
        comp = np.zeros((8, n), dtype=np.int64)
        comp[N_CONF] = [len(schema.pointers[i]) for i in order]
        d_max = int(comp[N_CONF].max())
        option, reference = schema.option_mdp, schema.reference if ratio else schema.option_mdp
        flat_o, flat_r = flat_model(option), flat_model(reference)
        mo = len(option.space)
        bg = np.array(
            [[option.space.position(o) for o in schema.background], [schema.world_space.position(w) for w in schema.background.values()]],
            dtype=np.int64,
        ).reshape(2, -1)
        ends = np.cumsum([len(schema.pointers[i].slots) for i in order])
        comp[SLOT_START], comp[SLOT_END] = ends - [len(schema.pointers[i].slots) for i in order], ends
        slot_option = np.concatenate([schema.slot_positions[i] for i in order]).astype(np.int64)
        s_max = int((comp[SLOT_END] - comp[SLOT_START]).max())
        config_world = np.zeros((n, d_max, s_max), dtype=np.int64)
        for l, i in enumerate(order):
            config_world[l, : comp[N_CONF, l], : len(schema.pointers[i].slots)] = schema.configuration_positions[i]
        conflict = np.zeros((n, n, d_max, d_max), dtype=np.uint8)
        for l, i in enumerate(order):
            for k, j in enumerate(order):
                conflict[l, k, : comp[N_CONF, l], : comp[N_CONF, k]] = schema.conflicts(i, j)
        comp[MODE] = [
            NEVER
            if identification is Identification.NONE
            else _MODES[identification]
            if schema.pointers[i].confirm is not None
            else THRESHOLD
            for i in order
        ]
        background = set(bg[0].tolist()) | {p + mo for p in bg[0].tolist()}
        events, event_mask = _event_arrays(schema, order, background, comp)
        slots = [set(schema.slot_positions[i].tolist()) for i in order]
        columns = np.zeros((n, s_max, 2), dtype=np.int64)  # each component's slots: their option columns in slices t and t+1
        for l in range(n):
            slot = slot_option[comp[SLOT_START, l] : comp[SLOT_END, l]]
            columns[l, : len(slot)] = np.stack([slot, slot + mo], axis=1)
        n_slots = comp[SLOT_END] - comp[SLOT_START]
        features = [c.features for c in schema.components]
        groups_r = _node_groups(flat_r, reference.compiled[0], features, slots, mo, columns, n_slots)
        rows = list(range(n))  # the group rows' components
        for l, c in enumerate(schema.components if unknown else ()):  # each component's features split by what governs them
            governed = [frozenset(c.features) & u.governed for u in unknown]  # checked affine by inference.unknown.unknown_parameters
            features += [frozenset(c.features) - frozenset().union(*governed), *governed]
            rows += [l] * (len(unknown) + 1)
        groups_o = _node_groups(flat_o, option.compiled[0], features, [slots[l] for l in rows], mo, columns[rows], n_slots[rows])
        log_unknown = np.zeros((len(unknown), 2, len(flat_o.log_prob)))
        for p, u in enumerate(unknown):
            log_unknown[p] = flat_model(u.at_zero).log_prob, flat_model(u.at_one).log_prob
        arrays = SchemaArrays(
            comp=comp,
            bg=bg,
            slot_option=slot_option,
            config_world=config_world,
            conflict=conflict,
            events=events,
            event_mask=event_mask,
            option_action_of=schema.option_action_of.astype(np.int64),
            option=CandidateTables.of(groups_o, flat_o),
            reference=CandidateTables.of(groups_r, flat_r),
            log_unknown=log_unknown,
            theta=quadrature(NODES)[0],
        )
        kernels = (candidates_kernel(flat_o, groups_o), candidates_kernel(flat_r, groups_r) if ratio else no_candidates)
        return CompiledSchema(
            n, np.array(order, dtype=np.int64), arrays, kernels, flat_o.n_columns, flat_r.n_columns, s_max, d_max, len(unknown)
        )


def _node_groups(flat, model, features: list, slots: list[set[int]], mo: int, columns: np.ndarray, n_slots: np.ndarray) -> tuple:
    """The candidates kernel's groups, one per feature set (a component's, with its candidate's
    ``slots``): the nodes its log P needs (padded), first those that read none of the candidate's
    slots (directly or through auxiliary nodes), then the others, each part in topological order;
    counts (context, nodes, slots); the slots' columns."""
    by_column = {nd.column: k for k, nd in enumerate(model.nodes)}
    rows, counts = [], []
    for l, group in enumerate(features):
        needed = flat.node_list(model, group).tolist()
        reads = {s for s in slots[l]} | {s + mo for s in slots[l]}
        candidate: set[int] = set()
        for k in needed:  # topological order: a node reads the candidate if a parent does
            parents = model.nodes[k].parents.tolist()
            if any(p in reads or (by_column.get(p) in candidate) for p in parents):
                candidate.add(k)
        context = [k for k in needed if k not in candidate]
        rows.append(context + [k for k in needed if k in candidate])
        counts.append((len(context), len(needed), int(n_slots[l])))
    nodes = np.zeros((len(rows), max(1, max(len(r) for r in rows))), dtype=np.int64)
    for l, r in enumerate(rows):
        nodes[l, : len(r)] = r
    return nodes, np.array(counts, dtype=np.int64).reshape(-1, 3), columns


def _event_arrays(
    schema: DeicticOptionSchema, order: list[int], background_positions: set[int], comp: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Every pointer's event (component order) as rows of one table, their ranges into ``comp``."""
    space = schema.option_mdp.space
    m = len(space)
    rows, masks, offset = [], [], 0
    for l, i in enumerate(order):
        when, same = schema.event_requirements(i)
        comp[REQ_START, l] = len(rows)
        for position, allowed in when:
            card = int(space.cards[position % m])
            mask = np.zeros(card, dtype=np.uint8)
            mask[list(allowed)] = 1
            rows.append((position, offset, int(position in background_positions)))
            masks.append(mask)
            offset += card
        comp[REQ_END, l] = comp[SAME_START, l] = len(rows)
        rows.extend((a, b, -1) for a, b in same)
        comp[SAME_END, l] = len(rows)
    events = np.array(rows, dtype=np.int64).reshape(-1, 3) if rows else np.zeros((0, 3), dtype=np.int64)
    return events, np.concatenate(masks) if masks else np.zeros(0, dtype=np.uint8)


class PosteriorState:
    """The mutable state of a compiled posterior (one value of ψ): weights and identification.

    ``arrays`` = (log_w, status, excluded, work, values, xo, xr, grid, scratch): ``status`` holds per component
    the rows named by this module's constants (identified, cause, instructed, updates, ...);
    ``work`` the evidence (row 0) and the admissible log-mass (row 1); ``values`` (the
    candidates' slot values), ``xo`` and ``xr`` are scratch for the likelihoods.  With unknown
    parameters, ``grid[l, c, p]`` is candidate c's posterior over parameter p as quadrature masses
    (summing to 1; :attr:`prior` at each reset) and ``scratch`` holds a step's P(θ = 1), P(θ = 0).
    """

    def __init__(self, compiled: CompiledSchema) -> None:
        n, d_max = compiled.n_pointers, compiled.max_configurations
        self.n_conf = compiled.arrays.comp[N_CONF]
        self.log_w = np.full((n, d_max), -np.inf)
        self.status = np.zeros((9, n), dtype=np.int64)
        self.excluded = np.zeros((n, d_max), dtype=np.uint8)
        self.work = np.zeros((2, max(d_max, n)))
        self.values = np.zeros((d_max, compiled.max_slots, 2), dtype=np.int64)
        self.xo = np.zeros(compiled.option_columns, dtype=np.int64)
        self.xr = np.zeros(compiled.reference_columns, dtype=np.int64)
        self.prior = np.broadcast_to(uniform_prior(), (n, d_max, compiled.n_unknown, NODES)).copy()
        self.grid = self.prior.copy()
        self.scratch = np.zeros((2, d_max))
        self.reset()

    @property
    def arrays(self) -> tuple:
        return (self.log_w, self.status, self.excluded, self.work, self.values, self.xo, self.xr, self.grid, self.scratch)

    def estimates(self) -> np.ndarray:
        """Each candidate's posterior mean of each unknown parameter, (L, C, P): its estimate as if it played the role."""
        return self.grid @ quadrature(NODES)[0]

    def reset(self) -> None:
        """Uniform weights, nothing identified or instructed, no updates; the unknown parameters' posteriors at their prior."""
        self.grid[:] = self.prior
        for l, n in enumerate(self.n_conf):
            self.log_w[l, :] = -np.inf
            self.log_w[l, :n] = -np.log(n)
        self.status[:] = -1
        self.status[[UPDATES, REFUSED, CHOSEN, PINNED]] = 0

    identified = property(lambda self: self.status[IDENTIFIED])
    cause = property(lambda self: self.status[CAUSE])
    instructed = property(lambda self: self.status[INSTRUCTED])
    updates = property(lambda self: self.status[UPDATES])
    identified_after = property(lambda self: self.status[IDENTIFIED_AFTER])
    top_at_event = property(lambda self: self.status[TOP_AT_EVENT])
    refused = property(lambda self: self.status[REFUSED])
    chosen = property(lambda self: self.status[CHOSEN])


# --- the compiled steps ------------------------------------------------------------------------------------
_jit = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")


@_jit
def bind_core(log_w, status, excluded, comp, conflict):  # pragma: no cover - compiled
    """Step 1: pinned pointers (instructed, identified) as they are, then each component its best
    candidate that does not conflict with the pointers bound before it (``excluded[l, c]`` marks
    those that do) into ``status[CHOSEN]``."""
    n = status.shape[1]
    for l in range(n):
        status[PINNED, l] = status[INSTRUCTED, l] if status[INSTRUCTED, l] >= 0 else status[IDENTIFIED, l]
        status[CHOSEN, l] = status[PINNED, l]
    for l in range(n):
        best = -1
        for c in range(comp[N_CONF, l]):
            ex = 0
            for j in range(n):
                if j != l and status[CHOSEN, j] >= 0 and conflict[l, j, c, status[CHOSEN, j]]:
                    ex = 1
                    break
            excluded[l, c] = ex
            if ex == 0 and (best < 0 or log_w[l, c] > log_w[l, best]):
                best = c
        if status[CHOSEN, l] < 0:
            if best < 0:  # every candidate conflicts: drop the constraint
                best = 0
                for c in range(1, comp[N_CONF, l]):
                    if log_w[l, c] > log_w[l, best]:
                        best = c
            status[CHOSEN, l] = best


@_jit
def _fill(xo, xw, mw, mo, world_at, comp, slot_option, config_world, l, c):  # pragma: no cover - compiled
    """Project configuration c of pointer l: its world features (both slices) into its option slots."""
    start = comp[SLOT_START, l]
    for s in range(start, comp[SLOT_END, l]):
        w = world_at[config_world[l, c, s - start]]
        xo[slot_option[s]] = xw[w]
        xo[mo + slot_option[s]] = xw[mw + w]


@_jit
def _fill_binding(xo, xw, mw, mo, world_at, status, comp, bg, slot_option, config_world):  # pragma: no cover - compiled
    """The option transition under the binding ``status[CHOSEN]``: background and every pointer's slots."""
    for b in range(bg.shape[1]):
        xo[bg[0, b]] = xw[world_at[bg[1, b]]]
        xo[mo + bg[0, b]] = xw[mw + world_at[bg[1, b]]]
    for j in range(status.shape[1]):
        _fill(xo, xw, mw, mo, world_at, comp, slot_option, config_world, j, status[CHOSEN, j])


@_jit
def _log_sum(log_w, l, n, excluded, admissible_only):  # pragma: no cover - compiled
    """log Σ_c exp(log_w[l, c]) over row l's n candidates (only the admissible ones if asked)."""
    top = -np.inf
    for c in range(n):
        if (not admissible_only or excluded[l, c] == 0) and log_w[l, c] > top:
            top = log_w[l, c]
    if top == -np.inf:
        return -np.inf
    total = 0.0
    for c in range(n):
        if not admissible_only or excluded[l, c] == 0:
            total += np.exp(log_w[l, c] - top)
    return top + np.log(total)


@_jit
def _weight_step(log_w, l, work, n, excluded, forgetting):  # pragma: no cover - compiled
    """:func:`inference.weights.weight_step` on row l of ``log_w`` (n candidates, the evidence in
    ``work[0]``), in place; the admissible candidates' log-mass (which the step keeps) into ``work[1, l]``."""
    if forgetting > 0.0:
        for c in range(n):
            log_w[l, c] *= 1.0 - forgetting
        shift = _log_sum(log_w, l, n, excluded, False)
        for c in range(n):
            log_w[l, c] -= shift
    any_excluded = False
    top_before = -np.inf
    top_after = -np.inf
    for c in range(n):
        if excluded[l, c]:
            any_excluded = True
            continue
        top_before = max(top_before, log_w[l, c])
        top_after = max(top_after, log_w[l, c] + work[0, c])
    if top_before == -np.inf:
        work[1, l] = -np.inf
        return
    before = 0.0
    after = 0.0
    for c in range(n):
        if excluded[l, c] == 0:
            after += np.exp(log_w[l, c] + work[0, c] - top_after)
            if any_excluded:
                before += np.exp(log_w[l, c] - top_before)
    mass = top_before + np.log(before) if any_excluded else 0.0
    shift = top_after + np.log(after) - mass
    for c in range(n):
        if excluded[l, c] == 0:
            log_w[l, c] += work[0, c] - shift
    work[1, l] = mass


@_jit
def _candidate_values(values, xw, mw, world_at, comp, config_world, l):  # pragma: no cover - compiled
    """Every configuration c of pointer l: its world features' values in slices t and t+1 into ``values[c]``."""
    start = comp[SLOT_START, l]
    for c in range(comp[N_CONF, l]):
        for s in range(start, comp[SLOT_END, l]):
            w = world_at[config_world[l, c, s - start]]
            values[c, s - start, 0] = xw[w]
            values[c, s - start, 1] = xw[mw + w]


def _update_core(marginal: bool):
    """:func:`update_core` (eq. 3 with the option MDP as declared) or, with ``marginal``, :func:`update_core_unknown`
    (its parameters integrated out: :func:`marginal_numerator`): two compiled functions, so that the declared reading's
    loop carries none of the other's code."""

    @numba.njit(nogil=True, error_model="numpy", inline="always")  # not cached: specialized to the kernels it is given
    def update(
        evidence_o,
        evidence_r,
        xw,
        world_at,
        option_action,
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
    ):  # pragma: no cover - compiled
        """Step 2, after :func:`bind_core`: project the world transition in ``xw`` under the binding,
        and update every component that is not frozen (eq. 3 or the ratio, excluded candidates
        held, forgetting), its candidates' log P^l by the kernels ``evidence_o`` (option model) and
        ``evidence_r`` (reference), under ``option_action`` (the option action the world's lifts, -1
        if none: no evidence; ``reference`` = the reference model's groups and arrays); with unknown
        parameters the option model's term is :func:`marginal_numerator`.  Returns a bit per component:
        1 if it was updated.  (Inlined into its callers, whose kernels are then direct calls.)"""
        log_nu = np.log(settings.nu)
        mw = len(world_at)
        mo = len(xo) - meta_o.shape[0]  # columns: 2 M + auxiliary; nodes: M + auxiliary
        _fill_binding(xo, xw, mw, mo, world_at, status, comp, bg, slot_option, config_world)
        oa = option_action
        updated = 0
        for l in range(status.shape[1]):
            if status[INSTRUCTED, l] >= 0 or (status[IDENTIFIED, l] >= 0 and not settings.keep_updating):
                continue
            n = comp[N_CONF, l]
            for c in range(n):
                work[0, c] = 0.0  # a world action no option action lifts to: no evidence
            if oa >= 0:
                _candidate_values(values, xw, mw, world_at, comp, config_world, l)
                if marginal:  # a constant of this compiled function
                    marginal_numerator(
                        l, xo, values, n, oa, log_nu, work, groups_o, meta_o, bases_o, parents_o, argmax_o, log_o, unknown, status.shape[1]
                    )
                else:
                    evidence_o(l, xo, values, n, oa, log_nu, 1.0, work, groups_o, meta_o, bases_o, parents_o, argmax_o, log_o)
                if settings.ratio:  # the reference's log P of the same projections
                    for k in range(2 * mo):
                        xr[k] = xo[k]
                    groups_r, meta_r, bases_r, parents_r, argmax_r, log_r = reference
                    evidence_r(l, xr, values, n, oa, log_nu, -1.0, work, groups_r, meta_r, bases_r, parents_r, argmax_r, log_r)
            _fill(xo, xw, mw, mo, world_at, comp, slot_option, config_world, l, status[CHOSEN, l])
            _weight_step(log_w, l, work, n, excluded, settings.forgetting)
            status[UPDATES, l] += 1
            updated |= 1 << l
        return updated

    return update


update_core = _update_core(False)
update_core_unknown = _update_core(True)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def marginal_numerator(
    l, xo, values, n, oa, log_nu, work, groups_o, meta_o, bases_o, parents_o, argmax_o, log_o, unknown, n_components
):  # pragma: no cover - compiled
    """The numerator with unknown parameters: the features no unknown parameter governs, then each
    parameter's factor integrated over the candidate's posterior (:func:`_marginal_evidence`), floored at ν.
    The table-driven kernel (a global, not the generated one passed in): the loops that call it stay cached on disk."""
    evidence_o = candidates_log_probability
    log_unknown, theta, grid, scratch = unknown
    first = n_components + l * (log_unknown.shape[0] + 1)
    evidence_o(first, xo, values, n, oa, -np.inf, 1.0, work, groups_o, meta_o, bases_o, parents_o, argmax_o, log_o)
    for p in range(log_unknown.shape[0]):
        for v in range(2):
            for c in range(n):
                scratch[v, c] = 0.0
            evidence_o(
                first + 1 + p,
                xo,
                values,
                n,
                oa,
                -np.inf,
                1.0,
                scratch[v:],
                groups_o,
                meta_o,
                bases_o,
                parents_o,
                argmax_o,
                log_unknown[p, v],
            )
        for c in range(n):
            work[0, c] += _marginal_evidence(grid, l, c, p, theta, scratch[1, c], scratch[0, c])
    for c in range(n):
        work[0, c] = max(log_nu, work[0, c])


@_jit
def _marginal_evidence(grid, l, c, p, theta, log_a, log_b):  # pragma: no cover - compiled
    """log E[a θ + b (1 − θ)] under candidate c's posterior over parameter p (quadrature masses
    ``grid[l, c, p]``), which the step then updates by Bayes' rule; ``log_a``, ``log_b``: the
    factor's log P at θ = 1 and 0.  A step no θ explains (both 0) leaves the posterior as it was."""
    top = max(log_a, log_b)
    if top == -np.inf:
        return -np.inf
    a = np.exp(log_a - top)
    b = np.exp(log_b - top)
    mean = 0.0
    for g in range(len(theta)):
        mean += grid[l, c, p, g] * (b + (a - b) * theta[g])
    for g in range(len(theta)):
        grid[l, c, p, g] *= (b + (a - b) * theta[g]) / mean
    return top + np.log(mean)


@_jit
def _event_holds(l, xo, comp, events, event_mask, background_only):  # pragma: no cover - compiled
    """Does pointer l's event hold on the option transition in xo (all of it, or only the
    requirements that read the background)?"""
    for r in range(comp[REQ_START, l], comp[REQ_END, l]):
        if background_only and events[r, 2] == 0:
            continue
        if event_mask[events[r, 1] + xo[events[r, 0]]] == 0:
            return False
    if background_only:
        return True
    for q in range(comp[SAME_START, l], comp[SAME_END, l]):
        if xo[events[q, 0]] != xo[events[q, 1]]:
            return False
    return True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def identify_core(
    xw, mw, world_at, log_w, status, excluded, xo, comp, slot_option, config_world, conflict, events, event_mask, mo, threshold
):  # pragma: no cover - compiled
    """Step 3, after :func:`update_core` projected the transition into ``xo``: identify, pointer
    by pointer in component order (the threshold, or the declared event on exactly one
    admissible candidate; ``confirm-top`` only on the top one)."""
    n = status.shape[1]
    for l in range(n):
        if status[IDENTIFIED, l] >= 0 or status[INSTRUCTED, l] >= 0 or comp[MODE, l] == NEVER:
            continue
        bind_core(log_w, status, excluded, comp, conflict)
        top = status[CHOSEN, l]
        if comp[MODE, l] == THRESHOLD:  # the top's weight among the admissible candidates
            if np.exp(log_w[l, top] - _log_sum(log_w, l, comp[N_CONF, l], excluded, True)) >= threshold:
                status[IDENTIFIED, l], status[CAUSE, l], status[IDENTIFIED_AFTER, l] = top, 0, status[UPDATES, l]
            continue
        if not _event_holds(l, xo, comp, events, event_mask, True):
            continue
        found = -1
        count = 0
        for c in range(comp[N_CONF, l]):
            clash = False
            for j in range(n):
                if j != l and status[PINNED, j] >= 0 and conflict[l, j, c, status[PINNED, j]]:
                    clash = True
            if clash:
                continue
            _fill(xo, xw, mw, mo, world_at, comp, slot_option, config_world, l, c)
            if _event_holds(l, xo, comp, events, event_mask, False):
                count += 1
                found = c
        _fill(xo, xw, mw, mo, world_at, comp, slot_option, config_world, l, top)
        if count != 1:
            continue
        if status[TOP_AT_EVENT, l] < 0:  # the weights' own binding when the first event came
            status[TOP_AT_EVENT, l] = top
        if comp[MODE, l] == KNOWLEDGE or found == top:
            status[IDENTIFIED, l], status[CAUSE, l], status[IDENTIFIED_AFTER, l] = found, 1, status[UPDATES, l]
        else:
            status[REFUSED, l] += 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def bind(state, schema):  # pragma: no cover - compiled
    """The binding every pointer has now (into the state's ``status[CHOSEN]``), for one call."""
    bind_core(state[0], state[1], state[2], schema[0], schema[4])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _observe(xw, mw, world_at, action, state, schema, settings):  # pragma: no cover - compiled
    """Steps 2 and 3 for the world transition in ``xw`` after :func:`bind`, for one call (the
    table-driven kernels: cached on disk, no compilation per process).  Returns a bit per
    component: 1 if it was updated."""
    log_w, status, excluded, work, values, xo, xr, grid, scratch = state
    comp, bg, slot_option, config_world = schema.comp, schema.bg, schema.slot_option, schema.config_world
    conflict, events, event_mask, option_action_of = schema.conflict, schema.events, schema.event_mask, schema.option_action_of
    o, reference, log_unknown, theta = schema.option, schema.reference, schema.log_unknown, schema.theta
    groups_o, meta_o, bases_o, parents_o, argmax_o, log_o = o.groups, o.meta, o.bases, o.parents, o.argmax, o.log_prob
    unknown, at = (log_unknown, theta, grid, scratch), world_at[:mw]
    if not settings.model:
        updated = update_core(
            candidates_log_probability,
            candidates_log_probability,
            xw,
            at,
            option_action_of[action],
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
    else:
        updated = update_core_unknown(
            candidates_log_probability,
            candidates_log_probability,
            xw,
            at,
            option_action_of[action],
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
    identify_core(
        xw,
        mw,
        world_at,
        log_w,
        status,
        excluded,
        xo,
        comp,
        slot_option,
        config_world,
        conflict,
        events,
        event_mask,
        len(xo) - meta_o.shape[0],
        settings.threshold,
    )
    return updated


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _scan(states, actions, next_states, state, schema, settings, trajectory):  # pragma: no cover
    """``update_batch``: bind, update and identify for each recorded transition in turn; the
    weights after each into ``trajectory``.  The table-driven kernels, so that the loop is cached on
    disk: a batch call costs no compilation in a new process (the agents' loops, compiled per
    process anyway, take the generated kernels)."""
    log_w, status, excluded, work, values, xo, xr, grid, scratch = state
    comp, bg, slot_option, config_world = schema.comp, schema.bg, schema.slot_option, schema.config_world
    conflict, events, event_mask, option_action_of = schema.conflict, schema.events, schema.event_mask, schema.option_action_of
    o, reference, log_unknown, theta = schema.option, schema.reference, schema.log_unknown, schema.theta
    groups_o, meta_o, bases_o, parents_o, argmax_o, log_o = o.groups, o.meta, o.bases, o.parents, o.argmax, o.log_prob
    m = states.shape[1]
    mo = len(xo) - meta_o.shape[0]
    xw = np.zeros(2 * m, dtype=np.int64)
    world_at = np.arange(m)
    touched = 0
    for t in range(len(states)):
        for k in range(m):
            xw[k] = states[t, k]
            xw[m + k] = next_states[t, k]
        bind_core(log_w, status, excluded, comp, conflict)
        touched |= update_core(
            candidates_log_probability,
            candidates_log_probability,
            xw,
            world_at,
            option_action_of[actions[t]],
            log_w,
            status,
            excluded,
            work,
            values,
            xo,
            xr,
            (log_unknown, theta, grid, scratch),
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
        identify_core(
            xw,
            m,
            world_at,
            log_w,
            status,
            excluded,
            xo,
            comp,
            slot_option,
            config_world,
            conflict,
            events,
            event_mask,
            mo,
            settings.threshold,
        )
        for l in range(log_w.shape[0]):
            for c in range(log_w.shape[1]):
                trajectory[t, l, c] = log_w[l, c]
    return touched


class CompiledPosterior:
    """The compiled face of a :class:`FactoredPosterior` (its schema and settings)."""

    def __init__(self, posterior: PosteriorSettings, unknown: tuple[UnknownParameter, ...] = ()) -> None:
        """``unknown``: option-MDP parameters integrated out per candidate (:mod:`inference.unknown`; the
        model-based reading, against the reference under ``ratio``) — a reading the compiled face alone has."""
        if not self.supports(posterior):
            raise ValueError("the compiled posterior needs single-pointer components, no ψ(s) and ARGMAX conditioning")
        self.posterior = posterior
        self.ratio = posterior.likelihood is Likelihood.RATIO
        self.schema = CompiledSchema.build(posterior.schema, posterior.identification, self.ratio, tuple(unknown))
        self.settings = UpdateSettings(
            nu=float(posterior.nu),
            threshold=float(posterior.threshold),
            forgetting=float(posterior.forgetting),
            keep_updating=bool(posterior.keep_updating),
            ratio=self.ratio,
            model=bool(unknown),
        )

    @staticmethod
    def supports(posterior: PosteriorSettings) -> bool:
        schema = posterior.schema
        models = [schema.option_mdp] + ([schema.reference] if posterior.likelihood is Likelihood.RATIO else [])
        return (
            all(len(c.pointers) == 1 for c in schema.components)
            and not schema.subproblem
            and posterior.conditioning is Conditioning.ARGMAX
            and all(len(m.compiled) == 1 for m in models)
        )

    def new_state(self) -> PosteriorState:
        return PosteriorState(self.schema)

    def observe(self, xw: np.ndarray, mw: int, world_at: np.ndarray, action: int, state: PosteriorState) -> int:
        """Steps 2 and 3 for the world transition in ``xw`` (slice t, then t+1, read through
        ``world_at``) after :func:`bind`; a bit per component: 1 if it was updated."""
        return _observe(xw, mw, world_at, action, state.arrays, self.schema.arrays, self.settings)

    def load(self, sub: Subproblem, instructed: dict[int, int]) -> PosteriorState:
        """A compiled state holding ``sub`` (and the instructed pointers)."""
        state = self.new_state()
        for l, i in enumerate(int(v) for v in self.schema.pointer):
            state.log_w[l, : len(sub.log_w[l])] = sub.log_w[l]
            state.updates[l] = sub.updates[l]
            state.identified[l] = sub.identified.get(i, -1)
            state.cause[l] = int(sub.cause[i]) if i in sub.cause else -1
            state.instructed[l] = instructed.get(i, -1)
            state.identified_after[l] = sub.identified_after.get(i, -1)
            state.top_at_event[l] = sub.top_at_event.get(i, -1)
            state.refused[l] = sub.refused.get(i, 0)
        return state

    def store(self, state: PosteriorState, sub: Subproblem) -> None:
        """Write a compiled state back into ``sub``."""
        for l, i in enumerate(int(v) for v in self.schema.pointer):
            sub.log_w[l] = state.log_w[l, : len(sub.log_w[l])].copy()
            sub.updates[l] = state.updates[l]
            if state.identified[l] >= 0 and state.instructed[l] < 0:
                sub.identified[i], sub.cause[i] = int(state.identified[l]), Cause(int(state.cause[l]))
                sub.identified_after[i] = int(state.identified_after[l])
            if state.top_at_event[l] >= 0:
                sub.top_at_event[i] = int(state.top_at_event[l])
            if state.refused[l]:
                sub.refused[i] = int(state.refused[l])

    def run(
        self, sub: Subproblem, states: np.ndarray, actions: np.ndarray, next_states: np.ndarray, instructed: dict[int, int]
    ) -> list[np.ndarray | None]:
        """``update_batch`` on subproblem ``sub``: the (T, C) log weights of each component after each update."""
        state = self.load(sub, instructed)
        n = len(states)
        trajectory = np.empty((n, *state.log_w.shape))
        touched = _scan(
            np.ascontiguousarray(states, dtype=np.int64),
            np.ascontiguousarray(actions, dtype=np.int64),
            np.ascontiguousarray(next_states, dtype=np.int64),
            state.arrays,
            self.schema.arrays,
            self.settings,
            trajectory,
        )
        self.store(state, sub)
        n_conf = self.schema.arrays.comp[N_CONF]
        return [trajectory[:, l, : n_conf[l]].copy() if touched >> l & 1 else None for l in range(self.schema.n_pointers)]
