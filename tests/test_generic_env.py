"""Any declared domain as a Gymnasium environment (fmdp/FactoredMDP-v0 and fmdp/NAME-v0)."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy import stats

import domains  # noqa: F401  (registers the fmdp/... ids)
import fmdp
from helpers import DATA, SPUDD_DATA
from fmdp.env.environment import GENERIC_ID, FactoredMDPEnv

SPUDD_FILES = sorted(p for p in SPUDD_DATA.glob("*/*") if p.suffix in (".spudd", ".dat"))
DOMAIN_IDS = [f"fmdp/{name}-v0" for name in domains.DOMAINS]


def checked(env: gymnasium.Env) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", DOMAIN_IDS)
def test_every_registered_domain_passes_the_env_checker(env_id):
    env = gymnasium.make(env_id)
    checked(env)
    mdp = env.unwrapped.mdp
    assert env.observation_space.shape == (len(mdp.space),) and env.action_space.n == len(mdp.actions)


def test_every_spudd_file_passes_the_env_checker():
    assert len(SPUDD_FILES) == 10, f"{SPUDD_DATA} should hold the 8 IPPC and 2 classic files"
    for path in SPUDD_FILES:
        checked(gymnasium.make(GENERIC_ID, domain=str(path)))


def test_steps_follow_eq2_chi_square():
    """From one state, 20,000 steps of the environment against the exact eq. 2 distribution."""
    env = FactoredMDPEnv("coffee_robot", flat=True)
    mdp = env.mdp
    env.reset(seed=5)
    start = mdp.space.values({"huc": "no", "hrc": "yes", "w": "no", "r": "yes", "u": "no", "l": "office"})
    action = mdp.actions.index("delc")
    counts = np.zeros(mdp.space.size)
    for _ in range(20_000):
        env.state = start
        obs, *_ = env.step(action)
        counts[obs] += 1
    exact = mdp.probability_batch(next_states=mdp.space.all_values(), states=np.tile(start, (mdp.space.size, 1)), actions=action)
    support = exact > 0
    assert counts[~support].sum() == 0
    assert stats.chisquare(counts[support], exact[support] * counts.sum()).pvalue > 1e-3


def test_reward_termination_and_truncation_at_the_horizon():
    env = gymnasium.make(GENERIC_ID, domain=str(DATA / "tiny_rddl.spudd"))
    mdp = env.unwrapped.mdp
    assert mdp.horizon == 5
    obs, info = env.reset(seed=0)
    for t in range(1, 6):
        before = env.unwrapped.state
        obs, reward, terminated, truncated, info = env.step(0)
        assert reward == pytest.approx(mdp.reward(before, 0, obs))
        assert truncated == (t == 5) and not terminated
    assert env.unwrapped.decode(obs).keys() == {"a", "b"}


ADMISSIBLE = """
[[variables]]
name = "door"
states = ["closed", "open"]

[[actions]]
name = "open"

[[actions]]
name = "walk"

[[cpds]]
child = "door"
actions = ["open"]
mechanism = "constant"
args = { state = "open" }

[[cpds]]
child = "door"
actions = ["walk"]
parents = ["door"]
mechanism = "copy"

[[admissible]]
actions = ["walk"]
when = { door = "open" }

[[terminal]]
when = { door = "open" }

[[initial]]
variable = "door"
state = "closed"
"""


def _door(tmp_path):
    path = tmp_path / "door.toml"
    path.write_text(ADMISSIBLE)
    return path


def test_the_action_mask_is_psi_in_both_conventions(tmp_path):
    env = FactoredMDPEnv(_door(tmp_path))
    obs, info = env.reset(seed=0)
    assert info["action_mask"].tolist() == [1, 0] and info["action_mask"].dtype == np.int8  # walking needs the door open
    assert env.action_masks().tolist() == [True, False] and env.action_masks().dtype == bool
    assert all(env.action_space.sample(mask=info["action_mask"]) == 0 for _ in range(20))
    obs, reward, terminated, truncated, info = env.step(0)
    assert env.decode(obs) == {"door": "open"} and terminated and info["action_mask"].tolist() == [1, 1]


@pytest.mark.parametrize("how, reward", [("noop", 0.0), ("penalty", -2.5)])
def test_a_forbidden_action_does_nothing_and_says_so(tmp_path, how, reward):
    env = FactoredMDPEnv(_door(tmp_path), invalid_action=how, invalid_penalty=-2.5)
    obs, info = env.reset(seed=0)
    assert "invalid_action" not in info
    after, r, terminated, truncated, info = env.step(1)  # walk with the door closed
    assert env.decode(after) == {"door": "closed"} and r == reward and not terminated and not truncated
    assert info["invalid_action"] is True and info["action_mask"].tolist() == [1, 0]
    assert env.elapsed_steps == 1  # the step counts toward truncation
    assert "invalid_action" not in env.step(0)[4]  # an admitted action is a normal step


def test_the_default_is_noop_and_raise_refuses_in_one_line(tmp_path):
    assert FactoredMDPEnv(_door(tmp_path)).invalid_action == "noop"
    env = FactoredMDPEnv(_door(tmp_path), invalid_action="raise")
    env.reset(seed=0)
    with pytest.raises(fmdp.DomainError, match="an action ψ admits"):
        env.step(1)
    with pytest.raises(fmdp.DomainError, match="invalid_action: expected one of 'noop', 'penalty', 'raise', found 'skip'"):
        FactoredMDPEnv(_door(tmp_path), invalid_action="skip")


def test_seeded_runs_repeat_and_flat_observations_decode():
    def trace(seed):
        env = FactoredMDPEnv("sysadmin", n=4)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for a in np.random.default_rng(1).integers(0, 5, size=50):
            out.append(env.step(int(a))[0])
        return np.array(out)

    assert (trace(3) == trace(3)).all() and not (trace(3) == trace(4)).all()
    flat = FactoredMDPEnv("sysadmin", flat=True, n=4)
    obs, _ = flat.reset(seed=3)
    assert isinstance(obs, int) and flat.observation_space.n == 16
    assert flat.mdp.space.encode(flat.mdp.space.values(flat.decode(obs))) == obs


def test_render_without_a_mode_warns_and_ansi_names_the_states():
    env = FactoredMDPEnv("coffee_robot")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="without specifying any render mode"):
        assert env.render() is None
    text = FactoredMDPEnv("coffee_robot", render_mode="ansi")
    text.reset(seed=0)
    assert text.render().startswith("t=0 huc=")
