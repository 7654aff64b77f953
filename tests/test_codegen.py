"""Generated steps (fmdp.compile.codegen) against the table-driven step: the same next state and the same
random stream, for every kind of model; the fallback; the on-disk cache."""

import numpy as np
import pytest

import fmdp
from helpers import random_mdp
from fmdp.compile import codegen
from fmdp.compile.codegen import world_step
from fmdp.compile.jit import FastRandom, flat_model, table_step


def models():
    game = fmdp.make("deictic_game", DELAYER=4, RETRIEVER=7)
    schema = game.schemas["fetch"]
    out = [game, schema.option_mdp, schema.reference, fmdp.make("sysadmin", n=5), fmdp.make("coffee_robot"), fmdp.make("pursuit")]
    out += [m for m in (random_mdp(seed, n_features=4, n_aux=2, n_actions=3) for seed in range(12)) if len(m.compiled) == 1]
    return out


@pytest.mark.parametrize("mdp", models(), ids=lambda m: m.name)
def test_generated_step_equals_the_table_driven_step(mdp):
    flat = flat_model(mdp)
    generated = codegen.generated_step(flat)
    assert generated is not None and world_step(flat) is generated
    rng = np.random.default_rng(0)
    states = mdp.sample_initial(rng, size=300) if mdp.initial else rng.integers(0, mdp.space.cards, size=(300, len(mdp.space)))
    for k, s in enumerate(states):
        a = int(rng.integers(len(mdp.actions)))
        x_table = np.zeros(flat.n_columns, dtype=np.int64)
        x_table[: flat.n_features] = s
        x_generated = x_table.copy()
        stream_table = FastRandom(np.random.default_rng(k)).state
        stream_generated = stream_table.copy()
        table_step(x_table, a, stream_table, *flat.arrays)
        generated(x_generated, a, stream_generated, *flat.arrays)
        np.testing.assert_array_equal(x_generated, x_table)
        assert stream_generated[0] == stream_table[0]  # the same uniforms were drawn


def test_too_large_models_fall_back_to_the_table(monkeypatch):
    flat = flat_model(fmdp.make("sysadmin", n=3))
    monkeypatch.setattr(codegen, "MAX_NODES", 1)
    monkeypatch.setattr(codegen, "_BY_MODEL", type(codegen._BY_MODEL)())
    assert codegen.step_source(flat) is None and world_step(flat) is table_step


def test_generated_modules_are_cached_by_content(tmp_path, monkeypatch):
    monkeypatch.setenv("FMDP_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(codegen, "_LOADED", {})
    monkeypatch.setattr(codegen, "_BY_MODEL", type(codegen._BY_MODEL)())
    flat = flat_model(fmdp.make("sysadmin", n=4))
    step = codegen.generated_step(flat)
    files = list((tmp_path / "generated").glob("step_*.py"))
    assert len(files) == 1 and files[0].read_text() == codegen.step_source(flat)
    assert codegen.generated_step(flat) is step
    source = files[0].read_text()
    assert "import numba" in source and "eval" not in source and "exec" not in source


@pytest.mark.parametrize(
    "name, parameters, features",
    [
        ("sysadmin", {"n": 6}, None),
        ("sysadmin", {"n": 6}, ["c2", "c3"]),
        ("coffee_robot", {}, None),
        ("deictic_game", {"N_ADVERSARIES": 3}, None),
        ("deictic_game", {"N_ADVERSARIES": 3}, ["ax", "ay"]),
    ],
)
def test_the_generated_batch_probability_is_eq2_bit_for_bit(name, parameters, features):
    """The generated loop adds the same log entries in the same order as the numpy path: equal
    log P (and projections through auxiliary nodes), impossible transitions included; out-of-range
    values and actions are one located error."""
    from fmdp.compile.codegen import log_probability_batch, probability_batch

    mdp = fmdp.make(name, **parameters)
    rng = np.random.default_rng(4)
    states = mdp.sample_initial(rng, 2000)
    actions = rng.integers(0, len(mdp.actions), size=2000)
    next_states = mdp.sample_batch(states, actions, rng)
    next_states[::5] = mdp.sample_initial(rng, len(next_states[::5]))
    np.testing.assert_array_equal(
        log_probability_batch(mdp, next_states, states, actions, features),
        mdp.log_probability_batch(next_states=next_states, states=states, actions=actions, features=features),
    )
    np.testing.assert_allclose(
        probability_batch(mdp, next_states, states, actions, features),
        mdp.probability_batch(next_states=next_states, states=states, actions=actions, features=features),
        rtol=1e-12,
        atol=0,
    )
    bad = states.copy()
    bad[7, 0] = mdp.space.variables[0].card
    with pytest.raises(fmdp.DomainError, match=rf"state values \[{mdp.space.names[0]}\]"):
        log_probability_batch(mdp, next_states, bad, actions, features)
    with pytest.raises(fmdp.DomainError, match="action indices"):
        log_probability_batch(mdp, next_states, states, np.full(len(states), len(mdp.actions)), features)


@pytest.mark.parametrize(
    "name, schema_name, ratio", [("deictic_game", "fetch", False), ("deictic_game", "fetch", True), ("pursuit", "evade", False)]
)
def test_the_generated_candidates_kernel_equals_the_table_kernel(name, schema_name, ratio):
    """The weight components' projected likelihoods (eq. 3) as generated code: every candidate's
    log P^l_O and the auxiliary values left in x equal the table-driven kernel's, float for float."""
    from fmdp.compile.jit import candidates_log_probability
    from inference.compiled import CompiledSchema
    from inference.readings import Identification

    schema = fmdp.make(name).schemas[schema_name]
    compiled = CompiledSchema.build(schema, Identification.KNOWLEDGE, ratio)
    kernel, model = (compiled.kernels[1], schema.reference) if ratio else (compiled.kernels[0], schema.option_mdp)
    assert kernel is not candidates_log_probability  # generated
    arrays, flat = compiled.arrays.reference if ratio else compiled.arrays.option, flat_model(model)
    groups = arrays.groups
    rng = np.random.default_rng(1)
    cards = model.space.cards
    for trial in range(300):
        x = np.zeros(flat.n_columns, dtype=np.int64)
        x[: 2 * len(cards)] = np.concatenate([rng.integers(0, cards), rng.integers(0, cards)])
        k = int(rng.integers(len(groups[1])))
        n_slots = int(groups[1][k, 2])
        columns = groups[2][k, :n_slots, 0]
        values = np.stack([rng.integers(0, cards[columns], size=(8, n_slots)), rng.integers(0, cards[columns], size=(8, n_slots))], axis=-1)
        out_table, out_generated = np.zeros((2, 8)), np.zeros((2, 8))
        x_table, x_generated = x.copy(), x.copy()
        action, sign = int(rng.integers(len(model.actions))), float(rng.choice([1.0, -1.0]))
        candidates_log_probability(k, x_table, values, 8, action, np.log(0.01), sign, out_table, *arrays)
        kernel(k, x_generated, values, 8, action, np.log(0.01), sign, out_generated, *arrays)
        np.testing.assert_array_equal(out_generated, out_table)
        np.testing.assert_array_equal(x_generated, x_table)


@pytest.mark.slow
def test_agents_with_generated_kernels_run_exactly_as_with_the_table_kernels(monkeypatch):
    """The agents' loop (projection, eq. 3 through the candidates kernels, identification, Q) gives
    the same run, number for number, with the generated kernels and with the table-driven ones a
    model too large to generate gets."""
    from fmdp.compile.jit import candidates_log_probability
    from inference.agents import AgentConfig, AgentKernels, run_if

    config = AgentConfig(episodes=30, nlearn=0, instruction_prob=0.0, identify="none", step_limit=200, role_block=5)
    world = fmdp.make("deictic_game", N_ADVERSARIES=4, DELAYER=1, RETRIEVER=2)
    generated = AgentKernels(world)
    assert generated.posterior(config).schema.kernels[0] is not candidates_log_probability
    first = run_if(generated, config, 3)
    monkeypatch.setattr(codegen, "MAX_NODES", 1)
    table = AgentKernels(fmdp.make("deictic_game", N_ADVERSARIES=4, DELAYER=1, RETRIEVER=2))
    assert table.posterior(config).schema.kernels[0] is candidates_log_probability
    second = run_if(table, config, 3)
    assert first.keys() == second.keys() and first["steps"].sum() > 1000
    for key in first:
        np.testing.assert_array_equal(first[key], second[key], err_msg=key)
