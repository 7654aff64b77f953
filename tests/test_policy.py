"""Policies out of ``fmdp solve`` and ``fmdp simulate``.

Oracles: exact policy evaluation of the stored table over the flat model (its value must be V*,
the solver's own number, to 1e-9 — the table is the optimal policy, step by step), and Monte-Carlo
returns through fmdp's environment and through pyRDDLGym's own simulator, whose mean must hold
V*(s0) in its interval (fixed seeds; the 99.9% interval, so that a correct policy fails one seed
in a thousand). The random and noop agents are read against the solver's exact values of them.
"""

import warnings

import numpy as np
import pytest
from scipy import stats

import fmdp
from fmdp.env.simulate import simulate
from fmdp.solve import solve
from fmdp.solve.policy import Policy
from helpers import run_fmdp


def _policy_value(mdp, policy: Policy) -> float:
    """V^π(s0) by exact evaluation of the table over P[A, S, S] (backward for a horizon, a linear solve when discounted)."""
    flat = mdp.to_flat()
    states = mdp.space.all_values()
    terminal = mdp.terminal_batch(states)
    reward = np.stack([fmdp.model.flat.expected_rewards(mdp, a) for a in range(len(mdp.actions))])
    reward[:, terminal] = 0.0
    init = np.ones(len(states))
    for factor in mdp.initial:
        init *= factor.probability(states)
    rows = np.arange(len(states))
    if policy.horizon is None:
        a = policy.table.astype(np.int64)
        p = flat.P[a, rows]
        p[terminal] = 0.0
        v = np.linalg.solve(np.eye(len(states)) - policy.discount * p, reward[a, rows])
        return float(init @ v)
    v = np.zeros(len(states))
    for t in range(policy.horizon - 1, -1, -1):
        a = policy.table[t].astype(np.int64)
        v = np.where(terminal, 0.0, reward[a, rows] + policy.discount * np.einsum("ij,j->i", flat.P[a, rows], np.where(terminal, 0.0, v)))
    return float(init @ v)


@pytest.mark.parametrize(
    "domain, kwargs",
    [
        ("sysadmin", {"horizon": 8}),
        ("coffee_robot", {"discount": 0.9}),
        pytest.param("pursuit", {"horizon": 12}, marks=pytest.mark.slow),  # ~30 s on 2 cores: its exact solve and flat evaluation
    ],
)
def test_the_stored_policy_is_optimal_by_exact_evaluation(domain, kwargs):
    mdp = fmdp.make(domain, **({"n": 4} if domain == "sysadmin" else {}))
    sol = solve(mdp, policy=True, **kwargs)
    policy = sol.policy
    assert (policy.horizon is None) == ("discount" in kwargs)
    assert policy.table.shape == ((mdp.space.size,) if policy.horizon is None else (policy.horizon, mdp.space.size))
    tolerance = 1e-9 if policy.horizon else 1e-6  # value iteration stops at a residual of 1e-8 (1 - γ) / 2γ
    assert _policy_value(mdp, policy) == pytest.approx(sol.value, abs=tolerance)
    # the table's action at the first step is the argmax of the solver's Q where ψ admits it
    if policy.horizon:
        np.testing.assert_array_equal(policy.table[0], sol.q.argmax(axis=0)[: mdp.space.size] * ~mdp.terminal_batch(mdp.space.all_values()))


def test_policy_files_round_trip_and_refuse_what_is_not_theirs(tmp_path):
    mdp = fmdp.make("sysadmin", n=3)
    policy = solve(mdp, horizon=5, policy=True).policy
    path = policy.save(tmp_path / "p.npz")
    back = Policy.load(path)
    assert back.horizon == 5 and back.value == policy.value and back.actions == policy.actions
    np.testing.assert_array_equal(back.table, policy.table)
    back.matches(mdp)
    with pytest.raises(
        fmdp.DomainError,
        match=r"policy: expected a policy for sysadmin \(4 features, 5 actions\), found one for sysadmin \(3 features, 4 actions\)",
    ):
        back.matches(fmdp.make("sysadmin", n=4))
    (tmp_path / "junk.npz").write_text("not a policy")
    with pytest.raises(fmdp.DomainError, match=r"junk.npz: policy file: expected an .npz policy written by fmdp solve --policy"):
        Policy.load(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", table=np.zeros(3))
    with pytest.raises(fmdp.DomainError, match="other.npz: policy file: expected the arrays .* found no domain"):
        Policy.load(tmp_path / "other.npz")


def _inside(result, value, level=0.999):
    n = len(result.returns)
    half = stats.t.ppf(0.5 + level / 2, n - 1) * result.returns.std(ddof=1) / np.sqrt(n)
    return abs(result.mean - value) <= half, (result.mean, half, value)


@pytest.mark.parametrize(
    "domain", ["sysadmin4", "rddl:SysAdmin_MDP_ippc2011/1", pytest.param("rddl:Elevators_MDP_ippc2011/1", marks=pytest.mark.slow)]
)
def test_simulated_returns_hold_the_exact_values(domain):
    mdp = fmdp.make("sysadmin", n=4) if domain == "sysadmin4" else fmdp.load(domain)
    sol = solve(mdp, horizon=None if mdp.horizon else 15, policy=True, fixed_action="noop")
    for agent, value in ((sol.policy, sol.value), ("random", sol.random_value), ("noop", sol.fixed_value)):
        result = simulate(mdp, agent, episodes=8000, seed=3, steps=sol.horizon)
        ok, figures = _inside(result, value)
        assert ok, (agent if isinstance(agent, str) else "policy", figures)
    assert sol.value > sol.random_value and sol.value > sol.fixed_value


def _pyrddlgym_returns(spec, policy: Policy, episodes: int, seed: int) -> np.ndarray:
    """Returns of ``policy`` run by pyRDDLGym's own simulator (its states mapped to fmdp's flat indices)."""
    from fmdp.formats.rddl import import_rddl

    mdp, problem, grounding = import_rddl(spec)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from pyRDDLGym.core.env import RDDLEnv

        env = RDDLEnv(problem.domain_path, problem.instance_path)
    strides = mdp.space.strides
    out = np.zeros(episodes)
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        for t in range(policy.horizon):
            action = mdp.actions[int(policy.act(int(grounding.state(obs) @ strides), t))]
            obs, reward, terminated, truncated, _ = env.step(grounding.action(action))
            out[k] += policy.discount**t * reward
            if terminated or truncated:
                break
    return out


@pytest.mark.parametrize(
    "spec, episodes", [("rddl:SysAdmin_MDP_ippc2011/1", 150), pytest.param("rddl:Elevators_MDP_ippc2011/1", 300, marks=pytest.mark.slow)]
)
def test_the_policy_holds_its_value_in_pyrddlgyms_simulator(spec, episodes):
    mdp = fmdp.load(spec)
    sol = solve(mdp, policy=True)
    returns = _pyrddlgym_returns(spec, sol.policy, episodes, seed=1)
    n = len(returns)
    half = stats.t.ppf(0.9995, n - 1) * returns.std(ddof=1) / np.sqrt(n)
    assert abs(returns.mean() - sol.value) <= half, (returns.mean(), half, sol.value)
    assert returns.mean() > sol.random_value + 2 * half  # and it is told apart from the random policy


def test_the_commands_write_and_simulate_a_policy(tmp_path):
    done = run_fmdp("solve", "sysadmin", "--param", "n=3", "--horizon", "6", "--policy", tmp_path / "p.npz")
    assert done.returncode == 0, done.stderr
    assert f"policy: {tmp_path / 'p.npz'} (one table per step, 6 x 8;" in done.stdout
    value = float(next(line for line in done.stdout.splitlines() if line.startswith("V*(s0) = ")).split(" = ")[1])
    run = run_fmdp(
        "simulate",
        "sysadmin",
        "--param",
        "n=3",
        "--policy",
        tmp_path / "p.npz",
        "--episodes",
        3000,
        "--seed",
        2,
        "--log",
        tmp_path / "steps.csv",
    )
    assert run.returncode == 0, run.stderr
    assert len((tmp_path / "steps.csv").read_text().splitlines()) == 1 + 3000 * 6  # a header, then a row per step
    assert f"V*(s0) = {value!r} (from the policy file): inside the interval" in run.stdout
    assert "simulate: 3,000 of 3,000 episodes" in run.stderr


@pytest.mark.parametrize(
    "args, message",
    [
        (["--agent", "random", "--policy", "p.npz"], "simulate: expected one of --policy FILE or --agent random|noop, found both"),
        ([], "simulate: expected one of --policy FILE or --agent random|noop, found neither"),
        (
            ["--policy", "missing.npz"],
            "missing.npz: policy file: expected an .npz policy written by fmdp solve --policy, found FileNotFoundError",
        ),
        (["--agent", "random", "--episodes", "0"], "--episodes: expected a whole number of episodes >= 1, found 0"),
        (["--agent", "noop", "--param", "n=3"], None),
    ],
)
def test_simulate_refuses_in_one_line(tmp_path, args, message):
    run = run_fmdp("simulate", "coffee_robot" if message is None else "sysadmin", *args, cwd=tmp_path)
    if message is None:  # coffee_robot has no noop action (and no n parameter: the first problem is said)
        assert run.returncode == 2 and run.stderr.count("\n") == 1 and "Traceback" not in run.stderr
        return
    assert run.returncode == 2 and run.stderr.strip().endswith(message) or message in run.stderr, run.stderr
    assert "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1


def test_the_noop_agent_needs_a_noop_action():
    with pytest.raises(
        fmdp.DomainError, match="--agent: expected an agent this domain has \\(coffee_robot has no action named 'noop'\\), found 'noop'"
    ):
        simulate(fmdp.make("coffee_robot"), "noop", episodes=5, steps=3)
