"""Solving: exact backward induction and value iteration, and tabular Q-learning's update rule."""

from fmdp.solve.exact import Solution, solve

__all__ = ["Solution", "solve"]
