"""ψ, rewards, termination, initial distributions, mechanisms and the pgmpy face of a declared MDP."""

import textwrap

import numpy as np
import pytest
from scipy import stats

import fmdp

DOOR = textwrap.dedent("""
    [domain]
    name = "door"
    discount = 0.5

    [[variables]]
    name = "pos"
    states = ["in", "door", "out"]

    [[variables]]
    name = "key"
    states = ["no", "yes"]

    [[actions]]
    name = "step"

    [[actions]]
    name = "unlock"

    [[cpds]]
    child = "pos"
    parents = ["pos", "key"]
    actions = ["step"]
    table = [[[0.5, 0.5, 0.0], [0.5, 0.5, 0.0]],
             [[0.0, 1.0, 0.0], [0.0, 0.2, 0.8]],
             [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]]

    [[cpds]]
    child = "pos"
    parents = ["pos"]
    actions = ["unlock"]
    mechanism = "copy"

    [[cpds]]
    child = "key"
    parents = ["key", "pos"]
    actions = ["unlock"]
    table = [[[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]], [[0.0, 1.0], [0.0, 1.0], [0.0, 1.0]]]

    [[cpds]]
    child = "key"
    parents = ["key"]
    actions = ["step"]
    mechanism = "copy"

    [[reward]]
    scope = ["pos"]
    table = [0.0, 0.0, 10.0]

    [[reward]]
    actions = ["unlock"]
    value = -1.0

    [[admissible]]
    actions = ["unlock"]
    when = { pos = "door", key = "no" }

    [[terminal]]
    when = { pos = "out" }

    [[initial]]
    variable = "pos"
    state = "in"

    [[initial]]
    variable = "key"
    distribution = { no = 0.7, yes = 0.3 }
""")


@pytest.fixture()
def door(tmp_path):
    path = tmp_path / "door.toml"
    path.write_text(DOOR)
    return fmdp.load(path)


def test_reward_is_the_sum_of_the_terms_that_apply(door):
    states = door.space.all_values()
    r_step = door.reward_batch(states, "step")
    r_unlock = door.reward_batch(states, "unlock")
    pos = states[:, 0]
    np.testing.assert_array_equal(r_step, np.where(pos == 2, 10.0, 0.0))
    np.testing.assert_array_equal(r_unlock, r_step - 1.0)
    mixed = door.reward_batch(states, np.arange(len(states)) % 2)
    np.testing.assert_array_equal(mixed, np.where(np.arange(len(states)) % 2, r_unlock, r_step))


def test_admissible_pairs(door):
    assert door.is_admissible({"pos": "door", "key": "no"}, "unlock")
    assert not door.is_admissible({"pos": "in", "key": "no"}, "unlock")
    assert not door.is_admissible({"pos": "door", "key": "yes"}, "unlock")
    assert all(door.admissible_batch(door.space.all_values(), "step"))


def test_terminal_states_and_flat_absorption(door):
    assert door.is_terminal({"pos": "out", "key": "yes"}) and not door.is_terminal({"pos": "door", "key": "yes"})
    flat = door.to_flat()
    for s in np.flatnonzero(flat.terminal):
        assert (flat.P[:, s, s] == 1.0).all() and (flat.R[s] == 0.0).all()
    s = door.space.encode(door.space.values({"pos": "door", "key": "yes"}))
    out = door.space.encode(door.space.values({"pos": "out", "key": "yes"}))
    assert flat.P[0, s, out] == pytest.approx(0.8, abs=1e-15)
    np.testing.assert_array_equal(flat.admissible[:, 1], door.admissible_batch(door.space.all_values(), 1))


def test_initial_distribution_and_its_sampler(door):
    assert door.initial_probability({"pos": "in", "key": "yes"}) == pytest.approx(0.3)
    assert door.initial_probability({"pos": "door", "key": "yes"}) == 0.0
    draws = door.sample_initial(np.random.default_rng(11), size=20_000)
    assert (draws[:, 0] == 0).all()
    assert stats.binomtest(int(draws[:, 1].sum()), len(draws), 0.3).pvalue > 1e-3


def test_discount_and_flat_initial(door):
    flat = door.to_flat()
    assert flat.discount == 0.5 and flat.initial.sum() == pytest.approx(1.0)


def test_pgmpy_face_has_explicit_slices_and_checks(door):
    model = door.to_pgmpy("step")
    assert set(model.edges) == {("pos_t", "pos_tp1"), ("key_t", "pos_tp1"), ("key_t", "key_tp1")}
    assert model.check_model()
    assert door.to_pgmpy("step") is model  # built once


def test_builtin_mechanisms_give_the_tables_they_promise():
    from fmdp.formats.mechanisms import get_mechanism

    x = fmdp.Variable("x", ("a", "b", "c"))
    y = fmdp.Variable("y", ("a", "b", "c"))
    np.testing.assert_array_equal(get_mechanism("copy")(y, [x], {}, "f"), np.eye(3))
    np.testing.assert_array_equal(get_mechanism("constant")(y, [x], {"state": "b"}, "f"), np.tile([0, 1, 0], (3, 1)))
    np.testing.assert_array_equal(get_mechanism("categorical")(y, [], {"probs": [0.2, 0.3, 0.5]}, "f"), [0.2, 0.3, 0.5])
    np.testing.assert_array_equal(get_mechanism("uniform")(y, [x, x], {}, "f"), np.full((3, 3, 3), 1 / 3))


def test_a_user_mechanism_registered_by_decorator(tmp_path):
    @fmdp.mechanism("test_noisy_copy")
    def noisy_copy(child, parents, p: float):
        table = np.full((parents[0].card, child.card), (1 - p) / (child.card - 1))
        np.fill_diagonal(table, p)
        return table

    path = tmp_path / "d.toml"
    text = DOOR.replace(
        'parents = ["key"]\nactions = ["step"]\nmechanism = "copy"',
        'parents = ["key"]\nactions = ["step"]\nmechanism = "test_noisy_copy"\nargs = { p = 0.9 }',
    )
    assert text != DOOR
    path.write_text(text)
    mdp = fmdp.load(path)
    assert mdp.networks["step"].cpds["key"].table[1, 1] == 0.9


def test_a_reward_on_the_next_state_and_its_expectation(tmp_path):
    """R(s, a, s') = 5 on arriving out; the flat R[s, a] is its expectation under P."""
    path = tmp_path / "door.toml"
    path.write_text(DOOR + '\n[[reward]]\nwhen = { "pos\'" = "out", key = "yes" }\nvalue = 5.0\n')
    door = fmdp.load(path)
    assert door.reward_reads_next_state
    s = {"pos": "door", "key": "yes"}
    assert door.reward(s, "step", {"pos": "out", "key": "yes"}) == 5.0
    assert door.reward(s, "step", {"pos": "door", "key": "yes"}) == 0.0
    with pytest.raises(fmdp.DomainError, match="next states"):
        door.reward(s, "step")
    flat = door.to_flat()
    i = door.space.encode(door.space.values(s))
    assert flat.R[i, 0] == pytest.approx(0.8 * 5.0, abs=1e-14)  # P(out | door, key, step) = 0.8


# --- the probability API cannot be called the wrong way round ----------------------------------
def test_probability_refuses_positional_states(coffee):
    s = coffee.space.all_values()[5]
    for method in (coffee.probability, coffee.log_probability):
        with pytest.raises(TypeError):
            method(s, s, 0)  # (state, action, next_state) or (next_state, state, action): neither is guessed
    with pytest.raises(TypeError):
        coffee.probability_batch(s[None], s[None], 0)


def test_a_partial_next_state_with_features_equals_the_full_one(coffee):
    states = coffee.space.all_values()
    rng = np.random.default_rng(3)
    for _ in range(20):
        s, s_next, a = states[rng.integers(len(states))], states[rng.integers(len(states))], int(rng.integers(len(coffee.actions)))
        for j in coffee.space.names:
            read = coffee.read_by(a, [j])
            full = coffee.probability(next_state=s_next, state=s, action=a, features=[j])
            partial = {n: coffee.space.assignment(s_next)[n] for n in read}
            assert coffee.probability(next_state=partial, state=s, action=a, features=[j]) == full


def test_next_state_errors_say_next_state(coffee):
    s = coffee.space.assignment(coffee.space.all_values()[0])
    with pytest.raises(fmdp.DomainError, match=r"^next state: expected a value for every variable"):
        coffee.probability(next_state={"w": "no"}, state=s, action=0)
    with pytest.raises(fmdp.DomainError, match=r"^next state: expected variables among"):
        coffee.probability(next_state={**s, "wet": "no"}, state=s, action=0)
    with pytest.raises(fmdp.DomainError, match=r"^next state"):
        coffee.probability(next_state=[0, 1], state=s, action=0)
    with pytest.raises(fmdp.DomainError, match=r"^state: expected a value for every variable"):
        coffee.probability(next_state=s, state={"w": "no"}, action=0)
