"""The factored posterior as compiled (numba) steps over flat arrays, for agents and long batches.

:class:`~inference.weights.FactoredPosterior` is the reference: readable numpy, every schema.
This module runs the same three steps — bind, update, identify (its module docstring) — for
schemas whose weight components are single pointers (independent and dependent ones; the
deictic game, pursuit), evaluating each candidate's P^l_O with :func:`fmdp.jit.projected_probability`
on the option MDP's compiled tables (and the reference model's, for the ratio).  The agents'
loops call :func:`bind` and :func:`observe` every step; :meth:`CompiledPosterior.run` is
``FactoredPosterior.update_batch``.  Both are tested equal to ``FactoredPosterior.update``.

Arrays are in *component order* (dependencies first): row l is the pointer of component l.
The world transition is read from a work vector ``xw`` (slice t at ``xw[:M]``, slice t+1 at
``xw[M:2M]``) through a position map ``world_at`` (world feature k is at ``xw[world_at[k]]``),
which lets an agent read relabelled observations without copying them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from fmdp.deixis import DeicticOptionSchema
from fmdp.jit import flat_model, projected_probability

from .weights import Cause, Conditioning, FactoredPosterior, Identification, Likelihood, _Subproblem

__all__ = ["CompiledPosterior", "CompiledSchema", "PosteriorState", "bind", "observe", "THRESHOLD", "KNOWLEDGE", "CONFIRM_TOP", "NEVER"]

#: Identification codes of the compiled steps (per pointer: a pointer with no event uses THRESHOLD).
THRESHOLD, KNOWLEDGE, CONFIRM_TOP, NEVER = 0, 1, 2, 3
_MODES = {Identification.THRESHOLD: THRESHOLD, Identification.KNOWLEDGE: KNOWLEDGE, Identification.CONFIRM_TOP: CONFIRM_TOP}


@dataclass(frozen=True, eq=False)
class CompiledSchema:
    """A schema's projection, conflicts, events and likelihood tables as flat arrays (component order)."""

    n_pointers: int
    pointer: np.ndarray  # (L,) schema index of the pointer of component l
    arrays: tuple  # what the compiled steps take, in their order (see :func:`observe`)
    option_columns: int
    reference_columns: int

    @staticmethod
    def build(schema: DeicticOptionSchema, identification: Identification, ratio: bool) -> CompiledSchema:
        order = [schema.pointer_index(c.pointers[0]) for c in schema.components]
        n = len(order)
        n_conf = np.array([len(schema.pointers[i]) for i in order], dtype=np.int64)
        d_max = int(n_conf.max())
        option, reference = schema.option_mdp, schema.reference if ratio else schema.option_mdp
        flat_o, flat_r = flat_model(option), flat_model(reference)
        mo = len(option.space)
        background_option = np.array([option.space.position(o) for o in schema.background], dtype=np.int64)
        background_world = np.array([schema.world_space.position(w) for w in schema.background.values()], dtype=np.int64)
        slot_start = np.zeros(n + 1, dtype=np.int64)
        slot_start[1:] = np.cumsum([len(schema.pointers[i].slots) for i in order])
        slot_option = np.concatenate([schema.slot_positions[i] for i in order]).astype(np.int64)
        s_max = int(np.diff(slot_start).max())
        config_world = np.zeros((n, d_max, s_max), dtype=np.int64)
        for l, i in enumerate(order):
            config_world[l, : n_conf[l], : len(schema.pointers[i].slots)] = schema.configuration_positions[i]
        conflict = np.zeros((n, n, d_max, d_max), dtype=np.uint8)
        for l, i in enumerate(order):
            for k, j in enumerate(order):
                conflict[l, k, : n_conf[l], : n_conf[k]] = schema.conflicts(i, j)
        mode = np.array([NEVER if identification is Identification.NONE else _MODES[identification] if schema.pointers[i].confirm is not None
                         else THRESHOLD for i in order], dtype=np.int64)
        events = _event_arrays(schema, order, set(background_option.tolist()) | {p + mo for p in background_option.tolist()})
        model_o, model_r = option.compiled[0], reference.compiled[0]
        masks_o = np.stack([flat_o.node_mask(model_o, c.features) for c in schema.components])
        masks_r = np.stack([flat_r.node_mask(model_r, c.features) for c in schema.components])
        arrays = (n_conf, background_option, background_world, slot_start, slot_option, config_world, conflict, mode, *events,
                  schema.option_action_of.astype(np.int64), masks_o, masks_r, flat_o.probability_arrays, flat_r.probability_arrays)
        return CompiledSchema(n, np.array(order, dtype=np.int64), arrays, flat_o.n_columns, flat_r.n_columns)


def _event_arrays(schema: DeicticOptionSchema, order: list[int], background_positions: set[int]) -> tuple[np.ndarray, ...]:
    """Per pointer (component order) its event as CSR arrays: requirements (position, allowed-mask
    offset, reads only the background) and equal pairs."""
    space = schema.option_mdp.space
    m = len(space)
    req_start, req_pos, req_mask_start, req_background, masks = [0], [], [], [], []
    same_start, same_a, same_b = [0], [], []
    offset = 0
    for i in order:
        when, same = schema.event_requirements(i)
        for position, allowed in when:
            card = int(space.cards[position % m])
            mask = np.zeros(card, dtype=np.uint8)
            mask[list(allowed)] = 1
            req_pos.append(position)
            req_mask_start.append(offset)
            req_background.append(int(position in background_positions))
            masks.append(mask)
            offset += card
        req_start.append(len(req_pos))
        for a, b in same:
            same_a.append(a)
            same_b.append(b)
        same_start.append(len(same_a))
    as_int = lambda v: np.array(v, dtype=np.int64)
    has_event = as_int([int(schema.pointers[i].confirm is not None) for i in order])
    return (has_event, as_int(req_start), as_int(req_pos), as_int(req_mask_start), as_int(req_background),
            np.concatenate(masks) if masks else np.zeros(0, dtype=np.uint8), as_int(same_start), as_int(same_a), as_int(same_b))


class PosteriorState:
    """The mutable state of a compiled posterior (one value of ψ): weights and identification."""

    def __init__(self, compiled: CompiledSchema) -> None:
        n_conf = compiled.arrays[0]
        n, d_max = compiled.n_pointers, int(n_conf.max())
        self.log_w = np.full((n, d_max), -np.inf)
        for l in range(n):
            self.log_w[l, : n_conf[l]] = -np.log(n_conf[l])
        self.identified = np.full(n, -1, dtype=np.int64)
        self.cause = np.full(n, -1, dtype=np.int64)
        self.instructed = np.full(n, -1, dtype=np.int64)
        self.updates = np.zeros(n, dtype=np.int64)
        self.identified_after = np.full(n, -1, dtype=np.int64)
        self.top_at_event = np.full(n, -1, dtype=np.int64)
        self.refused = np.zeros(n, dtype=np.int64)
        # work arrays
        self.chosen = np.zeros(n, dtype=np.int64)
        self.excluded = np.zeros((n, d_max), dtype=np.uint8)
        self.pinned = np.zeros(n, dtype=np.int64)
        self.evidence = np.zeros(d_max)
        self.xo = np.zeros(compiled.option_columns, dtype=np.int64)
        self.xr = np.zeros(compiled.reference_columns, dtype=np.int64)

    @property
    def arrays(self) -> tuple:
        return (self.log_w, self.identified, self.cause, self.instructed, self.updates, self.identified_after, self.top_at_event, self.refused,
                self.chosen, self.excluded, self.pinned, self.evidence, self.xo, self.xr)

    def reset(self, n_conf: np.ndarray) -> None:
        for l in range(len(n_conf)):
            self.log_w[l, :] = -np.inf
            self.log_w[l, : n_conf[l]] = -np.log(n_conf[l])
        for a in (self.identified, self.cause, self.instructed, self.identified_after, self.top_at_event):
            a[:] = -1
        self.updates[:] = 0
        self.refused[:] = 0


# --- the compiled steps ------------------------------------------------------------------------------------
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _pin(identified, instructed, pinned):  # pragma: no cover - compiled
    for l in range(len(pinned)):
        pinned[l] = instructed[l] if instructed[l] >= 0 else identified[l]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _bind(log_w, n_conf, conflict, pinned, chosen, excluded):  # pragma: no cover - compiled
    """Step 1: pinned pointers as they are, then each component its best candidate that does not
    conflict with the pointers bound before it (``excluded[l, c]`` marks those that do)."""
    n = len(n_conf)
    for l in range(n):
        chosen[l] = pinned[l]
    for l in range(n):
        best = -1
        for c in range(n_conf[l]):
            ex = 0
            for j in range(n):
                if j != l and chosen[j] >= 0 and conflict[l, j, c, chosen[j]]:
                    ex = 1
                    break
            excluded[l, c] = ex
            if ex == 0 and (best < 0 or log_w[l, c] > log_w[l, best]):
                best = c
        if chosen[l] < 0:
            if best < 0:  # every candidate conflicts: drop the constraint
                best = 0
                for c in range(1, n_conf[l]):
                    if log_w[l, c] > log_w[l, best]:
                        best = c
            chosen[l] = best


@numba.njit(cache=True, nogil=True, error_model="numpy")
def bind(state, schema):  # pragma: no cover - compiled
    """The binding every pointer has now (into ``state``'s ``chosen``), for the agent to act with."""
    log_w, identified, cause, instructed, updates, identified_after, top_at_event, refused, chosen, excluded, pinned, evidence, xo, xr = state
    n_conf, conflict = schema[0], schema[6]
    _pin(identified, instructed, pinned)
    _bind(log_w, n_conf, conflict, pinned, chosen, excluded)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _fill(xo, xw, mw, mo, world_at, start, stop, positions, worlds):  # pragma: no cover - compiled
    """Copy world features ``worlds`` (both slices) into option positions ``positions[start:stop]``."""
    for s in range(start, stop):
        k = s - start
        xo[positions[s]] = xw[world_at[worlds[k]]]
        xo[mo + positions[s]] = xw[mw + world_at[worlds[k]]]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _log_sum(log_w, n, excluded, l, admissible_only):  # pragma: no cover - compiled
    top = -np.inf
    for c in range(n):
        if (not admissible_only or excluded[l, c] == 0) and log_w[c] > top:
            top = log_w[c]
    if top == -np.inf:
        return -np.inf
    total = 0.0
    for c in range(n):
        if not admissible_only or excluded[l, c] == 0:
            total += np.exp(log_w[c] - top)
    return top + np.log(total)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _weight_step(log_w, evidence, n, excluded, l, forgetting):  # pragma: no cover - compiled
    """:func:`inference.weights.weight_step` on row ``log_w`` (n candidates) in place."""
    if forgetting > 0.0:
        for c in range(n):
            log_w[c] *= 1.0 - forgetting
        shift = _log_sum(log_w, n, excluded, l, False)
        for c in range(n):
            log_w[c] -= shift
    any_excluded = False
    for c in range(n):
        if excluded[l, c]:
            any_excluded = True
    mass = _log_sum(log_w, n, excluded, l, True) if any_excluded else 0.0
    if mass == -np.inf:
        return
    for c in range(n):
        if excluded[l, c] == 0:
            log_w[c] += evidence[c]
    shift = _log_sum(log_w, n, excluded, l, any_excluded) - mass
    for c in range(n):
        if excluded[l, c] == 0 or not any_excluded:
            log_w[c] -= shift


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _event_holds(l, xo, has_event, req_start, req_pos, req_mask_start, req_background, req_mask, same_start, same_a, same_b, background_only):  # pragma: no cover
    """Does pointer l's event hold on the option transition in xo (its requirements, or only those
    that read the background when ``background_only``)?"""
    if has_event[l] == 0:
        return False
    for r in range(req_start[l], req_start[l + 1]):
        if background_only and req_background[r] == 0:
            continue
        if req_mask[req_mask_start[r] + xo[req_pos[r]]] == 0:
            return False
    if background_only:
        return True
    for q in range(same_start[l], same_start[l + 1]):
        if xo[same_a[q]] != xo[same_b[q]]:
            return False
    return True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def observe(xw, mw, world_at, action, state, schema, nu, threshold, forgetting, keep_updating, ratio):  # pragma: no cover - compiled
    """Steps 2 and 3 for the world transition in ``xw``, after :func:`bind` gave ``chosen``:
    update every component that is not frozen (eq. 3, the excluded candidates held), then
    identify.  Returns a bit per component: 1 if it was updated."""
    log_w, identified, cause, instructed, updates, identified_after, top_at_event, refused, chosen, excluded, pinned, evidence, xo, xr = state
    (n_conf, bg_option, bg_world, slot_start, slot_option, config_world, conflict, mode,
     has_event, req_start, req_pos, req_mask_start, req_background, req_mask, same_start, same_a, same_b,
     option_action_of, masks_o, masks_r, arrays_o, arrays_r) = schema
    meta_o, block_o, parents_o, argmax_o, prob_o = arrays_o
    meta_r, block_r, parents_r, argmax_r, prob_r = arrays_r
    n = len(n_conf)
    mo = len(xo) - meta_o.shape[0]  # columns: 2 M + auxiliary; nodes: M + auxiliary
    _fill(xo, xw, mw, mo, world_at, 0, len(bg_option), bg_option, bg_world)
    for j in range(n):
        _fill(xo, xw, mw, mo, world_at, slot_start[j], slot_start[j + 1], slot_option, config_world[j, chosen[j]])
    oa = option_action_of[action]
    updated = 0
    for l in range(n):
        if instructed[l] >= 0 or (identified[l] >= 0 and not keep_updating):
            continue
        for c in range(n_conf[l]):
            if oa < 0:
                evidence[c] = 0.0
                continue
            _fill(xo, xw, mw, mo, world_at, slot_start[l], slot_start[l + 1], slot_option, config_world[l, c])
            p = projected_probability(xo, oa, masks_o[l], meta_o, block_o, parents_o, argmax_o, prob_o)
            evidence[c] = np.log(max(nu, p))
            if ratio:
                for k in range(2 * mo):
                    xr[k] = xo[k]
                evidence[c] -= np.log(max(nu, projected_probability(xr, oa, masks_r[l], meta_r, block_r, parents_r, argmax_r, prob_r)))
        _fill(xo, xw, mw, mo, world_at, slot_start[l], slot_start[l + 1], slot_option, config_world[l, chosen[l]])
        _weight_step(log_w[l], evidence, n_conf[l], excluded, l, forgetting)
        updates[l] += 1
        updated |= 1 << l
    # step 3: identify, pointer by pointer in component order
    for l in range(n):
        if identified[l] >= 0 or instructed[l] >= 0 or mode[l] == NEVER:
            continue
        _pin(identified, instructed, pinned)
        _bind(log_w, n_conf, conflict, pinned, chosen, excluded)
        top = chosen[l]
        if mode[l] == THRESHOLD:  # the top's weight among the admissible candidates
            if np.exp(log_w[l, top] - _log_sum(log_w[l], n_conf[l], excluded, l, True)) >= threshold:
                identified[l] = top
                cause[l] = 0
                identified_after[l] = updates[l]
            continue
        if not _event_holds(l, xo, has_event, req_start, req_pos, req_mask_start, req_background, req_mask, same_start, same_a, same_b, True):
            continue
        found = -1
        count = 0
        for c in range(n_conf[l]):
            clash = False
            for j in range(n):
                if j != l and pinned[j] >= 0 and conflict[l, j, c, pinned[j]]:
                    clash = True
            if clash:
                continue
            _fill(xo, xw, mw, mo, world_at, slot_start[l], slot_start[l + 1], slot_option, config_world[l, c])
            if _event_holds(l, xo, has_event, req_start, req_pos, req_mask_start, req_background, req_mask, same_start, same_a, same_b, False):
                count += 1
                found = c
        _fill(xo, xw, mw, mo, world_at, slot_start[l], slot_start[l + 1], slot_option, config_world[l, chosen[l]])
        if count != 1:
            continue
        top_at_event[l] = top
        if mode[l] == KNOWLEDGE or found == top:
            identified[l] = found
            cause[l] = 1
            identified_after[l] = updates[l]
        else:
            refused[l] += 1
    return updated


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _scan(states, actions, next_states, state, schema, nu, threshold, forgetting, keep_updating, ratio, trajectory):  # pragma: no cover
    """``update_batch``: bind and observe each recorded transition in turn; weights after each into ``trajectory``."""
    m = states.shape[1]
    xw = np.zeros(2 * m, dtype=np.int64)
    world_at = np.arange(m)
    touched = 0
    log_w = state[0]
    for t in range(len(states)):
        for k in range(m):
            xw[k] = states[t, k]
            xw[m + k] = next_states[t, k]
        bind(state, schema)
        touched |= observe(xw, m, world_at, actions[t], state, schema, nu, threshold, forgetting, keep_updating, ratio)
        for l in range(log_w.shape[0]):
            for c in range(log_w.shape[1]):
                trajectory[t, l, c] = log_w[l, c]
    return touched


class CompiledPosterior:
    """The compiled face of a :class:`FactoredPosterior` (its schema and settings)."""

    def __init__(self, posterior: FactoredPosterior) -> None:
        if not self.supports(posterior):
            raise ValueError("the compiled posterior needs single-pointer components, no ψ(s) and ARGMAX conditioning")
        self.posterior = posterior
        self.ratio = posterior.likelihood is Likelihood.RATIO
        self.schema = CompiledSchema.build(posterior.schema, posterior.identification, self.ratio)

    @staticmethod
    def supports(posterior: FactoredPosterior) -> bool:
        schema = posterior.schema
        models = [schema.option_mdp] + ([schema.reference] if posterior.likelihood is Likelihood.RATIO else [])
        return (all(len(c.pointers) == 1 for c in schema.components) and not schema.subproblem
                and posterior.conditioning is Conditioning.ARGMAX and all(len(m.compiled) == 1 for m in models))

    @property
    def settings(self) -> tuple:
        p = self.posterior
        return (p.nu, p.threshold, p.forgetting, p.keep_updating, self.ratio)

    def new_state(self) -> PosteriorState:
        return PosteriorState(self.schema)

    def load(self, sub: _Subproblem, instructed: dict[int, int]) -> PosteriorState:
        """A compiled state holding ``sub`` (and the instructed pointers)."""
        state = self.new_state()
        for l, i in enumerate(self.schema.pointer):
            state.log_w[l, : len(sub.log_w[l])] = sub.log_w[l]
            state.updates[l] = sub.updates[l]
            state.identified[l] = sub.identified.get(int(i), -1)
            state.cause[l] = int(sub.cause[int(i)]) if int(i) in sub.cause else -1
            state.instructed[l] = instructed.get(int(i), -1)
            state.identified_after[l] = sub.identified_after.get(int(i), -1)
            state.top_at_event[l] = sub.top_at_event.get(int(i), -1)
            state.refused[l] = sub.refused.get(int(i), 0)
        return state

    def store(self, state: PosteriorState, sub: _Subproblem) -> None:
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

    def run(self, sub: _Subproblem, states: np.ndarray, actions: np.ndarray, next_states: np.ndarray, instructed: dict[int, int]) -> list[np.ndarray | None]:
        """``update_batch`` on subproblem ``sub``: the (T, C) log weights of each component after each update."""
        state = self.load(sub, instructed)
        n = len(states)
        trajectory = np.empty((n, *state.log_w.shape))
        touched = _scan(np.ascontiguousarray(states, dtype=np.int64), np.ascontiguousarray(actions, dtype=np.int64),
                        np.ascontiguousarray(next_states, dtype=np.int64), state.arrays, self.schema.arrays, *self.settings, trajectory)
        self.store(state, sub)
        n_conf = self.schema.arrays[0]
        return [trajectory[:, l, : n_conf[l]].copy() if touched >> l & 1 else None for l in range(self.schema.n_pointers)]
