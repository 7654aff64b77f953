"""Estimation inside an IF run (inference/estimation.py, paper §7): the told transitions are the
world's own, the estimates converge to the world's CHASE and HOLD on a seeded long run, stage 1
is the plain IF run, stage 2 reads the option MDP at the estimates; the experiment's arms record
the option MDP they read and draw heterogeneous worlds from the declared ranges."""

import numpy as np
import pytest

import fmdp
from domains.deictic_game.settings import SCHEMA, agent_config, canonical_world, game_kernels
from inference.agents import TransitionBuffer, _world_phase, run_if
from inference.estimation import Estimated, run_if_estimating, stage_length

ESTIMATED = (Estimated("CHASE", "OPTION_CHASE", ("x1", "y1")), Estimated("HOLD", "OPTION_HOLD", ("held",)))
ESTIMATED_PER_OBJECT = (
    Estimated("CHASE", "OPTION_CHASE", ("x1", "y1"), {"delayer": ("x1", "y1"), "retriever": ("x2", "y2")}),
    Estimated("HOLD", "OPTION_HOLD", ("held",), {"delayer": ("held",)}),
)
WORLD = {"CHASE": 0.6, "HOLD": 0.85}  # away from the option MDP's 0.75 and 0.75


@pytest.fixture(scope="module")
def estimating_run():
    config = agent_config(episodes=1500, nlearn=0, identify="threshold")  # the weights decide: the option MDP's parameters show
    return config, run_if_estimating(canonical_world, WORLD, "fetch", config, 3, ESTIMATED, after=500)


@pytest.mark.slow
def test_the_estimates_converge_to_the_worlds_chase_and_hold(estimating_run):
    """On 20,000 told transitions: within 0.02 and 3 posterior sd of the world's values; the error
    over the last quarter of the stage-1 episodes with evidence is below the error over the first quarter."""
    _, out = estimating_run
    for name, truth in WORLD.items():
        mean, sd = out[f"estimate_{name}"][-1], out[f"estimate_sd_{name}"][-1]
        assert abs(mean - truth) < min(0.02, 3 * sd + 1e-3) and float(out[f"option_{name}"]) == mean
        assert float(out[f"truth_{name}"]) == truth
        curve = np.abs(out[f"estimate_{name}"] - truth)
        evidence = np.flatnonzero(
            out[f"estimate_sd_{name}"] < out[f"estimate_sd_{name}"][0]
        )  # the episodes after the first told transition
        quarter = max(1, len(evidence) // 4)
        assert (
            curve[evidence[-quarter:]].mean() < curve[evidence[:quarter]].mean()
        )  # closer over the last quarter than over the first (one early estimate can be close by chance)
    assert int(out["told_transitions"]) == 20_000


@pytest.mark.slow
def test_stage_one_is_the_plain_if_run_and_stage_two_reads_the_estimates(estimating_run):
    config, out = estimating_run
    first = stage_length(500, config)
    assert first == 500 and len(out["returns"]) == 1500 and len(out["delayer_how"]) == 150
    plain = run_if(game_kernels(**WORLD), config, 3)
    np.testing.assert_array_equal(out["returns"][:first], plain["returns"][:first])
    np.testing.assert_array_equal(out["delayer_how"][: first // 10], plain["delayer_how"][: first // 10])
    assert not np.array_equal(
        out["delayer_updates"][first // 10 :], plain["delayer_updates"][first // 10 :]
    )  # another option MDP from episode 501 on


@pytest.mark.slow
def test_the_kept_transitions_are_the_worlds_own_and_only_the_told_ones():
    """Every kept (s, a, s') has positive probability under the world (in its own labels, not the
    agent's relabelled view), and none is kept while some pointer is unnamed."""
    kernels = game_kernels(**WORLD)
    config = agent_config(episodes=60, nlearn=0, instruction_prob=0.5)
    rng = np.random.default_rng(1)
    from fmdp.compile.jit import FastRandom

    buffer = TransitionBuffer(len(kernels.world.space), 5000)
    out = _world_phase(kernels, config, 60, kernels.new_q(), rng, FastRandom(rng), learn=True, schedule=True, instruct=True, told=buffer)
    S, A, N = buffer.transitions()
    assert 0 < len(S) <= 5000 and (kernels.world.probability_batch(next_states=N, states=S, actions=A) > 0).all()
    grew = np.diff(np.r_[0, out["told_count"]]) > 0
    instructed = out["instructed"]
    assert grew.any() and all(
        instructed[10 * (e // 10) : e + 1].any() for e in np.flatnonzero(grew)
    )  # names hold from the instruction to the block's end
    none = TransitionBuffer(len(kernels.world.space), 100)
    _world_phase(
        kernels,
        agent_config(episodes=20, nlearn=0, instruction_prob=0.0),
        20,
        kernels.new_q(),
        rng,
        FastRandom(rng),
        learn=True,
        schedule=True,
        instruct=True,
        told=none,
    )
    assert none.count == 0  # and run_if_estimating then keeps the declared option MDP (below)


def test_stage_lengths_keep_the_schedules_aligned():
    assert stage_length(1, agent_config(greedy_every=10)) == 10 and stage_length(11, agent_config(greedy_every=10)) == 20
    assert (
        stage_length(11, agent_config(greedy_every=4)) == 20 and stage_length(5, agent_config(instruction_every=3, greedy_every=10)) == 30
    )
    with pytest.raises(fmdp.DomainError, match="estimate_after"):
        run_if_estimating(canonical_world, WORLD, "fetch", agent_config(episodes=20, nlearn=0), 0, ESTIMATED, after=20)


def test_the_option_parameters_reach_the_option_mdp_and_a_bad_one_is_located():
    option = fmdp.make("deictic_game", OPTION_CHASE=0.9, OPTION_HOLD=0.6).schemas["fetch"].option_mdp
    assert (option.parameters["CHASE"], option.parameters["HOLD"]) == (0.9, 0.6)
    assert fmdp.make("deictic_game").schemas["fetch"].option_mdp.parameters["CHASE"] == 0.75
    with pytest.raises(fmdp.DomainError, match=r"schemas\[0\]\.option_parameters: option\.toml: cpds\[\d+\]\.args\.chase"):
        fmdp.make("deictic_game", OPTION_CHASE=1.5)


@pytest.mark.slow
def test_the_experiments_worlds_and_option_mdps(tmp_path):
    """Heterogeneous worlds: CHASE and HOLD from the ranges, one world per run number, the same for
    every arm; the exact arm's option MDP is the world's, the index arm's the declared common constant."""
    from domains.deictic_game.instruction_kinds import _parser, _plan, work, world_parameters
    from fmdp.cli.runs import run_seed

    plan = _plan(
        _parser().parse_args(
            [
                "--runs",
                "40",
                "--arms",
                "index,exact",
                "--chase-range",
                "0.5,0.6",
                "--hold-range",
                "0.8,0.9",
                "--episodes",
                "40",
                "--out",
                str(tmp_path / "unused"),
            ]
        )
    )
    draws = [world_parameters(plan.settings, run_seed(0, r, 0)) for r in range(40)]
    assert all(0.5 <= d["CHASE"] <= 0.6 and 0.8 <= d["HOLD"] <= 0.9 for d in draws) and len({d["CHASE"] for d in draws}) == 40
    assert all(world_parameters(plan.settings, run_seed(0, r, 1)) == draws[r] for r in range(40))  # paired: run r of every arm
    exact, index = work(None, "exact", run_seed(0, 7, 1), plan.settings), work(None, "index", run_seed(0, 7, 0), plan.settings)
    assert float(exact["option_CHASE"]) == float(exact["truth_CHASE"]) == draws[7]["CHASE"]
    assert float(index["option_CHASE"]) == 0.75 and float(index["truth_HOLD"]) == draws[7]["HOLD"]


def test_a_first_stage_without_instructions_keeps_the_declared_option():
    """No told transition: the estimates are the uniform prior's, the option MDP stays as declared, the run goes on."""
    config = agent_config(episodes=40, nlearn=0, instruction_prob=0.0)
    out = run_if_estimating(canonical_world, {}, SCHEMA, config, 2, ESTIMATED_PER_OBJECT, 20)
    assert int(out["told_transitions"]) == 0 and len(out["returns"]) == 40
    assert np.all(out["estimate_CHASE"] == 0.5) and float(out["option_CHASE"]) == 0.75 and float(out["option_HOLD"]) == 0.75
    assert np.all(out["object_estimate_CHASE"] == 0.5) and np.all(out["object_told_CHASE"] == 0)
