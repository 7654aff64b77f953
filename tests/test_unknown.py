"""Unknown option-MDP parameters integrated out per candidate (inference.unknown): the compiled
model-based reading against an independent computation — each candidate's projected transitions
scored by the option MDP at θ = 0 and 1 (pgmpy-checked probability_batch), the exact Beta-mixture
posterior of inference.parameters, the reference model — and its errors."""

import numpy as np
import pytest

from domains.deictic_game.settings import SCHEMA, agent_config, canonical_world, game_kernels
from fmdp.errors import DomainError
from inference import FactoredPosterior
from inference.agents import AgentKernels, run_if
from inference.analysis import simulate
from inference.compiled import CompiledPosterior, bind
from inference.parameters import BetaMixturePosterior
from inference.unknown import NODES, quadrature, unknown_parameters

NU = 0.01


@pytest.fixture(scope="module")
def world():
    return canonical_world(CHASE=0.7)


@pytest.fixture(scope="module")
def chase(world):
    return unknown_parameters(lambda **o: canonical_world(CHASE=0.7, **o), SCHEMA, ["OPTION_CHASE"])


def test_quadrature_integrates_polynomials_of_degree_below_twice_the_nodes():
    theta, w = quadrature()
    rng = np.random.default_rng(0)
    a, b = rng.random(2 * NODES - 1), rng.random(2 * NODES - 1)
    exact = BetaMixturePosterior()
    exact.observe_batch(a, b)
    log_q = np.log(w @ np.prod(a[:, None] * theta + b[:, None] * (1 - theta), axis=0))
    assert abs(log_q - exact.log_evidence()) < 1e-10


def test_the_game_chase_governs_each_adversary_move_and_hold_no_component(world, chase):
    assert chase[0].governed == {"dx", "dy", "rx", "ry"}
    with pytest.raises(
        DomainError, match=r"unknown.OPTION_HOLD: expected a parameter that governs some weight component's features .*found only held"
    ):
        unknown_parameters(lambda **o: canonical_world(**o), SCHEMA, ["OPTION_HOLD"])
    with pytest.raises(
        DomainError,
        match=r"unknown.SLIP: expected a parameter that governs some weight component.s features .*found no table changes with it",
    ):
        unknown_parameters(lambda **o: canonical_world(**o), SCHEMA, ["SLIP"])


def test_a_factor_that_is_not_affine_is_refused(chase):
    with pytest.raises(DomainError, match=r"unknown.OPTION_CHASE: expected a likelihood over dy affine in it"):
        chase[0].check_affine(frozenset({"dy"}))  # P(y' | x', ...) of a move is a ratio of mixtures
    chase[0].check_affine(frozenset({"dx", "dy"}))


def oracle(world, chase, states, actions, next_states, likelihood):
    """The delayer's log weights after each step and each candidate's CHASE estimate, computed apart."""
    schema = world.schemas[SCHEMA]
    reference = schema.reference
    oa = schema.option_action_of[actions]
    n = len(schema.pointers[0].configurations)
    steps = np.zeros((len(states), n))
    means = np.zeros(n)
    for c in range(n):
        binding = (c, (c + 1) % n)  # the delayer's features J = (dx, dy) read only its own slots
        s, s2 = schema.project(states, binding), schema.project(next_states, binding)
        a, b = (
            m.probability_batch(next_states=s2, states=s, actions=oa, features=["dx", "dy"]) for m in (chase[0].at_one, chase[0].at_zero)
        )
        posterior, before = BetaMixturePosterior(), 0.0
        for t in range(len(states)):
            if a[t] == b[t] == 0:  # no θ explains it: floored, the posterior left as it was
                steps[t, c] = np.log(NU)
                continue
            posterior.observe(a[t], b[t])
            after = posterior.log_evidence()
            steps[t, c] = max(np.log(NU), after - before)
            before = after
        if likelihood == "ratio":
            with np.errstate(divide="ignore"):
                steps[:, c] -= np.maximum(
                    np.log(NU), np.log(reference.probability_batch(next_states=s2, states=s, actions=oa, features=["dx", "dy"]))
                )
        means[c] = posterior.mean()
    log_w = np.cumsum(steps, axis=0) - np.log(n)
    return log_w - np.logaddexp.reduce(log_w, axis=1, keepdims=True), means


@pytest.mark.parametrize("likelihood", ["projected", "ratio"])
def test_compiled_marginal_weights_equal_the_exact_beta_mixture(world, chase, likelihood):
    """Within 2·NODES − 1 steps the quadrature is exact: the compiled weights and estimates are the oracle's."""
    rng = np.random.default_rng(3)
    states, actions, next_states = simulate(world, 120, rng)
    compiled = CompiledPosterior(FactoredPosterior(world.schemas[SCHEMA], likelihood=likelihood, identification="none", nu=NU), chase)
    state = compiled.new_state()
    m = len(world.space)
    got = np.zeros((len(states), 8))
    for t, (s, a, n) in enumerate(zip(states, actions, next_states)):
        bind(state.arrays, compiled.schema.arrays)
        compiled.observe(np.concatenate([s, n]), m, np.arange(m), int(a), state)
        got[t] = state.log_w[0, :8]
    expected, means = oracle(world, chase, states, actions, next_states, likelihood)
    assert np.abs(got - expected).max() < 1e-9
    assert np.abs(state.estimates()[0, :8, 0] - means).max() < 1e-9
    fixed = CompiledPosterior(FactoredPosterior(world.schemas[SCHEMA], likelihood=likelihood, identification="none", nu=NU))
    other = fixed.new_state()
    for s, a, n in zip(states, actions, next_states):
        bind(other.arrays, fixed.schema.arrays)
        fixed.observe(np.concatenate([s, n]), m, np.arange(m), int(a), other)
    assert np.abs(other.log_w[0, :8] - state.log_w[0, :8]).max() > 1e-3  # θ unknown is not θ fixed


def test_quadrature_error_on_long_blocks_is_small(world, chase):
    """Past 2·NODES − 1 informative steps the rule approximates: measured on 1,500 steps of the true delayer."""
    rng = np.random.default_rng(4)
    states, actions, next_states = simulate(world, 1500, rng)
    compiled = CompiledPosterior(FactoredPosterior(world.schemas[SCHEMA], likelihood="projected", identification="none", nu=1e-300), chase)
    state = compiled.new_state()
    m = len(world.space)
    for s, a, n in zip(states, actions, next_states):
        bind(state.arrays, compiled.schema.arrays)
        compiled.observe(np.concatenate([s, n]), m, np.arange(m), int(a), state)
    schema = world.schemas[SCHEMA]
    s, s2 = schema.project(states, (0, 1)), schema.project(next_states, (0, 1))
    oa = schema.option_action_of[actions]
    exact = BetaMixturePosterior()
    exact.observe_batch(
        *(u.probability_batch(next_states=s2, states=s, actions=oa, features=["dx", "dy"]) for u in (chase[0].at_one, chase[0].at_zero))
    )
    assert abs(state.estimates()[0, 0, 0] - exact.mean()) < 1e-3  # the true delayer's CHASE estimate
    assert abs(exact.mean() - 0.7) < 0.05


@pytest.mark.slow
def test_agents_read_unknown_parameters_and_refuse_them_without_a_loader():
    kernels = game_kernels()
    config = agent_config(episodes=20, nlearn=20, likelihood="ratio", identify="threshold", unknown="OPTION_CHASE")
    unknown, fixed = (
        run_if(kernels, config, 5),
        run_if(kernels, agent_config(episodes=20, nlearn=20, likelihood="ratio", identify="threshold"), 5),
    )
    assert not np.array_equal(unknown["delayer_updates"], fixed["delayer_updates"])
    bare = AgentKernels(canonical_world(), SCHEMA)
    with pytest.raises(DomainError, match="unknown: expected agent kernels built with make_world"):
        run_if(bare, config, 5)
    with pytest.raises(DomainError, match="unknown: expected one of the world's parameters"):
        run_if(kernels, agent_config(episodes=2, nlearn=2, unknown="CHASEE"), 5)
