"""Value iteration on the coffee robot's flat export against an independent computation.

The independent side builds P(s' | s, a) from pgmpy VariableElimination queries (not from the
compiled tables), R from the reward table of SPUDD's coffee.dat written out here, and solves the
Bellman optimality equations by policy iteration with exact linear solves.
"""

import numpy as np

from helpers import pgmpy_conditional
from fmdp.solve.exact import solve


def policy_iteration(P, R, gamma):
    n = R.shape[0]
    policy = np.zeros(n, dtype=int)
    while True:
        P_pi = P[policy, np.arange(n)]
        v = np.linalg.solve(np.eye(n) - gamma * P_pi, R[np.arange(n), policy])
        q = R + gamma * np.einsum("ast,t->sa", P, v)
        better = q.argmax(axis=1)
        if np.all(q[np.arange(n), better] <= q[np.arange(n), policy] + 1e-12):
            return v, q
        policy = better


def test_coffee_robot_value_iteration(coffee):
    flat = coffee.to_flat()
    states = coffee.space.all_values()
    P = np.stack([np.stack([pgmpy_conditional(coffee, s, a) for s in states]) for a in range(4)])
    names = coffee.space.names
    huc, w = states[:, names.index("huc")], states[:, names.index("w")]
    reward = np.array([[1.0, 0.0], [10.0, 9.0]])[huc, w]  # coffee.dat: huc yes/no x w yes/no
    R = np.repeat(reward[:, None], 4, axis=1)

    np.testing.assert_allclose(flat.P, P, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(flat.R, R)
    v_star, q_star = policy_iteration(P, R, 0.9)
    solution = solve(coffee, discount=0.9, tolerance=1e-10)
    v, greedy = solution.values, solution.q.argmax(axis=0)
    np.testing.assert_allclose(v, v_star, rtol=0, atol=1e-9)
    # the greedy policy is optimal: its action values are within the tolerance of the best
    np.testing.assert_allclose(q_star[np.arange(len(v)), greedy], q_star.max(axis=1), atol=1e-8)
    # sanity of the problem itself: the best states have the user's coffee and a dry robot
    best = coffee.space.assignment(states[v_star.argmax()])
    assert best["huc"] == "yes" and best["w"] == "no"


def test_solve_reports_its_progress():
    """Backward induction: one call per step with the total; value iteration: residuals that shrink below the stopping bound."""
    import fmdp
    from fmdp.solve.exact import solve

    calls = []
    solve(fmdp.make("sysadmin", n=3), horizon=6, progress=lambda done, total, residual: calls.append((done, total, residual)))
    assert [c[:2] for c in calls] == [(k, 6) for k in range(1, 7)]
    calls.clear()
    sol = solve(fmdp.make("sysadmin", n=3), discount=0.9, progress=lambda done, total, residual: calls.append((done, total, residual)))
    assert len(calls) == sol.iterations and all(total is None for _, total, _ in calls)
    assert calls[-1][2] <= 1e-8 * 0.1 / 1.8 < calls[0][2]


def test_rewards_over_the_next_state_are_solved_in_expectation():
    """Pursuit's rewards read s' (reaching the end, ending on the chaser's cell): V* equals policy
    iteration on P and the expected reward Σ_s' P(s'|s,a) R(s,a,s') enumerated by hand."""
    import fmdp

    world = fmdp.make("pursuit", K=2, CHASER=1, FOLLOWER=2)
    states = world.space.all_values()
    n, A = len(states), len(world.actions)
    P = np.stack(
        [
            np.stack([world.probability_batch(next_states=states, states=np.repeat(s[None], n, 0), actions=a) for s in states])
            for a in range(A)
        ]
    )
    R = np.stack([[P[a, i] @ world.reward_batch(np.repeat(s[None], n, 0), a, states) for a in range(A)] for i, s in enumerate(states)])
    terminal = world.terminal_batch(states)
    P[:, terminal] = 0.0
    P[:, terminal, np.flatnonzero(terminal)] = 1.0
    R[terminal] = 0.0
    v_star, _ = policy_iteration(P, R, world.discount)
    solution = solve(world, tolerance=1e-11)
    np.testing.assert_allclose(solution.values, v_star, rtol=0, atol=1e-8)
    assert R.min() < -0.5 and R.max() > 0.5  # both kinds of term are live
