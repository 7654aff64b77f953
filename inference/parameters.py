"""Bayesian estimates of a world's declared parameters from observed transitions (paper §7: the
CHASE and HOLD of every adversary, "updated ... to be later used in identifying").

A parameter θ ∈ [0, 1] of a CPD family enters the game's tables as a mixture — a chasing step
with probability CHASE, else a walk step; a hold that persists with probability HOLD — so the
likelihood of an observed transition over the features the parameter governs is *affine* in θ:

    L_t(θ) = P_J(s'_t | s_t, a_t; θ) = a_t θ + b_t (1 − θ),   a_t = L_t(1), b_t = L_t(0).

:class:`AffineParameter` reads (a_t, b_t) off the declared model itself, by loading the world
at θ = 0 and θ = 1 and evaluating eq. 2 over the features J, and checks the affinity at θ = 1/2
on every batch (a family that is not affine in its parameter is refused in one line).

:class:`BetaMixturePosterior` is the exact posterior under a Beta(α, β) prior. Since every factor
is a polynomial of degree one, the posterior after n informative observations is

    p(θ | data) ∝ Σ_k w_k θ^(α+k−1) (1 − θ)^(β+n−k−1),   k = 0..n,

a mixture of Beta(α + k, β + n − k) (the Bernstein form of Π_t L_t): the family is closed under
the update, as a conjugate family is, and each update maps w_k to a_t w_{k−1} + b_t w_k.  A
Bernoulli observation (b_t = 0 or a_t = 0, as for HOLD while the agent is held) moves α or β
by one — the Beta–Bernoulli update — and a transition that says nothing (a_t = b_t) changes
nothing; one that no θ explains (a_t = b_t = 0) is counted apart.  Weights are kept in log space; components whose mixture weight falls below
e^−745 of the largest (under the smallest positive double) are dropped, so the posterior is
exact to double precision while its support stays a few standard deviations wide.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np
from scipy.special import betaln, logsumexp

from fmdp.compile.jit import Meta, flat_model
from fmdp.errors import DomainError
from fmdp.model.mdp import StructuredMDP

__all__ = ["AffineParameter", "BetaMixturePosterior", "RoleIdentification", "governed_nodes", "log_evidence", "role_posterior"]

#: Components whose log mixture weight is this far below the top are dropped (exp(-745) is 0 in double).
NEGLIGIBLE = 745.0


def governed_nodes(at_zero: StructuredMDP, at_one: StructuredMDP) -> list[int]:
    """The stochastic nodes (indices in the compiled model) whose tables differ between one model
    declared with a parameter at 0 and at 1: the nodes the parameter governs."""
    zero, one = flat_model(at_zero), flat_model(at_one)
    out = []
    for i, node in enumerate(at_zero.compiled[0].nodes):
        rows = slice(int(zero.meta[i, Meta.LOG_PROB_START]), int(zero.meta[i, Meta.LOG_PROB_START]) + node.prob.size)
        if not node.auxiliary and not np.array_equal(zero.log_prob[rows], one.log_prob[rows]):
            out.append(i)
    return out


class AffineParameter:
    """The coefficients (a_t, b_t) of a parameter θ's likelihood over ``features``, from the world
    declared at θ = 0 and θ = 1 (``world_at(theta)`` loads it: e.g.
    ``lambda c: fmdp.make("deictic_game", CHASE=c, DELAYER=3)`` with features ("x3", "y3"))."""

    def __init__(self, name: str, world_at: Callable[[float], StructuredMDP], features: Iterable[str], tolerance: float = 1e-12) -> None:
        self.name, self.features, self.tolerance = name, tuple(features), tolerance
        self.at_one, self.at_zero, self.at_half = world_at(1.0), world_at(0.0), world_at(0.5)
        for world in (self.at_one, self.at_zero, self.at_half):
            world.features(self.features)  # unknown names: one located error

    def coefficients(
        self, states: np.ndarray, actions: np.ndarray, next_states: np.ndarray, features: Iterable[str] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(a, b) per transition: the likelihood over the features (or ``features``: another set θ governs) at θ = 1 and at θ = 0."""
        features = self.features if features is None else tuple(features)
        a, b, half = (
            w.probability_batch(next_states=next_states, states=states, actions=actions, features=features)
            for w in (self.at_one, self.at_zero, self.at_half)
        )
        off = np.abs(half - (a + b) / 2)
        if off.size and off.max() > self.tolerance:
            t = int(off.argmax())
            raise DomainError(
                f"parameter {self.name}",
                f"a likelihood over {', '.join(features)} affine in it (P(1/2) = (P(0) + P(1)) / 2)",
                f"P(1/2) = {half[t]:.6g} against {(a[t] + b[t]) / 2:.6g} (transition {t})",
            )
        return a, b


class BetaMixturePosterior:
    """The exact posterior over θ ∈ [0, 1] from observations whose likelihood is affine in θ
    (module docstring): a mixture of Betas, updated in log space, never approximated."""

    def __init__(self, alpha: float = 1.0, beta: float = 1.0) -> None:
        if not (alpha > 0 and beta > 0):
            raise DomainError("prior", "Beta(alpha, beta) with alpha, beta > 0", f"Beta({alpha}, {beta})")
        self.prior = (float(alpha), float(beta))
        self.alpha, self.beta = float(alpha), float(beta)  # the prior, plus every Bernoulli observation
        self.log_scale = 0.0  # the constant factors taken out of the likelihood so far (for the evidence)
        self.first = 0  # k of the first kept component
        self.log_w = np.zeros(1)  # monomial weights of components first, first + 1, ...
        self.n = 0  # mixed observations
        self.observations = 0
        self.impossible = 0  # transitions no value of θ explains (a = b = 0)

    # --- the update ---------------------------------------------------------------------------------------
    def observe(self, a: float, b: float) -> None:
        """Multiply the posterior by a θ + b (1 − θ) (a, b ≥ 0).  A transition that no θ explains
        (a = b = 0: the model is wrong about it, e.g. a benign adversary scored as the delayer
        moving while it should hold) says nothing about θ: it is counted in :attr:`impossible`."""
        if a < 0 or b < 0 or not np.isfinite(a + b):
            raise DomainError("likelihood coefficients", "a, b >= 0 and finite", f"a = {a}, b = {b}")
        self.observations += 1
        if a == b:
            if a == 0.0:
                self.impossible += 1
            else:
                self.log_scale += np.log(a)
            return
        if b == 0.0:  # a θ
            self.alpha += 1.0
            self.log_scale += np.log(a)
            return
        if a == 0.0:  # b (1 − θ)
            self.beta += 1.0
            self.log_scale += np.log(b)
            return
        grown = np.full(len(self.log_w) + 1, -np.inf)
        grown[1:] = self.log_w + np.log(a)  # θ · component k -> k + 1
        grown[:-1] = np.logaddexp(grown[:-1], self.log_w + np.log(b))  # (1 − θ) · component k -> k
        self.log_w = grown
        self.n += 1
        self._prune()

    def observe_batch(self, a: np.ndarray, b: np.ndarray) -> None:
        """:meth:`observe` for each (a_t, b_t) in turn."""
        for a_t, b_t in zip(np.asarray(a, dtype=float), np.asarray(b, dtype=float)):
            self.observe(a_t, b_t)

    def _prune(self) -> None:
        log_pi = self._log_pi_unnormalised()
        keep = np.flatnonzero(log_pi >= log_pi.max() - NEGLIGIBLE)
        lo, hi = int(keep[0]), int(keep[-1]) + 1
        if lo > 0 or hi < len(self.log_w):
            self.first += lo
            self.log_w = self.log_w[lo:hi]
        top = self.log_w.max()
        self.log_w -= top
        self.log_scale += top

    # --- the posterior -------------------------------------------------------------------------------------
    @property
    def components(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(mixture weights, alphas, betas) of the kept Beta components."""
        log_pi = self._log_pi_unnormalised()
        k = self.first + np.arange(len(self.log_w))
        return np.exp(log_pi - logsumexp(log_pi)), self.alpha + k, self.beta + self.n - k

    def _log_pi_unnormalised(self) -> np.ndarray:
        k = self.first + np.arange(len(self.log_w))
        return self.log_w + betaln(self.alpha + k, self.beta + self.n - k)

    def log_evidence(self) -> float:
        """log ∫ Π_t L_t(θ) p(θ) dθ: how well "θ governs these transitions, θ unknown" explains them
        (−inf if one of them is impossible at every θ)."""
        if self.impossible:
            return -np.inf
        return float(self.log_scale + logsumexp(self._log_pi_unnormalised()) - betaln(*self.prior))

    def mean(self) -> float:
        pi, a, b = self.components
        return float(pi @ (a / (a + b)))

    def variance(self) -> float:
        pi, a, b = self.components
        m = a / (a + b)
        second = m * (a + 1) / (a + b + 1)
        return float(pi @ second - self.mean() ** 2)

    def pdf(self, theta: np.ndarray) -> np.ndarray:
        """The posterior density at ``theta``."""
        from scipy.stats import beta as beta_distribution

        pi, a, b = self.components
        theta = np.asarray(theta, dtype=float)
        return np.tensordot(
            pi, beta_distribution.pdf(theta[None, ...], a.reshape(-1, *([1] * theta.ndim)), b.reshape(-1, *([1] * theta.ndim))), 1
        )


def log_evidence(world: StructuredMDP, features: Iterable[str], states: np.ndarray, actions: np.ndarray, next_states: np.ndarray) -> float:
    """log Π_t P_J(s'_t | s_t, a_t) under ``world`` (every parameter known): a fixed hypothesis's evidence."""
    with np.errstate(divide="ignore"):
        return float(
            np.log(world.probability_batch(next_states=next_states, states=states, actions=actions, features=tuple(features))).sum()
        )


def role_posterior(role: np.ndarray, other: np.ndarray) -> np.ndarray:
    """P(candidate k plays the role | data), uniform prior, exactly one candidate playing it: each
    candidate's log evidence as the role player (``role[k]``, e.g. :meth:`BetaMixturePosterior.log_evidence`
    with its parameter unknown) against its log evidence otherwise (``other[k]``, e.g. :func:`log_evidence`
    under a model where it is benign).  Model-based identification, beside eq. 3's weights."""
    role, other = np.asarray(role, dtype=float), np.asarray(other, dtype=float)
    if role.shape != other.shape or role.ndim != 1 or not len(role):
        raise DomainError("evidence", "two vectors of one log evidence per candidate", f"shapes {role.shape} and {other.shape}")
    with np.errstate(invalid="ignore"):
        log_odds = np.where(role == -np.inf, -np.inf, role - other)  # the others' "otherwise" terms are common to every hypothesis
    if np.isposinf(log_odds).any():  # only it can be otherwise-impossible: certain
        return np.isposinf(log_odds) / np.isposinf(log_odds).sum()
    if np.isneginf(log_odds).all():
        raise DomainError("evidence", "a candidate that can play the role (finite evidence)", "every candidate refuted")
    return np.exp(log_odds - logsumexp(log_odds))


class RoleIdentification:
    """Model-based identification of one pointer's role, beside eq. 3's weights: for each of its
    configurations k, the evidence of k's features as the role player with ``parameter`` unknown
    (a :class:`BetaMixturePosterior` over the coefficients of ``role_world(k, θ)``) against their
    evidence in ``other_world(k)`` (k not playing it), turned into P(k plays the role | data) by
    :func:`role_posterior`; each candidate's parameter estimate comes with it.  For the game's
    delayer: ``role_world = lambda k, c: fmdp.make("deictic_game", DELAYER=k + 1, RETRIEVER=..., CHASE=c)``."""

    def __init__(
        self,
        schema,
        pointer: str,
        parameter: str,
        role_world: Callable[[int, float], StructuredMDP],
        other_world: Callable[[int], StructuredMDP],
        prior: tuple[float, float] = (1.0, 1.0),
    ) -> None:
        declared = schema.pointers[schema.pointer_index(pointer)]
        self.pointer, self.labels = pointer, tuple(declared.labels)
        self.features = [tuple(c) for c in declared.configurations]
        self.affine = [AffineParameter(parameter, lambda theta, k=k: role_world(k, theta), f) for k, f in enumerate(self.features)]
        self.others = [other_world(k) for k in range(len(self.features))]
        self.posteriors = [BetaMixturePosterior(*prior) for _ in self.features]
        self.other_log = np.zeros(len(self.features))

    def observe_batch(self, states: np.ndarray, actions: np.ndarray, next_states: np.ndarray) -> None:
        """Every candidate's two evidences, on B transitions (s, a, s')."""
        for k, (affine, posterior, other) in enumerate(zip(self.affine, self.posteriors, self.others)):
            posterior.observe_batch(*affine.coefficients(states, actions, next_states))
            self.other_log[k] += log_evidence(other, self.features[k], states, actions, next_states)

    def observe(self, state: np.ndarray, action: int, next_state: np.ndarray) -> None:
        self.observe_batch(np.asarray(state)[None], np.array([action]), np.asarray(next_state)[None])

    def probabilities(self) -> np.ndarray:
        """P(candidate k plays the role | data), uniform prior over the candidates."""
        return role_posterior(np.array([p.log_evidence() for p in self.posteriors]), self.other_log)

    def identified(self, threshold: float = 0.9) -> str | None:
        """The label of the candidate whose probability reached ``threshold``, else None."""
        p = self.probabilities()
        return self.labels[int(p.argmax())] if p.max() >= threshold else None

    def estimates(self) -> np.ndarray:
        """Each candidate's posterior mean of the parameter, as if it played the role."""
        return np.array([p.mean() for p in self.posteriors])
