"""SPUDD import and export, and the exact solver, on hand-written and competition files."""

import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

import fmdp
from fmdp.solve.exact import solve
from fmdp.formats.spudd import write_spudd
from helpers import DATA, SPUDD_DATA, run_fmdp

SPUDD_FILES = sorted(p for p in SPUDD_DATA.glob("*/*") if p.suffix in (".spudd", ".dat"))


def test_rddlsim_dialect_by_hand():
    mdp = fmdp.load(DATA / "tiny_rddl.spudd")
    assert mdp.space.names == ("a", "b") and mdp.actions == ("flip", "wait") and mdp.horizon == 5 and mdp.discount == 1.0
    t, f = 0, 1  # states are listed true then false
    # flip from (a=true, b=false): a' = true w.p. 0.1; b' = true w.p. 0.6 (a is true)
    assert mdp.probability(next_state=[t, t], state=[t, f], action="flip") == pytest.approx(0.1 * 0.6, abs=1e-15)
    # R(s, a) = reward(s) - cost_a(s): (a=true, b=false) under flip: 0.5 - (0.5 + 0.25)
    assert mdp.reward([t, f], "flip") == pytest.approx(-0.25) and mdp.reward([t, f], "wait") == pytest.approx(0.5)
    assert mdp.initial_probability([t, f]) == pytest.approx(0.75)
    # under wait, b' has no parent; a's CPT is the same object whatever the action that shares it
    assert mdp.networks["wait"].cpds["b"].parents == ()


def test_classic_dialect_by_hand():
    mdp = fmdp.load(DATA / "tiny_classic.dat")
    assert mdp.space.variable("s").states == ("lo", "mid", "hi") and mdp.parameters["tolerance"] == 0.01
    # m' reads s': an arc within slice t+1
    assert mdp.networks["up"].cpds["m"].parents == ("s'",)
    lo, mid, hi, off, on = 0, 1, 2, 0, 1
    assert mdp.probability(next_state=[hi, on], state=[mid, off], action="up") == pytest.approx(0.7 * 1.0)
    assert mdp.probability(next_state=[mid, on], state=[mid, off], action="up") == pytest.approx(0.3 * 0.5)
    assert mdp.reward([hi, on], "down") == 5 and mdp.reward([hi, off], "up") == 2
    assert mdp.initial_probability([lo, off]) == pytest.approx(1 / 6)


def test_coffee_dat_is_the_toml_coffee_robot():
    spudd, toml = fmdp.load(SPUDD_DATA / "classic" / "coffee.dat"), fmdp.make("coffee_robot")
    a, b = spudd.to_flat(), toml.to_flat()
    np.testing.assert_array_equal(a.P, b.P)
    np.testing.assert_array_equal(a.R, b.R)


@pytest.mark.parametrize("path", SPUDD_FILES, ids=lambda p: p.name)
def test_every_vendored_file_parses_with_normalised_cpts(path):
    mdp = fmdp.load(path)
    for net in mdp.networks.values():
        for cpd in net.cpds.values():
            np.testing.assert_allclose(cpd.table.sum(axis=-1), 1.0, atol=1e-12)
    assert mdp.actions and len(mdp.space) >= 6


ERRORS = [
    ("unbalanced", lambda t: t.rsplit(")", 1)[0], "end of the file"),
    ("unknown value", lambda t: t.replace("(false (a' (true (0.9))", "(falsy (a' (true (0.9))", 1), "'falsy'"),
    (
        "duplicate branch",
        lambda t: t.replace("(false (a' (true (0.9)) (false (0.1)))))", "(true (a' (true (0.9)) (false (0.1)))))", 1),
        "a second branch for 'true'",
    ),
    ("missing CPT", lambda t: t.replace("\tb\n\t\t(b' (true (0.5)) (false (0.5)))\n", ""), "none for ['b']"),
    ("not summing to one", lambda t: t.replace("(a' (true (0.1)) (false (0.9)))", "(a' (true (0.1)) (false (0.8)))", 1), "to sum to 1"),
    ("POMDP", lambda t: t.replace("discount 1.0", "observations (o x y)\ndiscount 1.0"), "POMDP"),
    ("unknown variable", lambda t: t.replace("(b (true (1.0)) (false (0.0)))", "(bb (true (1.0)) (false (0.0)))"), "did you mean 'b'?"),
    ("negative horizon", lambda t: t.replace("horizon 5", "horizon -3"), "a horizon that is a whole number"),
    ("fractional horizon", lambda t: t.replace("horizon 5", "horizon 0.5"), "a horizon that is a whole number"),
    ("infinite horizon", lambda t: t.replace("horizon 5", "horizon 1e999"), "a finite number"),
    ("NaN horizon", lambda t: t.replace("horizon 5", "horizon nan"), "a finite number"),
    ("discount above one", lambda t: t.replace("discount 1.0", "discount 1.5"), "a discount in [0, 1]"),
    ("two discounts", lambda t: t.replace("discount 1.0", "discount 1.0\ndiscount 0.9"), "one 'discount' per file"),
    ("NaN leaf", lambda t: t.replace("(a' (true (0.1)) (false (0.9)))", "(a' (true (nan)) (false (0.9)))", 1), "a finite number"),
    ("NaN reward", lambda t: t.replace("(b (true (1.0)) (false (0.0)))", "(b (true (nan)) (false (0.0)))"), "a finite number"),
    ("primed reward", lambda t: t.replace("(b (true (1.0)) (false (0.0)))", "(b' (true (1.0)) (false (0.0)))"), "current-state variables"),
    (
        "init not a distribution",
        lambda t: t.replace("(b (true (0.25)) (false (0.75)))", "(b (true (0.25)) (false (0.95)))"),
        "init factors that are distributions",
    ),
    (
        "deep nesting",
        lambda t: t.replace("reward\n", "reward\n" + "[+ " * 300, 1).replace("discount 1.0", "]" * 300 + "\ndiscount 1.0"),
        "nested at most 200",
    ),
    ("no actions", lambda t: t[: t.index("action flip")], "at least one action"),
]


@pytest.mark.parametrize("name,mutate,message", ERRORS, ids=[e[0] for e in ERRORS])
def test_malformed_files_name_file_line_and_column(tmp_path, name, mutate, message):
    text = (DATA / "tiny_rddl.spudd").read_text()
    bad = mutate(text)
    assert bad != text
    path = tmp_path / "bad.spudd"
    path.write_text(bad)
    with pytest.raises(fmdp.DomainError) as err:
        fmdp.load(path)
    line = str(err.value)
    assert line.startswith(str(path)) and message in line and "\n" not in line
    assert ": line " in line
    run = run_fmdp("check", str(path))
    assert run.returncode == 2 and "Traceback" not in run.stderr and message in run.stderr


@pytest.mark.parametrize("source", ["tiny_rddl", "tiny_classic", "coffee_robot", "sysadmin4", "barrels"])
def test_export_then_import_keeps_every_probability_and_reward(tmp_path, source):
    mdp = {
        "tiny_rddl": lambda: fmdp.load(DATA / "tiny_rddl.spudd"),
        "tiny_classic": lambda: fmdp.load(DATA / "tiny_classic.dat"),
        "coffee_robot": lambda: fmdp.make("coffee_robot"),
        "sysadmin4": lambda: fmdp.make("sysadmin", n=4),
        "barrels": lambda: fmdp.load(DATA / "barrels.toml"),
    }[source]()
    path = tmp_path / ("x.spudd" if all(set(v.states) == {"true", "false"} for v in mdp.space) else "x.dat")
    write_spudd(mdp, path)
    again = fmdp.load(path)
    a, b = mdp.to_flat(), again.to_flat()
    live = ~a.terminal  # SPUDD has no terminal states: the flat export makes the original's absorbing
    np.testing.assert_array_equal(a.P[:, live], b.P[:, live])
    np.testing.assert_array_equal(a.R[live], b.R[live])
    assert again.actions == mdp.actions and again.space.names == mdp.space.names and again.discount == mdp.discount
    if path.suffix == ".spudd":  # rddlsim's dialect keeps the initial state; classic SPUDD has none
        np.testing.assert_array_equal(a.initial, b.initial)


def test_export_refuses_what_spudd_cannot_say():
    with pytest.raises(fmdp.DomainError, match="auxiliary"):
        write_spudd(fmdp.make("deictic_game"))
    with pytest.raises(fmdp.DomainError, match="SPUDD rewards do not read s'"):
        write_spudd(fmdp.make("pursuit"))


def test_factored_and_flat_solutions_agree():
    mdp = fmdp.load(DATA / "tiny_classic.dat")
    flat = solve(mdp, max_bytes=1 << 30)
    factored = solve(mdp, max_bytes=0)
    assert (flat.method, factored.method) == ("flat", "factored")
    assert flat.value == pytest.approx(factored.value, abs=1e-9) and flat.first_action == factored.first_action
    assert flat.random_value == pytest.approx(factored.random_value, abs=1e-9)


def test_finite_horizon_by_hand():
    """tiny_rddl, horizon 1: V1(s0) = max_a E[R(s0, a)] over the initial distribution."""
    mdp = fmdp.load(DATA / "tiny_rddl.spudd")
    sol = solve(mdp, horizon=1, fixed_action="wait")
    # s0: a = true; b = true w.p. 0.25. R(., wait) = 1[b] + 0.5; R(., flip) = 1[b] + 0.5 - 0.75
    assert sol.value == pytest.approx(0.25 + 0.5) and sol.first_action == "wait"
    assert sol.random_value == pytest.approx(0.25 + 0.5 - 0.375) and sol.fixed_value == pytest.approx(0.75)


def test_uniform_random_value_matches_monte_carlo_on_sysadmin():
    mdp = fmdp.load(SPUDD_DATA / "ippc2011" / "sysadmin_inst_mdp__1.spudd")
    exact = solve(mdp).random_value
    rng = np.random.default_rng(0)
    n = 4000
    states = mdp.sample_initial(rng, size=n)
    total = np.zeros(n)
    for _ in range(mdp.horizon):
        actions = rng.integers(0, len(mdp.actions), size=n)
        total += mdp.reward_batch(states, actions)
        states = mdp.sample_batch(states, actions, rng)
    half = stats.norm.ppf(0.995) * total.std(ddof=1) / np.sqrt(n)
    assert abs(total.mean() - exact) < half, (total.mean(), exact, half)


def test_ippc_sysadmin_beside_the_toml_sysadmin():
    """Where the parameters agree the probabilities agree: every computer of the IPPC instance
    follows the TOML domain's sysadmin_running law over its own neighbours (the IPPC instance is a
    graph, not a ring), a reboot brings it up for sure, and the reward is the same."""
    from domains.sysadmin.mechanisms import sysadmin_running

    ippc = fmdp.load(SPUDD_DATA / "ippc2011" / "sysadmin_inst_mdp__1.spudd")
    toml = fmdp.make("sysadmin")
    p = toml.parameters
    for v in ippc.space:
        cpd = ippc.networks["noop"].cpds[v.name]
        parents = [v.name] + [q for q in cpd.parents if q != v.name]
        up_first = [ippc.space.variable(q) for q in parents]
        ours = sysadmin_running(
            fmdp.Variable("c", ("down", "up")),
            [fmdp.Variable(q.name, ("down", "up")) for q in up_first],
            base=p["STAY_BASE"],
            span=p["STAY_SPAN"],
            restart=p["RESTART"],
        )
        # IPPC lists true (up) first: flip every axis, then order the parents as the IPPC CPT does
        ours = np.flip(ours, axis=tuple(range(ours.ndim)))
        ours = np.transpose(ours, [parents.index(q) for q in cpd.parents] + [len(parents)])
        np.testing.assert_allclose(cpd.table, ours, atol=1e-12)
        reboot = ippc.networks[f"reboot__{v.name.split('__')[1]}"].cpds[v.name]
        assert reboot.parents == () and tuple(reboot.table) == (1.0, 0.0)
    all_up = np.zeros(len(ippc.space), dtype=np.int64)
    assert ippc.reward(all_up, "noop") == toml.reward(np.ones(10, dtype=np.int64), "noop") == 10
    assert ippc.reward(all_up, "reboot__c1") == pytest.approx(10 - 0.75)


def test_cli_solve_and_export(tmp_path):
    run = run_fmdp("solve", str(DATA / "tiny_rddl.spudd"))
    assert run.returncode == 0, run.stderr
    assert "V*(s0) = " in run.stdout and "first greedy action: " in run.stdout and "uniform-random" in run.stdout
    out = tmp_path / "coffee.dat"
    run = subprocess.run(
        [sys.executable, "-m", "fmdp", "export", "coffee_robot", "--format", "spudd", "--out", str(out)], capture_output=True, text=True
    )
    assert run.returncode == 0 and out.exists()
    bad = run_fmdp("solve", "coffee_robot", "--horizon", "0")
    assert bad.returncode == 2 and "--horizon" in bad.stderr


def test_flat_and_factored_agree_on_the_ippc_sysadmin():
    mdp = fmdp.load(SPUDD_DATA / "ippc2011" / "sysadmin_inst_mdp__1.spudd")
    flat, factored = solve(mdp, horizon=10, fixed_action="noop"), solve(mdp, horizon=10, fixed_action="noop", max_bytes=0)
    assert (flat.method, factored.method) == ("flat", "factored")
    for a, b in ((flat.value, factored.value), (flat.random_value, factored.random_value), (flat.fixed_value, factored.fixed_value)):
        assert a == pytest.approx(b, abs=1e-9)


@pytest.mark.parametrize(
    "instance, value",
    [
        ("navigation", -9.5669),
        ("skill_teaching", 66.2647),
        ("game_of_life", 209.4349),
        pytest.param("sysadmin", 342.6805, marks=pytest.mark.slow),
    ],
)  # sysadmin: flat P, ~10 s
def test_exact_values_of_ippc_instances(instance, value):
    """V*(s0) of IPPC 2011 instance 1 (horizon 40, no discount) to 4 decimals, as the README tables it."""
    path = SPUDD_DATA / "ippc2011" / f"{instance}_inst_mdp__1.spudd"
    run = run_fmdp("solve", str(path), timeout=300)
    assert run.returncode == 0, run.stderr
    printed = float(next(line for line in run.stdout.splitlines() if line.startswith("V*(s0) = ")).split("=")[1])
    assert round(printed, 4) == value
