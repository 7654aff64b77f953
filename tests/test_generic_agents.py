"""The generic agents (inference.agents) on a world that is not the deictic game: pursuit.

Role redraws are relabellings that equal the world declared with the drawn truths; the agents'
posterior through a relabelling is inference's; the oracle binder, the plain Q baseline, the
learning-rate rule read off the dependency types, and the refusals.
"""

import shutil
from pathlib import Path

import numpy as np
import pytest

import fmdp
from fmdp.compile.jit import FastRandom
from inference import FactoredPosterior
from inference.agents import AgentConfig, AgentKernels, _draw_roles, _q_episodes, relabelling, run_dos, run_if, run_q
from inference.analysis import simulate
from inference.compiled import bind

PURSUIT = Path(fmdp.formats.catalog.domain_path("pursuit"))


@pytest.fixture(scope="module")
def kernels():
    return AgentKernels(fmdp.make("pursuit", K=5, CHASER=3, FOLLOWER=1))


def test_a_role_redraw_is_the_world_declared_with_the_drawn_truths(kernels):
    """Seen through the relabelling, the canonical world's transitions have exactly the
    probabilities and rewards of the world whose CHASER and FOLLOWER are the drawn objects."""
    rng = np.random.default_rng(0)
    S, A, N = simulate(kernels.world, 400, rng)
    for _ in range(4):
        drawn, order = _draw_roles(kernels, kernels.truth, rng)
        world_at = relabelling(kernels.schema, order)
        declared = fmdp.make("pursuit", K=5, CHASER=int(drawn[0]) + 1, FOLLOWER=int(drawn[1]) + 1)
        seen_s, seen_n = S[:, world_at], N[:, world_at]  # observed feature i is the world's feature world_at[i]
        np.testing.assert_allclose(
            declared.probability_batch(next_states=seen_n, states=seen_s, actions=A),
            kernels.world.probability_batch(next_states=N, states=S, actions=A),
            rtol=0,
            atol=1e-12,
        )
        np.testing.assert_array_equal(declared.reward_batch(seen_s, A, seen_n), kernels.world.reward_batch(S, A, N))


def test_the_agents_posterior_through_a_relabelling_is_inferences(kernels):
    rng = np.random.default_rng(3)
    S, A, N = simulate(kernels.world, 800, rng)
    drawn, order = _draw_roles(kernels, kernels.truth, rng)
    world_at = relabelling(kernels.schema, order)
    for config in (AgentConfig(identify="threshold"), AgentConfig(identify="threshold", likelihood="projected", forgetting=0.02)):
        compiled = kernels.posterior(config)
        state = compiled.new_state()
        reference = FactoredPosterior(
            kernels.schema, nu=config.nu, threshold=config.threshold, identification=config.identify, forgetting=config.forgetting
        )
        for s, a, n in zip(S, A, N):
            bind(state.arrays, compiled.schema.arrays)
            compiled.observe(np.concatenate([s, n]), len(s), world_at, int(a), state)
            reference.update(s[world_at], int(a), n[world_at])
        for l, component in enumerate(kernels.schema.components):
            np.testing.assert_allclose(state.log_w[l], reference.log_weights(l), atol=1e-9)
            found = state.identified[l] if state.identified[l] >= 0 else None
            assert found == reference.identified(component.pointers[0])


def test_the_learning_rate_rule_follows_the_dependency_types(kernels):
    compiled = kernels.posterior(AgentConfig())
    names = [kernels.schema.pointers[int(i)].name for i in compiled.schema.pointer]
    assert dict(zip(names, kernels.ranks(compiled).tolist())) == {"chaser": 0, "follower": 1}


@pytest.mark.slow
def test_instructions_and_the_oracle_bind_the_truth_with_no_weight_update(kernels):
    for config in (
        AgentConfig(episodes=60, nlearn=0, instruction_prob=1.0, greedy_every=10**6, role_block=10, step_limit=50),
        AgentConfig(episodes=60, nlearn=0, instruction_prob=0.0, role_block=10, step_limit=50, binder="oracle"),
    ):
        out = run_if(kernels, config, 1)
        for pointer in ("chaser", "follower"):
            assert out[f"{pointer}_correct"].all() and (out[f"{pointer}_block_updates"] == 0).all()
            assert (out[f"{pointer}_truth"] == out[f"{pointer}_identified"]).all()
        assert len(set(out["chaser_truth"].tolist())) > 1  # the roles really were redrawn


@pytest.mark.slow
def test_the_weights_find_the_roles_and_knowing_them_pays(kernels):
    """Uninstructed, the weights (threshold rule) bind the true objects in most blocks; DOS with
    the oracle's bindings returns more than DOS with the weights' (same option policy, same seed)."""
    config = AgentConfig(episodes=4000, nlearn=5000, step_limit=100, role_block=10, identify="threshold")
    bayes = run_dos(kernels, config, 0)
    oracle = run_dos(kernels, AgentConfig(**{**config.__dict__, "binder": "oracle"}), 0)
    np.testing.assert_array_equal(bayes["learning_returns"], oracle["learning_returns"])  # the same option policy
    assert bayes["chaser_correct"].mean() > 0.75 and bayes["follower_correct"].mean() > 0.6
    se = np.hypot(bayes["returns"].std(), oracle["returns"].std()) / np.sqrt(len(bayes["returns"]))
    assert oracle["returns"].mean() - bayes["returns"].mean() > 3 * se


def test_plain_q_learns_on_the_world_state_and_is_refused_when_too_large(kernels):
    out = run_q(kernels, AgentConfig(episodes=3000, nlearn=3000, step_limit=100), 0)
    assert len(out["returns"]) == 6000 and out["returns"][-1000:].mean() > out["returns"][:300].mean()
    with pytest.raises(fmdp.DomainError, match="world Q-table of at most"):
        run_q(AgentKernels(fmdp.make("deictic_game")), AgentConfig(episodes=1, nlearn=0), 0)


def test_an_episode_that_starts_in_a_terminal_state_is_over_at_once(kernels):
    """The option MDP starts uniformly, so sometimes at the corridor's end (terminal): no step, no reward."""
    option = kernels.option
    returns, steps = np.zeros(400), np.zeros(400, dtype=np.int64)
    q = kernels.new_q()
    _q_episodes(kernels.option_step)(
        400,
        q,
        0.2,
        option.discount,
        0.1,
        100,
        FastRandom(np.random.default_rng(0)).state,
        kernels.option_strides,
        kernels.option_flat.n_columns,
        kernels.option_flat.arrays,
        kernels.option_episodes.arrays,
        kernels.option_rewards.arrays,
        np.arange(len(option.actions)),
        returns,
        steps,
    )
    assert 40 < (steps == 0).sum() < 130  # about one in five (L = 5)
    assert (returns[steps == 0] == 0).all()


@pytest.mark.slow
def test_teachers_need_a_declared_truth(tmp_path):
    for name in ("domain.toml", "option.toml"):
        shutil.copy(PURSUIT.parent / name, tmp_path / name)
    text = (tmp_path / "domain.toml").read_text()
    (tmp_path / "domain.toml").write_text("\n".join(line for line in text.splitlines() if not line.startswith("truth")))
    kernels = AgentKernels(fmdp.load(tmp_path / "domain.toml"))
    run_dos(kernels, AgentConfig(episodes=3, nlearn=3, identify="threshold", step_limit=20), 0)  # DOS scores nothing it cannot check
    with pytest.raises(fmdp.DomainError, match="a declared truth"):
        run_if(kernels, AgentConfig(episodes=3, nlearn=0, step_limit=20), 0)
    bad = text.replace('truth = "o{CHASER}"', 'truth = "o9"')
    (tmp_path / "domain.toml").write_text(bad)
    with pytest.raises(fmdp.DomainError, match=r"schemas\[0\].pointers\[0\].truth.*'o9'"):
        fmdp.load(tmp_path / "domain.toml")
