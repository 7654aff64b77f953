"""Step logs: the environments' ``step_log=`` and ``fmdp simulate --log`` write every step as a CSV row."""

import csv

import numpy as np

import fmdp
from fmdp.env.environment import FactoredMDPEnv
from fmdp.env.simulate import simulate
from fmdp.env.steplog import StepLog
from fmdp.solve import solve

from test_generic_env import ADMISSIBLE


def _rows(path):
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def test_an_environments_log_holds_each_step_it_took(tmp_path):
    domain = tmp_path / "door.toml"
    domain.write_text(ADMISSIBLE)
    env = FactoredMDPEnv(domain, step_log=tmp_path / "steps.csv")
    seen, total = [], 0.0
    for episode in range(3):
        obs, _ = env.reset(seed=episode)
        for action in (1, 1, 0):  # walk into the closed door twice (forbidden), then open it (terminal)
            seen.append((episode, env.decode(obs)["door"], env.mdp.actions[action]))
            obs, reward, terminated, truncated, info = env.step(action)
            total += reward
    env.close()
    rows = _rows(tmp_path / "steps.csv")
    assert list(rows[0]) == ["episode", "step", "door", "action", "reward", "terminated", "truncated", "invalid"]
    assert [(int(r["episode"]), r["door"], r["action"]) for r in rows] == seen
    assert [r["step"] for r in rows[:3]] == ["0", "1", "2"] and [r["invalid"] for r in rows[:3]] == ["True", "True", "False"]
    assert [r["terminated"] for r in rows[:3]] == ["False", "False", "True"] and sum(float(r["reward"]) for r in rows) == total


def test_a_simulations_log_adds_up_to_its_returns(tmp_path):
    mdp = fmdp.make("sysadmin", n=3)
    policy = solve(mdp, horizon=6, policy=True).policy
    log = StepLog(tmp_path / "sim.csv", mdp)
    result = simulate(mdp, policy, episodes=40, seed=1, log=log)
    log.close()
    rows = _rows(tmp_path / "sim.csv")
    assert len(rows) == 40 * 6 and {int(r["step"]) for r in rows} == set(range(6))
    discount = result.discount
    per_episode = np.zeros(40)
    for r in rows:
        per_episode[int(r["episode"])] += discount ** int(r["step"]) * float(r["reward"])
    np.testing.assert_allclose(per_episode, result.returns, rtol=1e-12, atol=1e-12)
    first = [r for r in rows if r["step"] == "0"]
    assert all(
        r["action"] == mdp.actions[int(policy.act(mdp.space.encode(mdp.space.values({k: r[k] for k in mdp.space.names}))))] for r in first
    )
