"""The factored Bayesian weights of eq. 3 (paper §3.2), kept in log space, and identification (§4).

Pure update rules first (rlax style, time-suffixed names):

    eq3_log_update(log_w_tm1, p_t, nu)  ->  log w_t(h) = log max(ν, P^l_O) + log w_{t-1}(h) − log K

with K the sum over the component's candidates, so the weights stay normalised;
:func:`weight_step` is the general step the posterior takes: an optional forgetting rate λ
(w ← w^(1−λ), renormalised: the log-weights stay bounded, so that a long-lived posterior
recovers after the roles change) and *excluded* candidates, whose weight is held while the
others share the rest of the mass by eq. 3 (a candidate that conflicts with a pointer bound
before this one gets no evidence, for or against).  Over a run of T transitions with neither,
the normalisations are constant shifts and the trajectory is a cumulative sum
(:func:`log_weight_trajectory`).

:class:`FactoredPosterior` holds one weight vector per component and per value of ψ(s), and per
transition (s, a, s'):

1. binds the pointers — instructed and identified ones as they are, then the others in component
   order, each to its most probable candidate among those that do not conflict with the pointers
   bound before it (distinct bindings: no two pointers on one object; see fmdp.deixis.schema);
2. updates every component that is not frozen with eq. 3 — the likelihood as written
   (``projected``) or divided by the schema's reference model (``ratio``) — a dependent component
   conditioned on its dependencies' bindings of step 1 (their argmax, or an average over weights);
3. identifies pointers: ``knowledge`` — the pointer's declared confirming event happening on
   exactly one admissible candidate identifies it (the weights chose the binding until then);
   ``confirm-top`` — the same, but only if that candidate is the current top; ``threshold`` —
   the top weight, among the admissible candidates, reaching the threshold; ``none`` — nothing
   is identified (a long-lived posterior that tracks the roles, with forgetting).  A pointer with
   no declared event is identified by the threshold in the first three modes.  An identified pointer keeps its binding until :meth:`reset`; its
   weights stop unless ``keep_updating``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from fmdp.deixis.schema import Binding, DeicticOptionSchema
from fmdp.errors import DomainError

from .likelihood import LikelihoodRatio, ProjectedLikelihood
from .readings import Cause, Conditioning, Identification, Likelihood
from .subproblem import Subproblem

__all__ = [
    "Cause",
    "Conditioning",
    "Identification",
    "Likelihood",
    "eq3_log_update",
    "weight_step",
    "log_weight_trajectory",
    "first_identification",
    "FactoredPosterior",
]

#: ν, the floor of eq. 3 (the deictic game declares the same value, NU).
DEFAULT_NU = 0.01
#: The weight at which a binding counts as identified under the threshold rule.
DEFAULT_THRESHOLD = 0.9


def _log_normalize(log_w: np.ndarray) -> np.ndarray:
    top = log_w.max(axis=-1, keepdims=True)
    return log_w - (top + np.log(np.exp(log_w - top).sum(axis=-1, keepdims=True)))


def _log_sum(log_w: np.ndarray) -> float:
    top = log_w.max()
    return float(top + np.log(np.exp(log_w - top).sum())) if np.isfinite(top) else -np.inf


def eq3_log_update(log_w_tm1: np.ndarray, p_t: np.ndarray, nu: float) -> np.ndarray:
    """Eq. 3: w_t(h) = max(ν, P^l_O(f(s), g_s(a), f(s'))) · w_{t-1}(h) / K, in log space.

    ``log_w_tm1`` and ``p_t`` have the candidates on their last axis (leading axes batch).
    The floor ν keeps a transition that is impossible under a candidate from zeroing it.
    """
    return _log_normalize(log_w_tm1 + np.log(np.maximum(nu, p_t)))


def weight_step(
    log_w_tm1: np.ndarray, log_evidence_t: np.ndarray, excluded: np.ndarray | None = None, forgetting: float = 0.0
) -> np.ndarray:
    """One step of a component's weights (C,) in log space: forget, then weigh the evidence.

    Forgetting tempers the weights, w ∝ w_{t-1}^(1−λ); then every admissible candidate gets its
    log-evidence (log max(ν, P^l_O), or the log-ratio) and the admissible candidates are
    renormalised within the mass they held, the excluded ones keeping theirs.  With nothing
    excluded and λ = 0 this is :func:`eq3_log_update`.  Candidates at weight 0 (log −inf) stay there.
    """
    log_w = _log_normalize((1.0 - forgetting) * log_w_tm1) if forgetting else log_w_tm1
    if excluded is None or not excluded.any():
        return _log_normalize(log_w + log_evidence_t)
    admissible = ~excluded
    mass = _log_sum(log_w[admissible])
    if mass == -np.inf:
        return log_w.copy()
    out = log_w.copy()
    updated = log_w[admissible] + log_evidence_t[admissible]
    out[admissible] = updated - _log_sum(updated) + mass
    return out


def log_weight_trajectory(log_w_0: np.ndarray, p: np.ndarray, nu: float) -> np.ndarray:
    """(T, C) normalised log weights after each of T consecutive eq. 3 updates with likelihoods ``p``."""
    return _log_normalize(log_w_0 + np.cumsum(np.log(np.maximum(nu, p)), axis=0))


def first_identification(log_w: np.ndarray, threshold: float) -> int:
    """Index of the first update after which some candidate's weight is ≥ threshold, or -1."""
    hits = np.flatnonzero(log_w.max(axis=1) >= np.log(threshold))
    return int(hits[0]) if len(hits) else -1


class FactoredPosterior:
    """Weight vectors w^l(·, ψ(s)) over the candidates of each component of a schema (module docstring)."""

    def __init__(
        self,
        schema: DeicticOptionSchema,
        nu: float = DEFAULT_NU,
        threshold: float = DEFAULT_THRESHOLD,
        conditioning: Conditioning | str = Conditioning.ARGMAX,
        identification: Identification | str = Identification.KNOWLEDGE,
        likelihood: Likelihood | str = Likelihood.PROJECTED,
        forgetting: float = 0.0,
        keep_updating: bool = False,
    ) -> None:
        if not 0.0 < nu <= 1.0:
            raise DomainError("nu", "a floor in (0, 1]", repr(nu))
        if not 0.0 < threshold <= 1.0:
            raise DomainError("threshold", "a weight in (0, 1]", repr(threshold))
        if not 0.0 <= forgetting < 1.0:
            raise DomainError("forgetting", "a rate in [0, 1)", repr(forgetting))
        self.schema = schema
        self.nu = nu
        self.threshold = threshold
        self.conditioning = Conditioning(conditioning)
        self.identification = Identification(identification)
        self.likelihood = Likelihood(likelihood)
        self.forgetting = forgetting
        self.keep_updating = keep_updating
        if self.likelihood is Likelihood.RATIO and schema.reference is None:
            raise DomainError(
                f"schema {schema.name!r}: reference", "a reference model for the ratio likelihood (schemas.reference)", "none"
            )
        self.components = schema.components
        self.likelihoods = tuple(
            LikelihoodRatio(schema, c, nu) if self.likelihood is Likelihood.RATIO else ProjectedLikelihood(schema, c)
            for c in self.components
        )
        self._component_of = {schema.pointer_index(p): l for l, c in enumerate(self.components) for p in c.pointers}
        self._internal = [self._internal_conflicts(lk) for lk in self.likelihoods]
        self._subproblems: dict[tuple[int, ...], Subproblem] = {}

    # --- state -------------------------------------------------------------------------------
    def _internal_conflicts(self, lk: ProjectedLikelihood) -> np.ndarray:
        """(C,) joint candidates of a mutually dependent set whose members conflict with each other."""
        bad = np.zeros(lk.n_candidates, dtype=bool)
        for a, i in enumerate(lk.members):
            for b, j in enumerate(lk.members):
                if a < b:
                    bad |= self.schema.conflicts(i, j)[lk.candidates[:, a], lk.candidates[:, b]]
        return bad

    def _sub(self, key: tuple[int, ...]) -> Subproblem:
        if key not in self._subproblems:
            log_w = []
            for lk, bad in zip(self.likelihoods, self._internal):
                w = np.where(bad, -np.inf, 0.0)
                log_w.append(w - _log_sum(w))
            self._subproblems[key] = Subproblem(log_w=log_w, updates=np.zeros(len(self.components), dtype=np.int64))
        return self._subproblems[key]

    def reset(self) -> None:
        """Uniform weights, no updates counted, nothing identified, for every ψ(s)."""
        self._subproblems.clear()

    def updates(self, key: tuple[int, ...] = ()) -> dict[tuple[str, ...], int]:
        """Number of eq. 3 updates each component has had in subproblem ``key``."""
        sub = self._sub(key)
        return {c.pointers: int(n) for c, n in zip(self.components, sub.updates)}

    def log_weights(self, component: int, key: tuple[int, ...] = ()) -> np.ndarray:
        """Normalised log weights of a component's candidates (joint for a mutually dependent set)."""
        return self._sub(key).log_w[component].copy()

    def weights(self, pointer: str, key: tuple[int, ...] = ()) -> np.ndarray:
        """The weight of each configuration of ``pointer`` (the marginal within its component)."""
        return self._marginal(self.schema.pointer_index(pointer), self._sub(key))

    def _marginal(self, pointer: int, sub: Subproblem) -> np.ndarray:
        l = self._component_of[pointer]
        lk = self.likelihoods[l]
        k = lk.members.index(pointer)
        return np.bincount(lk.candidates[:, k], weights=np.exp(sub.log_w[l]), minlength=len(self.schema.pointers[pointer]))

    def _admissible_marginal(self, pointer: int, sub: Subproblem, excluded: np.ndarray) -> np.ndarray:
        """The marginal of ``pointer`` given that its component's ``excluded`` candidates are out: the
        weight the threshold rule reads (a candidate held out by another pointer's binding does not
        keep the others below the threshold)."""
        lk = self.likelihoods[self._component_of[pointer]]
        w = np.where(excluded, 0.0, np.exp(sub.log_w[self._component_of[pointer]]))
        if w.sum() == 0.0:
            return self._marginal(pointer, sub)
        return np.bincount(lk.candidates[:, lk.members.index(pointer)], weights=w / w.sum(), minlength=len(self.schema.pointers[pointer]))

    # --- bindings ----------------------------------------------------------------------------------
    def _excluded(self, l: int, chosen: Mapping[int, int]) -> np.ndarray:
        """(C,) candidates of component l that conflict with a pointer outside it already bound."""
        lk = self.likelihoods[l]
        out = self._internal[l].copy()
        for k, i in enumerate(lk.members):
            for j, config in chosen.items():
                if j not in lk.members:
                    out |= self.schema.conflicts(i, j)[lk.candidates[:, k], config]
        return out

    def _bind(self, sub: Subproblem, pinned: Mapping[int, int]) -> tuple[list[int], list[np.ndarray]]:
        """Every pointer's binding, and per component the candidates the pointers bound before it exclude.

        Pinned pointers (instructed, identified) come first; then each component in order takes
        its most probable admissible candidate (a mutually dependent set its joint argmax), so a
        dependent pointer never binds the object of the pointer it depends on.  Should every
        candidate conflict, the constraint is dropped rather than leave a pointer unbound.
        """
        chosen = dict(pinned)
        excluded = []
        for l, lk in enumerate(self.likelihoods):
            ex = self._excluded(l, chosen)
            excluded.append(ex)
            if all(i in chosen for i in lk.members):
                continue
            ok = ~ex
            for k, i in enumerate(lk.members):
                if i in chosen:
                    ok &= lk.candidates[:, k] == chosen[i]
            w = sub.log_w[l]
            c = int(np.argmax(np.where(ok, w, -np.inf))) if ok.any() else int(np.argmax(w))
            for k, i in enumerate(lk.members):
                chosen.setdefault(i, int(lk.candidates[c, k]))
        return [chosen[i] for i in range(len(self.schema.pointers))], excluded

    def _pinned(self, sub: Subproblem, instructed: Mapping[int, int]) -> dict[int, int]:
        return {**sub.identified, **instructed}

    def binding(self, state: np.ndarray, fixed: Mapping[str | int, int | str] | None = None) -> Binding:
        """The binding of every pointer in ψ(state): identified (or ``fixed``) ones as they are, the
        others their most probable admissible configuration."""
        sub = self._sub(self.schema.subproblem_key(state))
        return tuple(self._bind(sub, self._pinned(sub, self._fixed(fixed)))[0])

    # --- identification --------------------------------------------------------------------------
    def identified(self, pointer: str, key: tuple[int, ...] = ()) -> int | None:
        """The configuration identified for ``pointer`` (by its event, the threshold or :meth:`confirm`), or None."""
        return self._sub(key).identified.get(self.schema.pointer_index(pointer))

    def identified_by(self, pointer: str, key: tuple[int, ...] = ()) -> Cause | None:
        """What identified ``pointer``, or None."""
        return self._sub(key).cause.get(self.schema.pointer_index(pointer))

    def identified_after(self, pointer: str, key: tuple[int, ...] = ()) -> int | None:
        """The number of updates ``pointer``'s component had had when the pointer was identified, or None."""
        return self._sub(key).identified_after.get(self.schema.pointer_index(pointer))

    def top_at_event(self, pointer: str, key: tuple[int, ...] = ()) -> int | None:
        """The weights' own binding of ``pointer`` when its confirming event first came, or None."""
        return self._sub(key).top_at_event.get(self.schema.pointer_index(pointer))

    def refused(self, pointer: str, key: tuple[int, ...] = ()) -> int:
        """Events that ``confirm-top`` refused because they pointed at a candidate not on top."""
        return self._sub(key).refused.get(self.schema.pointer_index(pointer), 0)

    def confirm(self, pointer: str, configuration: int | str, key: tuple[int, ...] = ()) -> None:
        """Domain knowledge identified ``pointer``: bind it so from now on."""
        i = self.schema.pointer_index(pointer)
        sub = self._sub(key)
        self._set(sub, i, self.schema.configuration_index(pointer, configuration), Cause.CONFIRMED)

    def _set(self, sub: Subproblem, pointer: int, configuration: int, cause: Cause) -> None:
        sub.identified[pointer], sub.cause[pointer] = configuration, cause
        sub.identified_after[pointer] = int(sub.updates[self._component_of[pointer]])

    def _identify(self, sub: Subproblem, state: np.ndarray, next_state: np.ndarray, instructed: Mapping[int, int]) -> None:
        """Step 3 of the module docstring, pointer by pointer in component order."""
        if self.identification is Identification.NONE:
            return
        for lk in self.likelihoods:
            for i in lk.members:
                if i in sub.identified or i in instructed:
                    continue
                pinned = self._pinned(sub, instructed)
                chosen, excluded = self._bind(sub, pinned)
                top = chosen[i]
                if self.identification is Identification.THRESHOLD or self.schema.pointers[i].confirm is None:
                    if self._admissible_marginal(i, sub, excluded[self._component_of[i]])[top] >= self.threshold:
                        self._set(sub, i, top, Cause.WEIGHTS)
                    continue
                holds = self.schema.event_holds(i, state, next_state)[0]
                for j, config in pinned.items():
                    holds &= ~self.schema.conflicts(i, j)[:, config]
                if holds.sum() != 1:
                    continue
                found = int(np.flatnonzero(holds)[0])
                sub.top_at_event.setdefault(i, top)  # the weights' own binding when the first event came
                if self.identification is Identification.KNOWLEDGE or found == top:
                    self._set(sub, i, found, Cause.EVENT)
                else:
                    sub.refused[i] = sub.refused.get(i, 0) + 1

    # --- eq. 3 ----------------------------------------------------------------------------------
    def _fixed(self, fixed: Mapping[str | int, int | str] | None) -> dict[int, int]:
        out = {}
        for pointer, config in (fixed or {}).items():
            i = pointer if isinstance(pointer, int) else self.schema.pointer_index(pointer)
            out[i] = self.schema.configuration_index(self.schema.pointers[i].name, config)
        return out

    def _frozen_component(self, l: int, sub: Subproblem, instructed: Mapping[int, int]) -> bool:
        """No update: every member is instructed, or identified (unless ``keep_updating``).
        (Pinning only part of a mutually dependent set leaves the set's joint update as it is.)"""
        return all(i in instructed or (i in sub.identified and not self.keep_updating) for i in self.likelihoods[l].members)

    def _context_weights(self, lk: ProjectedLikelihood, sub: Subproblem, pinned: Mapping[int, int]) -> np.ndarray:
        """(G,) weight of each joint configuration of the dependencies (for AVERAGE)."""
        joint = np.ones(1)
        for i in lk.dependencies:
            m = np.eye(len(self.schema.pointers[i]))[pinned[i]] if i in pinned else self._marginal(i, sub)
            joint = np.outer(joint, m).reshape(-1)
        return joint

    def update(self, state: np.ndarray, action: int, next_state: np.ndarray, fixed: Mapping[str | int, int | str] | None = None) -> None:
        """One transition (s, a, s'): bind, update every component that is not frozen, identify.

        ``fixed`` binds some pointers (an instruction): their components are not updated and the
        others are conditioned on, and kept off, the given configurations.
        """
        state, next_state = np.asarray(state), np.asarray(next_state)
        sub = self._sub(self.schema.subproblem_key(state))
        instructed = self._fixed(fixed)
        pinned = self._pinned(sub, instructed)
        before, excluded = self._bind(sub, pinned)
        for l, lk in enumerate(self.likelihoods):
            if self._frozen_component(l, sub, instructed):
                continue
            if lk.dependencies and self.conditioning is Conditioning.AVERAGE:
                p = self._context_weights(lk, sub, pinned) @ lk.all_contexts(state[None], np.array([action]), next_state[None])[0]
            else:
                context = np.array([[before[i] for i in lk.dependencies]], dtype=np.int64) if lk.dependencies else None
                p = lk(state[None], np.array([action]), next_state[None], context)[0]
            sub.log_w[l] = weight_step(sub.log_w[l], np.log(np.maximum(self.nu, p)), excluded[l], self.forgetting)
            sub.updates[l] += 1
        self._identify(sub, state[None], next_state[None], instructed)

    def update_batch(
        self, states: np.ndarray, actions: np.ndarray, next_states: np.ndarray, fixed: Mapping[str | int, int | str] | None = None
    ) -> list[np.ndarray | None]:
        """T consecutive updates, exactly as :meth:`update` makes them one by one.

        Returns, per component, the (T, C) normalised log weights after each update (None for a
        component no transition updated).  Schemas whose components are single pointers run in
        one compiled loop (:mod:`inference.compiled`, tested equal to :meth:`update`); mutually
        dependent sets, ψ(s) and AVERAGE conditioning step through :meth:`update`.
        """
        states, next_states = np.atleast_2d(states), np.atleast_2d(next_states)
        actions = np.broadcast_to(np.asarray(actions, dtype=np.int64), (len(states),))
        from .compiled import CompiledPosterior

        if CompiledPosterior.supports(self):
            return CompiledPosterior(self).run(self._sub(()), states, actions, next_states, self._fixed(fixed))
        n = len(states)
        trajectories = [np.empty((n, lk.n_candidates)) for lk in self.likelihoods]
        touched = [False] * len(self.likelihoods)
        for t in range(n):
            sub = self._sub(self.schema.subproblem_key(states[t]))
            counts = sub.updates.copy()
            self.update(states[t], int(actions[t]), next_states[t], fixed)
            for l in range(len(self.likelihoods)):
                trajectories[l][t] = sub.log_w[l]
                touched[l] |= bool(sub.updates[l] > counts[l])
        return [traj if hit else None for traj, hit in zip(trajectories, touched)]
