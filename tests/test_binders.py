"""Binders on the pursuit domain: inferring bindings from simulated transitions, and instructions."""

import numpy as np
import pytest

import fmdp
from fmdp.deixis.binder import Binder
from inference import BayesianBinder, Conditioning, FactoredPosterior, InstructedBinder


def simulate(world, binder, steps, seed):
    """Random actions in the world; the binder sees every transition. Returns its bindings over time."""
    rng = np.random.default_rng(seed)
    s = world.sample_initial(rng)
    bindings = []
    for _ in range(steps):
        bindings.append(binder.binding(s))
        a = int(rng.integers(len(world.actions)))
        n = world.sample(s, a, rng)
        binder.observe(s, a, n)
        s = world.sample_initial(rng) if world.is_terminal(n) else n
    return bindings


@pytest.mark.parametrize("chaser,follower", [(3, 1), (2, 4), (4, 3)])
@pytest.mark.parametrize("conditioning", [Conditioning.ARGMAX, Conditioning.AVERAGE])
def test_bayesian_binder_identifies_the_true_roles(chaser, follower, conditioning):
    world = fmdp.make("pursuit", CHASER=chaser, FOLLOWER=follower)
    # pursuit declares no confirming events: the threshold identifies, once and for good, so it
    # is set high (a first crossing of 0.9 is often noise: seeds 24 and 43 cross it on a wrong object)
    posterior = FactoredPosterior(world.schemas["evade"], conditioning=conditioning, threshold=0.999)
    binder = BayesianBinder(posterior)
    assert isinstance(binder, Binder)
    simulate(world, binder, 600, seed=chaser * 10 + follower)
    assert posterior.identified("chaser") == chaser - 1
    assert posterior.identified("follower") == follower - 1
    assert binder.binding(world.sample_initial(np.random.default_rng(0))) == (chaser - 1, follower - 1)


def test_instructed_binder_is_right_from_the_first_step():
    world = fmdp.make("pursuit")  # chaser o3, follower o1
    posterior = FactoredPosterior(world.schemas["evade"])
    binder = InstructedBinder(posterior, {"chaser": "o3", "follower": "o1"})
    assert isinstance(binder, Binder)
    bindings = simulate(world, binder, 50, seed=1)
    assert all(b == (2, 0) for b in bindings)
    assert posterior.updates() == {("chaser",): 0, ("follower",): 0}  # nothing left to infer


def test_instructing_only_the_dependent_pointer():
    """The follower is told; the chaser keeps being inferred, from the first step on."""
    world = fmdp.make("pursuit")
    posterior = FactoredPosterior(world.schemas["evade"])
    binder = InstructedBinder(posterior, {"follower": "o1"})
    bindings = simulate(world, binder, 400, seed=2)
    assert all(b[1] == 0 for b in bindings)
    assert posterior.identified("chaser") == 2
    # the chaser's weights stop once it is identified
    assert posterior.updates()[("follower",)] == 0 and posterior.updates()[("chaser",)] == posterior.identified_after("chaser") < 400


def test_instructing_the_chaser_conditions_the_follower_on_it():
    world = fmdp.make("pursuit")
    posterior = FactoredPosterior(world.schemas["evade"])
    binder = InstructedBinder(posterior, {"chaser": 2})
    bindings = simulate(world, binder, 400, seed=3)
    assert all(b[0] == 2 for b in bindings)
    assert posterior.identified("follower") == 0


def test_confirmation_and_reset():
    world = fmdp.make("pursuit")
    posterior = FactoredPosterior(world.schemas["evade"])
    posterior.confirm("chaser", "o3")
    assert posterior.identified("chaser") == 2
    s = world.sample_initial(np.random.default_rng(0))
    posterior.update(s, 0, world.sample(s, 0, np.random.default_rng(1)))
    assert posterior.updates() == {("chaser",): 0, ("follower",): 1}
    posterior.reset()
    assert posterior.identified("chaser") is None
    np.testing.assert_allclose(posterior.weights("follower"), 0.25)
    with pytest.raises(fmdp.DomainError, match="did you mean 'o3'"):
        posterior.confirm("chaser", "o33")


def test_weight_vectors_are_indexed_by_the_subproblem(tmp_path):
    """ψ(s) = the agent's cell: transitions from one cell leave the other cells' weights alone."""
    from pathlib import Path

    folder = Path(fmdp.formats.catalog.domain_path("pursuit")).parent
    (tmp_path / "option.toml").write_text((folder / "option.toml").read_text())
    text = (folder / "domain.toml").read_text().replace('background = { a = "a" }', 'background = { a = "a" }\nsubproblem = ["a"]')
    (tmp_path / "domain.toml").write_text(text)
    world = fmdp.load(tmp_path / "domain.toml")
    posterior = FactoredPosterior(world.schemas["evade"])
    s = world.space.values({"a": "2", "o1": "0", "o2": "1", "o3": "3", "o4": "4"})
    n = world.space.values({"a": "3", "o1": "0", "o2": "1", "o3": "3", "o4": "4"})
    posterior.update(s, 1, n)
    assert posterior.updates((2,)) == {("chaser",): 1, ("follower",): 1}
    assert posterior.updates((0,)) == {("chaser",): 0, ("follower",): 0}
    assert not np.allclose(posterior.weights("chaser", (2,)), 0.25)
    np.testing.assert_allclose(posterior.weights("chaser", (0,)), 0.25)
