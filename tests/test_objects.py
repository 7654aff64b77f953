"""Per-adversary CHASE and HOLD (inference.objects): the world's tables per role draw against the
declaration loaded at the role players' values, sampling against those worlds' probabilities
(chi-square, fixed seed), per-adversary estimates converging to each adversary's values, and the
estimates as the model reading's per-candidate priors."""

import subprocess
import sys

import numpy as np
import pytest
from scipy.stats import chisquare

from domains.deictic_game.settings import SCHEMA, agent_config, canonical_world, game_kernels
from fmdp.compile.jit import FastRandom, flatten_model, table_step
from fmdp.errors import DomainError
from inference.estimation import Estimated, _priors, run_if_estimating
from inference.objects import ObjectParameters
from inference.parameters import BetaMixturePosterior
from inference.unknown import quadrature

CHASE = np.array([0.55, 0.9, 0.6, 0.85, 0.65, 0.8, 0.7, 0.75])
HOLD = np.array([0.6, 0.85, 0.65, 0.8, 0.7, 0.75, 0.5, 0.9])
ESTIMATED = (
    Estimated("CHASE", "OPTION_CHASE", ("x1", "y1"), {"delayer": ("x1", "y1"), "retriever": ("x2", "y2")}),
    Estimated("HOLD", "OPTION_HOLD", ("held",), {"delayer": ("held",)}),
)


@pytest.fixture(scope="module")
def objects():
    return ObjectParameters(canonical_world, SCHEMA, {"CHASE": CHASE, "HOLD": HOLD})


def order_with(delayer: int, retriever: int) -> np.ndarray:
    """A relabelling in which observed object ``delayer`` is the world's delayer (object 0) and ``retriever`` its retriever (object 1)."""
    order = np.full(8, -1)
    order[[delayer, retriever]] = [0, 1]
    order[order < 0] = [w for w in range(2, 8)]
    return order


def test_governed_nodes_belong_to_the_role_players(objects):
    assert {objects.model.nodes[i].name: w for i, w in objects.governed.items()} == {"x1": 0, "y1": 0, "held": 0, "x2": 1, "y2": 1}


@pytest.mark.parametrize("delayer,retriever", [(5, 3), (0, 7), (2, 1)])
def test_tables_per_role_draw_are_the_declaration_at_the_players_values(objects, delayer, retriever):
    arrays = objects.arrays(order_with(delayer, retriever))
    as_delayer = flatten_model(canonical_world(CHASE=CHASE[delayer], HOLD=HOLD[delayer]).compiled[0])
    as_retriever = flatten_model(canonical_world(CHASE=CHASE[retriever]).compiled[0])
    names = [n.name for n in objects.model.nodes]
    for i, name in enumerate(names):
        if objects.model.nodes[i].auxiliary:
            continue
        expected = as_delayer if name in ("x1", "y1", "held") else as_retriever if name in ("x2", "y2") else objects.base
        assert np.array_equal(arrays[3][objects._range(i)], expected.cumulative[objects._range(i)]), name


def test_sampled_moves_follow_the_drawn_delayer_chase(objects):
    """The delayer's next cell, sampled by the compiled step from the per-draw tables, against the declared world at its values."""
    world = canonical_world()
    state = world.space.values(
        {"ax": 4, "ay": 4, "held": 0, "has": 0, **{f"x{k}": k for k in range(1, 9)}, **{f"y{k}": 8 for k in range(1, 9)}}
    )
    arrays = objects.arrays(order_with(3, 6))
    fast = FastRandom(np.random.default_rng(11))
    m = len(world.space)
    counts = {}
    x = np.zeros(world.compiled[0].n_columns, dtype=np.int64)
    for _ in range(6000):
        x[:m] = state
        table_step(x, 0, fast.state, *arrays)
        key = (int(x[m + world.space.position("x1")]), int(x[m + world.space.position("y1")]))
        counts[key] = counts.get(key, 0) + 1
    truth = canonical_world(CHASE=CHASE[3], HOLD=HOLD[3])
    cells = sorted({(cx, cy) for cx in range(10) for cy in range(10)})
    nexts = np.tile(state, (len(cells), 1))
    nexts[:, world.space.position("x1")], nexts[:, world.space.position("y1")] = zip(*cells)
    p = truth.probability_batch(
        next_states=nexts, states=np.tile(state, (len(cells), 1)), actions=np.zeros(len(cells), dtype=int), features=["x1", "y1"]
    )
    support = p > 0
    observed = np.array([counts.get(c, 0) for c in cells])
    assert observed[~support].sum() == 0
    assert chisquare(observed[support], 6000 * p[support]).pvalue > 0.001
    other = canonical_world(CHASE=CHASE[0], HOLD=HOLD[0]).probability_batch(
        next_states=nexts, states=np.tile(state, (len(cells), 1)), actions=np.zeros(len(cells), dtype=int), features=["x1", "y1"]
    )
    assert (
        chisquare(observed[support], 6000 * other[support] / other[support].sum()).pvalue < 1e-6
    )  # another adversary's CHASE is told apart


def test_bad_values_are_refused_in_one_line():
    with pytest.raises(DomainError, match=r"objects.CHASE: expected 8 values in \(0, 1\), one per object"):
        ObjectParameters(canonical_world, SCHEMA, {"CHASE": [0.5] * 7})
    with pytest.raises(DomainError, match=r"objects.HOLD: expected 8 values in \(0, 1\)"):
        ObjectParameters(canonical_world, SCHEMA, {"HOLD": [1.0] * 8})
    with pytest.raises(DomainError, match="objects: expected one of the world's parameters"):
        ObjectParameters(canonical_world, SCHEMA, {"CHASEE": [0.5] * 8})


@pytest.fixture(scope="module")
def estimating_run():
    config = agent_config(episodes=3000, nlearn=0, instruction_prob=0.1, unknown="OPTION_CHASE")
    return run_if_estimating(canonical_world, {}, SCHEMA, config, 1, ESTIMATED, 2000, objects={"CHASE": CHASE, "HOLD": HOLD})


@pytest.mark.slow
def test_per_adversary_estimates_converge_to_each_adversary(estimating_run):
    """On a seeded run, every adversary named often enough is estimated within 4 posterior sd of its own
    CHASE, and within 0.05 where its posterior is precise (sd < 0.02); together they beat the pooled
    estimate, which is one number for eight."""
    out = estimating_run
    told = out["object_told_CHASE"]
    assert (told > 1000).sum() >= 6
    error = np.abs(out["object_estimate_CHASE"] - CHASE)
    sd = out["object_sd_CHASE"]
    assert np.all(error[told > 1000] <= np.maximum(4 * sd[told > 1000], 1e-3))
    precise = (told > 1000) & (sd < 0.02)  # an adversary the told moves say little about (its chases rare) may stay far, within its sd
    assert precise.sum() >= 4 and error[precise].max() < 0.05
    assert error[told > 1000].mean() < np.abs(float(out["option_CHASE"]) - CHASE[told > 1000]).mean() / 2
    held = out["object_told_HOLD"] > 500
    assert held.any() and np.abs(out["object_estimate_HOLD"] - HOLD)[held].max() < 0.08
    assert np.all(out["object_estimate_HOLD"][out["object_told_HOLD"] == 0] == 0.5)  # never the delayer: the uniform prior


def test_the_estimates_become_each_candidate_prior():
    kernels = game_kernels()
    config = agent_config(unknown="OPTION_CHASE")
    posteriors = [BetaMixturePosterior(2 + k, 5) for k in range(8)]
    prior = _priors(kernels, config, {"OPTION_CHASE": posteriors})
    theta, weights = quadrature()
    for k, posterior in enumerate(posteriors):
        mass = weights * posterior.pdf(theta)
        assert np.allclose(prior[0, k, 0], mass / mass.sum()) and np.allclose(prior[1, k, 0], mass / mass.sum())
    uniform = _priors(kernels, config, {"OPTION_HOLD": posteriors})  # a parameter the reading does not integrate: uniform
    assert np.allclose(uniform[0, 0, 0], weights)


def test_per_adversary_needs_ranges():
    done = subprocess.run(
        [sys.executable, "-m", "fmdp", "reproduce", "instructions", "--quick", "--per-adversary"], capture_output=True, text=True
    )
    assert done.returncode != 0 and len(done.stderr.strip().splitlines()) == 1
    assert "--per-adversary: expected --chase-range or --hold-range" in done.stderr
