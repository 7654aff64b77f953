"""Option-MDP parameters left unknown in eq. 3, integrated out per candidate: model-based
identification inside the compiled agents (paper §7: estimates "used in identifying" the roles).

Eq. 3 weighs candidate k by P^l_O(f(s), a, f(s')) with the option MDP's parameters fixed (the
paper's "common constant": one CHASE, one HOLD for every adversary).  With a parameter θ left
unknown, the evidence for "k plays the role" is instead the marginal likelihood

    P(J_1..t | k) = ∫ Π_τ P^l_O(J_τ | k; θ) p_k(θ) dθ,

accumulated step by step as log E_{p_k(θ | J_1..t-1)}[P^l_O(J_t | k; θ)], and each candidate
carries its own posterior p_k(θ | data): its estimate of the parameter *as if* it played the role.
Against the reference model (the ratio reading: k a benign walker), the weights are the
posterior P(k plays the role | data) of :func:`inference.parameters.role_posterior`, the
Bayesian answer to "which object behaves like a delayer, whatever its CHASE".

Each unknown parameter is named by the world parameter that sets it in the option MDP (the game's
``OPTION_CHASE``, ``OPTION_HOLD``: a schema's ``option_parameters``); :func:`unknown_parameters`
loads the option MDP at θ = 0, 1/2 and 1 and finds the features θ governs (their CPDs differ
between 0 and 1) and that no feature is governed by two parameters, so that the likelihood of a
weight component factorises into one factor per parameter times the ungoverned rest, and checks
each factor affine in θ (:meth:`UnknownParameter.check_affine`).  The integral is a Gauss–Legendre rule
with :data:`NODES` nodes on [0, 1]: exact (to rounding) while the product is a polynomial of degree
< 2·NODES — the first 2·NODES − 1 informative transitions under a polynomial prior such as the
uniform — and a smooth-integrand quadrature after that (its error is measured in the tests).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from fmdp.compile.jit import STRUCTURE_META, Meta, flat_model
from fmdp.errors import DomainError
from fmdp.model.mdp import StructuredMDP

from .parameters import governed_nodes

__all__ = ["NODES", "UnknownParameter", "unknown_parameters", "parse_unknown", "quadrature", "uniform_prior"]

#: Gauss–Legendre nodes of the per-candidate posterior over each unknown parameter.
NODES = 64
#: How far a governed table may stray from affinity in θ (P(1/2) against the mean of P(0) and P(1)).
AFFINE_TOLERANCE = 1e-12


def quadrature(n: int = NODES) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre nodes and weights on [0, 1] (the weights sum to 1)."""
    x, w = np.polynomial.legendre.leggauss(n)
    return (x + 1.0) / 2.0, w / 2.0


def uniform_prior(n: int = NODES) -> np.ndarray:
    """The uniform prior over θ as normalised quadrature masses."""
    return quadrature(n)[1].copy()


@dataclass(frozen=True, eq=False)
class UnknownParameter:
    """An option-MDP parameter left unknown: the option MDP at θ = 0 and 1, and the features it governs."""

    name: str
    at_zero: StructuredMDP
    at_half: StructuredMDP
    at_one: StructuredMDP
    governed: frozenset[str]

    def check_affine(self, features: frozenset[str], samples: int = 2000, seed: int = 0) -> None:
        """Refuse, in one line, a likelihood over ``features`` that is not affine in θ, on ``samples``
        transitions from uniformly drawn states and actions (next states drawn at θ = 1/2, where
        the support is the widest): the factor the quadrature integrates must be a θ + b (1 − θ).
        (A single CPD need not be: P(y' | x', ...) of a move is a ratio; the joint P(x', y' | ...) is a mixture.)"""
        rng = np.random.default_rng(seed)
        space = self.at_half.space
        states = rng.integers(0, space.cards, size=(samples, len(space.cards)))
        actions = rng.integers(0, len(self.at_half.actions), size=samples)
        next_states = self.at_half.sample_batch(states, actions, rng)
        p0, ph, p1 = (
            m.probability_batch(next_states=next_states, states=states, actions=actions, features=sorted(features))
            for m in (self.at_zero, self.at_half, self.at_one)
        )
        off = np.abs(ph - (p0 + p1) / 2)
        if off.size and off.max() > AFFINE_TOLERANCE:
            raise DomainError(
                f"unknown.{self.name}",
                f"a likelihood over {', '.join(sorted(features))} affine in it (P(1/2) = (P(0) + P(1)) / 2)",
                f"off by {off.max():.3g}",
            )


def parse_unknown(text: str | None) -> tuple[str, ...]:
    """``"OPTION_CHASE,OPTION_HOLD"`` as names (none for None)."""
    if text is None:
        return ()
    names = tuple(n.strip() for n in text.split(","))
    if not all(names) or len(set(names)) != len(names):
        raise DomainError("unknown", "distinct world parameter names NAME[,NAME...] that set the option MDP's parameters", repr(text))
    return names


def unknown_parameters(make_world: Callable[..., StructuredMDP], schema: str, names: Sequence[str]) -> tuple[UnknownParameter, ...]:
    """The option MDP of ``schema`` with each world parameter of ``names`` at 0, 1/2 and 1 (``make_world(**overrides)``
    loads the world), the features each governs (by one parameter at most, some weight component's), each
    component's factor checked affine."""
    world = make_world()
    declared = world.schemas[schema].option_mdp
    components = [frozenset(c.features) for c in world.schemas[schema].components]
    out, owner = [], {}
    for name in names:
        if name not in world.parameters:
            raise DomainError("unknown", f"one of the world's parameters ({', '.join(sorted(world.parameters))})", repr(name))
        at = {v: make_world(**{name: v}).schemas[schema].option_mdp for v in (0.0, 0.5, 1.0)}
        governed = set()
        for option in at.values():
            _check_layout(declared, option, name)
        for i in governed_nodes(at[0.0], at[1.0]):
            node = at[0.0].compiled[0].nodes[i]
            if node.name in owner:
                raise DomainError(
                    f"unknown.{name}", "features governed by one unknown parameter each", f"{node.name} also by {owner[node.name]}"
                )
            owner[node.name] = name
            governed.add(node.name)
        parameter = UnknownParameter(name, at[0.0], at[0.5], at[1.0], frozenset(governed))
        if not any(parameter.governed & c for c in components):
            raise DomainError(
                f"unknown.{name}",
                f"a parameter that governs some weight component's features ({', '.join(sorted(frozenset().union(*components)))})",
                f"only {', '.join(sorted(governed))}" if governed else "no table changes with it",
            )
        for c in components:
            if parameter.governed & c:
                parameter.check_affine(parameter.governed & c)
        out.append(parameter)
    return tuple(out)


def _check_layout(declared: StructuredMDP, option: StructuredMDP, name: str) -> None:
    """The candidates kernels read the tables at θ with the declared model's structure: refuse a parameter that changes it."""
    a, b = flat_model(declared), flat_model(option)
    same = (
        a.log_prob.shape == b.log_prob.shape
        and np.array_equal(a.meta[:, list(STRUCTURE_META)], b.meta[:, list(STRUCTURE_META)])
        and np.array_equal(a.block, b.block)
        and np.array_equal(a.parents, b.parents)
    )
    for i, node in enumerate(declared.compiled[0].nodes if same else ()):  # the auxiliary nodes' values (the kernels compute them)
        rows = slice(int(a.meta[i, Meta.ROW_START]), int(a.meta[i, Meta.ROW_START]) + len(node.argmax))
        same = same and (not node.auxiliary or np.array_equal(a.argmax[rows], b.argmax[rows]))
    if not same:
        raise DomainError(
            f"unknown.{name}",
            "a parameter that changes the option MDP's probabilities, not its structure or deterministic nodes",
            "a different structure",
        )
