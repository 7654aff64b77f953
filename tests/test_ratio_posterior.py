"""The ratio likelihood is the exact posterior over the game's role hypotheses (docs/deixis.md,
"What the ratio computes"), tested against brute-force Bayes.

The hypotheses: adversary d is the delayer, r ≠ d the retriever, every other adversary a benign
walker; the world under (d, r) is the game declared with DELAYER = d, RETRIEVER = r.  Brute force:
P(d, r | transitions) ∝ Π_t P_(d, r)(s' | s, a), eq. 2 of each hypothesis' own world, normalised
over the 12 hypotheses of a 4-adversary room.  The claim: with ν → 0, and where the option MDP
models the roles as the world plays them, that posterior is

    ∝ Π_t ρ_delayer(d) · ρ_retriever(r | d) · [d ≠ r],   ρ = P_role(the candidate's move) / P_benign(its move),

with ρ the ratio likelihood fmdp computes from the schema's option MDP and reference model.

The scenario is scripted so that the projection is exact: the option MDP at the world's CHASE,
HOLD and map, and states where no adversary is next to the agent (no benign adversary blocks its
move, none can catch it or take the diamond: those factors are the same under every hypothesis).
Outside such states the ratio is an approximation, which docs/deixis.md lists.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import fmdp
from inference.likelihood import LikelihoodRatio, ProjectedLikelihood
from inference.weights import FactoredPosterior

K = 4  # adversaries: 12 (delayer, retriever) hypotheses
NU = 1e-15  # ν → 0: every move in the scenario has probability > 1e-6 under every hypothesis
TRUE_DELAYER, TRUE_RETRIEVER = 2, 0  # configuration indices (adversary3, adversary1)


@pytest.fixture(scope="module")
def game():
    matched = {"N_ADVERSARIES": K, "OPTION_CHASE": 0.8, "OPTION_HOLD": 0.7}  # the option MDP's CHASE and HOLD at the world's
    option_map = fmdp.make("deictic_game", **matched).schemas["fetch"].option_mdp.parameters["MAP"]
    worlds = {
        (d, r): fmdp.make("deictic_game", **matched, MAP=option_map, DELAYER=d + 1, RETRIEVER=r + 1)
        for d, r in itertools.permutations(range(K), 2)
    }
    return worlds, option_map


def _free_cells(option_map: str) -> list[tuple[int, int]]:
    rows = [line for line in option_map.strip("\n").splitlines()]
    return [(x, y) for y, line in enumerate(rows) for x, ch in enumerate(line[:10]) if ch in ".*"]


def scenario(world: fmdp.StructuredMDP, option_map: str, n: int, has: tuple[str, ...], seed: int):
    """``n`` transitions drawn from ``world`` from scripted states: the agent on a free room cell,
    not held, with the diamond or not (cycling through ``has``), the adversaries on free cells at
    Manhattan distance >= 3 from it (so no adversary blocks, catches or robs it in the step)."""
    rng = np.random.default_rng(seed)
    cells = _free_cells(option_map)
    states, actions, nexts = [], [], []
    while len(states) < n:
        ax, ay = cells[rng.integers(len(cells))]
        far = [c for c in cells if abs(c[0] - ax) + abs(c[1] - ay) >= 3]
        adversaries = [far[i] for i in rng.choice(len(far), size=K)]
        assignment = {
            "ax": ax,
            "ay": ay,
            "held": "no",
            "has": has[len(states) % len(has)],
            **{f"x{k + 1}": adversaries[k][0] for k in range(K)},
            **{f"y{k + 1}": adversaries[k][1] for k in range(K)},
        }
        s = world.space.values({k: str(v) for k, v in assignment.items()})
        a = int(rng.integers(len(world.actions)))
        states.append(s)
        actions.append(a)
        nexts.append(world.sample(s, a, rng))
    return np.array(states), np.array(actions), np.array(nexts)


def brute_force(worlds, states, actions, nexts) -> np.ndarray:
    """(K, K) P(delayer d, retriever r | transitions) by eq. 2 of every hypothesis' world (0 on the diagonal)."""
    log = np.full((K, K), -np.inf)
    for (d, r), world in worlds.items():
        log[d, r] = world.log_probability_batch(next_states=nexts, states=states, actions=actions).sum()
    return _normalised(log)


def _normalised(log: np.ndarray) -> np.ndarray:
    p = np.exp(log - log.max())
    return p / p.sum()


def factored_joint(schema, likelihood, states, actions, nexts) -> np.ndarray:
    """(K, K) the joint that per-candidate likelihoods of the two components give: Π_t ℓ_delayer(d) ℓ_retriever(r | d), d ≠ r."""
    delayer, retriever = (likelihood(schema, c) for c in schema.components)
    log_d = np.log(delayer(states, actions, nexts)).sum(axis=0)
    log = np.full((K, K), -np.inf)
    for d in range(K):
        context = np.full((len(states), 1), d, dtype=np.int64)
        log_r = np.log(retriever(states, actions, nexts, context)).sum(axis=0)
        for r in range(K):
            if r != d:
                log[d, r] = log_d[d] + log_r[r]
    return _normalised(log)


@pytest.fixture(scope="module")
def evidence(game):
    worlds, option_map = game
    truth = worlds[(TRUE_DELAYER, TRUE_RETRIEVER)]
    return scenario(truth, option_map, 4, has=("yes", "no"), seed=7)


def test_the_ratio_likelihood_gives_the_exact_joint_posterior_over_the_roles(game, evidence):
    worlds, _ = game
    schema = worlds[(TRUE_DELAYER, TRUE_RETRIEVER)].schemas["fetch"]
    exact = brute_force(worlds, *evidence)
    ratio = factored_joint(schema, lambda s, c: LikelihoodRatio(s, c, NU), *evidence)
    np.testing.assert_allclose(ratio, exact, rtol=0, atol=1e-12)
    assert 0.1 < exact.max() < 0.99 and (exact > 1e-3).sum() >= 3  # informative, not decided: the comparison is of spread-out posteriors
    off = ~np.eye(K, dtype=bool)
    np.testing.assert_allclose(np.log(ratio[off]), np.log(exact[off]), rtol=0, atol=1e-9)  # the small hypotheses too
    # eq. 3 as written scores each candidate by its own move alone: not the posterior
    projected = factored_joint(schema, ProjectedLikelihood, *evidence)
    assert np.abs(projected - exact).max() > 0.01


def test_the_factored_posterior_under_the_ratio_is_the_exact_conditional_of_the_dependent_pointer(game, evidence):
    """Told the delayer, the retriever's weights (over the admissible candidates: distinct
    bindings exclude the delayer's) are P(r | d, transitions) of brute force."""
    worlds, _ = game
    schema = worlds[(TRUE_DELAYER, TRUE_RETRIEVER)].schemas["fetch"]
    exact = brute_force(worlds, *evidence)
    posterior = FactoredPosterior(schema, nu=NU, likelihood="ratio", identification="none")
    posterior.update_batch(*evidence, fixed={"delayer": TRUE_DELAYER})
    w = posterior.weights("retriever")
    admissible = np.arange(K) != TRUE_DELAYER
    np.testing.assert_allclose(
        w[admissible] / w[admissible].sum(), exact[TRUE_DELAYER, admissible] / exact[TRUE_DELAYER].sum(), rtol=0, atol=1e-12
    )


def test_the_independent_pointers_weights_are_its_exact_marginal_while_the_retriever_is_benign(game):
    """Without the diamond the retriever walks like the benign adversaries, so its evidence is
    flat and the delayer's factored weights are its exact marginal Σ_r P(d, r | transitions)."""
    worlds, option_map = game
    truth = worlds[(TRUE_DELAYER, TRUE_RETRIEVER)]
    evidence = scenario(truth, option_map, 6, has=("no",), seed=11)
    exact = brute_force(worlds, *evidence).sum(axis=1)
    posterior = FactoredPosterior(truth.schemas["fetch"], nu=NU, likelihood="ratio", identification="none")
    posterior.update_batch(*evidence)
    np.testing.assert_allclose(posterior.weights("delayer"), exact, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.log(posterior.weights("delayer")), np.log(exact), rtol=0, atol=1e-9)
    assert exact.argmax() == TRUE_DELAYER and 0.01 < exact[TRUE_DELAYER - 1] + exact[TRUE_DELAYER + 1]  # not yet decided
