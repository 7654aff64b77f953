"""The benchmarks' hand-written game loop plays the declared game: its next states against the exact
P of eq. 2 (chi-square over enumerated outcomes), its candidate likelihoods against
ProjectedLikelihood, and the loops run."""

import itertools

import numpy as np
import pytest
from scipy import stats

import fmdp
from domains.deictic_game import reference
from inference.likelihood import ProjectedLikelihood

MOVES = ((0, -1), (0, 1), (1, 0), (-1, 0), (0, 0))


@pytest.fixture(scope="module")
def world():
    return fmdp.make("deictic_game", DELAYER=3, RETRIEVER=6)  # roles off their defaults: the loop reads them


@pytest.fixture(scope="module")
def rules(world):
    return reference.GameRules.of(world)


def random_states(world, rng, n):
    """States anywhere: the agent on any free cell, held/has at random, adversaries on room cells."""
    from domains.deictic_game.mechanisms import parse_map

    game = parse_map(world.parameters["MAP"])
    agent = np.argwhere(game.agent_free)  # (y, x)
    room = np.argwhere(game.room)
    out = np.zeros((n, len(world.space)), dtype=np.int64)
    a = agent[rng.integers(0, len(agent), n)]
    out[:, 0], out[:, 1] = a[:, 1], a[:, 0]
    out[:, 2], out[:, 3] = rng.integers(0, 2, n), rng.integers(0, 2, n)
    for k in range(8):
        c = room[rng.integers(0, len(room), n)]
        out[:, 4 + k], out[:, 12 + k] = c[:, 1], c[:, 0]
    return out


def scripted_states(world):
    """The rules' corners: caught and held, carrying with the retriever adjacent, blocked by a benign one."""
    base = dict(ax=5, ay=8, held=0, has=0, **{f"x{k}": 0 for k in range(1, 9)}, **{f"y{k}": 9 for k in range(1, 9)})
    cases = [
        dict(),  # delayer (3) far: it chases
        dict(held=1, x3=5, y3=8),  # held on the delayer's cell
        dict(has=1, x6=5, y6=7, x4=4, y4=8),  # the retriever above, a benign adversary to the west
        dict(has=1, x3=5, y3=8, x6=6, y6=8),  # carrying on the delayer's cell: the retriever is benign
        dict(ax=1, ay=2, x5=1, y5=3, x3=2, y3=2),
    ]  # next to the diamond, a benign one south, the delayer east
    return [world.space.values({**base, **c}) for c in cases]


def group_outcomes(world, s, pairs, flags):
    """Every value of the coordinate ``pairs`` (each moving by one of N, S, E, W, stay) and the
    ``flags`` (both values) reachable in one step, as full next-state rows."""
    pos = world.space.position
    rows = set()
    for moves in itertools.product(MOVES, repeat=len(pairs)):
        for bits in itertools.product((0, 1), repeat=len(flags)):
            row = s.copy()
            for (x, y), (dx, dy) in zip(pairs, moves):
                row[pos(x)], row[pos(y)] = s[pos(x)] + dx, s[pos(y)] + dy
            for f, b in zip(flags, bits):
                row[pos(f)] = b
            if np.all(row >= 0) and np.all(row < world.space.cards):
                rows.add(tuple(int(v) for v in row))
    return np.array(sorted(rows), dtype=np.int64)


def chi_square_p(world, rules, s, action, pairs, flags=(), n=20_000, seed=0):
    """p-value of the reference's next values of the ``pairs`` and ``flags`` against their exact distribution."""
    names = [f for pair in pairs for f in pair] + list(flags)
    outcomes = group_outcomes(world, s, pairs, flags)
    exact = world.probability_batch(
        next_states=outcomes, states=np.tile(s, (len(outcomes), 1)), actions=np.full(len(outcomes), action), features=names
    )
    assert abs(exact.sum() - 1.0) < 1e-9  # the enumeration holds the whole support
    cols = [world.space.position(n) for n in names]
    index = {tuple(r[cols]): i for i, r in enumerate(outcomes)}
    counts = np.zeros(len(outcomes))
    z, rng = s.copy(), np.array([seed + 12345], dtype=np.uint64)
    for _ in range(n):
        z[:] = s
        reference.next_state(z, action, rng, *rules.arrays)
        counts[index[tuple(z[cols])]] += 1  # a value outside the support raises KeyError
    keep = exact > 0
    assert counts[~keep].sum() == 0
    expected = exact[keep] * n
    small = expected < 5  # pool the rare outcomes into one cell
    obs = np.append(counts[keep][~small], counts[keep][small].sum())
    exp = np.append(expected[~small], expected[small].sum())
    if exp[-1] == 0:
        obs, exp = obs[:-1], exp[:-1]
    return stats.chisquare(obs, exp).pvalue


AGENT_GROUP = dict(pairs=[("ax", "ay"), ("x3", "y3"), ("x6", "y6")], flags=("held", "has"))  # the agent, the delayer, the retriever


@pytest.mark.parametrize("case", range(5))
def test_reference_step_agent_delayer_retriever_against_eq2(world, rules, case):
    s = scripted_states(world)[case]
    for action in range(4):
        assert chi_square_p(world, rules, s, action, **AGENT_GROUP, seed=10 * case + action) > 1e-4


def test_reference_step_on_random_states_against_eq2(world, rules):
    rng = np.random.default_rng(5)
    p = [
        chi_square_p(world, rules, s, int(rng.integers(0, 4)), **AGENT_GROUP, n=5_000, seed=i)
        for i, s in enumerate(random_states(world, rng, 8))
    ]
    p += [chi_square_p(world, rules, s, 0, [("x4", "y4")], n=5_000, seed=50 + i) for i, s in enumerate(random_states(world, rng, 4))]
    assert min(p) > 1e-4 / len(p)  # Bonferroni over the states


def test_reference_candidate_likelihoods_equal_projected_likelihood(world, rules):
    schema = world.schemas["fetch"]
    rng = np.random.default_rng(2)
    states = random_states(world, rng, 3000)
    actions = rng.integers(0, 4, len(states))
    next_states = world.sample_batch(states, actions, rng)
    delayer, retriever = (ProjectedLikelihood(schema, c) for c in schema.components)
    binding = rng.integers(0, 8, len(states))
    nu = world.parameters["NU"]
    with np.errstate(divide="ignore"):
        expected_d = np.maximum(np.log(nu), np.log(delayer(states, actions, next_states)))
        expected_r = np.maximum(np.log(nu), np.log(retriever(states, actions, next_states, binding[:, None])))
    option = schema.option_mdp
    log_table = reference.move_log_table(rules.option_open, option.parameters["CHASE"])
    out = np.zeros((2, 8))
    for t in range(len(states)):
        reference.candidate_logs(states[t], next_states[t], binding[t], log_table, np.log(nu), rules.ints, out)
        np.testing.assert_allclose(out[0], expected_d[t], rtol=0, atol=1e-12)
        np.testing.assert_allclose(out[1], expected_r[t], rtol=0, atol=1e-12)
    assert (expected_d > np.log(nu)).any() and (expected_d == np.log(nu)).any()  # both the floor and real likelihoods were compared


def test_reference_loops_run_and_finish_episodes(world, rules):
    rng = np.array([7], dtype=np.uint64)
    assert reference.rollout(20_000, 100, rng, *rules.arrays) >= 200 - 1
    option = world.schemas["fetch"].option_mdp
    q = np.zeros((option.space.size, 4), dtype=np.float32)
    log_table = reference.move_log_table(rules.option_open, option.parameters["CHASE"])
    finished = reference.agent_steps(5_000, 100, 0.1, np.log(0.01), q, log_table, rng, rules.option_strides, *rules.arrays)
    assert finished >= 49


def test_reference_refuses_rules_it_does_not_know():
    with pytest.raises(ValueError, match="default rules"):
        reference.GameRules.of(fmdp.make("deictic_game", CHASE_MOVES="any"))


@pytest.mark.parametrize("theft", ["chasing", "contact"])
def test_the_reference_follows_either_theft_rule(theft):
    """Held with the diamond, the (benign) retriever next to the agent: the reference's next states
    follow eq. 2 under the paper's rule (no theft) and under the old one (its cell takes the diamond)."""
    from test_deictic_game import state

    world = fmdp.make("deictic_game", DELAYER=3, RETRIEVER=6, THEFT=theft)
    s = state(world, agent=(8, 8), has=True, held=True, adversaries={3: (8, 8), 6: (7, 8)})
    assert chi_square_p(world, reference.GameRules.of(world), s, 0, **AGENT_GROUP, n=5_000, seed=77) > 1e-4
