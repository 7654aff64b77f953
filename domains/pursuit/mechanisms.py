"""Movement on a corridor of cells 0..L-1 (the states of a position variable, in order)."""

from collections.abc import Sequence

import numpy as np

import fmdp
from fmdp.formats.mechanisms import Probability
from fmdp.model.variables import Variable

STEPS = (-1, 0, 1)


def _walk(n: int) -> np.ndarray:
    """(n, n): left, stay or right with probability 1/3 each; a move into a wall stays put."""
    table = np.zeros((n, n))
    for x in range(n):
        for step in STEPS:
            table[x, min(max(x + step, 0), n - 1)] += 1 / 3
    return table


@fmdp.mechanism("corridor_walk")
def corridor_walk(child: Variable, parents: Sequence[Variable]) -> np.ndarray:
    """P(x' | x): a random walk (left, stay, right uniformly, walls block)."""
    return _walk(child.card)


@fmdp.mechanism("corridor_approach")
def corridor_approach(child: Variable, parents: Sequence[Variable], p: Probability) -> np.ndarray:
    """P(x' | x, target): with probability p one step toward the target (stay on it), else a walk."""
    n = child.card
    table = np.zeros((n, n, n))
    walk = _walk(n)
    for x in range(n):
        for target in range(n):
            table[x, target] = (1 - p) * walk[x]
            table[x, target, x + int(np.sign(target - x))] += p
    return table


@fmdp.mechanism("corridor_move")
def corridor_move(child: Variable, parents: Sequence[Variable], step: int, slip: Probability) -> np.ndarray:
    """P(x' | x) for the agent's action ``step`` (-1 left, +1 right): with probability ``slip`` a
    uniformly random action among left and right replaces it; walls block."""
    n = child.card
    table = np.zeros((n, n))
    for x in range(n):
        for s, weight in ((step, 1 - slip / 2), (-step, slip / 2)):
            table[x, min(max(x + s, 0), n - 1)] += weight
    return table
