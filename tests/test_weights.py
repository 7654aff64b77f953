"""Eq. 3 and the factored posterior: hand computations, the joint posterior, floors, stability."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import fmdp
from fmdp.model.cpd import CPD
from fmdp.deixis.schema import DeicticOptionSchema, Pointer
from fmdp.model.mdp import StructuredMDP
from fmdp.model.network import TwoSliceTBN
from fmdp.model.variables import StateSpace, Variable
from inference import FactoredPosterior, ProjectedLikelihood, eq3_log_update, first_identification, log_weight_trajectory


def test_eq3_two_steps_by_hand():
    """Three candidates, uniform prior, ν = 0.01.

    Step 1, P = (0.5, 0.2, 0.0): the floor lifts 0.0 to 0.01, so w ∝ (0.5, 0.2, 0.01)/3 and
    K = 0.71/3, giving w1 = (0.5, 0.2, 0.01) / 0.71.
    Step 2, P = (0.1, 0.6, 0.3): w ∝ (0.05, 0.12, 0.003) / 0.71, K = 0.173 / 0.71, giving
    w2 = (0.05, 0.12, 0.003) / 0.173.
    """
    log_w0 = np.log(np.full(3, 1 / 3))
    log_w1 = eq3_log_update(log_w0, np.array([0.5, 0.2, 0.0]), nu=0.01)
    np.testing.assert_allclose(np.exp(log_w1), np.array([0.5, 0.2, 0.01]) / 0.71, rtol=1e-13)
    log_w2 = eq3_log_update(log_w1, np.array([0.1, 0.6, 0.3]), nu=0.01)
    np.testing.assert_allclose(np.exp(log_w2), np.array([0.05, 0.12, 0.003]) / 0.173, rtol=1e-13)
    traj = log_weight_trajectory(log_w0, np.array([[0.5, 0.2, 0.0], [0.1, 0.6, 0.3]]), nu=0.01)
    np.testing.assert_allclose(traj, np.stack([log_w1, log_w2]), atol=1e-14)


def test_the_floor_keeps_an_impossible_candidate_alive():
    log_w = eq3_log_update(np.log(np.full(2, 0.5)), np.array([1.0, 0.0]), nu=0.01)
    w = np.exp(log_w)
    assert w[1] > 0 and w[1] == pytest.approx(0.01 / 1.01, rel=1e-13)
    # and it can come back when the evidence turns
    for _ in range(3):
        log_w = eq3_log_update(log_w, np.array([0.0, 1.0]), nu=0.01)
    assert np.exp(log_w)[1] > 0.99


@settings(max_examples=200, deadline=None)
@given(
    arrays(np.float64, st.integers(2, 12), elements=st.floats(-50, 0)),
    st.data(),
    st.floats(1e-6, 0.5),
)
def test_eq3_normalizes_and_is_permutation_equivariant(log_w, data, nu):
    p = data.draw(arrays(np.float64, log_w.shape, elements=st.floats(0, 1)))
    out = eq3_log_update(log_w, p, nu)
    assert np.exp(out).sum() == pytest.approx(1.0, abs=1e-12)
    perm = data.draw(st.permutations(range(len(log_w))))
    np.testing.assert_allclose(eq3_log_update(log_w[perm], p[perm], nu), out[perm], atol=1e-12)


def test_a_hundred_thousand_updates_stay_finite_and_normalized():
    rng = np.random.default_rng(0)
    p = rng.random((100_000, 8)) * (rng.random((100_000, 8)) < 0.7)  # many impossible transitions
    log_w = np.log(np.full(8, 1 / 8))
    for t in range(100_000):
        log_w = eq3_log_update(log_w, p[t], 0.01)
    assert np.isfinite(log_w).all() and np.exp(log_w).sum() == pytest.approx(1.0, abs=1e-12)
    traj = log_weight_trajectory(np.log(np.full(8, 1 / 8)), p, 0.01)
    assert np.isfinite(traj).all()
    np.testing.assert_allclose(np.exp(traj[-1]), np.exp(log_w), atol=1e-8)


def test_first_identification():
    log_w = np.log(np.array([[0.5, 0.5], [0.85, 0.15], [0.91, 0.09], [0.95, 0.05]]))
    assert first_identification(log_w, 0.9) == 2
    assert first_identification(log_w[:2], 0.9) == -1


# --- factored vs joint ---------------------------------------------------------------------------
def positive_schema(seed, dependent, mutual=False):
    """Option MDP (b, x, y) with all-positive CPDs; pointer p fills x, q fills y; q needs x if dependent.
    World: b and four objects o1..o4 of the option's card."""
    rng = np.random.default_rng(seed)
    card = 3
    var = lambda n: Variable(n, tuple(map(str, range(card))))
    option_space = StateSpace((var("b"), var("x"), var("y")))
    networks = {}
    for a in ("u", "v"):
        y_parents = ("y", "x") if dependent or mutual else ("y", "b")
        x_parents = ("x", "y") if mutual else ("x", "b")
        cpds = {
            "b": CPD("b", ("b",), rng.dirichlet(np.ones(card), size=card)),
            "x": CPD("x", x_parents, rng.dirichlet(np.ones(card), size=(card, card))),
            "y": CPD("y", y_parents, rng.dirichlet(np.ones(card), size=(card, card))),
        }
        networks[a] = TwoSliceTBN(a, option_space, cpds)
    option = StructuredMDP("opt", option_space, ("u", "v"), networks)
    world_space = StateSpace((var("b"),) + tuple(var(f"o{k}") for k in range(1, 5)))
    configs = tuple((f"o{k}",) for k in range(1, 5))
    # distinct = False: the joint posterior over all of H is the oracle, pairs on one object included
    return DeicticOptionSchema(
        "s", option, world_space, ("u", "v"), (Pointer("p", ("x",), configs), Pointer("q", ("y",), configs)), {"b": "b"}, distinct=False
    )


def joint_posterior(schema, S, A, N):
    """w(h) ∝ Π_t P_O over J = {x, y} under binding h: the monolithic update over all of H."""
    H = list(schema.bindings())
    log_w = np.zeros(len(H))
    for k, h in enumerate(H):
        idx = schema.projection_index(h)
        p = schema.option_mdp.probability_batch(next_states=N[:, idx], states=S[:, idx], actions=A, features=["x", "y"])
        log_w[k] = np.log(p).sum()
    w = np.exp(log_w - log_w.max())
    return (w / w.sum()).reshape(4, 4)


def random_transitions(schema, seed, n=40):
    rng = np.random.default_rng(seed)
    S = rng.integers(0, 3, size=(n, 5))
    N = rng.integers(0, 3, size=(n, 5))
    A = rng.integers(0, 2, size=n)
    return S, A, N


@pytest.mark.parametrize("seed", range(3))
def test_independent_components_multiply_to_the_joint_posterior(seed):
    schema = positive_schema(seed, dependent=False)
    S, A, N = random_transitions(schema, seed)
    post = FactoredPosterior(schema, nu=1e-300, keep_updating=True)  # all likelihoods are positive: the floor never binds
    for s, a, n in zip(S, A, N):
        post.update(s, a, n)
    np.testing.assert_allclose(np.outer(post.weights("p"), post.weights("q")), joint_posterior(schema, S, A, N), atol=1e-12)


def test_dependent_component_is_the_joint_conditional_only_once_its_dependency_is_fixed():
    """With q dependent on p, the factored weights of q are the joint posterior's conditional
    given p's binding at each step. Fix p (an instruction) and they equal the joint conditional
    given that p exactly; left to its argmax, q is scored against whatever p looked like at each
    step, and the factored weights differ from the joint marginal of q."""
    schema = positive_schema(7, dependent=True)
    S, A, N = random_transitions(schema, 7, n=60)
    joint = joint_posterior(schema, S, A, N)
    fixed = FactoredPosterior(schema, nu=1e-300, keep_updating=True)
    for s, a, n in zip(S, A, N):
        fixed.update(s, a, n, fixed={"p": 2})
    np.testing.assert_allclose(fixed.weights("q"), joint[2] / joint[2].sum(), atol=1e-12)
    free = FactoredPosterior(schema, nu=1e-300, keep_updating=True)
    for s, a, n in zip(S, A, N):
        free.update(s, a, n)
    assert np.abs(free.weights("q") - joint.sum(axis=0)).max() > 1e-3


def test_batched_updates_equal_step_by_step_ones():
    schema = positive_schema(3, dependent=True)
    S, A, N = random_transitions(schema, 3, n=200)
    for keep in (True, False):  # with the weights stopping at identification, and without
        step, batch = FactoredPosterior(schema, keep_updating=keep), FactoredPosterior(schema, keep_updating=keep)
        for s, a, n in zip(S, A, N):
            step.update(s, a, n)
        trajectories = batch.update_batch(S, A, N)
        for l in range(2):
            np.testing.assert_allclose(batch.log_weights(l), step.log_weights(l), atol=1e-9)
            assert trajectories[l].shape == (200, 4)
        assert batch.updates() == step.updates()
        assert [batch.identified(p) for p in "pq"] == [step.identified(p) for p in "pq"]
    assert step.updates() != {("p",): 200, ("q",): 200} and batch.identified("p") is not None


def test_projected_likelihood_by_hand_on_pursuit():
    """The chaser pointer on objects o1..o4, option CHASE = 0.75: an object at 1 with the agent at
    3 steps to 2 with probability 0.75 + 0.25/3, stays with 0.25/3, and cannot reach 4."""
    world = fmdp.make("pursuit")
    schema = world.schemas["evade"]
    chaser = ProjectedLikelihood(schema, schema.components[0])
    s = world.space.values({"a": "3", "o1": "1", "o2": "1", "o3": "1", "o4": "3"})
    n = world.space.values({"a": "3", "o1": "2", "o2": "1", "o3": "0", "o4": "3"})
    p = chaser(s[None], np.array([world.action_index("right")]), n[None])[0]
    np.testing.assert_allclose(p, [0.75 + 0.25 / 3, 0.25 / 3, 0.25 / 3, 0.75 + 0.25 / 3], atol=1e-15)
    follower = ProjectedLikelihood(schema, schema.components[1])
    # the follower chases the chaser: bound to o4 (at 3), an object at 1 steps to 2 as above
    q = follower(s[None], np.array([1]), n[None], context=np.array([[3]]))[0]
    np.testing.assert_allclose(q, [0.75 + 0.25 / 3, 0.25 / 3, 0.25 / 3, 0.75 + 0.25 / 3], atol=1e-15)
    # bound to o2 (at 1, the follower's own cell): the step to 2 is a walk only, 0.25/3
    q = follower(s[None], np.array([1]), n[None], context=np.array([[1]]))[0]
    assert q[0] == pytest.approx(0.25 / 3, abs=1e-15)


def test_a_mutually_dependent_set_is_the_monolithic_joint_update():
    schema = positive_schema(11, dependent=False, mutual=True)
    assert len(schema.components) == 1 and schema.components[0].pointers == ("p", "q")
    S, A, N = random_transitions(schema, 11, n=50)
    # threshold 1: nothing is identified, so that the binding is the weights' own
    step, batch = (FactoredPosterior(schema, nu=1e-300, threshold=1.0) for _ in range(2))
    for s, a, n in zip(S, A, N):
        step.update(s, a, n)
    batch.update_batch(S, A, N)
    joint = joint_posterior(schema, S, A, N)
    np.testing.assert_allclose(np.exp(step.log_weights(0)).reshape(4, 4), joint, atol=1e-12)
    np.testing.assert_allclose(batch.log_weights(0), step.log_weights(0), atol=1e-9)
    np.testing.assert_allclose(step.weights("q"), joint.sum(axis=0), atol=1e-12)
    assert step.binding(S[0]) == np.unravel_index(np.argmax(joint), joint.shape)  # a mutually dependent set binds its joint argmax


def test_batched_updates_of_a_dependent_on_a_mutually_dependent_set():
    """p and q need each other, r needs q: the batch reads r's context off the joint's marginal."""
    rng = np.random.default_rng(21)
    card = 3
    var = lambda n: Variable(n, tuple(map(str, range(card))))
    space = StateSpace(tuple(var(f) for f in ("b", "x", "y", "z")))
    parents = {"b": ("b",), "x": ("x", "y"), "y": ("y", "x"), "z": ("z", "y")}
    networks = {
        a: TwoSliceTBN(a, space, {f: CPD(f, ps, rng.dirichlet(np.ones(card), size=(card,) * len(ps))) for f, ps in parents.items()})
        for a in ("u", "v")
    }
    option = StructuredMDP("opt3", space, ("u", "v"), networks)
    world = StateSpace((var("b"),) + tuple(var(f"o{k}") for k in range(1, 4)))
    configs = tuple((f"o{k}",) for k in range(1, 4))
    schema = DeicticOptionSchema(
        "s3",
        option,
        world,
        ("u", "v"),
        tuple(Pointer(n, (f,), configs) for n, f in (("p", "x"), ("q", "y"), ("r", "z"))),
        {"b": "b"},
        distinct=False,
    )
    assert [c.pointers for c in schema.components] == [("p", "q"), ("r",)]
    S = rng.integers(0, 3, size=(150, 4))
    N = rng.integers(0, 3, size=(150, 4))
    A = rng.integers(0, 2, size=150)
    step, batch = FactoredPosterior(schema), FactoredPosterior(schema)
    for s, a, n in zip(S, A, N):
        step.update(s, a, n)
    batch.update_batch(S, A, N)
    for l in range(2):
        np.testing.assert_allclose(batch.log_weights(l), step.log_weights(l), atol=1e-9)


def test_chunked_likelihoods_equal_one_big_chunk():
    world = fmdp.make("pursuit")
    schema = world.schemas["evade"]
    rng = np.random.default_rng(2)
    S = world.sample_initial(rng, size=5000)
    A = rng.integers(0, 2, size=5000)
    N = world.sample_batch(S, A, rng)
    ctx = rng.integers(0, 4, size=(5000, 1))
    lk = ProjectedLikelihood(schema, schema.components[1])
    np.testing.assert_array_equal(lk(S, A, N, ctx), lk._chunk(S, A, N, ctx))
