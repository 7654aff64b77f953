"""Named observation and action spaces (``observation="dict"``, ``action="dict"``).

The oracle is pyRDDLGym's own environment: stepped with the same named actions from the same
initial state, the named observations of fmdp and of pyRDDLGym must have the same distribution
(per fluent, a chi-square test of the two samples' counts, Bonferroni over the fluents) — which
checks pyRDDLGym's names, the boolean value order (true is 1) and the mapping of named actions onto
joint actions at once.
"""

import warnings

import gymnasium
import numpy as np
import pytest
from scipy import stats

import fmdp
from fmdp.env.environment import GENERIC_ID, FactoredMDPEnv
from fmdp.env.vector import FactoredMDPVectorEnv
from fmdp.formats.rddl import import_rddl


def _pyrddlgym(spec):
    _, problem, _ = import_rddl(spec)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from pyRDDLGym.core.env import RDDLEnv

        return RDDLEnv(problem.domain_path, problem.instance_path)


def _named_value(value):
    """pyRDDLGym's value of a boolean or integer fluent as the named index (true 1, false 0)."""
    return int(value.item() if hasattr(value, "item") else value)


PLANS = {  # named actions stepped in turn from the initial state
    "rddl:SysAdmin_MDP_ippc2011/1": [{"reboot___c3": 1}, {}, {"reboot___c7": 1}],
    "rddl:AcademicAdvising_ippc2018/1": [{"take-course___c0000": 1}, {"take-course___c0002": 1}, {}],
}


@pytest.mark.parametrize("spec", list(PLANS))
def test_named_observations_follow_pyrddlgyms_distribution_under_named_actions(spec):
    plan, episodes = PLANS[spec], 1500
    ours = FactoredMDPEnv(spec, observation="dict", action="dict")
    theirs = _pyrddlgym(spec)
    counts = {}
    for k in range(episodes):
        ours.reset(seed=k)
        theirs.reset(seed=k)
        for named in plan:
            mine, *_ = ours.step(named)
            other, *_ = theirs.step({key: bool(v) for key, v in named.items()})
        for key, value in mine.items():
            if key in other:
                pair = counts.setdefault(key, np.zeros((2, ours.observation_space[key].n)))
                pair[0, int(value)] += 1
                pair[1, _named_value(other[key])] += 1
    assert counts.keys() == {k for k in ours.observation_space.keys() if k in other}  # every state fluent compared
    varied = 0
    for key, table in counts.items():
        table = table[:, table.sum(axis=0) > 0]
        if table.shape[1] < 2:
            assert (table[0] == table[1]).all(), key  # both always took the same value
            continue
        varied += 1
        assert stats.chi2_contingency(table)[1] > 1e-3 / len(counts), (key, table)
    assert varied >= 2  # the plan moved some fluents (the courses taken; the machines that failed)


def test_booleans_are_one_when_true_and_the_names_are_pyrddlgyms():
    spec = "rddl:SysAdmin_MDP_ippc2011/1"
    env = FactoredMDPEnv(spec, observation="dict")
    obs, _ = env.reset(seed=0)
    other, _ = _pyrddlgym(spec).reset(seed=0)
    assert set(obs) == set(other) and all(obs[k] == int(bool(other[k])) for k in obs)  # every machine runs at the start: 1
    assert env.mdp.space.variables[0].states[0] == "true" and obs["running___c1"] == 1  # fmdp's own order is rddlsim's (true first)
    assert env.decode(obs) == FactoredMDPEnv(spec).decode(env.state)


def test_dict_observations_of_a_toml_domain_name_its_features_and_decode_back():
    env = gymnasium.make("fmdp/coffee_robot-v0", observation="dict")
    obs, _ = env.reset(seed=1)
    assert list(obs) == list(env.unwrapped.mdp.space.names) and obs in env.observation_space
    assert env.unwrapped.decode(obs) == env.unwrapped.mdp.space.assignment(env.unwrapped.state)


def test_the_vector_environments_dict_observations_are_the_single_ones():
    spec = "rddl:SysAdmin_MDP_ippc2011/1"
    vector = FactoredMDPVectorEnv(3, spec, observation="dict")
    batch, _ = vector.reset(seed=5)
    assert batch in vector.observation_space
    for i in range(3):
        single, _ = FactoredMDPEnv(spec, observation="dict").reset(seed=5 + i)
        assert {k: int(v[i]) for k, v in batch.items()} == {k: int(v) for k, v in single.items()}


def test_named_actions_outside_the_joint_actions_are_forbidden_steps_or_refused():
    spec = "rddl:SysAdmin_MDP_ippc2011/1"
    env = FactoredMDPEnv(spec, action="dict")
    env.reset(seed=0)
    *_, info = env.step({"reboot___c1": 1, "reboot___c2": 1})  # max-nondef-actions is 1
    assert info["invalid_action"] is True and env.elapsed_steps == 1
    *_, info = env.step({"reboot___c2": 1})
    assert "invalid_action" not in info
    strict = FactoredMDPEnv(spec, action="dict", invalid_action="raise")
    strict.reset(seed=0)
    with pytest.raises(
        fmdp.DomainError,
        match=r"^action: expected at most 1 action fluent\(s\) set \(the problem's max-nondef-actions\), found 2: reboot___c1, reboot___c2$",
    ):
        strict.step({"reboot___c1": 1, "reboot___c2": 1})
    with pytest.raises(fmdp.DomainError, match=r"action: expected a dictionary of the action fluents .* found unknown \['reboot___c99'\]"):
        env.step({"reboot___c99": 1})
    with pytest.raises(fmdp.DomainError, match=r"action\['reboot___c1'\]: expected an index in 0..1, found 2"):
        env.step({"reboot___c1": 2})
    with pytest.raises(
        fmdp.DomainError,
        match="action: expected 'dict' for an RDDL problem given by its spec .* found sysadmin, whose actions are plain names",
    ):
        FactoredMDPEnv("sysadmin", action="dict")
    with pytest.raises(fmdp.DomainError, match="observation: expected one of 'vector', 'index', 'dict', found 'names'"):
        FactoredMDPEnv("sysadmin", observation="names")


def test_gymnasiums_checker_passes_with_named_spaces():
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(
            gymnasium.make(GENERIC_ID, domain="rddl:AcademicAdvising_ippc2018/1", observation="dict", action="dict").unwrapped,
            skip_render_check=True,
        )
