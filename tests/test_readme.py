"""The README's domain example loads and its Python example computes what it says."""

import re
from pathlib import Path

import pytest


README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def block(language):
    return re.search(rf"```{language}\n(.*?)```", README, re.S).group(1)


def test_readme_domain_and_example(tmp_path, monkeypatch):
    (tmp_path / "robot.toml").write_text(block("toml"))
    monkeypatch.chdir(tmp_path)
    namespace = {}
    exec(block("python"), namespace)
    mdp = namespace["mdp"]
    assert mdp.probability(next_state={"speed": "fast", "lane": "right"}, state={"speed": "slow", "lane": "mid"}, action="go") == pytest.approx(0.4, abs=1e-15)
    assert mdp.networks["go"].cpds["lane"] is mdp.networks["wait"].cpds["lane"]
    assert mdp.reward({"speed": "slow", "lane": "right"}, "wait") == 1.0
    assert len(block("toml").strip().splitlines()) <= 28


def python_block(containing):
    """The README's Python block that contains ``containing``."""
    return next(code for code in re.findall(r"```python\n(.*?)```", README, re.S) if containing in code)


def test_readme_weights_example():
    code = re.findall(r"```python\n(.*?)```", README, re.S)[1]
    namespace = {}
    exec(code, namespace)
    posterior = namespace["posterior"]
    assert (posterior.identified("chaser"), posterior.identified("follower")) == (1, 3)


def test_readme_game_example(capsys):
    code = python_block("DeicticGame")
    namespace = {}
    exec(code, namespace)
    assert namespace["obs"].shape == (20,) and "delayer" in namespace["info"]["roles"]
    assert "A" in capsys.readouterr().out


def test_readme_environment_example():
    code = python_block("fmdp/FactoredMDP-v0")
    assert "fmdp/FactoredMDP-v0" in code
    namespace = {}
    exec(code, namespace)
    first = namespace["obs"]
    assert first.shape == (4,) and namespace["info"]["action_mask"].tolist() == [1] * 5
    assert namespace["env"].spec.id == "fmdp/coffee_robot-v0"


def test_readme_parameters_example(capsys):
    exec(python_block("BetaMixturePosterior"), {})
    mean, sd = map(float, re.search(r"CHASE ([0-9.]+) \+- ([0-9.]+)", capsys.readouterr().out).groups())
    assert abs(mean - 0.8) < max(3 * sd, 0.02) and sd < 0.03
