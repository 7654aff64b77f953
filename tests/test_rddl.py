"""The RDDL reader against two independent oracles and hand computations.

(a) rddlsim's SPUDD translations of the eight IPPC 2011 domains (instance 1): the RDDL import and
    the SPUDD import give the same CPDs (as functions, whatever their parent order), the same
    rewards and the same exact V*(s0).
(b) pyRDDLGym's own simulator, on domains of IPPC 2011, 2014 and 2018: its next states, under
    random admissible joint actions, pass chi-square tests against fmdp's exact probabilities
    (each feature's CPD row given its sampled parents — a probability integral transform — and
    the joint distribution at the initial state), and its reward equals fmdp's R on every step.
"""

from __future__ import annotations

import itertools
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

import fmdp
from fmdp.errors import DomainError
from fmdp.formats.rddl import import_rddl, load_rddl
from fmdp.formats.spudd import load_spudd
from fmdp.solve.exact import solve
from helpers import SPUDD_DATA, run_fmdp
import helpers

DATA = helpers.DATA / "rddl"
TOY = f"{DATA / 'toy_domain.rddl'},{DATA / 'toy_instance.rddl'}"

SPUDD_TWINS = {
    "sysadmin": "SysAdmin_MDP_ippc2011",
    "crossing_traffic": "CrossingTraffic_MDP_ippc2011",
    "elevators": "Elevators_MDP_ippc2011",
    "game_of_life": "GameOfLife_MDP_ippc2011",
    "navigation": "Navigation_MDP_ippc2011",
    "recon": "CooperativeRecon_MDP_ippc2011",
    "skill_teaching": "SkillTeaching_MDP_ippc2011",
    "traffic": "Traffic_CTM_MDP_ippc2011",
}
SOLVABLE = 2**18  # states up to which the oracle solves both models exactly


# --- (a) the SPUDD translations ------------------------------------------------------------------
def _as_function(mdp, action: str, child: str, parents: list[str]) -> np.ndarray:
    """P(child' = each state, in name order | every assignment of ``parents``, in state-name order)."""
    cpd = mdp.networks[action].cpds[child]
    variable = lambda ref: mdp.space.variable(ref.rstrip("'"))  # noqa: E731
    by_name = [np.argsort(variable(p).states) for p in parents]  # state index of each name-ordered state
    grid = np.indices([variable(p).card for p in parents]).reshape(len(parents), -1) if parents else np.zeros((0, 1), dtype=int)
    own = tuple(by_name[parents.index(p)][grid[parents.index(p)]] for p in cpd.parents)
    rows = cpd.table[own] if cpd.parents else np.broadcast_to(cpd.table, (grid.shape[1], cpd.table.shape[-1]))
    return rows[:, np.argsort(mdp.space.variable(child).states)]


def _same_state(rddl, spudd, x: np.ndarray) -> np.ndarray:
    """SPUDD value vectors (rows of x) as the RDDL model's value vectors (by feature and state name)."""
    out = np.zeros_like(x)
    for j, name in enumerate(spudd.space.names):
        states = spudd.space.variable(name).states
        out[:, rddl.space.position(name)] = [rddl.space.variable(name).states.index(states[k]) for k in x[:, j]]
    return out


# the four largest twins are long oracles; the four smallest stay in the quick suite
@pytest.mark.parametrize(
    "short",
    [
        pytest.param(s, marks=pytest.mark.slow) if s in ("elevators", "sysadmin", "crossing_traffic", "traffic") else s
        for s in sorted(SPUDD_TWINS)
    ],
)
def test_rddl_import_equals_the_spudd_translation(short):
    rddl = load_rddl(f"rddl:{SPUDD_TWINS[short]}/1")
    spudd = load_spudd(SPUDD_DATA / "ippc2011" / f"{short}_inst_mdp__1.spudd")
    assert sorted(rddl.space.names) == sorted(spudd.space.names)
    assert sorted(rddl.actions) == sorted(spudd.actions)
    assert (rddl.horizon, rddl.discount) == (spudd.horizon, spudd.discount)
    for action in spudd.actions:
        for child in spudd.space.names:
            parents = sorted(set(rddl.networks[action].cpds[child].parents) | set(spudd.networks[action].cpds[child].parents))
            np.testing.assert_allclose(
                _as_function(rddl, action, child, parents),
                _as_function(spudd, action, child, parents),
                rtol=0,
                atol=1e-12,
                err_msg=f"{short}: {action}, {child}'",
            )
    rng = np.random.default_rng(5)
    x = np.stack([rng.integers(0, c, 3000) for c in spudd.space.cards], axis=1)
    for action in spudd.actions:
        np.testing.assert_allclose(
            rddl.reward_batch(_same_state(rddl, spudd, x), action), spudd.reward_batch(x, action), rtol=0, atol=1e-12
        )
    s0 = spudd.sample_initial(rng)[None]
    assert rddl.initial_probability(_same_state(rddl, spudd, s0)[0]) == spudd.initial_probability(s0[0]) == 1.0
    if spudd.space.size <= SOLVABLE:  # recon (2^31 states) and traffic (2^32) are past any exact solver
        assert solve(rddl).value == pytest.approx(solve(spudd).value, rel=1e-12, abs=1e-9)


# --- (b) pyRDDLGym's simulator ----------------------------------------------------------------------
SIMULATED = [
    "SysAdmin_MDP_ippc2011",
    "Elevators_MDP_ippc2011",
    "Wildfire_MDP_ippc2014",
    "TriangleTireworld_MDP_ippc2014",
    "Tamarisk_MDP_ippc2014",
    "AcademicAdvising_ippc2018",
    "RedFinnedBlueEye_ippc2018",
    "EarthObservation_ippc2018",
]
STEPS = {"TriangleTireworld_MDP_ippc2014": 8000}  # most random joint actions there move nothing: walk longer


def _environment(problem):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from pyRDDLGym.core.env import RDDLEnv

        return RDDLEnv(problem.domain_path, problem.instance_path)


def _hidden_positions(mdp, grounding) -> list[int]:
    return [i for i, name in enumerate(grounding.features) if name in grounding.hidden]


def _observed_probability(mdp, grounding, next_states, states, actions) -> np.ndarray:
    """P(the observed part of s' | s, a): the hidden features (random intermediate fluents) summed out."""
    hidden = _hidden_positions(mdp, grounding)
    total = np.zeros(len(states))
    for values in itertools.product(*(range(mdp.space.cards[i]) for i in hidden)):
        full = next_states.copy()
        full[:, hidden] = values
        total += mdp.probability_batch(next_states=full, states=states, actions=actions)
    return total


def _walk(mdp, grounding, env, steps: int, seed: int, episode: int = 20):
    """(s, a, s', r) of random walks in pyRDDLGym's simulator under uniformly drawn admissible joint
    actions, restarted every ``episode`` steps (and at a terminal state)."""
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    s = grounding.state(obs)
    every = np.arange(len(mdp.actions))
    out = []
    for t in range(steps):
        a = int(rng.choice(np.flatnonzero(mdp.admissible_batch(np.repeat(s[None], len(every), axis=0), every))))
        obs, reward, terminated, truncated, _ = env.step(grounding.action(mdp.actions[a]))
        s2 = grounding.state(obs)
        out.append((s, a, s2, reward))
        s = s2
        if terminated or truncated or (t + 1) % episode == 0:
            obs, _ = env.reset()
            s = grounding.state(obs)
    states, actions, next_states, rewards = (np.array(c) for c in zip(*out))
    return states, actions, next_states, rewards


def _slice_order(mdp) -> list[str]:
    """The features in an order that every action's arcs within slice t+1 (and through auxiliary nodes) respect."""
    import networkx as nx

    graph = nx.DiGraph()
    for net in mdp.networks.values():
        graph.add_edges_from((p, net.node(child)) for child, cpd in net.cpds.items() for p in cpd.parents if p not in mdp.space.names)
        graph.add_nodes_from(f"{v}'" for v in mdp.space.names)
    return [n[:-1] for n in nx.lexicographical_topological_sort(graph) if n.endswith("'") and n[:-1] in mdp.space.names]


def _integral_transform(mdp, grounding, states, actions, next_states, rng) -> np.ndarray:
    """u = F(x'_i - 1) + U·P(x'_i) for each observed feature i, with P(x'_i | s, a, the features
    before it) from fmdp's CPDs (the hidden features summed out): uniform on [0, 1] and independent
    when pyRDDLGym's samples follow those CPDs (the chain rule in slice t+1 order)."""
    hidden = [mdp.space.names[i] for i in _hidden_positions(mdp, grounding)]
    at = [mdp.space.position(h) for h in hidden]

    def marginal(x, features):  # P(features of x | s, a), the hidden features summed out
        total = np.zeros(len(states))
        for values in itertools.product(*(range(mdp.space.cards[i]) for i in at)):
            full = x.copy()
            full[:, at] = values
            total += mdp.probability_batch(next_states=full, states=states, actions=actions, features=features + hidden)
        return total

    us, before = [], []
    for name in _slice_order(mdp):
        if name in hidden:
            continue
        i = mdp.space.position(name)
        base = marginal(next_states, before) if before else np.ones(len(states))
        probs = np.empty((len(states), mdp.space.cards[i]))
        for v in range(mdp.space.cards[i]):
            x = next_states.copy()
            x[:, i] = v
            probs[:, v] = marginal(x, before + [name]) / base
        before.append(name)
        observed = next_states[:, i]
        p_obs = probs[np.arange(len(states)), observed]
        assert (p_obs > 0).all(), f"{name}: pyRDDLGym drew a value fmdp gives probability 0"
        random = probs.max(axis=1) < 1 - 1e-9
        below = np.cumsum(probs, axis=1)[np.arange(len(states)), observed] - p_obs
        us.append((below + rng.random(len(states)) * p_obs)[random])
    return np.concatenate(us)


@pytest.mark.slow
@pytest.mark.parametrize("name", SIMULATED)
def test_pyrddlgym_samples_follow_the_exact_probabilities(name):
    mdp, problem, grounding = import_rddl(f"rddl:{name}/1")
    env = _environment(problem)
    states, actions, next_states, rewards = _walk(mdp, grounding, env, steps=STEPS.get(name, 1500), seed=3)
    fmdp_rewards = mdp.reward_batch(states, actions, next_states) if mdp.reward_reads_next_state else mdp.reward_batch(states, actions)
    np.testing.assert_allclose(fmdp_rewards, rewards, rtol=0, atol=1e-9)
    assert (_observed_probability(mdp, grounding, next_states, states, actions) > 0).all()
    u = _integral_transform(mdp, grounding, states, actions, next_states, np.random.default_rng(4))
    assert len(u) > 150, "too few random draws for the test to mean anything"
    counts = np.histogram(u, bins=20, range=(0, 1))[0]
    assert stats.chisquare(counts).pvalue > 1e-3, counts
    _check_joint_at_start(mdp, grounding, env)


def _check_joint_at_start(mdp, grounding, env, samples: int = 2000) -> None:
    """The joint next-state distribution from the initial state under two joint actions (chi-square)."""
    obs, _ = env.reset(seed=11)
    s0 = grounding.state(obs)
    every = np.arange(len(mdp.actions))
    allowed = np.flatnonzero(mdp.admissible_batch(np.repeat(s0[None], len(every), axis=0), every))
    for a in allowed[[0, len(allowed) // 2]]:
        outcomes = []
        for _ in range(samples):
            env.reset()
            obs, *_ = env.step(grounding.action(mdp.actions[a]))
            outcomes.append(tuple(grounding.state(obs)))
        seen, counts = np.unique(np.array(outcomes), axis=0, return_counts=True)
        p = _observed_probability(mdp, grounding, seen, np.repeat(s0[None], len(seen), axis=0), int(a))
        assert (p > 0).all()
        expected = samples * p
        big = expected >= 5
        observed, wanted = counts[big], expected[big]
        rest = samples - expected[big].sum()
        if rest > 1e-6:  # the outcomes too rare for a cell of their own, together
            observed, wanted = np.append(observed, counts[~big].sum()), np.append(wanted, rest)
        else:
            assert counts[~big].sum() == 0
            wanted = wanted * samples / wanted.sum()
        if len(observed) > 2:
            assert stats.chisquare(observed, wanted).pvalue > 1e-3, (mdp.actions[a], observed, wanted)
        else:  # (nearly) one outcome: it must be the likely one
            assert counts[big].sum() >= samples * 0.9


# --- hand computations on a toy domain --------------------------------------------------------
@pytest.fixture(scope="module")
def toy():
    return import_rddl(TOY)


def _state(mdp, **values):
    base = {"on__c1": "true", "on__c2": "false", "on__c3": "false", "mode": "low", "count": "0", "coin": "false"}
    return mdp.values({**base, **values})


def test_toy_structure(toy):
    mdp, _, grounding = toy
    assert mdp.space.names == ("on__c1", "on__c2", "on__c3", "mode", "count", "coin")
    assert mdp.space.variable("mode").states == ("low", "mid", "high")
    assert mdp.space.variable("count").states == ("0", "1", "2", "3")  # the values reachable from 0
    assert [a.name for a in mdp.networks["noop"].auxiliary] == ["lit"]  # deterministic: an auxiliary node
    assert grounding.hidden == {"coin"}  # random, read by two CPFs: one draw, a state feature
    assert len(mdp.actions) == 1 + 4 + 6  # at most 2 of 4 action fluents
    assert mdp.actions[:5] == ("noop", "boost", "toggle__c1", "toggle__c2", "toggle__c3")
    assert grounding.action("boost___toggle__c2") == {"toggle___c2": True, "boost": True}
    assert (mdp.horizon, mdp.discount) == (10, 0.9)
    assert mdp.initial_probability(_state(mdp)) == 1.0


def test_toy_probabilities_by_hand(toy):
    mdp, _, _ = toy
    s = _state(mdp)
    nxt = lambda **kw: _state(mdp, **kw)  # noqa: E731
    # c2 has a lit neighbour (c1): Bernoulli(P-FLIP = 0.3); c3's neighbour c2 is off: it persists
    assert mdp.probability(next_state=nxt(on__c2="true"), state=s, action="noop", features=["on__c2"]) == pytest.approx(0.3, abs=1e-15)
    assert mdp.probability(next_state=nxt(on__c3="false"), state=s, action="noop", features=["on__c3"]) == 1.0
    assert mdp.probability(next_state=nxt(on__c2="true"), state=s, action="toggle__c2", features=["on__c2"]) == 1.0
    # mode low: mid exactly when the coin (drawn once) came up; count' = min(0 + lit 1 + Bern(.5)·coin, 3)
    for coin, mode, counts in (("true", "mid", {"1": 0.5, "2": 0.5}), ("false", "low", {"1": 1.0})):
        assert mdp.probability(next_state=nxt(coin=coin, mode=mode), state=s, action="noop", features=["mode"]) == 1.0
        for count, p in counts.items():
            assert mdp.probability(next_state=nxt(coin=coin, count=count), state=s, action="noop", features=["count"]) == pytest.approx(
                p, abs=1e-15
            )
    assert mdp.probability(next_state=nxt(coin="true"), state=s, action="noop", features=["coin"]) == 0.5
    mid = _state(mdp, mode="mid")
    for mode, p in (("low", 0.2), ("mid", 0.5), ("high", 0.3)):
        assert mdp.probability(next_state=nxt(mode=mode), state=mid, action="noop", features=["mode"]) == pytest.approx(p, abs=1e-15)
    high = _state(mdp, mode="high")
    assert mdp.probability(next_state=nxt(mode="high"), state=high, action="boost", features=["mode"]) == 1.0
    assert mdp.probability(next_state=nxt(mode="mid"), state=high, action="noop", features=["mode"]) == 1.0
    # the whole transition: the product over the features (eq. 2), coin included
    full = nxt(on__c2="true", mode="mid", count="2", coin="true")
    assert mdp.probability(next_state=full, state=s, action="noop") == pytest.approx(
        1.0 * 0.3 * 1.0 * 1.0 * 0.5 * 0.5, abs=1e-15
    )  # on1 on2 on3 mode count coin


def test_toy_reward_psi_and_terminal(toy):
    mdp, _, _ = toy
    s = _state(mdp, on__c3="true")  # lit = 2
    assert mdp.reward(s, "toggle__c1___toggle__c2", _state(mdp, mode="high")) == pytest.approx(2 - 1.0 + 1)
    assert mdp.reward(s, "noop", _state(mdp)) == 2
    assert not mdp.is_admissible(_state(mdp, mode="low"), "boost")
    assert mdp.is_admissible(_state(mdp, mode="mid"), "boost___toggle__c3")
    assert mdp.is_admissible(_state(mdp, mode="low"), "toggle__c3")
    assert mdp.is_terminal(_state(mdp, count="3", mode="high"))
    assert not mdp.is_terminal(_state(mdp, count="3", mode="mid")) and not mdp.is_terminal(_state(mdp, count="2", mode="high"))


def test_toy_against_pyrddlgym(toy):
    mdp, problem, grounding = toy
    env = _environment(problem)
    states, actions, next_states, rewards = _walk(mdp, grounding, env, steps=1500, seed=8)
    np.testing.assert_allclose(mdp.reward_batch(states, actions, next_states), rewards, rtol=0, atol=1e-12)
    assert (_observed_probability(mdp, grounding, next_states, states, actions) > 0).all()
    _check_joint_at_start(mdp, grounding, env, samples=3000)


# --- refusals: one located line ------------------------------------------------------------------
def _variant(tmp_path, old: str, new: str, instance: tuple[str, str] | None = None) -> str:
    text = (DATA / "toy_domain.rddl").read_text()
    assert old in text
    domain = tmp_path / "domain.rddl"
    domain.write_text(text.replace(old, new))
    inst = (DATA / "toy_instance.rddl").read_text()
    if instance:
        inst = inst.replace(*instance)
    (tmp_path / "instance.rddl").write_text(inst)
    return f"{domain},{tmp_path / 'instance.rddl'}"


@pytest.mark.parametrize(
    "old, new, found",
    [
        ("count' = min[count + lit + Bernoulli(0.5) * coin, 3];", "count' = count + 1;", "unbounded integer"),
        ("coin = Bernoulli(0.5);", "coin = Bernoulli(0.5 + lit);", "Bernoulli probability"),
        ("coin = Bernoulli(0.5);", "coin = Poisson(2) > 1;", "Poisson"),
        ("count : { state-fluent, int, default = 0 };", "count : { state-fluent, real, default = 0 };", "real-valued state fluent"),
        ("boost : { action-fluent, bool, default = false };", "boost : { action-fluent, int, default = 0 };", "int-valued action fluent"),
        (
            "mode : { state-fluent, grade, default = @low };",
            "mode : { state-fluent, grade, default = @low }",
            "expected RDDL syntax, found 'count'",
        ),
        ("Discrete(grade, @low : 0.2, @mid : 0.5, @high : 0.3)", "Discrete(grade, @low : 0.2, @mid : 0.5, @high : 0.2)", "summing to"),
    ],
)
def test_refused_with_one_located_line(tmp_path, old, new, found):
    spec = _variant(tmp_path, old, new)
    with pytest.raises(DomainError) as info:
        load_rddl(spec)
    message = str(info.value)
    assert "\n" not in message and found in message
    assert "domain.rddl" in message and "line " in message, message


def test_a_pomdp_is_refused_naming_its_observation_fluent():
    with pytest.raises(DomainError, match=r"POMDP/domain.rddl: line \d+ \(pvariable running-obs\).*observation fluent"):
        load_rddl("rddl:SysAdmin_POMDP_ippc2011/1")


def test_too_many_joint_actions_are_refused(tmp_path, monkeypatch):
    import fmdp.formats.rddl.compile as compiled

    monkeypatch.setattr(compiled, "MAX_JOINT_ACTIONS", 10)
    with pytest.raises(DomainError, match="at most 10 joint actions"):
        load_rddl(TOY)


def test_unknown_problems_and_instances():
    with pytest.raises(DomainError, match="did you mean 'SysAdmin_MDP_ippc2011'"):
        fmdp.make("rddl:SysAdmin_MDP_ipc2011")
    with pytest.raises(DomainError, match=r"an instance of SysAdmin_MDP_ippc2011 \(1, 2"):
        fmdp.make("rddl:SysAdmin_MDP_ippc2011/99")
    with pytest.raises(DomainError, match="no such file"):
        fmdp.load(f"{DATA / 'missing.rddl'},{DATA / 'toy_instance.rddl'}")
    with pytest.raises(DomainError, match="no parameter overrides"):
        fmdp.make("rddl:SysAdmin_MDP_ippc2011/1", n=3)


# --- everywhere a domain goes ------------------------------------------------------------------------
@pytest.mark.slow
def test_cli_takes_rddl(tmp_path):
    run = run_fmdp("check", TOY)
    assert run.returncode == 0 and "6 variables, 192 states, 11 actions" in run.stdout
    run = run_fmdp("solve", "rddl:SysAdmin_MDP_ippc2011/1")
    assert run.returncode == 0 and "V*(s0) = 342.68046367996" in run.stdout
    state = "on__c1=true,on__c2=false,on__c3=false,mode=low,count=0,coin=false"
    run = run_fmdp(
        "prob", TOY, "--state", state, "--action", "noop", "--next", state.replace("on__c2=false", "on__c2=true"), "--features", "on__c2"
    )
    assert run.returncode == 0 and "P_J (J = on__c2) = 0.3" in run.stdout
    run = run_fmdp("export", "rddl:Wildfire_MDP_ippc2014/1", "--out", str(tmp_path / "wildfire.spudd"))
    assert run.returncode == 0
    exported, original = fmdp.load(tmp_path / "wildfire.spudd"), load_rddl("rddl:Wildfire_MDP_ippc2014/1")
    rng = np.random.default_rng(0)
    x = np.stack([rng.integers(0, 2, 500) for _ in original.space], axis=1)
    for a in original.actions:
        y = original.sample_batch(x, a, rng)
        np.testing.assert_allclose(
            exported.probability_batch(next_states=y, states=x, actions=a),
            original.probability_batch(next_states=y, states=x, actions=a),
            rtol=1e-12,
        )
        np.testing.assert_allclose(exported.reward_batch(x, a), original.reward_batch(x, a), rtol=0, atol=1e-12)
    run = run_fmdp("info", "rddl:SysAdmin_MDP_ipc2011")
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1 and "did you mean" in run.stderr


def test_gymnasium_environment_of_an_rddl_problem():
    import gymnasium

    import domains  # noqa: F401  (registers fmdp/FactoredMDP-v0)

    env = gymnasium.make("fmdp/FactoredMDP-v0", domain="rddl:SysAdmin_MDP_ippc2011/1")
    obs, info = env.reset(seed=0)
    assert obs.shape == (10,) and (obs == 0).all()  # every computer running (true is state 0, as in SPUDD)
    total = 0.0
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(0)
        total += reward
    assert total > 0 and info["action_mask"].shape == (11,)


def test_render_draws_any_domain(tmp_path):
    run = run_fmdp("render", TOY, "--out", str(tmp_path / "toy.png"), "--seed", "3", "--steps", "4")
    assert run.returncode == 0, run.stderr
    data = (tmp_path / "toy.png").read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) > 500
    run = run_fmdp("render", "rddl:Nothing_here", "--out", str(tmp_path / "x.png"))
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1


def test_spudd_export_composes_auxiliary_nodes_and_refuses_what_spudd_cannot_say(tmp_path):
    from fmdp.formats.spudd import write_spudd

    toy, _, _ = import_rddl(TOY)
    with pytest.raises(DomainError, match="SPUDD rewards do not read s'"):
        write_spudd(toy)
    # the same dynamics with a reward over s only: lit (an auxiliary node) is composed into count's CPD
    spec = _variant(
        tmp_path,
        "reward = lit - 0.5 * (sum_{?c : cell} [ toggle(?c) ]) + [mode' == @high];",
        "reward = lit - 0.5 * (sum_{?c : cell} [ toggle(?c) ]) + [mode == @high];",
    )
    mdp = load_rddl(spec)
    assert mdp.networks["noop"].auxiliary
    text = write_spudd(mdp)
    assert "admissible actions (psi) are not written" in text
    back = fmdp.formats.spudd.parse_spudd(text, "toy.spudd")
    x = mdp.space.all_values()
    for a in mdp.actions:
        y = mdp.sample_batch(x, a, np.random.default_rng(1))
        np.testing.assert_allclose(
            back.probability_batch(next_states=y, states=x, actions=a),
            mdp.probability_batch(next_states=y, states=x, actions=a),
            rtol=1e-12,
        )
        np.testing.assert_allclose(back.reward_batch(x, a), mdp.reward_batch(x, a), rtol=0, atol=1e-12)


def test_the_rddl_page_example():
    import re

    page = (Path(__file__).resolve().parents[1] / "docs" / "rddl.md").read_text()
    code = next(c for c in re.findall(r"```python\n(.*?)```", page, re.S) if "import_rddl" in c and "wildfire" in c)
    namespace = {}
    exec(code, namespace)
    assert namespace["mdp"].actions[:3] == ("noop", "reboot__c1", "reboot__c10")
    assert namespace["grounding"].action("reboot__c3") == {"reboot___c3": True}
    assert len(namespace["wildfire"].space) == 18


def test_enum_valued_action_fluents(tmp_path):
    """An action fluent over an enumerated type: each non-default value is its own joint action."""
    domain = (DATA / "toy_domain.rddl").read_text()
    for old, new in (
        ("boost : { action-fluent, bool, default = false };", "boost : { action-fluent, grade, default = @low };"),
        ("default : if (boost) then @high else @mid", "default : if (boost == @high) then @high else @mid"),
        ("boost => (mode ~= @low);", "(boost ~= @low) => (mode ~= @low);"),
    ):
        assert old in domain
        domain = domain.replace(old, new)
    (tmp_path / "domain.rddl").write_text(domain)
    spec = f"{tmp_path / 'domain.rddl'},{DATA / 'toy_instance.rddl'}"
    mdp, problem, grounding = import_rddl(spec)
    assert len(mdp.actions) == 1 + 5 + 9  # at most 2 of: 3 toggles and boost off @low (2 values)
    assert {"boost=mid", "boost=high", "boost=high___toggle__c2"} <= set(mdp.actions)
    assert grounding.action("boost=high___toggle__c2") == {"toggle___c2": True, "boost": "high"}
    high = _state(mdp, mode="high")
    assert mdp.probability(next_state=_state(mdp, mode="high"), state=high, action="boost=high", features=["mode"]) == 1.0
    assert mdp.probability(next_state=_state(mdp, mode="mid"), state=high, action="boost=mid", features=["mode"]) == 1.0
    assert not mdp.is_admissible(_state(mdp, mode="low"), "boost=mid") and mdp.is_admissible(_state(mdp, mode="low"), "toggle__c1")
    env = _environment(problem)
    states, actions, next_states, rewards = _walk(mdp, grounding, env, steps=400, seed=2)
    np.testing.assert_allclose(mdp.reward_batch(states, actions, next_states), rewards, rtol=0, atol=1e-12)
    assert (_observed_probability(mdp, grounding, next_states, states, actions) > 0).all()
    assert any("boost=" in mdp.actions[a] for a in actions)


def test_without_the_rddl_extra_a_spec_is_refused_saying_how_to_install(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pyRDDLGym" else real(name, *a))
    with pytest.raises(DomainError, match=r"pip install 'fmdp\[rddl\]'.*found pyRDDLGym missing"):
        fmdp.make("rddl:SysAdmin_MDP_ippc2011/1")
