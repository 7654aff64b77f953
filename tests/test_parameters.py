"""Posteriors over declared parameters (inference/parameters.py): the Beta mixture against numerical
integration, the Beta–Bernoulli update by hand, the coefficients against the declared model at
other values of the parameter, and estimates that converge to the world's CHASE and HOLD."""

import numpy as np
import pytest
from scipy import integrate, stats

import fmdp
from inference.parameters import AffineParameter, BetaMixturePosterior, RoleIdentification, log_evidence, role_posterior


def quad_moments(alpha, beta, a, b):
    """Mean, variance and normaliser of prior × Π (a θ + b (1 − θ)) by quadrature (the oracle)."""

    def density(t):
        return stats.beta.pdf(t, alpha, beta) * np.prod(a * t + b * (1 - t))

    z = integrate.quad(density, 0, 1, limit=200)[0]
    m1 = integrate.quad(lambda t: t * density(t), 0, 1, limit=200)[0] / z
    m2 = integrate.quad(lambda t: t * t * density(t), 0, 1, limit=200)[0] / z
    return m1, m2 - m1**2, z, density


def test_the_mixture_posterior_equals_numerical_integration():
    rng = np.random.default_rng(0)
    a, b = rng.random(25), rng.random(25)
    a[3], b[7] = 0.0, 0.0  # Bernoulli factors
    a[9] = b[9]  # an uninformative one
    posterior = BetaMixturePosterior(2.0, 3.0)
    posterior.observe_batch(a, b)
    mean, variance, z, density = quad_moments(2.0, 3.0, a, b)
    assert posterior.mean() == pytest.approx(mean, rel=1e-10)
    assert posterior.variance() == pytest.approx(variance, rel=1e-8)
    grid = np.linspace(0.01, 0.99, 33)
    np.testing.assert_allclose(posterior.pdf(grid), [density(t) / z for t in grid], rtol=1e-8)
    assert posterior.observations == 25 and posterior.n == 22  # 22 mixed factors, 2 Bernoulli, 1 constant
    assert posterior.log_evidence() == pytest.approx(np.log(z), rel=1e-10)


def test_bernoulli_observations_are_the_beta_bernoulli_update():
    posterior = BetaMixturePosterior(1.0, 1.0)
    posterior.observe_batch([1, 1, 0, 1, 0.3, 0.3], [0, 0, 1, 0, 0.3, 0.3])  # 3 successes, 1 failure, 2 constants
    pi, alphas, betas = posterior.components
    assert (alphas.tolist(), betas.tolist(), pi.tolist()) == ([4.0], [2.0], [1.0])
    assert posterior.mean() == pytest.approx(4 / 6, abs=1e-15)


def test_pruning_keeps_the_long_posterior_exact_to_double_precision():
    """6,000 chase-or-walk moves as the game makes them (n reducing moves; a chase picks one of
    them, a walk any of 5): the pruned mixture's mean against quadrature on a fine grid."""
    rng = np.random.default_rng(1)
    theta, T = 0.8, 6000
    n = rng.integers(1, 3, T)
    chases = rng.random(T) < theta
    reducing = chases | (rng.random(T) < n / 5)  # the observed move is one of the reducing ones
    a = np.where(reducing, 1 / n, 0.0)  # P(that move | chase)
    b = np.full(T, 1 / 5)  # P(that move | walk)
    posterior = BetaMixturePosterior()
    posterior.observe_batch(a, b)
    grid = np.linspace(0.6, 0.95, 40_001)  # the posterior's sd is about 0.006: no mass is left out
    log_p = np.zeros_like(grid)
    for chunk in np.array_split(np.arange(T), 10):
        log_p += np.log(a[chunk, None] * grid[None, :] + b[chunk, None] * (1 - grid[None, :])).sum(axis=0)
    weights = np.exp(log_p - log_p.max())
    mean = np.trapezoid(grid * weights, grid) / np.trapezoid(weights, grid)
    assert posterior.mean() == pytest.approx(mean, abs=1e-8)
    assert (
        abs(posterior.mean() - theta) < 0.03
        and 0.6 + 20 * posterior.variance() ** 0.5 < posterior.mean() < 0.95 - 20 * posterior.variance() ** 0.5
    )
    assert len(posterior.components[0]) < posterior.n / 3  # the support was pruned, not the mass


def test_bad_coefficients_and_priors_are_one_line_errors():
    with pytest.raises(fmdp.DomainError, match="likelihood coefficients"):
        BetaMixturePosterior().observe(-0.1, 0.5)
    with pytest.raises(fmdp.DomainError, match="prior"):
        BetaMixturePosterior(0.0, 1.0)


def _game_run(steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random-policy run of the game with the delayer adversary 3 (CHASE 0.8, HOLD 0.7); the
    same seed for every length, so a shorter run is the start of a longer one."""
    world = fmdp.make("deictic_game", DELAYER=3, RETRIEVER=6)
    rng = np.random.default_rng(7)
    states, actions, next_states = [], [], []
    s = world.sample_initial(rng)
    for _ in range(steps):
        a = int(rng.integers(4))
        n = world.sample(s, a, rng)
        states.append(s), actions.append(a), next_states.append(n)
        s = world.sample_initial(rng) if world.is_terminal(n) else n
    return np.array(states), np.array(actions), np.array(next_states)


@pytest.fixture(scope="module")
def trajectory():
    return _game_run(12_000)


@pytest.fixture(scope="module")
def start():
    return _game_run(2_000)


def test_the_coefficients_are_the_declared_model_at_any_value(start):
    S, A, N = start
    chase = AffineParameter("CHASE", lambda c: fmdp.make("deictic_game", CHASE=c, DELAYER=3, RETRIEVER=6), ["x3", "y3"])
    a, b = chase.coefficients(S[:2000], A[:2000], N[:2000])
    declared = fmdp.make("deictic_game", CHASE=0.37, DELAYER=3, RETRIEVER=6).probability_batch(
        next_states=N[:2000], states=S[:2000], actions=A[:2000], features=["x3", "y3"]
    )
    np.testing.assert_allclose(0.37 * a + 0.63 * b, declared, rtol=1e-12, atol=1e-15)
    assert (a != b).mean() > 0.3  # most of the delayer's moves say something about CHASE


def test_a_likelihood_that_is_not_affine_is_refused(start):
    S, A, N = start
    y_alone = AffineParameter("CHASE", lambda c: fmdp.make("deictic_game", CHASE=c, DELAYER=3, RETRIEVER=6), ["y3"])  # P(y'|x') is a ratio
    with pytest.raises(fmdp.DomainError, match="parameter CHASE: expected a likelihood over y3 affine in it"):
        y_alone.coefficients(S[:2000], A[:2000], N[:2000])
    with pytest.raises(fmdp.DomainError, match="nope"):
        AffineParameter("CHASE", lambda c: fmdp.make("deictic_game", CHASE=c), ["nope"])


@pytest.mark.slow
def test_estimates_converge_to_the_worlds_chase_and_hold(trajectory):
    """On 12,000 seeded random-policy steps: the delayer's CHASE and HOLD within 3 posterior
    standard deviations of the truth and within 0.05 of it; a benign adversary, scored as if it
    were the delayer, gets a CHASE near 0 (it walks) — what model-based identification reads."""
    S, A, N = trajectory
    estimates = {}
    for name, features, k in (("CHASE", ["x3", "y3"], 3), ("HOLD", ["held"], 3), ("CHASE", ["x5", "y5"], 5)):
        parameter = AffineParameter(
            name, lambda v, name=name, k=k: fmdp.make("deictic_game", **{name: v}, DELAYER=k, RETRIEVER=6), features
        )
        posterior = BetaMixturePosterior()
        posterior.observe_batch(*parameter.coefficients(S, A, N))
        estimates[name, k] = posterior
    for name, truth in (("CHASE", 0.8), ("HOLD", 0.7)):
        post = estimates[name, 3]
        assert abs(post.mean() - truth) < min(0.05, 3 * np.sqrt(post.variance())), (name, post.mean(), post.variance())
    assert estimates["HOLD", 3].n == 0 and estimates["HOLD", 3].alpha + estimates["HOLD", 3].beta > 100  # HOLD: Bernoulli observations only
    assert estimates["CHASE", 5].mean() < 0.05
    assert estimates["CHASE", 5].impossible > 0 and estimates["CHASE", 3].impossible == 0  # a walker moving while the agent is held


def test_impossible_transitions_are_counted_and_leave_the_posterior():
    posterior = BetaMixturePosterior(2.0, 2.0)
    posterior.observe_batch([0.0, 0.5], [0.0, 0.1])
    assert posterior.impossible == 1 and posterior.observations == 2 and posterior.n == 1


@pytest.mark.slow
def test_the_evidence_identifies_the_delayer_with_its_chase_unknown(trajectory):
    """Model-based identification: for each adversary k, the evidence of its moves as the delayer
    with CHASE unknown (the Beta mixture's) against its evidence as a benign walker; the posterior
    over which adversary delays puts more than 0.99 on the true one (3) after 12,000 steps."""
    S, A, N = trajectory
    role, other = [], []
    for k in range(1, 9):
        features = [f"x{k}", f"y{k}"]
        others = [j for j in range(1, 9) if j != k]
        as_delayer = AffineParameter("CHASE", lambda c, k=k: fmdp.make("deictic_game", CHASE=c, DELAYER=k, RETRIEVER=others[0]), features)
        posterior = BetaMixturePosterior()
        posterior.observe_batch(*as_delayer.coefficients(S, A, N))
        role.append(posterior.log_evidence())
        other.append(log_evidence(fmdp.make("deictic_game", DELAYER=others[0], RETRIEVER=others[1]), features, S, A, N))
    p = role_posterior(np.array(role), np.array(other))
    assert p.argmax() == 2 and p[2] > 0.99 and p.sum() == pytest.approx(1.0)
    # the streaming identifier (batches of 500, then one transition at a time) gives the same posterior
    world = fmdp.make("deictic_game", DELAYER=3)
    identifier = RoleIdentification(
        world.schemas["fetch"],
        "delayer",
        "CHASE",
        lambda k, c: fmdp.make("deictic_game", CHASE=c, DELAYER=k + 1, RETRIEVER=(k + 1) % 8 + 1),
        lambda k: fmdp.make("deictic_game", DELAYER=(k + 1) % 8 + 1, RETRIEVER=(k + 2) % 8 + 1),
    )
    for start in range(0, len(S) - 3, 500):
        identifier.observe_batch(
            S[start : min(start + 500, len(S) - 3)], A[start : min(start + 500, len(S) - 3)], N[start : min(start + 500, len(S) - 3)]
        )
    for t in range(len(S) - 3, len(S)):
        identifier.observe(S[t], int(A[t]), N[t])
    np.testing.assert_allclose(identifier.probabilities(), p, rtol=1e-9, atol=1e-300)
    assert identifier.identified(0.99) == "adversary3" and abs(identifier.estimates()[2] - 0.8) < 0.05


def test_role_posterior_edge_cases():
    np.testing.assert_allclose(role_posterior(np.array([0.0, np.log(3.0)]), np.zeros(2)), [0.25, 0.75])
    np.testing.assert_array_equal(role_posterior(np.array([-np.inf, 0.0]), np.array([-np.inf, -1.0])), [0.0, 1.0])
    np.testing.assert_array_equal(role_posterior(np.array([-1.0, -2.0]), np.array([-np.inf, 0.0])), [1.0, 0.0])
    with pytest.raises(fmdp.DomainError, match="every candidate refuted"):
        role_posterior(np.array([-np.inf, -np.inf]), np.zeros(2))
