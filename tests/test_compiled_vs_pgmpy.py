"""The compiled face against pgmpy VariableElimination (the oracle), to 1e-12 (docs/design.md)."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helpers import pgmpy_conditional, random_mdp


def assert_matches_pgmpy(mdp, states=None):
    all_next = mdp.space.all_values()
    states = mdp.space.all_values() if states is None else states
    for a in range(len(mdp.actions)):
        for s in states:
            oracle = pgmpy_conditional(mdp, s, a)
            ours = mdp.probability_batch(next_states=all_next, states=np.tile(s, (len(all_next), 1)), actions=a)
            np.testing.assert_allclose(ours, oracle, rtol=0, atol=1e-12)
            with np.errstate(divide="ignore"):
                np.testing.assert_allclose(
                    mdp.log_probability_batch(next_states=all_next, states=np.tile(s, (len(all_next), 1)), actions=a),
                    np.log(oracle),
                    rtol=0,
                    atol=1e-9,
                )


def test_coffee_robot_every_transition(coffee):
    assert_matches_pgmpy(coffee)


def test_sysadmin_every_transition(sysadmin3):
    assert_matches_pgmpy(sysadmin3)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n_features=st.integers(1, 4), n_aux=st.integers(0, 2), intra=st.sampled_from([0.0, 0.5, 1.0]))
def test_random_two_slice_networks(seed, n_features, n_aux, intra):
    mdp = random_mdp(seed, n_features=n_features, n_aux=n_aux, intra=intra)
    states = mdp.space.all_values()
    if len(states) > 12:  # every s' for a random subset of s keeps the example fast
        states = states[np.random.default_rng(seed).choice(len(states), 12, replace=False)]
    assert_matches_pgmpy(mdp, states)


def test_random_networks_exercise_intra_slice_arcs_and_auxiliary_nodes():
    """The generator used above does produce the structures it is meant to test."""
    kinds = set()
    for seed in range(20):
        mdp = random_mdp(seed, n_features=3, n_aux=2, intra=1.0)
        for net in mdp.networks.values():
            for cpd in net.cpds.values():
                kinds |= {"intra" for p in cpd.parents if p.endswith("'")}
                kinds |= {"aux-parent" for p in cpd.parents if p.startswith("a")}
        kinds |= {"shared" for _ in [0] if mdp.unique_cpds() < sum(len(n.cpds) for n in mdp.networks.values())}
    assert kinds == {"intra", "aux-parent", "shared"}


def test_merged_and_per_action_models_agree():
    """Both compiled layouts (all actions in one model, or one model per action) give eq. 2."""
    from fmdp.model.compiled import CompiledModel

    layouts = set()
    for seed in range(30):
        mdp = random_mdp(seed, n_features=3, n_aux=1, intra=1.0, n_actions=3)
        layouts.add(len(mdp.compiled))
        rng = np.random.default_rng(seed)
        states = rng.integers(0, mdp.space.cards, size=(500, 3))
        actions = rng.integers(0, 3, size=500)
        next_states = mdp.sample_batch(states, actions, rng)
        merged = mdp.probability_batch(next_states=next_states, states=states, actions=actions)
        for a in range(3):
            alone = CompiledModel.build([mdp.networks[mdp.actions[a]]])
            rows = actions == a
            np.testing.assert_allclose(alone.probability(states[rows], next_states[rows], 0), merged[rows], rtol=1e-14, atol=0)
    assert layouts == {1, 3}, "the generator should produce both mergeable and cyclic unions of arcs"


def test_single_transition_api_agrees_with_batch(coffee):
    rng = np.random.default_rng(3)
    for _ in range(50):
        s, a = coffee.sample_initial(rng), int(rng.integers(len(coffee.actions)))
        s_next = coffee.sample(s, a, rng)
        p = coffee.probability(next_state=s_next, state=s, action=a)
        assert p > 0
        assert p == coffee.probability_batch(next_states=s_next[None], states=s[None], actions=[a])[0]
        assert np.isclose(np.log(p), coffee.log_probability(next_state=s_next, state=s, action=a), rtol=0, atol=1e-12)


def test_projected_product_is_the_product_over_the_chosen_features(coffee):
    """Π_{j∈J} Prob(s'_j|Parents): the J-projection times the complement's equals eq. 2."""
    rng = np.random.default_rng(5)
    names = coffee.space.names
    for _ in range(30):
        s, a = coffee.sample_initial(rng), int(rng.integers(4))
        s_next = coffee.sample(s, a, rng)
        j = [n for n in names if rng.random() < 0.5]
        rest = [n for n in names if n not in j]
        p_j = coffee.projected_probability(next_state=s_next, state=s, action=a, features=j)
        p_rest = coffee.projected_probability(next_state=s_next, state=s, action=a, features=rest)
        assert p_j * p_rest == pytest.approx(coffee.probability(next_state=s_next, state=s, action=a), abs=1e-15)
    # one feature alone is exactly its CPD entry: P(r' = yes | r = yes) = 0.63 under any action
    s = {"huc": "no", "hrc": "no", "w": "no", "r": "yes", "u": "no", "l": "office"}
    assert coffee.projected_probability(next_state=dict(s, l="shop"), state=s, action="move", features=["r"]) == 0.63
