"""What the tests share, importable as ``helpers`` (as Gymnasium's tests share ``tests/testing_env.py``):
independent oracles, small domains, commands and processes, and experiments' run files."""

from .domains import DATA, SPUDD_DATA, random_mdp
from .oracles import pgmpy_conditional, pgmpy_local_conditional
from .processes import ROOT, descendants, live_processes, run_fmdp, run_python, wait_until
from .runs import Interrupted, assert_resumes, assert_same_runs, interrupt_when_saved, run_files

__all__ = [
    "DATA",
    "SPUDD_DATA",
    "random_mdp",
    "pgmpy_conditional",
    "pgmpy_local_conditional",
    "ROOT",
    "descendants",
    "live_processes",
    "run_fmdp",
    "run_python",
    "wait_until",
    "Interrupted",
    "assert_resumes",
    "assert_same_runs",
    "interrupt_when_saved",
    "run_files",
]
