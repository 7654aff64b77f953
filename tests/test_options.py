"""Options, sub-goal options, relativized options and the schema's projection and lift."""

import numpy as np
import pytest

import fmdp
from fmdp.deixis.options import Option, SubgoalOption


@pytest.fixture(scope="module")
def pursuit():
    return fmdp.make("pursuit")


def test_schema_projection_and_lift(pursuit):
    schema = pursuit.schemas["evade"]
    s = pursuit.space.values({"a": "1", "o1": "0", "o2": "2", "o3": "4", "o4": "3"})
    # chaser -> o3, follower -> o1: the option state is (a, c, f) = (1, 4, 0)
    assert schema.project(s, (2, 0)).tolist() == [1, 4, 0]
    assert schema.project(np.stack([s, s]), (3, 1)).tolist() == [[1, 3, 2], [1, 3, 2]]
    assert schema.n_candidates == 16 and len(list(schema.bindings())) == 16
    assert [schema.lift_index[k] for k in range(2)] == [pursuit.action_index("left"), pursuit.action_index("right")]
    assert schema.option_action_of.tolist() == [0, 1]
    with pytest.raises(fmdp.DomainError, match="one configuration per pointer"):
        schema.project(s, (1,))


def test_relativized_option_reads_initiation_and_termination_through_f(pursuit):
    schema = pursuit.schemas["evade"]
    option = schema.relativized_option((2, 0))
    at_goal = pursuit.space.values({"a": "4", "o1": "0", "o2": "0", "o3": "0", "o4": "0"})
    start = pursuit.space.values({"a": "0", "o1": "0", "o2": "0", "o3": "0", "o4": "0"})
    assert option.can_start(start) and not option.can_start(at_goal)
    assert option.beta(at_goal) == 1.0 and option.beta(start) == 0.0
    assert option.transformation.g(1) == pursuit.action_index("right")


def test_subgoal_option_over_the_option_mdp(pursuit):
    mdp = pursuit.schemas["evade"].option_mdp
    always_right = SubgoalOption.over(mdp, lambda s, rng: 1)
    rng = np.random.default_rng(0)
    s = np.array([0, 2, 2])
    assert always_right.can_start(s)
    steps = 0
    while not always_right.stops(s, rng):
        s = mdp.sample(s, always_right.act(s, rng), rng)
        steps += 1
    assert s[0] == 4 and steps >= 4 and not always_right.can_start(s)
    with pytest.raises(fmdp.DomainError, match="sub-goal"):
        SubgoalOption.over(fmdp.make("coffee_robot"), lambda s, rng: 0)


def test_option_termination_is_drawn_with_probability_beta():
    option = Option(initiation=lambda s: True, policy=lambda s, rng: 0, termination=lambda s: 0.3)
    rng = np.random.default_rng(4)
    stops = sum(option.stops(np.zeros(1), rng) for _ in range(20_000))
    from scipy import stats

    assert stats.binomtest(stops, 20_000, 0.3).pvalue > 1e-3
