"""The SysAdmin computer-status CPD (Guestrin et al. 2003, with the IPPC 2011 numbers)."""

from collections.abc import Sequence

import numpy as np

import fmdp
from fmdp.formats.mechanisms import Probability
from fmdp.model.variables import Variable


@fmdp.mechanism("sysadmin_running")
def sysadmin_running(child: Variable, parents: Sequence[Variable], base: float, span: float, restart: Probability) -> np.ndarray:
    """P(c_i' = up | c_i, neighbours) for a computer that is not rebooted.

    The first parent is the computer itself, the others its neighbours (states ``down, up``).
    An up computer stays up with probability ``base + span * (1 + #up neighbours) /
    (1 + #neighbours)``; a down one comes back up by itself with probability ``restart``.
    This is the running'(c) law of the IPPC 2011 RDDL sysadmin_mdp.
    """
    n_neighbours = len(parents) - 1
    up = np.indices([p.card for p in parents]).reshape(len(parents), -1).T  # rows in C order
    p_up = np.where(up[:, 0] == 1, base + span * (1 + up[:, 1:].sum(axis=1)) / (1 + n_neighbours), restart)
    if np.any((p_up < 0) | (p_up > 1)):
        raise fmdp.DomainError("base", "base, span, restart giving probabilities in [0, 1]", f"{p_up.min()}..{p_up.max()}")
    return np.stack([1 - p_up, p_up], axis=1).reshape(*(p.card for p in parents), 2)
