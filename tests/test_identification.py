"""Distinct bindings, identification modes, the ratio likelihood and forgetting: by hand, on
scripted scenarios of the deictic game, and the compiled posterior against the reference one."""

import numpy as np
import pytest

import fmdp
from fmdp.model.cpd import CPD
from fmdp.deixis.schema import DeicticOptionSchema, Pointer
from fmdp.model.mdp import StructuredMDP
from fmdp.model.network import TwoSliceTBN
from fmdp.model.variables import StateSpace, Variable
from inference import Cause, FactoredPosterior
from inference.weights import weight_step
from inference.analysis import recovered_after, role_swap_run, simulate
from inference.compiled import CompiledPosterior

MODES = ("knowledge", "confirm-top", "threshold", "none")
LIKELIHOODS = ("projected", "ratio")


@pytest.fixture(scope="module")
def game():
    return fmdp.make("deictic_game", DELAYER=3, RETRIEVER=6)


def at(world, agent, held=False, has=False, adversaries=None):
    """A game state: the agent's cell, held/has, adversary k at adversaries[k] (others spread on row 9)."""
    values = {"ax": agent[0], "ay": agent[1], "held": int(held), "has": int(has)}
    for k in range(1, 9):
        values[f"x{k}"], values[f"y{k}"] = (adversaries or {}).get(k, (k, 9))
    return world.space.values(values)


def both(schema, transitions, **options):
    """The reference posterior stepped by hand and the compiled one over the same transitions."""
    step, batch = FactoredPosterior(schema, **options), FactoredPosterior(schema, **options)
    for s, a, n in transitions:
        step.update(s, a, n)
    S, A, N = (np.array([t[k] for t in transitions]) for k in range(3))
    batch.update_batch(S, A, N)
    return step, batch


# --- the pure rule --------------------------------------------------------------------------------------------
def test_weight_step_holds_excluded_candidates_by_hand():
    """w = (0.5, 0.3, 0.2), evidence (0.1, 0.5, 0.4), candidate 0 excluded: it keeps 0.5; the others
    get 0.3·0.5 = 0.15 and 0.2·0.4 = 0.08, renormalised within the remaining 0.5."""
    out = np.exp(weight_step(np.log([0.5, 0.3, 0.2]), np.log([0.1, 0.5, 0.4]), np.array([True, False, False])))
    np.testing.assert_allclose(out, [0.5, 0.5 * 0.15 / 0.23, 0.5 * 0.08 / 0.23], rtol=1e-13)


def test_weight_step_forgetting_by_hand():
    """λ = 0.5 on w = (0.8, 0.2): w ∝ (0.8^0.5, 0.2^0.5) = (2/3, 1/3); evidence (0.3, 0.6) then gives
    (0.2, 0.2) / 0.4 = (1/2, 1/2)."""
    out = np.exp(weight_step(np.log([0.8, 0.2]), np.log([0.3, 0.6]), forgetting=0.5))
    np.testing.assert_allclose(out, [0.5, 0.5], rtol=1e-13)
    bounded = np.log([0.5, 0.5])
    for _ in range(10_000):  # the same evidence forever: the log-odds converge to log(2)/λ, not to infinity
        bounded = weight_step(bounded, np.log([1.0, 0.5]), forgetting=0.1)
    assert bounded[0] - bounded[1] == pytest.approx(np.log(2) / 0.1, rel=1e-9)


# --- distinct bindings -------------------------------------------------------------------------------------
def twin_schema(distinct=True):
    """Two pointers with the same CPD (p fills x, q fills y, each x' ~ T[x], y' ~ T[y]): without
    distinct bindings their weights are equal and both pointers bind the same object."""
    rng = np.random.default_rng(4)
    card = 4
    var = lambda n: Variable(n, tuple(map(str, range(card))))
    table = rng.dirichlet(np.ones(card), size=card)
    space = StateSpace((var("x"), var("y")))
    net = TwoSliceTBN("u", space, {"x": CPD("x", ("x",), table), "y": CPD("y", ("y",), table)})
    option = StructuredMDP("twins", space, ("u",), {"u": net})
    world = StateSpace(tuple(var(f"o{k}") for k in range(1, 5)))
    configs = tuple((f"o{k}",) for k in range(1, 5))
    return DeicticOptionSchema(
        "twins", option, world, ("u",), (Pointer("p", ("x",), configs), Pointer("q", ("y",), configs)), {}, distinct=distinct
    )


@pytest.mark.parametrize("mode", MODES)
def test_two_pointers_never_bind_one_object(mode):
    rng = np.random.default_rng(0)
    S, N = rng.integers(0, 4, size=(300, 4)), rng.integers(0, 4, size=(300, 4))
    transitions = [(s, 0, n) for s, n in zip(S, N)]
    free = FactoredPosterior(twin_schema(distinct=False), identification=mode, threshold=1.0)
    for s, a, n in transitions[:50]:
        free.update(s, a, n)
    assert free.binding(S[0])[0] == free.binding(S[0])[1]  # what happens without the rule
    for options in ({}, {"keep_updating": True}, {"forgetting": 0.05}):
        step = FactoredPosterior(twin_schema(), identification=mode, **options)
        compiled = CompiledPosterior(FactoredPosterior(twin_schema(), identification=mode, **options))
        state = compiled.new_state()
        from inference.compiled import bind

        for s, a, n in transitions:
            b = step.binding(s)
            assert b[0] != b[1]
            bind(state.arrays, compiled.schema.arrays)
            assert state.chosen[0] != state.chosen[1] and tuple(state.chosen) == b  # the compiled binding is the same
            compiled.observe(np.concatenate([s, n]), 4, np.arange(4), a, state)
            step.update(s, a, n)
        identified = [step.identified(p) for p in "pq"]
        assert None in identified or identified[0] != identified[1]


def test_instructed_pointer_keeps_the_other_off_its_object():
    schema = twin_schema()
    posterior = FactoredPosterior(schema, threshold=1.0)
    rng = np.random.default_rng(1)
    for _ in range(40):
        posterior.update(rng.integers(0, 4, size=4), 0, rng.integers(0, 4, size=4))
    top = int(np.argmax(posterior.weights("q")))
    assert posterior.binding(np.zeros(4, dtype=int), fixed={"p": top})[1] != top
    assert posterior.binding(np.zeros(4, dtype=int), fixed={"q": top})[0] != top


def test_excluded_candidate_gets_no_evidence(game):
    """The retriever's candidates exclude the delayer's binding: that candidate's weight is held."""
    schema = game.schemas["fetch"]
    posterior = FactoredPosterior(schema, threshold=1.0)
    rng = np.random.default_rng(2)
    S, A, N = simulate(game, 30, rng)
    for s, a, n in zip(S, A, N):
        before_binding = posterior.binding(s)
        held = posterior.weights("retriever")[before_binding[0]]
        posterior.update(s, a, n)
        assert posterior.weights("retriever")[before_binding[0]] == pytest.approx(held, rel=1e-12)


# --- identification modes on scripted scenarios --------------------------------------------------------------
def capture(game, captor, others=None, agent=(5, 8)):
    """The agent at (5, 8) moves E onto (6, 8) where adversary ``captor`` stands: caught."""
    adversaries = {captor: (6, 8), **(others or {})}
    s = at(game, agent, adversaries=adversaries)
    n = at(game, (agent[0] + 1, agent[1]), held=True, adversaries=adversaries)
    return s, game.action_index("E"), n


def lure(game, k, steps=3):
    """Adversary k steps towards the agent at (8, 1) each step, the others stay: eq. 3 puts k on top."""
    out = []
    for t in range(steps):
        before = {j: (j, 9) for j in range(1, 9)}
        before[k] = (4 + t, 1)
        after = dict(before)
        after[k] = (5 + t, 1)
        out.append((at(game, (8, 1), adversaries=before), game.action_index("N"), at(game, (8, 1), adversaries=after)))
    return out


@pytest.mark.parametrize("likelihood", LIKELIHOODS)
def test_a_scripted_capture_identifies_the_delayer(game, likelihood):
    for posterior in both(game.schemas["fetch"], [capture(game, 5)], likelihood=likelihood):
        assert posterior.identified("delayer") == 4 and posterior.identified_by("delayer") is Cause.EVENT
        assert posterior.identified_after("delayer") == 1


def test_an_ambiguous_capture_identifies_nobody(game):
    for posterior in both(game.schemas["fetch"], [capture(game, 5, others={2: (6, 8)})]):
        assert posterior.identified("delayer") is None


@pytest.mark.parametrize("likelihood", LIKELIHOODS)
def test_confirm_top_refuses_a_captor_that_is_not_on_top(game, likelihood):
    transitions = lure(game, 7) + [capture(game, 5)]
    for posterior in both(game.schemas["fetch"], transitions, identification="confirm-top", likelihood=likelihood):
        assert posterior.binding(transitions[0][0])[0] == 6  # adversary 7 on top
        assert posterior.identified("delayer") is None and posterior.refused("delayer") == 1
        assert posterior.top_at_event("delayer") == 6
    transitions = lure(game, 7) + [capture(game, 7)]
    for posterior in both(game.schemas["fetch"], transitions, identification="confirm-top", likelihood=likelihood):
        assert posterior.identified("delayer") == 6 and posterior.refused("delayer") == 0


def test_knowledge_identifies_a_captor_that_is_not_on_top_and_records_the_top(game):
    transitions = lure(game, 7) + [capture(game, 5)]
    for posterior in both(game.schemas["fetch"], transitions):
        assert posterior.identified("delayer") == 4 and posterior.top_at_event("delayer") == 6


def test_threshold_ignores_events(game):
    for posterior in both(game.schemas["fetch"], [capture(game, 5)], identification="threshold"):
        assert posterior.identified("delayer") is None  # one capture does not lift a weight to 0.9
    for posterior in both(game.schemas["fetch"], lure(game, 7, steps=3), identification="threshold"):
        assert posterior.identified("delayer") == 6 and posterior.identified_by("delayer") is Cause.WEIGHTS


def test_the_retriever_is_identified_when_it_takes_the_diamond_and_never_on_the_delayer(game):
    """Delayer identified as adversary 3; the diamond is then taken on a cell where adversaries 3
    and 6 both stand: 3 is the delayer's, so 6 is the only admissible candidate."""
    first = capture(game, 3)
    adversaries = {3: (6, 8), 6: (6, 8)}
    s = at(game, (5, 8), has=True, adversaries=adversaries)
    n = at(game, (6, 8), has=False, adversaries=adversaries)
    for posterior in both(game.schemas["fetch"], [first, (s, game.action_index("E"), n)]):
        assert posterior.identified("delayer") == 2 and posterior.identified("retriever") == 5
    for posterior in both(game.schemas["fetch"], [(s, game.action_index("E"), n)]):  # delayer unknown: ambiguous
        assert posterior.identified("retriever") is None


# --- the ratio likelihood by hand -------------------------------------------------------------------------------
def test_ratio_likelihood_by_hand(game):
    """Option CHASE 0.75, so a chasing step the agent's way has P_O = 0.75 + 0.25/5 = 0.8, any other
    0.05; the benign reference walks, 0.2 each: ratios 4 and 1/4.  Candidate 4 steps E towards the
    agent at (8, 1), candidate 5 steps W away, the others stay (P_O 0.05 with option CHASE, ref 0.2)."""
    from inference import LikelihoodRatio, ProjectedLikelihood

    schema = game.schemas["fetch"]
    before = {k: (k - 1, 9) for k in range(1, 9)}
    before.update({4: (5, 1), 5: (5, 0)})
    after = dict(before)
    after.update({4: (6, 1), 5: (4, 0)})
    s, n = at(game, (8, 1), adversaries=before), at(game, (8, 1), adversaries=after)
    a = np.array([game.action_index("N")])
    ratio = LikelihoodRatio(schema, schema.components[0], nu=0.01)(s[None], a, n[None])[0]
    projected = ProjectedLikelihood(schema, schema.components[0])(s[None], a, n[None])[0]
    assert projected[3] == pytest.approx(0.8, abs=1e-12) and projected[4] == pytest.approx(0.05, abs=1e-12)
    assert ratio[3] == pytest.approx(4.0, abs=1e-12) and ratio[4] == pytest.approx(0.25, abs=1e-12)
    # against the two models' own probabilities, projected by hand
    for k in (1, 4, 5, 8):
        idx = schema.projection_index((k - 1, 0))
        p_o = schema.option_mdp.probability(next_state=n[idx], state=s[idx], action=0, features=["dx", "dy"])
        p_r = schema.reference.probability(next_state=n[idx], state=s[idx], action=0, features=["dx", "dy"])
        assert ratio[k - 1] == pytest.approx(max(0.01, p_o) / max(0.01, p_r), abs=1e-12)
    # the retriever, while the agent has no diamond, is scored as the reference scores it: ratio 1
    retriever = LikelihoodRatio(schema, schema.components[1], nu=0.01)(s[None], a, n[None], context=np.array([[3]]))[0]
    np.testing.assert_allclose(retriever, 1.0, atol=1e-12)


# --- the compiled posterior against the reference, and recovery after a swap --------------------------------------
# two of the eight readings in the quick suite, all eight behind the marker
@pytest.mark.parametrize(
    "mode, likelihood",
    [
        (m, l) if (m, l) in (("knowledge", "projected"), ("confirm-top", "ratio")) else pytest.param(m, l, marks=pytest.mark.slow)
        for l in LIKELIHOODS
        for m in MODES
    ],
)
def test_compiled_posterior_equals_the_reference_in_the_game(game, mode, likelihood):
    S, A, N = simulate(game, 2500, np.random.default_rng(5))
    transitions = list(zip(S, A, N))
    for options in ({}, {"keep_updating": True, "forgetting": 0.01}):
        step, batch = both(game.schemas["fetch"], transitions, identification=mode, likelihood=likelihood, **options)
        for l in range(2):
            np.testing.assert_allclose(batch.log_weights(l), step.log_weights(l), atol=1e-9)
        for p in ("delayer", "retriever"):
            assert (batch.identified(p), batch.identified_by(p), batch.identified_after(p), batch.top_at_event(p), batch.refused(p)) == (
                step.identified(p),
                step.identified_by(p),
                step.identified_after(p),
                step.top_at_event(p),
                step.refused(p),
            )


def test_compiled_posterior_with_an_instruction(game):
    S, A, N = simulate(game, 500, np.random.default_rng(6))
    step, batch = FactoredPosterior(game.schemas["fetch"]), FactoredPosterior(game.schemas["fetch"])
    for s, a, n in zip(S, A, N):
        step.update(s, a, n, fixed={"delayer": 2})
    batch.update_batch(S, A, N, fixed={"delayer": 2})
    np.testing.assert_allclose(batch.log_weights(1), step.log_weights(1), atol=1e-9)
    assert batch.updates() == step.updates() and batch.updates()[("delayer",)] == 0


@pytest.mark.slow
@pytest.mark.parametrize("likelihood", LIKELIHOODS)
def test_forgetting_recovers_after_a_role_swap(likelihood):
    """Adversary 1 delays for 20,000 updates, then adversary 2 (a posterior that never identifies,
    tracking the roles). Without forgetting the weights have piled up so much evidence that 3,000
    updates do not bring adversary 2 on top; with λ = 0.02 they do within a few hundred."""
    before, after = fmdp.make("deictic_game", DELAYER=1, RETRIEVER=2), fmdp.make("deictic_game", DELAYER=2, RETRIEVER=3)
    S, A, N = role_swap_run(before, after, 20_000, 3_000, seed=3)
    recovery = {}
    for forgetting in (0.0, 0.02):
        posterior = FactoredPosterior(before.schemas["fetch"], likelihood=likelihood, forgetting=forgetting, identification="none")
        top = posterior.update_batch(S, A, N)[0].argmax(axis=1)
        assert (top[15_000:20_000] == 0).mean() > 0.95  # adversary 1 found before the swap
        recovery[forgetting] = recovered_after(top[20_000:], 1)
    assert recovery[0.0] is None and recovery[0.02] < 300, recovery


# --- the declarations, malformed -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "old,new,expected",
    [
        (
            'confirm = { when = { held = "no", "held\'" = "yes" }',
            'confirm = { when = { hold = "no", "held\'" = "yes" }',
            "did you mean 'held'?",
        ),
        (
            'confirm = { when = { held = "no", "held\'" = "yes" }',
            'confirm = { when = { held = "nope", "held\'" = "yes" }',
            "a state of 'held'",
        ),
        (
            'same = [["dx\'", "ax\'"], ["dy\'", "ay\'"]] }',
            'same = [["dx\'", "ax\'"], ["dy\'"]] }',
            "a pair [option feature, option feature]",
        ),
        ('same = [["dx\'", "ax\'"], ["dy\'", "ay\'"]] }', 'same = [["rx\'", "ax\'"]] }', "background or of the pointer's slots"),
        (
            'confirm = { when = { held = "no", "held\'" = "yes" }, same = [["dx\'", "ax\'"], ["dy\'", "ay\'"]] }',
            'confirm = { when = { held = "no", "held\'" = "yes" } }',
            "reads the pointer's own slots",
        ),
        ("distinct = true\nreference", 'distinct = "yes"\nreference', "distinct: expected a bool"),
        ('parameters = { DELAYER_KIND = "benign"', 'parameters = { DELAYER_KIN = "benign"', "DELAYER_KIN"),
        ('reference = { option = "option.toml"', 'reference = { option = "nowhere.toml"', "no file"),
    ],
)
def test_malformed_schema_declarations_get_located_errors(tmp_path, old, new, expected):
    from pathlib import Path

    folder = Path(fmdp.formats.catalog.domain_path("deictic_game")).parent
    text = (folder / "domain.toml").read_text()
    assert old in text
    (tmp_path / "option.toml").write_text((folder / "option.toml").read_text())
    (tmp_path / "domain.toml").write_text(text.replace(old, new, 1))
    with pytest.raises(fmdp.DomainError) as err:
        fmdp.load(tmp_path / "domain.toml")
    message = str(err.value)
    assert expected in message and "domain.toml" in message and "schemas[0]" in message, message


@pytest.mark.parametrize("likelihood", ["projected", "ratio"])
def test_the_compiled_settings_are_the_posteriors_readings_by_name(likelihood):
    """The record the compiled steps read (UpdateSettings) holds, field by field, the reference
    posterior's readings it was built from."""
    schema = fmdp.make("deictic_game").schemas["fetch"]
    posterior = FactoredPosterior(schema, likelihood=likelihood, nu=0.02, threshold=0.8, forgetting=0.95, keep_updating=True)
    settings = CompiledPosterior(posterior).settings
    assert settings._asdict() == {
        "nu": 0.02,
        "threshold": 0.8,
        "forgetting": 0.95,
        "keep_updating": True,
        "ratio": likelihood == "ratio",
        "model": False,
    }


@pytest.mark.parametrize("ratio", [False, True])
def test_the_compiled_schema_arrays_are_what_their_names_say(ratio):
    """SchemaArrays and CandidateTables, read by name, against the schema and models they were built from."""
    from fmdp.compile.jit import flat_model
    from inference.compiled import N_CONF, CompiledSchema
    from inference.readings import Identification

    schema = fmdp.make("deictic_game").schemas["fetch"]
    arrays = CompiledSchema.build(schema, Identification.KNOWLEDGE, ratio).arrays
    order = [schema.pointer_index(c.pointers[0]) for c in schema.components]
    for tables, model in ((arrays.option, schema.option_mdp), (arrays.reference, schema.reference if ratio else schema.option_mdp)):
        flat = flat_model(model)
        for name in ("meta", "bases", "parents", "argmax", "log_prob"):
            np.testing.assert_array_equal(getattr(tables, name), getattr(flat, name), err_msg=name)
    assert list(arrays.comp[N_CONF]) == [len(schema.pointers[i]) for i in order]
    np.testing.assert_array_equal(arrays.slot_option, np.concatenate([schema.slot_positions[i] for i in order]))
    np.testing.assert_array_equal(arrays.option_action_of, schema.option_action_of)
    assert arrays.bg.shape[0] == 2 and arrays.bg.shape[1] == len(schema.background)
