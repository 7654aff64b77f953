"""The compiled sampler's empirical distribution against eq. 2 (chi-square, fixed seeds)."""

import numpy as np
import pytest
from scipy import stats

from helpers import random_mdp


def chi_square_pvalue(mdp, state, action, samples):
    """p-value of the observed next-state counts under P(· | state, action)."""
    flat = mdp.space.encode(samples)
    all_next = mdp.space.all_values()
    expected = mdp.probability_batch(next_states=all_next, states=np.tile(state, (len(all_next), 1)), actions=action) * len(samples)
    observed = np.bincount(flat, minlength=mdp.space.size).astype(float)
    assert observed[expected == 0].sum() == 0, "sampled an impossible next state"
    # pool the cells expected fewer than 5 times into one, as the test requires
    small = expected < 5
    obs = np.append(observed[~small], observed[small].sum())
    exp = np.append(expected[~small], expected[small].sum())
    if exp[-1] == 0:
        obs, exp = obs[:-1], exp[:-1]
    return stats.chisquare(obs, exp).pvalue


@pytest.mark.parametrize("action", ["move", "delc", "getu", "buyc"])
def test_coffee_robot_sampler_matches_probability(coffee, action):
    rng = np.random.default_rng(20261214)
    state = coffee.space.values({"huc": "no", "hrc": "yes", "w": "no", "r": "yes", "u": "no", "l": "office"})
    samples = coffee.sample_batch(np.tile(state, (40_000, 1)), action, rng)
    assert chi_square_pvalue(coffee, state, action, samples) > 1e-3


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_network_sampler_matches_probability(seed):
    """Intra-slice arcs and auxiliary nodes: sampling in topological order is exact."""
    mdp = random_mdp(seed, n_features=3, n_aux=2, intra=1.0)
    rng = np.random.default_rng(seed)
    state = mdp.sample_initial(rng)
    for a in range(len(mdp.actions)):
        samples = mdp.sample_batch(np.tile(state, (30_000, 1)), a, rng)
        assert chi_square_pvalue(mdp, state, a, samples) > 1e-3


def test_mixed_action_batches_sample_each_row_from_its_own_action(sysadmin3):
    """A batch with different actions per row: reboot rows always bring their computer up."""
    rng = np.random.default_rng(0)
    states = np.zeros((3000, 3), dtype=np.int64)  # every computer down
    actions = rng.integers(0, len(sysadmin3.actions), size=3000)
    out = sysadmin3.sample_batch(states, actions, rng)
    for i in range(1, 4):
        rebooted = actions == sysadmin3.action_index(f"reboot{i}")
        assert (out[rebooted, i - 1] == 1).all()
    noop = actions == 0
    # a down computer restarts by itself with probability 0.05 under noop
    assert stats.binomtest(int(out[noop].sum()), int(noop.sum()) * 3, 0.05).pvalue > 1e-3


def test_same_seed_same_samples(coffee):
    state = coffee.sample_initial(np.random.default_rng(1))
    a = coffee.sample_batch(np.tile(state, (100, 1)), 0, np.random.default_rng(42))
    b = coffee.sample_batch(np.tile(state, (100, 1)), 0, np.random.default_rng(42))
    assert (a == b).all()


def test_zero_probability_states_are_never_sampled():
    """Rows ending in zeros: rounding in the cumulative sum cannot reach the impossible states."""
    from fmdp.model.compiled import _cumulative

    cumulative = _cumulative(np.array([[0.1, 0.2, 0.7, 0.0, 0.0]]))
    assert cumulative[0, 2] == 1.0 and cumulative[0, 3] == 1.0
    u = np.nextafter(1.0, 0.0)
    assert (u >= cumulative[0]).sum() == 2
