"""The Q-learning rule and the small tabular agent, against hand computations."""

import numpy as np
import pytest
from scipy import stats

from fmdp.solve.learning import QLearner, greedy_action, q_learning


def test_q_learning_by_hand():
    # Q = 0.5, r = 1, γ = 0.95, max Q(s') = 2, α = 0.2: 0.5 + 0.2 (1 + 1.9 − 0.5) = 0.98
    assert q_learning(0.5, 1.0, 0.95, 2.0, 0.2) == pytest.approx(0.98, abs=1e-15)
    # terminal next state: the discount is 0, so the target is the reward alone
    assert q_learning(0.5, 1.0, 0.0, 123.0, 0.2) == pytest.approx(0.6, abs=1e-15)
    # α = 1 jumps to the target; α = 0 changes nothing
    assert q_learning(0.5, 1.0, 0.5, 2.0, 1.0) == pytest.approx(2.0, abs=1e-15)
    assert q_learning(0.5, 1.0, 0.5, 2.0, 0.0) == 0.5


def test_greedy_action_breaks_ties_uniformly():
    q = np.array([1.0, 3.0, 3.0, 0.0, 3.0])
    picks = [greedy_action(q, u) for u in np.random.default_rng(0).random(30_000)]
    counts = np.bincount(picks, minlength=5)
    assert counts[0] == counts[3] == 0
    assert stats.chisquare(counts[[1, 2, 4]]).pvalue > 1e-3
    assert greedy_action(np.array([0.0, 5.0, 1.0]), 0.99) == 1


def test_q_learner_update_and_epsilon():
    agent = QLearner(3, 2, alpha=0.5, discount=0.9, epsilon=0.0, rng=np.random.default_rng(1))
    agent.q[2] = [1.0, 4.0]
    agent.update(0, 1, reward=1.0, next_state=2, terminal=False)
    assert agent.q[0, 1] == pytest.approx(0.5 * (1 + 0.9 * 4.0))
    assert agent.act(0) == 1
    explorer = QLearner(3, 2, epsilon=1.0, rng=np.random.default_rng(2))
    assert {explorer.act(0) for _ in range(50)} == {0, 1}
    with pytest.raises(ValueError, match="alpha"):
        QLearner(3, 2, alpha=1.5)
