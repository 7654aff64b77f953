"""The compiled (numba) sampler against the numpy reference and against eq. 2."""

import numpy as np
import pytest
from scipy import stats

import fmdp
from helpers import random_mdp
from fmdp.compile.codegen import random_rollout
from fmdp.compile.jit import FastRandom, flat_model, flatten_model, step, step_with_uniforms


class ScriptedUniforms:
    """A stand-in Generator whose random() returns given uniforms in order."""

    def __init__(self, uniforms):
        self.uniforms = list(uniforms)

    def random(self, n):
        return np.array([self.uniforms.pop(0) for _ in range(n)])


def assert_same_as_numpy(mdp, steps, seed):
    flat = flatten_model(mdp.compiled[0])
    rng = np.random.default_rng(seed)
    s = mdp.sample_initial(rng)
    for _ in range(steps):
        u = rng.random(flat.n_stochastic)
        a = int(rng.integers(len(mdp.actions)))
        ours = step_with_uniforms(flat, s, a, u)
        reference = mdp.compiled[0].sample(s[None], a, ScriptedUniforms(u))[0]
        np.testing.assert_array_equal(ours, reference)
        s = mdp.sample_initial(rng) if mdp.is_terminal(ours) else ours


def test_same_uniforms_same_next_states_on_the_game():
    assert_same_as_numpy(fmdp.make("deictic_game"), 500, seed=0)


def mergeable_random_mdps(count):
    """The first ``count`` random MDPs (seeds 0, 1, ...) whose actions compile into one model."""
    found = []
    for seed in range(500):
        mdp = random_mdp(seed, n_features=4, n_aux=2, intra=0.5, n_actions=2)
        if len(mdp.compiled) == 1:
            found.append((seed, mdp))
        if len(found) == count:
            return found
    raise AssertionError("the generator should produce mergeable MDPs")


def test_same_uniforms_same_next_states_on_random_networks():
    """Intra-slice arcs, auxiliary nodes and several actions merged into one model."""
    chosen = mergeable_random_mdps(4)
    parents = [p for _, mdp in chosen for net in mdp.networks.values() for c in net.cpds.values() for p in c.parents]
    assert any(p.endswith("'") for p in parents) and any(p.startswith("a") for p in parents)
    for seed, mdp in chosen:
        assert_same_as_numpy(mdp, 300, seed)


def test_compiled_sampler_matches_probability(coffee):
    flat = flat_model(coffee)
    fast = FastRandom(np.random.default_rng(7))
    s = coffee.space.values({"huc": "no", "hrc": "yes", "w": "no", "r": "yes", "u": "no", "l": "office"})
    draws = np.array([coffee.space.encode(step(flat, s, 0, fast)) for _ in range(20_000)])
    all_next = coffee.space.all_values()
    expected = coffee.probability_batch(next_states=all_next, states=np.tile(s, (len(all_next), 1)), actions=0) * len(draws)
    observed = np.bincount(draws, minlength=coffee.space.size)
    assert observed[expected == 0].sum() == 0
    keep = expected > 0
    assert stats.chisquare(observed[keep], expected[keep]).pvalue > 1e-3


def test_fast_random_is_seeded_by_its_generator():
    a, b = FastRandom(np.random.default_rng(3)), FastRandom(np.random.default_rng(3))
    np.testing.assert_array_equal(a.uniforms(100), b.uniforms(100))
    u = FastRandom(np.random.default_rng(4)).uniforms(200_000)
    assert u.min() >= 0 and u.max() < 1
    assert stats.kstest(u, "uniform").pvalue > 1e-3


def test_rollouts_are_deterministic_given_the_seed():
    world = fmdp.make("deictic_game")
    first = random_rollout(world, 50_000, FastRandom(np.random.default_rng(11)), 1000)
    again = random_rollout(world, 50_000, FastRandom(np.random.default_rng(11)), 1000)
    assert first == again and first > 0


@pytest.mark.parametrize("name, parameters", [("sysadmin", {"n": 6}), ("coffee_robot", {}), ("deictic_game", {"N_ADVERSARIES": 3})])
def test_the_compiled_batch_probability_is_eq2(name, parameters):
    """The one-loop batch gives the numpy path's log P bit for bit (the same log entries, summed in
    the same order) and its P to 1e-12, impossible transitions included (log P = -inf, P = 0)."""
    from fmdp.compile.jit import log_probability_batch, probability_batch

    mdp = fmdp.make(name, **parameters)
    rng = np.random.default_rng(3)
    states = mdp.sample_initial(rng, 3000)
    actions = rng.integers(0, len(mdp.actions), size=3000)
    next_states = mdp.sample_batch(states, actions, rng)
    next_states[::7] = mdp.sample_initial(rng, len(next_states[::7]))  # many of these are impossible
    expected = mdp.log_probability_batch(next_states=next_states, states=states, actions=actions)
    np.testing.assert_array_equal(log_probability_batch(mdp, next_states, states, actions), expected)
    assert np.isfinite(expected).any() and (np.isneginf(expected).any() or name == "sysadmin")  # sysadmin: every transition possible
    np.testing.assert_allclose(
        probability_batch(mdp, next_states, states, actions),
        mdp.probability_batch(next_states=next_states, states=states, actions=actions),
        rtol=1e-12,
        atol=0,
    )
    one = log_probability_batch(mdp, next_states, states, 1)
    np.testing.assert_array_equal(one, mdp.log_probability_batch(next_states=next_states, states=states, actions=1))


@pytest.mark.parametrize("seed", range(4))
def test_each_meta_column_holds_what_its_name_says(seed):
    """The flat model's meta table, read by its Meta names, against the compiled nodes it was built from."""
    from fmdp.compile.jit import Meta

    mdp = random_mdp(seed, n_features=4, n_aux=2)
    model, flat = mdp.compiled[0], flat_model(mdp)
    rows = cumulative = log_prob = 0
    for i, node in enumerate(model.nodes):
        m = {c: int(flat.meta[i, c]) for c in Meta}
        assert (m[Meta.COLUMN], m[Meta.AUXILIARY], m[Meta.CARD]) == (node.column, int(node.auxiliary), node.card)
        assert m[Meta.BLOCK_ROWS] == node.block_size // node.card
        assert list(flat.parents[m[Meta.FIRST_PARENT] : m[Meta.END_PARENT], 0]) == list(node.parents)
        assert (m[Meta.ROW_START], m[Meta.CUMULATIVE_START], m[Meta.LOG_PROB_START]) == (rows, cumulative, log_prob)
        table = node.prob.reshape(-1, node.card)
        first = flat.first[rows : rows + len(table)]
        nonzero = np.nonzero(table)
        assert ((nonzero[1] >= first[nonzero[0]]) & (nonzero[1] < first[nonzero[0]] + m[Meta.WIDTH])).all()  # the support window
        rows += len(node.argmax)
        cumulative += len(table) * (m[Meta.WIDTH] - 1)
        log_prob += node.prob.size
