"""Estimating a world's declared parameters inside an IF run, and using the estimates (paper §7).

The paper's next step: with the roles named by the teacher, estimate the adversaries' CHASE and
HOLD from what they do, and use the estimates where the agents otherwise assume "a common
constant".  :func:`run_if_estimating` is that IF run in two stages:

1. the first ``after`` episodes (rounded up to whole role blocks and IFgreedy cycles) are IF as
   usual, the option MDP at its declared parameters; every world transition whose roles the
   teacher had named (all pointers instructed) is kept (:class:`inference.agents.TransitionBuffer`,
   up to ``capacity``), in the world's own labels;
2. the posterior of each :class:`Estimated` parameter is computed from them exactly
   (:class:`inference.parameters.BetaMixturePosterior`, uniform prior, the likelihood's
   coefficients read off the world declared at θ = 0 and 1 by :class:`inference.parameters.AffineParameter`),
   and the rest of the run plays with the option MDP's parameters set to the posterior means (as
   declared if no instruction came: the estimates are then the prior's) —
   which moves eq. 3's likelihoods (IF learns on the world itself; the option MDP is the model its
   weights read).  Q carries over: the option MDP's states do not change.

The run records, besides the agents' own arrays, per episode of stage 1 each parameter's
posterior mean and standard deviation after it (``estimate_NAME``, ``estimate_sd_NAME``: the
estimate over episodes), the world's value (``truth_NAME``) and the value stage 2 used
(``option_NAME``).

**Per object** (§7's "all 8 adversaries"): a parameter declared with ``by_pointer`` (the features
it governs when an object plays each pointer, in the canonical world's labels) is also estimated
for each object apart, from the told transitions in which that object played a role
(:attr:`inference.agents.TransitionBuffer.roles`): ``object_estimate_NAME``, ``object_sd_NAME``,
``object_told_NAME`` (its transitions) and, in a heterogeneous world (``objects``: per-object
values, :class:`inference.objects.ObjectParameters`), ``object_truth_NAME``.  When stage 2 reads
the option parameter as unknown (``config.unknown``: model-based identification), each
candidate's prior over it is its object's stage-1 posterior — the estimates "used in identifying".
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from fmdp.compile.jit import FastRandom
from fmdp.errors import DomainError
from fmdp.model.mdp import StructuredMDP

from .agents import AgentConfig, AgentKernels, Evaluation, TransitionBuffer, _world_phase
from .objects import ObjectParameters
from .parameters import AffineParameter, BetaMixturePosterior
from .unknown import NODES, parse_unknown, quadrature

__all__ = ["Estimated", "run_if_estimating", "stage_length", "estimates_over_episodes"]


@dataclass(frozen=True)
class Estimated:
    """A parameter to estimate: its name among the world's parameters, the option-MDP parameter the
    estimate sets (a world parameter that reaches the option, e.g. ``OPTION_CHASE``), and the world
    features its likelihood reads (the canonical role player's: ``("x1", "y1")`` for the delayer)."""

    name: str
    option: str
    features: tuple[str, ...]
    by_pointer: Mapping[str, tuple[str, ...]] | None = None  # per object: the features it governs when the object plays each pointer


def stage_length(after: int, config: AgentConfig) -> int:
    """``after`` rounded up to whole role blocks, IFgreedy cycles and fixed-schedule periods, so that
    stage 2 continues the run's schedules where stage 1 left them."""
    period = math.lcm(config.role_block or 1, config.greedy_every, config.instruction_every or 1)
    return -(-after // period) * period


def estimates_over_episodes(
    parameter: AffineParameter, buffer: TransitionBuffer, counts: np.ndarray
) -> tuple[np.ndarray, np.ndarray, BetaMixturePosterior]:
    """The posterior mean and sd after each episode (``counts``: the buffer's count after it), and the final posterior."""
    a, b = parameter.coefficients(*buffer.transitions()) if buffer.count else (np.zeros(0), np.zeros(0))
    posterior = BetaMixturePosterior()
    means, sds = np.zeros(len(counts)), np.zeros(len(counts))
    seen, mean, sd = 0, posterior.mean(), posterior.variance() ** 0.5
    for e, count in enumerate(counts):
        if count > seen:  # the moments change only when the posterior does
            posterior.observe_batch(a[seen:count], b[seen:count])
            seen, mean, sd = int(count), posterior.mean(), posterior.variance() ** 0.5
        means[e], sds[e] = mean, sd
    return means, sds, posterior


def _per_object(affine: AffineParameter, buffer: TransitionBuffer, schema, parameter: Estimated, out: dict) -> list[BetaMixturePosterior]:
    """Each object's posterior of ``parameter`` from the told transitions in which it played a role
    (over the features the role's ``by_pointer`` entry names), with its mean, sd and count into ``out``."""
    n = len(schema.pointers[0].configurations)
    states, actions, next_states = buffer.transitions()
    roles = buffer.roles[: buffer.count]
    posteriors, told = [BetaMixturePosterior() for _ in range(n)], np.zeros(n, dtype=np.int64)
    for pointer, features in parameter.by_pointer.items() if buffer.count else ():
        column = roles[:, schema.pointer_index(pointer)]
        a, b = affine.coefficients(states, actions, next_states, features)
        for k in range(n):
            posteriors[k].observe_batch(a[column == k], b[column == k])
            told[k] += int((column == k).sum())
    out[f"object_estimate_{parameter.name}"] = np.array([p.mean() for p in posteriors])
    out[f"object_sd_{parameter.name}"] = np.array([p.variance() ** 0.5 for p in posteriors])
    out[f"object_told_{parameter.name}"] = told
    return posteriors


def _priors(kernels: AgentKernels, config: AgentConfig, posteriors: Mapping[str, list[BetaMixturePosterior]]) -> np.ndarray:
    """The unknown parameters' prior per component and candidate: the candidate's object's posterior
    where one was estimated (its density at the quadrature nodes, times their weights), else uniform."""
    state = kernels.posterior(config).new_state()
    prior = state.prior.copy()
    theta, weights = quadrature(NODES)
    for p, name in enumerate(parse_unknown(config.unknown)):
        for k, posterior in enumerate(posteriors.get(name, ())):
            mass = weights * posterior.pdf(theta)  # the posterior at the quadrature's resolution
            if not mass.sum() > 0:  # narrower than the nodes' spacing: all on the node nearest its mean
                mass = (np.arange(len(theta)) == np.abs(theta - posterior.mean()).argmin()).astype(float)
            prior[:, k, p] = mass / mass.sum()
    return prior


def run_if_estimating(
    make_world: Callable[..., StructuredMDP],
    parameters: Mapping,
    schema: str | None,
    config: AgentConfig,
    seed: int,
    estimated: Sequence[Estimated],
    after: int,
    capacity: int = 20_000,
    objects: Mapping[str, Sequence[float]] | None = None,
) -> dict[str, np.ndarray]:
    """IF over ``nlearn + episodes`` episodes that estimates ``estimated`` in its first ``after``
    and plays the rest on the option MDP at the estimates (module docstring).  ``make_world(**p)``
    loads the world (``parameters`` and the estimates' option parameters among ``p``); ``objects``:
    per-object values of world parameters (a heterogeneous world)."""
    total = config.nlearn + config.episodes
    first = stage_length(after, config)
    if not 0 < first < total:
        raise DomainError("estimate_after", f"a first stage of 1 to {total - 1} episodes (whole role blocks: {first} here)", str(after))
    world_with = lambda **other: make_world(**{**parameters, **other})
    kernels = AgentKernels(world_with(), schema, world_with)
    per_object = ObjectParameters(world_with, kernels.schema.name, objects) if objects else None
    rng = np.random.default_rng(seed)
    fast = FastRandom(rng)
    q = kernels.new_q(config.salient)
    buffer = TransitionBuffer(len(kernels.world.space), capacity)
    evaluation = Evaluation(rng, len(kernels.schema.pointers))
    phase = dict(learn=True, schedule=True, instruct=True, evaluation=evaluation, objects=per_object)
    out = _world_phase(kernels, config, first, q, rng, fast, told=buffer, **phase)
    counts = out.pop("told_count")
    found, posteriors = {}, {}
    for parameter in estimated:  # no told transition (no instruction came): the prior's estimates, the option MDP as declared
        affine = AffineParameter(parameter.name, lambda theta: world_with(**{parameter.name: theta}), parameter.features)
        means, sds, posterior = estimates_over_episodes(affine, buffer, counts)
        out[f"estimate_{parameter.name}"], out[f"estimate_sd_{parameter.name}"] = means, sds
        out[f"truth_{parameter.name}"] = np.array(float(kernels.world.parameters[parameter.name]))
        if buffer.count:
            found[parameter.option] = float(posterior.mean())
        out[f"option_{parameter.name}"] = np.array(found.get(parameter.option, float(kernels.world.parameters[parameter.option])))
        if parameter.by_pointer:
            posteriors[parameter.option] = _per_object(affine, buffer, kernels.schema, parameter, out)
            if objects and parameter.name in objects:
                out[f"object_truth_{parameter.name}"] = np.asarray(objects[parameter.name], dtype=float)
    out["told_transitions"] = np.array(buffer.count)
    later = AgentKernels(world_with(**found), schema, lambda **other: world_with(**{**found, **other}))
    prior = _priors(later, config, posteriors) if posteriors and config.unknown else None
    evaluation.offset = first
    rest = _world_phase(later, config, total - first, q, rng, fast, prior=prior, **phase)
    for key, value in rest.items():
        if key != "role_block":
            out[key] = np.concatenate([out[key], value])
    return out
