"""The deictic game's Gymnasium environment."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy import stats

import domains  # noqa: F401  (registers fmdp/DeicticGame-v0)
import fmdp
from domains.deictic_game.env import ENV_ID, DeicticGameEnv
from helpers import run_fmdp


def test_registered_and_passes_the_env_checker():
    env = gymnasium.make(ENV_ID)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.observation_space.shape == (20,) and env.action_space.n == 4


def test_seeded_runs_are_identical():
    def run(seed):
        env = DeicticGameEnv()
        obs, _ = env.reset(seed=seed)
        trace = [obs]
        actions = np.random.default_rng(0).integers(0, 4, size=300)
        for a in actions:
            obs, r, term, trunc, _ = env.step(int(a))
            trace.append(np.append(obs, [r, term, trunc]))
            if term or trunc:
                trace.append(env.reset()[0])
        return np.concatenate(trace)

    np.testing.assert_array_equal(run(5), run(5))
    assert not np.array_equal(run(5), run(6))


def test_truncation_at_the_step_limit():
    env = DeicticGameEnv(STEP_LIMIT=5)
    env.reset(seed=0)
    flags = [env.step(3)[2:4] for _ in range(5)]  # W: away from the door, no exit possible
    assert flags[:4] == [(False, False)] * 4 and flags[4] == (False, True)


def test_exit_reward_through_the_env():
    env = DeicticGameEnv(SLIP=0.0)
    env.reset(seed=1)
    _, r1, t1, _, _ = env.step(2)  # E: door -> corridor
    _, r2, t2, _, _ = env.step(2)  # E: corridor -> exit, without the diamond
    assert (t1, t2, r1, r2) == (False, True, 0.0, 0.0)


def test_roles_are_redrawn_every_block_and_never_repeat_an_adversary():
    env = DeicticGameEnv(debug=True)
    env.reset(seed=2)
    blocks, delayers = [], []
    for episode in range(10 * 400):
        _, info = env.reset() if episode else env.reset(seed=2)
        roles = info["roles"]
        assert roles["delayer"] != roles["retriever"]
        if episode % 10 == 0:
            blocks.append((roles["delayer"], roles["retriever"]))
            delayers.append(roles["delayer"])
        else:
            assert (roles["delayer"], roles["retriever"]) == blocks[-1]
    assert len(set(blocks)) > 30
    assert stats.chisquare(np.bincount(delayers, minlength=9)[1:]).pvalue > 1e-3


def test_roles_only_in_debug_info_and_every_action_admitted():
    env = DeicticGameEnv()
    _, info = env.reset(seed=0)
    assert info.keys() == {"action_mask"} and env.step(0)[4].keys() == {"action_mask"}
    assert info["action_mask"].tolist() == [1] * env.action_space.n and env.action_masks().all()


def test_observation_relabels_the_canonical_adversaries():
    env = DeicticGameEnv(debug=True)
    shown, info = env.reset(seed=4)
    names = env.world.space.names
    canonical = env.state
    obs = env.observe(canonical)
    np.testing.assert_array_equal(obs, shown)  # the compiled step's relabelling is the documented one
    d = info["roles"]["delayer"]
    assert obs[names.index(f"x{d}")] == canonical[names.index("x1")] and obs[names.index(f"y{d}")] == canonical[names.index("y1")]


def test_invalid_action():
    env = DeicticGameEnv()
    env.reset(seed=0)
    with pytest.raises(fmdp.DomainError, match="an action in 0..3"):
        env.step(7)


def test_render_modes():
    env = DeicticGameEnv(render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    x, y = env.map.diamond
    assert (
        text.count("\n") == 11 and "A" in text and text.splitlines()[y][x] in "*12345678"
    )  # the diamond, unless an adversary stands on it
    env = DeicticGameEnv(render_mode="rgb_array")
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (240 + 48, 312, 3) and image.dtype == np.uint8  # the map, then two legend rows
    assert (image[:240] == (30, 170, 60)).all(axis=2).any()  # the agent is drawn
    assert env.unwrapped.rgb_array(legend=False).shape == (240, 312, 3)
    with pytest.raises(fmdp.DomainError):
        DeicticGameEnv(render_mode="human")


def test_cli_render_writes_a_png(tmp_path):
    out = tmp_path / "game.png"
    run = run_fmdp("render", "deictic_game", "--out", str(out))
    assert run.returncode == 0, run.stderr
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 500
    bad = run_fmdp("render", "deictic_gam", "--out", str(out))
    assert bad.returncode == 2 and "did you mean 'deictic_game'?" in bad.stderr and "Traceback" not in bad.stderr


def test_the_legend_names_every_mark_it_shows():
    """Under the map, a strip with one disc per mark and its name in dark text; the roles only with debug."""
    from domains.deictic_game.env import LEGEND_TEXT, MARKS

    heights = []
    for debug in (False, True):
        env = DeicticGameEnv(render_mode="rgb_array", debug=debug)
        env.reset(seed=0)
        strip = env.render()[240:]
        heights.append(strip.shape[0])
        assert strip.shape[0] in (24, 48, 72)  # whole rows of marks, wrapped to the map's width
        ink = (np.abs(strip.astype(int) - LEGEND_TEXT).max(axis=2) < 60) & (strip.max(axis=2) < 128)  # the text's colour, antialiased
        assert ink.sum() > 200  # the names are written
        for name in ("agent", "held agent", "diamond", "adversary"):
            assert (strip == MARKS[name]).all(axis=2).any(), name
        assert (strip == MARKS["delayer"]).all(axis=2).any() == debug
    assert heights[1] >= heights[0]


def test_the_picture_hides_the_roles_unless_asked():
    """Pixels must not hand a pixel-based agent the hidden roles: no black or white disc without debug."""
    black, white = (0, 0, 0), (255, 255, 255)
    hidden = DeicticGameEnv(render_mode="rgb_array")
    shown = DeicticGameEnv(render_mode="rgb_array", debug=True)
    seen = {"black": 0, "white": 0}
    for seed in range(6):
        for env in (hidden, shown):
            env.reset(seed=seed)
        plain, revealed = hidden.render(), shown.render()
        assert not (plain == black).all(axis=2).any() and not (plain == white).all(axis=2).any()
        seen["black"] += (revealed == black).all(axis=2).any()
        seen["white"] += (revealed == white).all(axis=2).any()  # unless another disc covers the retriever's cell
    assert seen["black"] > 0 and seen["white"] > 0, seen


def test_render_without_a_mode_warns_and_the_spec_truncates_at_the_step_limit():
    env = DeicticGameEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="without specifying any render mode"):
        assert env.render() is None
    assert gymnasium.spec(ENV_ID).max_episode_steps == env.step_limit == int(fmdp.make("deictic_game").parameters["STEP_LIMIT"])
