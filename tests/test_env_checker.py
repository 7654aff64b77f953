"""Every environment passes Gymnasium's own checker, domains with ψ included.

``check_env`` steps sampled actions, so on a ψ domain it steps forbidden ones: with the default
``invalid_action="noop"`` they do nothing (tests/test_generic_env.py), and the checker, like any
random-action loop, runs through. Any warning the checker gives fails the test.
"""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from fmdp.env.environment import GENERIC_ID, FactoredMDPEnv
from fmdp.env.registration import fmdp_ids

from test_generic_env import ADMISSIBLE

# rddlrepository problems whose preconditions are state-dependent (ψ forbids actions in some states)
RDDL_WITH_PSI = [
    "rddl:TSP_or/0",
    pytest.param("rddl:RedFinnedBlueEye_ippc2018/1", marks=pytest.mark.slow),
    pytest.param("rddl:Manufacturer_ippc2018/1", marks=pytest.mark.slow),
]


def _checked(env: gymnasium.Env) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)


@pytest.mark.parametrize("env_id", fmdp_ids())
def test_every_registered_id_passes_check_env(env_id):
    _checked(gymnasium.make(env_id, **({"domain": "sysadmin"} if env_id == GENERIC_ID else {})))


def test_a_psi_domain_passes_check_env_and_a_random_loop(tmp_path):
    path = tmp_path / "door.toml"
    path.write_text(ADMISSIBLE)
    for how in ("noop", "penalty"):
        _checked(gymnasium.make(GENERIC_ID, domain=str(path), invalid_action=how))
    env = FactoredMDPEnv(path)
    env.reset(seed=0)
    forbidden = 0
    for _ in range(200):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        forbidden += info.get("invalid_action", False)
        if terminated or truncated:
            env.reset()
    assert forbidden > 0  # the loop did step forbidden actions, and went on


@pytest.mark.parametrize("problem", RDDL_WITH_PSI)
def test_rddl_problems_with_psi_pass_check_env(problem):
    env = gymnasium.make(GENERIC_ID, domain=problem)
    mdp = env.unwrapped.mdp
    assert mdp.constrained_actions()  # ψ does forbid something here
    _checked(env)
    obs, info = env.reset(seed=1)
    masks = []
    for _ in range(30):
        masks.append(info["action_mask"])
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, info = env.reset()
    masks = np.array(masks)
    assert (masks == 0).any() and masks.any(axis=1).all()  # some action forbidden, some admitted, in every state seen
