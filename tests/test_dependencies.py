"""Pointer dependency types from the option MDP's network structure (docs/design.md)."""

import numpy as np
import pytest

import fmdp
from fmdp.model.cpd import CPD
from fmdp.deixis.dependencies import Dependency, weight_components
from fmdp.model.mdp import StructuredMDP
from fmdp.model.network import TwoSliceTBN
from fmdp.model.variables import StateSpace, Variable


def option_mdp(parents_per_action, features=("b", "x", "y", "z"), aux=()):
    """An MDP over binary features whose CPDs have the given parents (uniform tables; the
    structure is all that the analysis reads). ``aux`` lists (name, parents) of auxiliary nodes."""
    space = StateSpace(tuple(Variable(f, ("0", "1")) for f in features))
    aux_vars = tuple(Variable(name, ("0", "1")) for name, _ in aux)
    networks = {}
    for action, parents in parents_per_action.items():
        cpds = {f: CPD(f, tuple(parents.get(f, (f,))), np.full((2,) * (len(parents.get(f, (f,))) + 1), 0.5)) for f in features}
        for name, ps in aux:
            table = np.zeros((2,) * (len(ps) + 1))
            table[..., 0] = 1.0
            cpds[name] = CPD(name, tuple(ps), table)
        networks[action] = TwoSliceTBN(action, space, cpds, aux_vars)
    return StructuredMDP("synthetic", space, tuple(networks), networks)


def kinds(mdp, pointers):
    return {c.pointers: (c.kind, c.depends_on) for c in weight_components(mdp, pointers)}


P, Q, R = "p", "q", "r"


def test_independent_pointers_need_only_their_features_and_the_background():
    mdp = option_mdp({"go": {"x": ("x", "b"), "y": ("y", "b'")}})
    assert kinds(mdp, {P: ("x",), Q: ("y",)}) == {(P,): (Dependency.INDEPENDENT, ()), (Q,): (Dependency.INDEPENDENT, ())}


def test_a_direct_parent_makes_a_dependent_pointer():
    mdp = option_mdp({"go": {"y": ("y", "x")}})
    assert kinds(mdp, {P: ("x",), Q: ("y",)}) == {(P,): (Dependency.INDEPENDENT, ()), (Q,): (Dependency.DEPENDENT, (P,))}


def test_an_intra_slice_arc_makes_a_dependent_pointer():
    mdp = option_mdp({"go": {"y": ("y", "x'")}})
    assert kinds(mdp, {P: ("x",), Q: ("y",)})[(Q,)] == (Dependency.DEPENDENT, (P,))


def test_dependency_through_a_chain_of_auxiliary_nodes():
    mdp = option_mdp({"go": {"y": ("y", "h2")}}, aux=(("h1", ("x", "b")), ("h2", ("h1",))))
    assert kinds(mdp, {P: ("x",), Q: ("y",)})[(Q,)] == (Dependency.DEPENDENT, (P,))


def test_an_observed_background_feature_stops_the_walk():
    """y' reads b', and b' is caused by x; but b' is observed, so y's likelihood does not need x."""
    mdp = option_mdp({"go": {"y": ("y", "b'"), "b": ("b", "x")}})
    assert kinds(mdp, {P: ("x",), Q: ("y",)})[(Q,)] == (Dependency.INDEPENDENT, ())


def test_mutually_dependent_pair_is_one_component():
    mdp = option_mdp({"go": {"x": ("x", "y"), "y": ("y", "x")}})
    components = weight_components(mdp, {P: ("x",), Q: ("y",)})
    assert len(components) == 1
    assert components[0].pointers == (P, Q) and components[0].kind is Dependency.MUTUALLY_DEPENDENT
    assert components[0].features == ("x", "y")
    assert components[0].cpds["go"] == (mdp.networks["go"].cpds["x"], mdp.networks["go"].cpds["y"])


def test_a_cycle_of_three_is_one_mutually_dependent_set_and_its_dependent_comes_after():
    mdp = option_mdp({"go": {"x": ("x", "y"), "y": ("y", "z"), "z": ("z", "x"), "w": ("w", "y")}}, features=("b", "x", "y", "z", "w"))
    components = weight_components(mdp, {"s": ("w",), P: ("x",), Q: ("y",), R: ("z",)})
    assert [c.pointers for c in components] == [(P, Q, R), ("s",)]
    assert components[1].kind is Dependency.DEPENDENT and components[1].depends_on == (Q,)


def test_a_dependency_in_one_action_only_counts():
    mdp = option_mdp({"stay": {}, "push": {"y": ("y", "x")}})
    assert kinds(mdp, {P: ("x",), Q: ("y",)})[(Q,)] == (Dependency.DEPENDENT, (P,))


def test_a_pointer_with_two_slots():
    mdp = option_mdp({"go": {"y": ("y", "z'"), "z": ("z", "x")}})
    comps = kinds(mdp, {P: ("x",), Q: ("y", "z")})
    assert comps[(Q,)] == (Dependency.DEPENDENT, (P,))


def test_pursuit_schema_follower_depends_on_chaser():
    schema = fmdp.make("pursuit").schemas["evade"]
    (chaser, follower) = schema.components
    assert chaser.pointers == ("chaser",) and chaser.kind is Dependency.INDEPENDENT and chaser.features == ("c",)
    assert follower.pointers == ("follower",) and follower.kind is Dependency.DEPENDENT and follower.depends_on == ("chaser",)


def test_fmdp_info_prints_the_analysis():
    from fmdp.render.describe import describe

    text = describe(fmdp.make("pursuit"))
    assert "chaser: independent; J = {c}" in text and "follower: dependent on chaser; J = {f}" in text


@pytest.mark.parametrize(
    "broken,message",
    [
        ('background = { a = "o1" }', None),
        ('background = { aa = "a" }', "did you mean 'a'?"),
        ("background = { }", "every option feature filled"),
    ],
)
def test_schema_declaration_errors(tmp_path, broken, message):
    from pathlib import Path

    folder = Path(fmdp.formats.catalog.domain_path("pursuit")).parent
    text = (folder / "domain.toml").read_text().replace('background = { a = "a" }', broken)
    (tmp_path / "option.toml").write_text((folder / "option.toml").read_text())
    (tmp_path / "domain.toml").write_text(text)
    if message is None:  # o1 has the same states as a: a legal, if odd, background
        fmdp.load(tmp_path / "domain.toml")
        return
    with pytest.raises(fmdp.DomainError) as err:
        fmdp.load(tmp_path / "domain.toml")
    assert any(message in str(p) for p in err.value.problems), str(err.value)
