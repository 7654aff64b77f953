"""The readings of the factored posterior (paper §3.2, §4): how a dependent component is
conditioned, what identifies a pointer, which likelihood eq. 3 multiplies by, and why a pointer
was identified — shared by the reference posterior and its compiled face."""

from __future__ import annotations

import enum

__all__ = ["Conditioning", "Identification", "Likelihood", "Cause"]


class Conditioning(enum.Enum):
    """How a dependent component reads the pointers it depends on."""

    ARGMAX = "argmax"  # their binding (the one the agent acts with)
    AVERAGE = "average"  # Σ_g w(g) P^l_O(· | g): a mixture over their weights


class Identification(enum.Enum):
    """What identifies a pointer (paper §4: domain knowledge confirms the identification)."""

    KNOWLEDGE = "knowledge"  # its declared confirming event, on exactly one admissible candidate
    CONFIRM_TOP = "confirm-top"  # the same, only when that candidate is the top-weighted one
    THRESHOLD = "threshold"  # the top weight reaching the threshold
    NONE = "none"  # nothing is identified: the weights bind, always (a long-lived, forgetting posterior)


class Likelihood(enum.Enum):
    """The P of eq. 3."""

    PROJECTED = "projected"  # P^l_O exactly as written
    RATIO = "ratio"  # max(ν, P^l_O) / max(ν, P^l_reference): only informative transitions move the weights


class Cause(enum.IntEnum):
    """Why a pointer is identified."""

    WEIGHTS = 0  # the threshold
    EVENT = 1  # its confirming event
    INSTRUCTION = 2  # a teacher (the agents')
    CONFIRMED = 3  # :meth:`FactoredPosterior.confirm`
