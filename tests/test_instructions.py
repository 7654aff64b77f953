"""Instructions as declared objects (inference/instructions.py) on scripted scenarios: an index
instruction binds and freezes, a period instruction holds its pointer outside the period and moves
it exactly as eq. 3 on the period's transitions alone; the schedules fire when declared; bad
declarations are one located line."""

import numpy as np
import pytest
from scipy import stats

import fmdp
from inference.instructions import (
    Condition,
    EpisodeSchedule,
    EventSchedule,
    IndexInstruction,
    InstructedPosterior,
    PeriodInstruction,
    Teacher,
    UniformSchedule,
)
from inference.weights import FactoredPosterior


@pytest.fixture(scope="module")
def world():
    return fmdp.make("deictic_game", DELAYER=3, RETRIEVER=6)


@pytest.fixture(scope="module")
def transitions(world):
    """Random-policy transitions from states anywhere, half of them with the agent carrying the diamond."""
    from test_reference_game import random_states

    rng = np.random.default_rng(3)
    S = random_states(world, rng, 1500)
    S[:, 2] = 0  # not held: the retriever chases while the agent carries
    A = rng.integers(0, 4, len(S))
    return S, A, world.sample_batch(S, A, rng)


def test_an_index_instruction_binds_and_freezes_its_pointer(world, transitions):
    S, A, N = transitions
    binder = InstructedPosterior(FactoredPosterior(world.schemas["fetch"], identification="none"))
    binder.instruct(IndexInstruction({"delayer": "adversary3"}))
    before = binder.posterior.log_weights(0).copy()
    for s, a, n in zip(S[:200], A[:200], N[:200]):
        binder.observe(s, int(a), n)
    assert binder.binding(S[0])[0] == 2  # adversary3 is configuration 2
    np.testing.assert_array_equal(binder.posterior.log_weights(0), before)
    assert not np.array_equal(binder.posterior.log_weights(1), before)  # the retriever is still inferred


def test_a_period_instruction_moves_its_pointer_only_inside_the_period(world, transitions):
    """With the delayer told, "watch the retriever while the agent has the diamond": the retriever's
    weights equal eq. 3 on the carrying transitions alone (the independent oracle: a plain
    posterior fed only those), and do not move on the others."""
    S, A, N = transitions
    schema = world.schemas["fetch"]
    watched = InstructedPosterior(FactoredPosterior(schema, identification="none"))
    watched.instruct(IndexInstruction({"delayer": "adversary3"}))
    watched.instruct(PeriodInstruction("retriever", during={"has": ["yes"]}))
    oracle = FactoredPosterior(schema, identification="none")
    carrying = S[:, 3] == 1
    assert 300 < carrying.sum() < 1200
    for t, (s, a, n) in enumerate(zip(S, A, N)):
        before = watched.posterior.log_weights(1).copy()
        watched.observe(s, int(a), n)
        if carrying[t]:
            oracle.update(s, int(a), n, fixed={"delayer": "adversary3"})
        else:
            np.testing.assert_array_equal(watched.posterior.log_weights(1), before)
    np.testing.assert_allclose(watched.posterior.log_weights(1), oracle.log_weights(1), rtol=0, atol=1e-12)
    assert np.exp(watched.posterior.log_weights(1)).argmax() == 5  # the retriever, adversary 6, on top


def test_schedules_fire_when_declared(world):
    rng = np.random.default_rng(0)
    every = EpisodeSchedule(every=3, episodes=frozenset({0}))
    assert [e for e in range(10) if every.at_episode(e, rng)] == [0, 2, 5, 8]
    uniform = UniformSchedule(0.3)
    fired = sum(uniform.at_episode(e, rng) for e in range(4000))
    assert stats.binomtest(fired, 4000, 0.3).pvalue > 1e-3
    pickup = EventSchedule.of(world.space, {"has": ["no"], "has'": ["yes"]})
    s = world.space.values(
        {"ax": 1, "ay": 2, "held": 0, "has": 0, **{f"x{k}": 9 for k in range(1, 9)}, **{f"y{k}": 9 for k in range(1, 9)}}
    )
    picked = s.copy()
    picked[world.space.position("has")] = 1
    assert pickup.at_transition(s, picked) and not pickup.at_transition(s, s) and not pickup.at_transition(picked, picked)
    teacher = Teacher(PeriodInstruction("retriever", during={"has": ["yes"]}), pickup, rng)
    assert teacher.episode(0) is None
    assert teacher.transition(s, picked) is teacher.instruction and teacher.transition(s, picked) is None  # once per episode
    teacher.episode(1)
    assert teacher.transition(s, picked) is teacher.instruction


def test_bad_declarations_are_one_located_line(world):
    with pytest.raises(fmdp.DomainError, match=r"schedule\.when\.hass.*did you mean 'has'"):
        EventSchedule.of(world.space, {"hass": ["yes"]})
    with pytest.raises(fmdp.DomainError, match=r"a state of 'has' \(no, yes\).*'yess'"):
        Condition.of(world.space, {"has'": ["yess"]}, "schedule.when")
    binder = InstructedPosterior(FactoredPosterior(world.schemas["fetch"]))
    with pytest.raises(fmdp.DomainError, match="pointer.*'retreiver'.*did you mean 'retriever'"):
        binder.instruct(PeriodInstruction("retreiver", during={"has": ["yes"]}))
    with pytest.raises(fmdp.DomainError, match="adversary9"):
        binder.instruct(IndexInstruction({"delayer": "adversary9"}))
    with pytest.raises(fmdp.DomainError, match="probability"):
        UniformSchedule(1.5)
    with pytest.raises(fmdp.DomainError, match="every"):
        EpisodeSchedule(every=0)
    with pytest.raises(fmdp.DomainError, match="during"):
        PeriodInstruction("retriever")


# --- the schedules inside the compiled agents ------------------------------------------------------------
@pytest.fixture(scope="module")
def game_kernels():
    from domains.deictic_game.settings import game_kernels

    return game_kernels()


@pytest.mark.parametrize("scope", ["block", "episode"])
def test_a_fixed_schedule_instructs_exactly_every_kth_episode(game_kernels, scope):
    """Under the block scope the names hold to the block's end (so the pointers told before being
    identified end the block instructed); under Algorithm 2's episode scope they lapse, and the
    weights or the events go on to identify pointers told earlier in the block."""
    from domains.deictic_game.settings import agent_config
    from inference.agents import run_if

    out = run_if(game_kernels, agent_config(episodes=40, nlearn=0, instruction_every=4, greedy_every=10, instruction_scope=scope), 1)
    expected = [(e + 1) % 4 == 0 for e in range(40)]  # every 4th IF episode (IFgreedy plays its own evaluation episodes)
    assert out["instructed"].tolist() == expected
    for name in ("delayer", "retriever"):  # every block got its instruction (episodes 4 and 8 of it) unless identified first
        how, told = out[f"{name}_how"], out[f"{name}_told_after"]
        assert ((how == 2) <= (told >= 0)).all() and (how >= 0).all()
        identified_after_told = (how <= 1) & (told >= 0)
        if scope == "block":
            assert (how == 2).any() and not identified_after_told.any()
        else:
            assert identified_after_told.any()
            assert (out[f"{name}_updates"][identified_after_told] >= told[identified_after_told]).all()


def test_an_event_schedule_instructs_once_per_block_when_the_event_comes(game_kernels):
    """With the event "the agent is not held" (true at the first step of every episode) the teacher
    speaks in the first non-greedy episode of each block and names both truths; with the pickup it
    speaks only in episodes where the agent picked the diamond up, and never twice in a block."""
    from domains.deictic_game.settings import agent_config
    from inference.agents import run_if

    out = run_if(
        game_kernels, agent_config(episodes=30, nlearn=0, instruction_at="held=no", greedy_every=1000, instruction_scope="block"), 2
    )
    assert out["instructed"].tolist() == [e % 10 == 0 for e in range(30)]
    every = run_if(game_kernels, agent_config(episodes=30, nlearn=0, instruction_at="held=no", greedy_every=1000), 2)
    assert every["instructed"].all()  # Algorithm 2's scope: the names lapse with their episode, and the event comes again
    for name in ("delayer", "retriever"):
        assert ((out[f"{name}_how"] == 2) | (out[f"{name}_updates"] == 0)).all()  # told at the first step, unless identified by it
        assert (out[f"{name}_identified"] == out[f"{name}_truth"]).all()
    pickup = run_if(
        game_kernels,
        agent_config(episodes=200, nlearn=0, instruction_at="has=no,has'=yes", greedy_every=1000, instruction_scope="block"),
        3,
    )
    told = pickup["instructed"].reshape(20, 10)
    assert told.sum(axis=1).max() <= 1 and 0 < told.sum() < 20


def test_the_agents_refuse_a_bad_schedule_in_one_line(game_kernels):
    from domains.deictic_game.settings import agent_config
    from inference.agents import run_if

    with pytest.raises(fmdp.DomainError, match=r"instruction_at\.hass.*did you mean 'has'"):
        run_if(game_kernels, agent_config(episodes=2, nlearn=0, instruction_at="hass=yes"), 0)
    with pytest.raises(fmdp.DomainError, match="instruction_at"):
        run_if(game_kernels, agent_config(episodes=2, nlearn=0, instruction_at="has"), 0)
    with pytest.raises(fmdp.DomainError, match="one instruction schedule"):
        agent_config(instruction_every=3, instruction_at="has=yes")
    with pytest.raises(fmdp.DomainError, match="instruction_every"):
        agent_config(instruction_every=0)


def test_settings_keep_their_keys_unless_a_schedule_is_set():
    from dataclasses import asdict

    from inference.agents import AgentConfig

    later = ("instruction_every", "instruction_at", "salient", "watch", "unknown")
    assert AgentConfig().settings() == {k: v for k, v in asdict(AgentConfig()).items() if k not in later}
    assert AgentConfig(salient="held=yes").settings()["salient"] == "held=yes"
    assert AgentConfig(instruction_every=5).settings()["instruction_every"] == 5
    assert AgentConfig(**AgentConfig(instruction_at="has=yes").settings()) == AgentConfig(instruction_at="has=yes")


@pytest.mark.parametrize(
    "command, flag",
    [
        (["reproduce", "figure2", "--quick", "--instruction-at", "hass=yes"], "--instruction-at.hass"),
        (["learn", "pursuit", "--agent", "if", "--quick", "--instruction-at", "nope=1"], "--instruction-at.nope"),
        (["reproduce", "figure2", "--quick", "--instruction-every", "0"], "--instruction-every"),
        (["reproduce", "figure2", "--quick", "--watch", "retriever:hass=yes"], "--watch.retriever.hass"),
        (["learn", "deictic_game", "--quick", "--salient", "held=maybe"], "--salient.held"),
        (["learn", "deictic_game", "--quick", "--salient", "held=yes:much"], "--salient.value"),
    ],
)
def test_a_bad_schedule_at_the_command_line_is_one_line_exit_2(tmp_path, command, flag):
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "fmdp", *command, "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and proc.stderr.startswith(flag), proc.stderr
    assert not (tmp_path / "out" / "runs").exists()


# --- salient features: a prior over Q (a potential), and period instructions inside the compiled agents ----
def test_a_salient_feature_is_a_potential_over_the_option_states(game_kernels):
    """Φ by hand on every option state, decoded independently of the space's strides: -1 (minus the
    largest |reward|) where the agent is held, +1 where it has the diamond, their sum where both."""
    from inference.instructions import SalientFeatureInstruction, q_prior, salient_instructions

    option = game_kernels.option
    told = salient_instructions("held=yes;has=yes:+1")
    assert told == (SalientFeatureInstruction({"held": ["yes"]}), SalientFeatureInstruction({"has": ["yes"]}, 1.0))
    q0 = q_prior(option, told)
    rng = np.random.default_rng(0)
    index = rng.integers(0, option.space.size, 3000)
    for i in index:
        assignment = option.space.assignment(np.unravel_index(int(i), tuple(option.space.cards)))  # the last feature fastest
        expected = -1.0 * (assignment["held"] == "yes") + 1.0 * (assignment["has"] == "yes")
        assert (q0[i] == expected).all()
    assert q0.shape == (option.space.size, len(option.actions)) and q0.dtype == np.float32


def test_a_q_prior_learns_as_the_potential_shaped_learner_does():
    """Wiewiora (2003), the reason for reading the salient feature as a prior: Q-learning from
    Q0 = Φ(s) on the rewards r, and Q-learning from 0 on r + γΦ(s') - Φ(s), see the same
    transitions and keep Q_prior - Φ(s) = Q_shaped after every update (so they act alike)."""
    from fmdp.solve.learning import q_learning

    rng = np.random.default_rng(5)
    n_states, n_actions, gamma, alpha = 12, 3, 0.9, 0.3
    phi = rng.normal(size=n_states)
    prior = np.repeat(phi[:, None], n_actions, axis=1)
    shaped = np.zeros((n_states, n_actions))
    for _ in range(3000):
        s, a, s2 = rng.integers(n_states), rng.integers(n_actions), rng.integers(n_states)
        r, done = rng.normal(), rng.random() < 0.1  # a terminal next state: Φ = 0 there, no bootstrap
        prior[s, a] = q_learning(prior[s, a], r, 0.0 if done else gamma, prior[s2].max(), alpha)
        bonus = (0.0 if done else gamma * phi[s2]) - phi[s]
        shaped[s, a] = q_learning(shaped[s, a], r + bonus, 0.0 if done else gamma, shaped[s2].max(), alpha)
        np.testing.assert_allclose(prior - phi[:, None], shaped, atol=1e-9)


def test_the_agents_start_from_the_salient_prior(game_kernels):
    """config.salient reaches the agents' Q-table: the run equals the one started from the prior
    built by hand, and differs from the run started from zeros."""
    from domains.deictic_game.settings import agent_config
    from inference.agents import run_dos, run_if
    from inference.instructions import SalientFeatureInstruction, q_prior

    told = agent_config(episodes=120, nlearn=0, instruction_prob=0.0, salient="held=yes")
    plain = agent_config(episodes=120, nlearn=0, instruction_prob=0.0)
    by_hand = q_prior(game_kernels.option, [SalientFeatureInstruction({"held": ["yes"]}, -1.0)])
    with_prior, from_hand, from_zeros = (
        run_if(game_kernels, told, 4),
        run_if(game_kernels, plain, 4, q=by_hand.copy()),
        run_if(game_kernels, plain, 4),
    )  # run_if updates q in place
    for key in with_prior:
        np.testing.assert_array_equal(with_prior[key], from_hand[key])
    assert not np.array_equal(with_prior["steps"], from_zeros["steps"])
    dos = agent_config(episodes=20, nlearn=300, salient="held=yes")
    np.testing.assert_array_equal(
        run_dos(game_kernels, dos, 2)["learning_returns"],
        run_dos(game_kernels, agent_config(episodes=20, nlearn=300), 2, q=by_hand.copy())["learning_returns"],
    )


def test_a_watched_pointer_moves_only_inside_its_period_in_the_agents(game_kernels):
    """ "Watch the retriever while the agent has the diamond" inside the compiled IF: a period that
    always holds changes nothing; a period that never holds (the agent on a wall cell) leaves the
    retriever with no update while the event still identifies it (under knowledge: confirm-top
    would refuse an event on any but the weights' top, which never moves); the has=yes period
    counts fewer updates."""
    from domains.deictic_game.settings import agent_config
    from inference.agents import run_if

    def run(watch):
        return run_if(game_kernels, agent_config(episodes=150, nlearn=0, instruction_prob=0.0, watch=watch, identify="knowledge"), 6)

    plain, always, never, carrying = run(None), run("retriever:held=no|yes"), run("retriever:ax=12,ay=0"), run("retriever:has=yes")
    for key in plain:
        np.testing.assert_array_equal(plain[key], always[key])
    assert (never["retriever_block_updates"] == 0).all() and (never["retriever_how"] == 1).any()
    assert (carrying["retriever_block_updates"] <= plain["retriever_block_updates"]).all()
    assert carrying["retriever_block_updates"].sum() < plain["retriever_block_updates"].sum() / 5
    with pytest.raises(fmdp.DomainError, match=r"watch\.retriever\.hass.*did you mean 'has'"):
        run("retriever:hass=yes")
    with pytest.raises(fmdp.DomainError, match="retriver"):
        run("retriver:has=yes")
    with pytest.raises(fmdp.DomainError, match=r"salient\.held'"):
        run_if(game_kernels, agent_config(episodes=2, nlearn=0, salient="held'=yes"), 0)
