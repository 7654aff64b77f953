"""Shared helpers: a pgmpy oracle for eq. 2 and random 2-TBN generators."""

from __future__ import annotations

import signal
import warnings
from pathlib import Path

import numpy as np
import pytest

import fmdp
from fmdp.model.cpd import CPD
from fmdp.model.mdp import StructuredMDP
from fmdp.model.network import TwoSliceTBN, next_name
from fmdp.model.pgmpy_face import pgmpy_node
from fmdp.model.variables import StateSpace, Variable

# A suite started in the background by a non-interactive shell (`nohup bash .ci/run &`) inherits
# SIGINT ignored, and so would every command a test starts: the Ctrl-C tests send SIGINT to those
# commands as a terminal would, so the suite takes SIGINT back (a handled signal is default again
# in an exec'd child).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

# The IPPC 2011 and classic SPUDD files, vendored with their provenance (tests/data/spudd/README.md).
SPUDD_DATA = Path(__file__).resolve().parent / "data" / "spudd"


def pgmpy_conditional(mdp: StructuredMDP, state: np.ndarray, action: int) -> np.ndarray:
    """P(· | s, a) over all next states (flat-index order) by pgmpy VariableElimination."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        from pgmpy.inference import VariableElimination
    net = mdp.networks[mdp.actions[action]]
    model = mdp.to_pgmpy(action)
    evidence = {pgmpy_node(net, v.name): v.states[int(x)] for v, x in zip(mdp.space, state)}
    targets = [pgmpy_node(net, next_name(v.name)) for v in mdp.space]
    factor = VariableElimination(model).query(targets, evidence=evidence, show_progress=False)
    # reorder the factor's axes to the state space's variable order
    axes = [factor.variables.index(t) for t in targets]
    values = np.transpose(factor.values, axes)
    for t, v in zip(targets, mdp.space):
        assert factor.state_names[t] == list(v.states)
    return values.reshape(-1)


def random_mdp(
    seed: int, n_features: int = 3, max_card: int = 3, n_aux: int = 1, n_actions: int = 2, intra: float = 0.5, max_parents: int = 3
) -> StructuredMDP:
    """A random structured MDP with intra-slice arcs, deterministic auxiliary nodes and shared CPDs.

    Each action orders its slice t+1 and auxiliary nodes at random; a node's parents are drawn
    from slice t and from the nodes before it in that order, so the network is acyclic.
    """
    rng = np.random.default_rng(seed)
    space = StateSpace(tuple(Variable(f"x{i}", tuple(f"v{k}" for k in range(rng.integers(2, max_card + 1)))) for i in range(n_features)))
    aux = tuple(Variable(f"a{k}", tuple(f"w{j}" for j in range(rng.integers(2, max_card + 1)))) for k in range(n_aux))
    shared: dict[str, CPD] = {}
    networks = {}
    for a in range(n_actions):
        children = [v.name for v in space] + [x.name for x in aux]
        order = [str(c) for c in rng.permutation(children)]
        cpds = {}
        for pos, child in enumerate(order):
            if (
                child in shared
                and rng.random() < 0.5
                and all((p in space.names) or (p.rstrip("'") in order[:pos]) or (p in order[:pos]) for p in shared[child].parents)
            ):
                cpds[child] = shared[child]  # the same object under two actions
                continue
            earlier = [c if c.startswith("a") else next_name(c) for c in order[:pos]]
            pool = list(space.names) + [e for e in earlier if rng.random() < intra]
            k = int(rng.integers(0, min(max_parents, len(pool)) + 1))
            parents = tuple(str(p) for p in rng.choice(pool, size=k, replace=False)) if k else ()
            card_of = lambda ref: (aux[[x.name for x in aux].index(ref)] if ref.startswith("a") else space.variable(ref.rstrip("'"))).card
            shape = (*(card_of(p) for p in parents), card_of(child if child.startswith("a") else child))
            if child.startswith("a"):
                table = np.eye(shape[-1])[rng.integers(0, shape[-1], size=shape[:-1])]
            else:
                table = rng.dirichlet(np.full(shape[-1], 0.7), size=shape[:-1])
                table[rng.random(shape[:-1]) < 0.2] = np.eye(shape[-1])[0]  # some deterministic rows
            cpds[child] = CPD(child, parents, table, origin=f"random[{a}].{child}")
            shared.setdefault(child, cpds[child])
        networks[f"act{a}"] = TwoSliceTBN(f"act{a}", space, cpds, aux)
    return StructuredMDP(name=f"random{seed}", space=space, actions=tuple(networks), networks=networks)


@pytest.fixture(scope="session")
def coffee():
    return fmdp.make("coffee_robot")


@pytest.fixture(scope="session")
def sysadmin3():
    return fmdp.make("sysadmin", n=3)


def pgmpy_local_conditional(mdp, action, state, next_state, feature):
    """pgmpy's P(f' | slice t, every next-slice feature that is not a descendant of f').

    By the local Markov property this is the CPD entry Prob(f' | Parents(f')) — computed by
    VariableElimination on the pgmpy model, auxiliary nodes summed out.
    """
    import networkx as nx

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        from pgmpy.inference import VariableElimination
    net = mdp.networks[mdp.actions[action]]
    model = mdp.to_pgmpy(action)
    target = pgmpy_node(net, next_name(feature))
    descendants = nx.descendants(nx.DiGraph(model.edges), target)
    evidence = {pgmpy_node(net, v.name): v.states[int(x)] for v, x in zip(mdp.space, state)}
    for v, x in zip(mdp.space, next_state):
        node = pgmpy_node(net, next_name(v.name))
        if node != target and node not in descendants:
            evidence[node] = v.states[int(x)]
    factor = VariableElimination(model).query([target], evidence=evidence, show_progress=False)
    return float(factor.values[int(next_state[mdp.space.position(feature)])])


def live_processes() -> dict[int, tuple[int, int, str]]:
    """Live (non-zombie) processes: pid -> (parent pid, process group, command line) (Linux /proc)."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        if fields[0] != "Z":
            found[int(entry.name)] = (int(fields[1]), int(fields[2]), command)
    return found


def _descendants(pid: int) -> list[tuple[int, str]]:
    """Live descendants of ``pid`` with their command lines."""
    processes = live_processes()
    children: dict[int, list[int]] = {}
    for p, (parent, _, _) in processes.items():
        children.setdefault(parent, []).append(p)
    found, stack = [], list(children.get(pid, []))
    while stack:
        p = stack.pop()
        found.append((p, processes[p][2][:200]))
        stack.extend(children.get(p, []))
    return found


def pytest_sessionfinish(session, exitstatus):
    """No process a test started may outlive the test run: fail the session if one does."""
    if not Path("/proc").exists():
        return
    import os
    import time

    deadline = time.time() + 5
    left = _descendants(os.getpid())
    while left and time.time() < deadline:
        time.sleep(0.2)
        left = _descendants(os.getpid())
    if left:
        print("\nprocesses started by the tests are still running:\n" + "\n".join(f"  {pid}: {cmd}" for pid, cmd in left))
        session.exitstatus = 1


def run_files(out) -> dict:
    """Every run file under ``out`` (``runs/*.npz`` at any depth): relative path → its arrays."""
    out = Path(out)
    return {str(p.relative_to(out)): dict(np.load(p)) for p in sorted(out.rglob("runs/*.npz"))}


def assert_same_runs(a: dict, b: dict, count: int | None = None) -> None:
    """Two sets of run files (:func:`run_files`) hold the same runs, array for array, bit for bit."""
    assert a.keys() == b.keys() and (count is None or len(a) == count), (sorted(a), sorted(b))
    for name in a:
        assert a[name].keys() == b[name].keys(), name
        for key in a[name]:
            np.testing.assert_array_equal(a[name][key], b[name][key])
