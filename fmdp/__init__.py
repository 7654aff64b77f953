"""fmdp — factored MDPs as per-action 2-TBNs, held in pgmpy and compiled to numpy.

The kernel: :class:`Variable` and :class:`StateSpace`; :class:`CPD` and the per-action
:class:`TwoSliceTBN`; the :class:`StructuredMDP` ⟨S, A, ψ, P, R⟩ with exact eq. 2 probabilities and
sampling on compiled tables; declarative domain files (:func:`load`, :func:`make`) whose CPDs are
explicit tables or registered :func:`mechanism` functions.
"""

from fmdp.model.cpd import CPD
from fmdp.errors import DomainError, DomainErrors
from fmdp.model.mdp import FlatMDP, StructuredMDP
from fmdp.formats.mechanisms import allow_mechanisms, mechanism
from fmdp.model.network import TwoSliceTBN
from fmdp.plugins import register_benchmark, register_command, register_experiment, register_renderer
from fmdp.formats.catalog import domain_names, load, make, register
from fmdp.env.registration import install as _install_gymnasium_ids, register_environment
from fmdp.model.variables import StateSpace, Variable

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
    "register_command",
    "register_environment",
]
__version__ = "0.1.0"

_install_gymnasium_ids()  # fmdp/... ids registered the moment Gymnasium is imported (fmdp.env.registration)
