"""The factored Bayesian weights of eq. 3 (paper §3.2), kept in log space.

Pure update rules first (rlax style, time-suffixed names):

    eq3_log_update(log_w_tm1, p_t, nu)  ->  log w_t(h) = log max(ν, P^l_O) + log w_{t-1}(h) − log K

with K the sum over the component's candidates, so the weights stay normalised.  Over a run of
T transitions the normalisations are constant shifts, so the whole trajectory is a cumulative
sum (:func:`log_weight_trajectory`), which is what makes batched updates cheap.

:class:`FactoredPosterior` holds one weight vector per component and per value of ψ(s), updates
the components in dependency order, conditions a dependent component on the current binding of
the pointers it depends on (their argmax, or an average over their weights), counts updates, and
knows when a pointer is identified (its weight reaches the threshold, or domain knowledge
confirmed it).
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from fmdp.deixis import Binding, DeicticOptionSchema
from fmdp.errors import DomainError

from .likelihood import ProjectedLikelihood

__all__ = ["Conditioning", "eq3_log_update", "log_weight_trajectory", "first_identification", "FactoredPosterior"]

#: ν, the floor of eq. 3 (DESIGN §5).
DEFAULT_NU = 0.01
#: The weight at which a binding counts as identified (DESIGN §5).
DEFAULT_THRESHOLD = 0.9


def _log_normalize(log_w: np.ndarray) -> np.ndarray:
    top = log_w.max(axis=-1, keepdims=True)
    return log_w - (top + np.log(np.exp(log_w - top).sum(axis=-1, keepdims=True)))


def eq3_log_update(log_w_tm1: np.ndarray, p_t: np.ndarray, nu: float) -> np.ndarray:
    """Eq. 3: w_t(h) = max(ν, P^l_O(f(s), g_s(a), f(s'))) · w_{t-1}(h) / K, in log space.

    ``log_w_tm1`` and ``p_t`` have the candidates on their last axis (leading axes batch).
    The floor ν keeps a transition that is impossible under a candidate from zeroing it.
    """
    return _log_normalize(log_w_tm1 + np.log(np.maximum(nu, p_t)))


def log_weight_trajectory(log_w_0: np.ndarray, p: np.ndarray, nu: float) -> np.ndarray:
    """(T, C) normalised log weights after each of T consecutive eq. 3 updates with likelihoods ``p``."""
    return _log_normalize(log_w_0 + np.cumsum(np.log(np.maximum(nu, p)), axis=0))


def first_identification(log_w: np.ndarray, threshold: float) -> int:
    """Index of the first update after which some candidate's weight is ≥ threshold, or -1."""
    hits = np.flatnonzero(log_w.max(axis=1) >= np.log(threshold))
    return int(hits[0]) if len(hits) else -1


class Conditioning(enum.Enum):
    """How a dependent component reads the pointers it depends on."""

    ARGMAX = "argmax"  # their most probable configuration (the binding the agent acts with)
    AVERAGE = "average"  # Σ_g w(g) P^l_O(· | g): a mixture over their weights


@dataclass
class _Subproblem:
    """The weights of one value of ψ(s)."""

    log_w: list[np.ndarray]
    updates: np.ndarray
    confirmed: dict[int, int] = field(default_factory=dict)


class FactoredPosterior:
    """Weight vectors w^l(·, ψ(s)) over the candidates of each component of a schema."""

    def __init__(self, schema: DeicticOptionSchema, nu: float = DEFAULT_NU, threshold: float = DEFAULT_THRESHOLD,
                 conditioning: Conditioning = Conditioning.ARGMAX) -> None:
        if not 0.0 < nu <= 1.0:
            raise DomainError("nu", "a floor in (0, 1]", repr(nu))
        if not 0.0 < threshold <= 1.0:
            raise DomainError("threshold", "a weight in (0, 1]", repr(threshold))
        self.schema = schema
        self.nu = nu
        self.threshold = threshold
        self.conditioning = Conditioning(conditioning)
        self.components = schema.components
        self.likelihoods = tuple(ProjectedLikelihood(schema, c) for c in self.components)
        self._component_of = {schema.pointer_index(p): l for l, c in enumerate(self.components) for p in c.pointers}
        self._subproblems: dict[tuple[int, ...], _Subproblem] = {}

    # --- state -------------------------------------------------------------------------------
    def _sub(self, key: tuple[int, ...]) -> _Subproblem:
        if key not in self._subproblems:
            self._subproblems[key] = _Subproblem(
                log_w=[np.full(lk.n_candidates, -np.log(lk.n_candidates)) for lk in self.likelihoods],
                updates=np.zeros(len(self.components), dtype=np.int64),
            )
        return self._subproblems[key]

    def reset(self) -> None:
        """Uniform weights, no updates counted, no confirmations, for every ψ(s)."""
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
        i = self.schema.pointer_index(pointer)
        return self._marginal(i, self._sub(key))

    def _marginal(self, pointer: int, sub: _Subproblem) -> np.ndarray:
        l = self._component_of[pointer]
        lk = self.likelihoods[l]
        w = np.exp(sub.log_w[l])
        k = lk.members.index(pointer)
        return np.bincount(lk.candidates[:, k], weights=w, minlength=len(self.schema.pointers[pointer]))

    # --- bindings and identification ------------------------------------------------------------
    def _binding(self, sub: _Subproblem, fixed: Mapping[int, int]) -> list[int]:
        out = []
        for i in range(len(self.schema.pointers)):
            if i in fixed:
                out.append(fixed[i])
            elif i in sub.confirmed:
                out.append(sub.confirmed[i])
            else:
                out.append(int(np.argmax(self._marginal(i, sub))))
        return out

    def binding(self, state: np.ndarray) -> Binding:
        """The most probable (or confirmed) configuration of every pointer in ψ(state)."""
        return tuple(self._binding(self._sub(self.schema.subproblem_key(state)), {}))

    def identified(self, pointer: str, key: tuple[int, ...] = ()) -> int | None:
        """The configuration identified for ``pointer`` (confirmed, or weight ≥ threshold), or None."""
        i = self.schema.pointer_index(pointer)
        sub = self._sub(key)
        if i in sub.confirmed:
            return sub.confirmed[i]
        w = self._marginal(i, sub)
        return int(np.argmax(w)) if w.max() >= self.threshold else None

    def confirm(self, pointer: str, configuration: int | str, key: tuple[int, ...] = ()) -> None:
        """Domain knowledge identified ``pointer``: bind it so from now on and stop updating it alone."""
        i = self.schema.pointer_index(pointer)
        self._sub(key).confirmed[i] = self.schema.configuration_index(pointer, configuration)

    # --- eq. 3 ----------------------------------------------------------------------------------
    def _fixed(self, fixed: Mapping[str | int, int | str] | None) -> dict[int, int]:
        out = {}
        for pointer, config in (fixed or {}).items():
            i = pointer if isinstance(pointer, int) else self.schema.pointer_index(pointer)
            out[i] = self.schema.configuration_index(self.schema.pointers[i].name, config)
        return out

    def _frozen_component(self, l: int, sub: _Subproblem, fixed: Mapping[int, int]) -> bool:
        return all(i in fixed or i in sub.confirmed for i in self.likelihoods[l].members)

    def _context_weights(self, lk: ProjectedLikelihood, sub: _Subproblem, fixed: Mapping[int, int]) -> np.ndarray:
        """(G,) weight of each joint configuration of the dependencies (for AVERAGE)."""
        marginals = []
        for i in lk.dependencies:
            pinned = fixed.get(i, sub.confirmed.get(i))
            marginals.append(np.eye(len(self.schema.pointers[i]))[pinned] if pinned is not None else self._marginal(i, sub))
        joint = np.ones(1)
        for m in marginals:
            joint = np.outer(joint, m).reshape(-1)
        return joint

    def update(self, state: np.ndarray, action: int, next_state: np.ndarray, fixed: Mapping[str | int, int | str] | None = None) -> None:
        """One eq. 3 update of every component from the world transition (s, a, s').

        ``fixed`` binds some pointers (an instruction): their components are not updated and
        the components that depend on them are conditioned on the given configuration.  (Pinning
        only part of a mutually dependent set leaves the set's joint update as it is.)
        Dependent components are conditioned on the binding as it stood before this transition.
        """
        state, next_state = np.asarray(state), np.asarray(next_state)
        sub = self._sub(self.schema.subproblem_key(state))
        pinned = self._fixed(fixed)
        before = self._binding(sub, pinned)
        context_weights = [self._context_weights(lk, sub, pinned) for lk in self.likelihoods]
        for l, lk in enumerate(self.likelihoods):
            if self._frozen_component(l, sub, pinned):
                continue
            if lk.dependencies and self.conditioning is Conditioning.AVERAGE:
                p = context_weights[l] @ lk.all_contexts(state[None], np.array([action]), next_state[None])[0]
            else:
                context = np.array([[before[i] for i in lk.dependencies]], dtype=np.int64) if lk.dependencies else None
                p = lk(state[None], np.array([action]), next_state[None], context)[0]
            sub.log_w[l] = eq3_log_update(sub.log_w[l], p, self.nu)
            sub.updates[l] += 1

    def update_batch(self, states: np.ndarray, actions: np.ndarray, next_states: np.ndarray,
                     fixed: Mapping[str | int, int | str] | None = None) -> list[np.ndarray | None]:
        """T consecutive updates, as :meth:`update` would make them one by one, in vectorized form.

        All transitions must share one value of ψ(s).  Returns, per component, the (T, C)
        normalised log weights after each update (None for a component left alone).
        With ARGMAX conditioning a dependent component reads, at each t, the argmax of its
        dependencies' weights before update t.
        """
        states, next_states = np.atleast_2d(states), np.atleast_2d(next_states)
        actions = np.asarray(actions, dtype=np.int64)
        keys = {self.schema.subproblem_key(s) for s in states} if self.schema.subproblem else {()}
        if len(keys) > 1:
            raise DomainError("update_batch", "transitions of a single subproblem ψ(s)", f"{len(keys)} subproblems")
        sub = self._sub(keys.pop())
        pinned = self._fixed(fixed)
        n = len(states)
        trajectories: list[np.ndarray | None] = [None] * len(self.components)
        # per pointer, its configuration before each update t (filled as components are done)
        before: dict[int, np.ndarray] = {}
        for l, lk in enumerate(self.likelihoods):
            if self._frozen_component(l, sub, pinned):
                for i in lk.members:
                    before[i] = np.full(n, pinned.get(i, sub.confirmed.get(i)), dtype=np.int64)
                continue
            if lk.dependencies and self.conditioning is Conditioning.AVERAGE:
                raise DomainError("update_batch", "ARGMAX conditioning (AVERAGE needs the step-by-step update)", "AVERAGE")
            context = np.stack([before[i] for i in lk.dependencies], axis=1) if lk.dependencies else None
            traj = log_weight_trajectory(sub.log_w[l], lk(states, actions, next_states, context), self.nu)
            prior = np.vstack([sub.log_w[l][None], traj[:-1]])
            for k, i in enumerate(lk.members):
                if i in pinned or i in sub.confirmed:
                    before[i] = np.full(n, pinned.get(i, sub.confirmed.get(i)), dtype=np.int64)
                    continue
                if len(lk.members) == 1:
                    before[i] = prior.argmax(axis=1)
                else:  # candidates are the C-order product of the members' configurations
                    joint = np.exp(prior).reshape(n, *(len(self.schema.pointers[j]) for j in lk.members))
                    others = tuple(1 + j for j in range(len(lk.members)) if j != k)
                    before[i] = joint.sum(axis=others).argmax(axis=1)
            sub.log_w[l] = traj[-1].copy()
            sub.updates[l] += n
            trajectories[l] = traj
        return trajectories
