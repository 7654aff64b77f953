"""RDDL problems (rddlrepository's, or any domain and instance files) as fmdp models.

pyRDDLGym parses the files into its lifted model; :mod:`~fmdp.formats.rddl.ground` grounds each
expression, :mod:`~fmdp.formats.rddl.evaluate` evaluates it exactly on every parent assignment and
:mod:`~fmdp.formats.rddl.compile` assembles the :class:`~fmdp.model.mdp.StructuredMDP`:

    >>> mdp = load_rddl("rddl:SysAdmin_MDP_ippc2011/1")      # doctest: +SKIP
    >>> mdp = load_rddl("domain.rddl,instance.rddl")          # doctest: +SKIP
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from fmdp.formats.rddl.source import PREFIX, is_rddl_spec, repository_problems

if TYPE_CHECKING:
    from fmdp.model.mdp import StructuredMDP

__all__ = ["load_rddl", "import_rddl", "is_rddl_spec", "repository_problems", "PREFIX"]


def load_rddl(spec: str) -> StructuredMDP:
    """The StructuredMDP of an RDDL problem: ``rddl:Name/instance``, ``domain.rddl,instance.rddl``
    or one ``.rddl`` file with both (see :mod:`fmdp.formats.rddl.source`)."""
    from fmdp.formats.rddl.compile import compile_problem
    from fmdp.formats.rddl.source import read

    return compile_problem(read(str(spec)))


def import_rddl(spec: str):
    """(model, problem, grounding): the StructuredMDP, pyRDDLGym's parse of the problem and the
    :class:`~fmdp.formats.rddl.compile.Grounding` that names pyRDDLGym's fluents and actions."""
    from fmdp.formats.rddl.compile import compile_with_grounding
    from fmdp.formats.rddl.source import read

    problem = read(str(spec))
    mdp, grounding = compile_with_grounding(problem)
    return mdp, problem, grounding
