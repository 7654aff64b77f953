"""The README's domain example loads and its Python example computes what it says; so do the
examples of the pages it links to."""

import re

import pytest
from helpers import ROOT

README = (ROOT / "README.md").read_text()
PAGES = README + "".join(p.read_text(encoding="utf-8") for p in sorted((ROOT / "docs").glob("*.md")))


def block(language):
    return re.search(rf"```{language}\n(.*?)```", README, re.S).group(1)


def test_readme_domain_and_example(tmp_path, monkeypatch):
    (tmp_path / "robot.toml").write_text(block("toml"))
    monkeypatch.chdir(tmp_path)
    namespace = {}
    exec(block("python"), namespace)
    mdp = namespace["mdp"]
    assert mdp.probability(
        next_state={"speed": "fast", "lane": "right"}, state={"speed": "slow", "lane": "mid"}, action="go"
    ) == pytest.approx(0.4, abs=1e-15)
    assert mdp.networks["go"].cpds["lane"] is mdp.networks["wait"].cpds["lane"]
    assert mdp.reward({"speed": "slow", "lane": "right"}, "wait") == 1.0
    assert len(block("toml").strip().splitlines()) <= 28


def python_block(containing):
    """The Python block of the README or a docs page that contains ``containing``."""
    return next(code for code in re.findall(r"```python\n(.*?)```", PAGES, re.S) if containing in code)


def test_readme_is_a_front_door():
    assert len(README.splitlines()) <= 250
    first = re.search(r"```bash\n(.*?)```", README, re.S).group(1).splitlines()
    assert "fmdp reproduce figure2 --quick" in first[0] and "pytest" in first[1]  # set up + main job, then the tests


def test_readme_weights_example():
    code = python_block('FactoredPosterior(world.schemas["evade"]')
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


@pytest.mark.slow
def test_readme_parameters_example(capsys):
    exec(python_block("BetaMixturePosterior"), {})
    mean, sd = map(float, re.search(r"CHASE ([0-9.]+) \+- ([0-9.]+)", capsys.readouterr().out).groups())
    assert abs(mean - 0.8) < max(3 * sd, 0.02) and sd < 0.03
