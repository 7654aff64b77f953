"""The deictic game: its declaration, the schema's dependency types, and every rule against its
parameter (scripted scenarios sampled from the compiled 2-TBN, tested statistically)."""

import numpy as np
import pytest
from scipy import stats

import fmdp
from helpers import pgmpy_local_conditional, run_fmdp

SLIP, CHASE, HOLD = 0.1, 0.8, 0.7
N = 20_000


@pytest.fixture(scope="module")
def world():
    return fmdp.make("deictic_game")


def state(world, agent=(5, 8), held=False, has=False, adversaries=None):
    """A world state: the agent's cell, held/has, adversary k at adversaries[k] (default: far corners)."""
    cells = {k: (0, 9) for k in range(1, 9)}
    cells.update(adversaries or {})
    values = {"ax": agent[0], "ay": agent[1], "held": int(held), "has": int(has)}
    for k, (x, y) in cells.items():
        values[f"x{k}"], values[f"y{k}"] = x, y
    return world.space.values(values)


def sample(world, s, action, n=N, seed=0):
    return world.sample_batch(np.tile(s, (n, 1)), world.action_index(action), np.random.default_rng(seed))


def col(world, next_states, name):
    return next_states[:, world.space.position(name)]


def binom_ok(successes, n, p):
    return stats.binomtest(int(successes), n, p).pvalue > 1e-3


def test_parameters_are_the_design_defaults(world):
    p = world.parameters
    assert (p["SLIP"], p["CHASE"], p["HOLD"], p["N_ADVERSARIES"], p["ROLE_BLOCK"], p["STEP_LIMIT"], p["GAMMA"], p["NU"]) == (
        0.1,
        0.8,
        0.7,
        8,
        10,
        1000,
        0.95,
        0.01,
    )
    option = world.schemas["fetch"].option_mdp
    assert (option.parameters["CHASE"], option.parameters["HOLD"]) == (0.75, 0.75)
    assert option.parameters["MAP"] != p["MAP"]  # the option MDP's obstacles differ
    assert world.discount == 0.95


def test_schema_delayer_independent_retriever_dependent(world):
    from fmdp.deixis.dependencies import Dependency

    delayer, retriever = world.schemas["fetch"].components
    assert delayer.pointers == ("delayer",) and delayer.kind is Dependency.INDEPENDENT and delayer.features == ("dx", "dy")
    assert retriever.pointers == ("retriever",) and retriever.kind is Dependency.DEPENDENT and retriever.depends_on == ("delayer",)
    schema = world.schemas["fetch"]
    assert [len(p) for p in schema.pointers] == [8, 8]
    assert set(schema.background) == {"ax", "ay", "held", "has"}


def test_cpds_against_pgmpy(world):
    """Each next-state CPD entry equals pgmpy's P(f' | slice t, the non-descendants of f')."""
    rng = np.random.default_rng(3)
    s = state(world, agent=(4, 3), adversaries={1: (5, 3), 2: (4, 4)}, has=True)
    a = world.action_index("E")
    s_next = world.sample(s, a, rng)
    for feature in ("ax", "ay", "held", "has", "x1", "y1", "x2", "y2", "x3", "y3"):
        ours = world.probability(next_state=s_next, state=s, action=a, features=[feature])
        assert pgmpy_local_conditional(world, a, s, s_next, feature) == pytest.approx(ours, abs=1e-12)


def test_slip(world):
    """Action E in the open: E with 1 - SLIP + SLIP/4, each other direction with SLIP/4."""
    nxt = sample(world, state(world, agent=(5, 8)), "E")
    ax, ay = col(world, nxt, "ax"), col(world, nxt, "ay")
    moves = np.array([(ax == 6).sum(), (ax == 4).sum(), (ay == 7).sum(), (ay == 9).sum()])
    assert moves.sum() == N
    assert stats.chisquare(moves, N * np.array([1 - SLIP + SLIP / 4, SLIP / 4, SLIP / 4, SLIP / 4])).pvalue > 1e-3


def test_walls_block(world):
    """Against the obstacle at (6, 4), action E leaves the agent in place unless it slips."""
    nxt = sample(world, state(world, agent=(5, 4)), "E")
    assert (col(world, nxt, "ax") != 6).all()
    assert binom_ok(((col(world, nxt, "ax") == 5) & (col(world, nxt, "ay") == 4)).sum(), N, 1 - SLIP + SLIP / 4)


def test_chase(world):
    """The delayer two cells west of nothing but the agent east of it: one reducing move (E)."""
    nxt = sample(world, state(world, agent=(8, 8), adversaries={1: (2, 8)}), "N")
    assert binom_ok((col(world, nxt, "x1") == 3).sum(), N, CHASE + (1 - CHASE) / 5)
    # a benign adversary in the same place only walks
    nxt = sample(world, state(world, agent=(8, 8), adversaries={3: (2, 8)}), "N")
    assert binom_ok((col(world, nxt, "x3") == 3).sum(), N, 1 / 5)


def test_chase_splits_between_reducing_moves(world):
    """Agent to the south-east: E and S both reduce the distance, CHASE/2 each."""
    nxt = sample(world, state(world, agent=(8, 9), adversaries={1: (4, 6)}), "W", seed=1)
    x, y = col(world, nxt, "x1"), col(world, nxt, "y1")
    assert binom_ok((x == 5).sum(), N, CHASE / 2 + (1 - CHASE) / 5)
    assert binom_ok((y == 7).sum(), N, CHASE / 2 + (1 - CHASE) / 5)


def test_capture_and_hold_duration_is_geometric(world):
    """Held: nothing moves and the hold persists with HOLD each step, a geometric duration."""
    s = state(world, agent=(5, 8), held=True, adversaries={1: (5, 8)})
    chains = np.tile(s, (N, 1))
    rng = np.random.default_rng(1)
    released_at = np.zeros(N, dtype=int)
    for t in range(1, 40):
        nxt = world.sample_batch(chains, world.action_index("E"), rng)
        still = released_at == 0
        assert (col(world, nxt[still], "ax") == 5).all() and (col(world, nxt[still], "x1") == 5).all()
        released_at[still & (col(world, nxt, "held") == 0)] = t
        chains = np.where((released_at == 0)[:, None], nxt, chains)
    assert (released_at > 0).all()
    counts = np.bincount(released_at, minlength=40)[1:9]
    k = np.arange(1, 9)
    expected = N * HOLD ** (k - 1) * (1 - HOLD)
    observed = np.append(counts, N - counts.sum())
    assert stats.chisquare(observed, np.append(expected, N - expected.sum())).pvalue > 1e-3
    assert released_at.mean() == pytest.approx(1 / (1 - HOLD), rel=0.03)


def test_meeting_the_delayer_holds(world):
    nxt = sample(world, state(world, agent=(5, 8), adversaries={1: (6, 8)}), "E")
    meet = (col(world, nxt, "ax") == col(world, nxt, "x1")) & (col(world, nxt, "ay") == col(world, nxt, "y1"))
    assert meet.any() and (col(world, nxt, "held") == meet).all()


def test_pick_up(world):
    nxt = sample(world, state(world, agent=(2, 1)), "W")
    on_diamond = (col(world, nxt, "ax") == 1) & (col(world, nxt, "ay") == 1)
    assert (col(world, nxt, "has") == on_diamond).all()
    assert binom_ok(on_diamond.sum(), N, 1 - SLIP + SLIP / 4)


def test_retriever_steals_on_contact(world):
    """With the diamond (the retriever chasing), ending a step on the retriever's cell returns the diamond."""
    nxt = sample(world, state(world, agent=(5, 8), has=True, adversaries={2: (6, 8)}), "E")
    contact = (col(world, nxt, "ax") == col(world, nxt, "x2")) & (col(world, nxt, "ay") == col(world, nxt, "y2"))
    assert contact.any() and (col(world, nxt, "has") == ~contact).all()


def test_retriever_chases_only_while_the_agent_has_the_diamond(world):
    with_diamond = sample(world, state(world, agent=(8, 8), has=True, adversaries={2: (2, 8)}), "N")
    assert binom_ok((col(world, with_diamond, "x2") == 3).sum(), N, CHASE + (1 - CHASE) / 5)
    without = sample(world, state(world, agent=(8, 8), has=False, adversaries={2: (2, 8)}), "N")
    assert binom_ok((col(world, without, "x2") == 3).sum(), N, 1 / 5)


def test_retriever_is_benign_while_the_delayer_holds_the_agent(world):
    s = state(world, agent=(8, 8), has=True, held=True, adversaries={1: (8, 8), 2: (2, 8)})
    nxt = sample(world, s, "N")
    assert binom_ok((col(world, nxt, "x2") == 3).sum(), N, 1 / 5)


def test_exit_ends_the_episode_with_its_reward(world):
    for has, reward in ((True, 1.0), (False, 0.0)):
        s = state(world, agent=(11, 4), has=has)
        nxt = sample(world, s, "E", n=2000)
        exited = (col(world, nxt, "ax") == 12) & (col(world, nxt, "ay") == 4)
        assert binom_ok(exited.sum(), 2000, 1 - SLIP + SLIP / 4)
        assert (world.terminal_batch(nxt) == exited).all()
        rewards = world.reward_batch(np.tile(s, (2000, 1)), world.action_index("E"), nxt)
        assert (rewards == np.where(exited, reward, 0.0)).all()


def test_adversaries_stay_in_the_room_and_the_agent_off_the_walls(world):
    from domains.deictic_game.mechanisms import parse_map

    game_map = parse_map(world.parameters["MAP"])
    rng = np.random.default_rng(9)
    states = world.sample_initial(rng, size=2000)
    names = world.space.names
    for _ in range(300):
        states = world.sample_batch(states, rng.integers(0, 4, size=len(states)), rng)
        for k in range(1, 9):
            x, y = states[:, names.index(f"x{k}")], states[:, names.index(f"y{k}")]
            assert game_map.room[y, x].all()
        assert game_map.agent_free[states[:, names.index("ay")], states[:, names.index("ax")]].all()
        done = world.terminal_batch(states)
        states[done] = world.sample_initial(rng, size=int(done.sum()))


def test_initial_state(world):
    from domains.deictic_game.mechanisms import parse_map

    game_map = parse_map(world.parameters["MAP"])
    draws = world.sample_initial(np.random.default_rng(2), size=5000)
    names = world.space.names
    assert (draws[:, names.index("ax")] == 10).all() and (draws[:, names.index("ay")] == 4).all()
    assert (draws[:, names.index("held")] == 0).all() and (draws[:, names.index("has")] == 0).all()
    cells = draws[:, names.index("x1")] * 10 + draws[:, names.index("y1")]
    free = np.flatnonzero(game_map.room[:10, :10].T.reshape(-1))
    assert set(np.unique(cells)) <= set(free)
    counts = np.bincount(cells, minlength=100)[free]
    assert stats.chisquare(counts).pvalue > 1e-3


def test_roles_as_parameters_relabel_the_canonical_world(world):
    """The world declared with DELAYER=d, RETRIEVER=r is the canonical one, adversaries relabelled."""
    from domains.deictic_game.env import role_permutation

    other = fmdp.make("deictic_game", DELAYER=5, RETRIEVER=3)
    order = role_permutation(8, 4, 2)
    names = world.space.names
    xs = np.array([names.index(f"x{k}") for k in range(1, 9)])
    ys = np.array([names.index(f"y{k}") for k in range(1, 9)])

    def relabel(v):
        out = v.copy()
        out[:, xs] = v[:, xs[order]]
        out[:, ys] = v[:, ys[order]]
        return out

    rng = np.random.default_rng(4)
    s = world.sample_initial(rng, size=3000)
    a = rng.integers(0, 4, size=3000)
    s_next = world.sample_batch(s, a, rng)
    np.testing.assert_allclose(
        other.probability_batch(next_states=relabel(s_next), states=relabel(s), actions=a),
        world.probability_batch(next_states=s_next, states=s, actions=a),
        rtol=1e-12,
        atol=0,
    )


def test_malformed_map_is_reported(tmp_path):
    from pathlib import Path

    folder = Path(fmdp.formats.catalog.domain_path("deictic_game")).parent
    text = (folder / "domain.toml").read_text().replace(".*........###", ".*....?...###", 1)
    (tmp_path / "option.toml").write_text((folder / "option.toml").read_text())
    (tmp_path / "domain.toml").write_text(text)
    with pytest.raises(fmdp.DomainError) as err:
        fmdp.load(tmp_path / "domain.toml")
    assert "MAP" in str(err.value) and "'?'" in str(err.value)


def test_fmdp_info_deictic_game_prints_the_dependency_types():

    run = run_fmdp("info", "deictic_game")
    assert run.returncode == 0, run.stderr
    assert "delayer: independent; J = {dx, dy}" in run.stdout
    assert "retriever: dependent on delayer; J = {rx, ry}" in run.stdout


# --- the chase rule among free moves, and mobile obstacles (exact, by hand and against pgmpy) ------
def move_distribution(world, s, action, xname, yname):
    """Exact P(x', y' | s, a) of one mover over its five possible cells, from the compiled 2-TBN."""
    names = world.space.names
    x, y = int(s[names.index(xname)]), int(s[names.index(yname)])
    out = {}
    for move, (dx, dy) in zip("NSEWs", ((0, -1), (0, 1), (1, 0), (-1, 0), (0, 0))):
        nxt = s.copy()
        nxt[names.index(xname)], nxt[names.index(yname)] = x + dx, y + dy
        if 0 <= x + dx < world.space.variable(xname).card and 0 <= y + dy < world.space.variable(yname).card:
            out[move] = world.probability(next_state=nxt, state=s, action=action, features=[xname, yname])
    return out


def test_chase_is_uniform_among_the_free_reducing_moves(world):
    """Delayer at (2, 2), agent at (5, 5): E and S reduce the distance, but (3, 2) is an obstacle.
    By hand: S = CHASE + (1 − CHASE)/5 = 0.84; stay = (1 − CHASE)/5 + the blocked walk step E
    (1 − CHASE)/5 = 0.08; N and W (1 − CHASE)/5 = 0.04 each."""
    s = state(world, agent=(5, 5), adversaries={1: (2, 2)})
    p = move_distribution(world, s, world.action_index("N"), "x1", "y1")
    assert p == pytest.approx({"N": 0.04, "S": 0.84, "E": 0.0, "W": 0.04, "s": 0.08}, abs=1e-12)
    nxt = s.copy()
    nxt[world.space.position("y1")] = 3
    for feature in ("x1", "y1"):
        assert pgmpy_local_conditional(world, 0, s, nxt, feature) == pytest.approx(
            world.probability(next_state=nxt, state=s, action=0, features=[feature]), abs=1e-12
        )


def test_chase_rule_any_is_the_earlier_rule(world):
    """CHASE_MOVES = "any": CHASE/2 for each reducing move, the blocked one (E) becoming a stay:
    S 0.4 + 0.04 = 0.44, stay 0.4 + 0.04 + 0.04 = 0.48."""
    other = fmdp.make("deictic_game", CHASE_MOVES="any")
    s = state(other, agent=(5, 5), adversaries={1: (2, 2)})
    p = move_distribution(other, s, other.action_index("N"), "x1", "y1")
    assert p == pytest.approx({"N": 0.04, "S": 0.44, "E": 0.0, "W": 0.04, "s": 0.48}, abs=1e-12)


def test_a_chaser_with_no_free_reducing_move_stays(world):
    """Delayer at (2, 2), agent due east behind the obstacle at (3, 2): the only reducing move E is
    not free, so the chase share stays: stay = 0.8 + 0.04 (walk: stay) + 0.04 (walk: E, blocked)."""
    s = state(world, agent=(7, 2), adversaries={1: (2, 2)})
    p = move_distribution(world, s, world.action_index("N"), "x1", "y1")
    assert p == pytest.approx({"N": 0.04, "S": 0.04, "E": 0.0, "W": 0.04, "s": 0.88}, abs=1e-12)


@pytest.mark.parametrize("blocker", [3, 2])
def test_benign_adversaries_and_the_benign_retriever_are_mobile_obstacles(world, blocker):
    """Agent at (5, 8), adversary 3 (benign) or 2 (the retriever, no diamond) at (6, 8): action E
    cannot enter (6, 8); the blocked move stays: stay = 1 − SLIP + SLIP/4, N, S, W SLIP/4 each."""
    s = state(world, agent=(5, 8), adversaries={blocker: (6, 8)})
    e = world.action_index("E")
    p = move_distribution(world, s, e, "ax", "ay")
    assert p == pytest.approx({"N": SLIP / 4, "S": SLIP / 4, "E": 0.0, "W": SLIP / 4, "s": 1 - SLIP + SLIP / 4}, abs=1e-12)
    nxt = s.copy()  # the agent stays
    for feature in ("ax", "ay"):
        assert pgmpy_local_conditional(world, e, s, nxt, feature) == pytest.approx(
            world.probability(next_state=nxt, state=s, action=e, features=[feature]), abs=1e-12
        )


def test_the_delayer_and_the_chasing_retriever_do_not_block(world):
    """Stepping onto the delayer's cell is how the agent is caught; the retriever, chasing while
    the agent has the diamond, can be touched (which returns the diamond)."""
    e = world.action_index("E")
    for adversaries, has in (({1: (6, 8)}, False), ({2: (6, 8)}, True)):
        s = state(world, agent=(5, 8), adversaries=adversaries, has=has)
        assert move_distribution(world, s, e, "ax", "ay")["E"] == pytest.approx(1 - SLIP + SLIP / 4, abs=1e-12)


def test_no_obstacles_rule(world):
    other = fmdp.make("deictic_game", OBSTACLES="none")
    s = state(other, agent=(5, 8), adversaries={3: (6, 8)})
    assert move_distribution(other, s, other.action_index("E"), "ax", "ay")["E"] == pytest.approx(1 - SLIP + SLIP / 4, abs=1e-12)


def test_obstacles_chain_sampled_against_exact(world):
    """Several blockers around the agent: the sampled next cell of the agent matches the exact
    distribution (chi-square), and no sample enters a blocked cell."""
    s = state(world, agent=(5, 8), adversaries={3: (6, 8), 4: (5, 7), 2: (4, 8)})  # E, N, W blocked
    e = world.action_index("E")
    p = move_distribution(world, s, e, "ax", "ay")
    assert p["E"] == p["N"] == p["W"] == 0.0 and p["S"] == pytest.approx(SLIP / 4, abs=1e-12)
    nxt = sample(world, s, "E")
    ax, ay = col(world, nxt, "ax"), col(world, nxt, "ay")
    stay, south = ((ax == 5) & (ay == 8)).sum(), ((ax == 5) & (ay == 9)).sum()
    assert stay + south == N
    assert stats.chisquare([stay, south], N * np.array([p["s"], p["S"]])).pvalue > 1e-3


def test_option_mdp_retriever_blocks_as_in_the_world(world):
    option = world.schemas["fetch"].option_mdp
    v = {"ax": 5, "ay": 8, "held": 0, "has": 0, "dx": 0, "dy": 0, "rx": 6, "ry": 8}
    s = option.space.values(v)
    e = option.action_index("E")
    assert move_distribution(option, s, e, "ax", "ay")["E"] == 0.0
    s[option.space.position("has")] = 1
    assert move_distribution(option, s, e, "ax", "ay")["E"] == pytest.approx(1 - SLIP + SLIP / 4, abs=1e-12)


def test_a_benign_retriever_takes_nothing_the_old_rule_a_switch(world):
    """Paper §3.3: the retriever is benign again while the delayer holds the agent, and a benign
    retriever takes nothing. Held with the diamond, the retriever walking onto the agent's cell
    leaves the diamond; under THEFT = "contact" (fmdp's rule before 2026-12-22) its cell takes it."""
    s = state(world, agent=(8, 8), has=True, held=True, adversaries={1: (8, 8), 2: (7, 8)})
    nxt = sample(world, s, "N")
    contact = (col(world, nxt, "x2") == 8) & (col(world, nxt, "y2") == 8)
    assert contact.any() and col(world, nxt, "has").all()
    old = fmdp.make("deictic_game", THEFT="contact")
    nxt = sample(old, s, "N")
    contact = (col(old, nxt, "x2") == 8) & (col(old, nxt, "y2") == 8)
    assert contact.any() and (col(old, nxt, "has") == ~contact).all()
    option = world.schemas["fetch"].option_mdp
    assert option.parameters["THEFT"] == "chasing" and old.schemas["fetch"].option_mdp.parameters["THEFT"] == "contact"
    with pytest.raises(fmdp.DomainError, match="rule: expected one of \\['chasing', 'contact'\\], found 'always'"):
        fmdp.make("deictic_game", THEFT="always")
