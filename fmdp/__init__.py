"""fmdp — factored MDPs as per-action 2-TBNs, held in pgmpy and compiled to numpy.

The kernel: :class:`Variable` and :class:`StateSpace`; :class:`CPD` and the per-action
:class:`TwoSliceTBN`; the :class:`StructuredMDP` ⟨S, A, ψ, P, R⟩ with exact eq. 2 probabilities and
sampling on compiled tables; declarative domain files (:func:`load`, :func:`make`) whose CPDs are
explicit tables or registered :func:`mechanism` functions.
"""

from .cpd import CPD
from .errors import DomainError, DomainErrors
from .mdp import FlatMDP, StructuredMDP
from .mechanisms import allow_mechanisms, mechanism
from .network import TwoSliceTBN
from .registry import domain_names, load, make, register, register_benchmark, register_experiment, register_renderer
from .variables import StateSpace, Variable

__all__ = [
    "CPD",
    "DomainError",
    "DomainErrors",
    "FlatMDP",
    "StateSpace",
    "StructuredMDP",
    "allow_mechanisms",
    "TwoSliceTBN",
    "Variable",
    "domain_names",
    "load",
    "make",
    "mechanism",
    "register",
    "register_benchmark",
    "register_experiment",
    "register_renderer",
]
__version__ = "0.1.0"
