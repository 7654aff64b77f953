"""RDDL inputs refused in one located line: values of the wrong type, horizons and discounts out of
range, missing instance fields, syntax errors, non-finite rewards — before any model is built.

Each case mutates a problem of rddlrepository (or the toy problem of tests/data/rddl) and checks the
exact message: the file, the line, what was expected and what was found; through ``fmdp check`` it is
one line on stderr, exit 2, no traceback and no warning.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fmdp
from fmdp.errors import DomainError
from fmdp.formats.rddl import load_rddl
import helpers

DATA = helpers.DATA / "rddl"


def _repository(name: str) -> tuple[Path, Path]:
    from rddlrepository.core.manager import RDDLRepoManager

    info = RDDLRepoManager(rebuild=False).get_problem(name)
    return Path(info.get_domain()), Path(info.get_instance("1"))


def _mutant(tmp_path: Path, name: str, domain_edit=None, instance_edit=None) -> tuple[Path, Path]:
    """Copies of a problem's files, ``old -> new`` replaced in each (the old text must be there)."""
    domain, instance = _repository(name) if "/" not in name else (DATA / "toy_domain.rddl", DATA / "toy_instance.rddl")
    out = []
    for path, edit, target in ((domain, domain_edit, "domain.rddl"), (instance, instance_edit, "instance.rddl")):
        text = path.read_text()
        if edit is not None:
            old, new = edit
            assert old in text, old
            text = text.replace(old, new, 1)
        (tmp_path / target).write_text(text)
        out.append(tmp_path / target)
    return out[0], out[1]


def _line_of(path: Path, text: str) -> int:
    return next(i for i, line in enumerate(path.read_text().splitlines(), 1) if text in line)


def _refusal(domain: Path, instance: Path) -> str:
    with pytest.raises(DomainError) as info:
        load_rddl(f"{domain},{instance}")
    return str(info.value)


SYSADMIN = "SysAdmin_MDP_ippc2011"


@pytest.mark.parametrize(
    "edit, field, expected, found",
    [
        (("running(c1);", "running(c1) = 3;"), "init-state running(c1)", "true or false (running is a bool state fluent)", "3"),
        (("running(c1);", "running(c1) = 1.0;"), "init-state running(c1)", "true or false (running is a bool state fluent)", "1.0"),
        (
            ("CONNECTED(c1,c4);", "CONNECTED(c1,c4) = 2.5;"),
            "non-fluents CONNECTED(c1, c4)",
            "true or false (CONNECTED is a bool non-fluent)",
            "2.5",
        ),
        (
            ("REBOOT-PROB = 0.05;", "REBOOT-PROB = @x;"),
            "non-fluents REBOOT-PROB",
            "a finite number (REBOOT-PROB is a real non-fluent)",
            "@x",
        ),
        (
            ("running(c1);", "running(c11);"),
            "init-state running(c11)",
            "an object of type computer (c1, c2, c3, c4, c5, c6)",
            "'c11' (did you mean 'c1'?)",
        ),
        (("running(c1);", "running(c1, c2);"), "init-state running(c1, c2)", "1 object (computer)", "2"),
        (
            ("running(c1);", "runing(c1);"),
            "init-state runing",
            "a state-fluent the domain declares (running)",
            "'runing' (did you mean 'running'?)",
        ),
        (
            ("running(c1);", "REBOOT-PROB = 0.5;"),
            "init-state REBOOT-PROB",
            "a state-fluent the domain declares (running)",
            "'REBOOT-PROB' (a non-fluent)",
        ),
        (
            ("running(c1);", "running(c1) = false; running(c1) = true;"),
            "init-state running(c1)",
            "one value for each ground fluent",
            "false and true",
        ),
        (("horizon  = 40;", "horizon  = 0;"), "horizon", "a whole number of steps >= 1 (pos-inf and terminate-when are not read)", "0"),
        (
            ("horizon  = 40;", "horizon  = pos-inf;"),
            "horizon",
            "a whole number of steps >= 1 (pos-inf and terminate-when are not read)",
            "pos-inf",
        ),
        (("discount = 1.0;", "discount = 2.0;"), "discount", "a number in [0, 1]", "2.0"),
        (("max-nondef-actions = 1;", "max-nondef-actions = 0;"), "max-nondef-actions", "a whole number >= 1 or pos-inf", "0"),
    ],
)
def test_a_wrong_value_in_the_instance_is_one_located_line(tmp_path, edit, field, expected, found):
    domain, instance = _mutant(tmp_path, SYSADMIN, instance_edit=edit)
    line = _line_of(instance, edit[1].split(";")[0])
    assert _refusal(domain, instance) == f"{instance}: line {line} ({field}): expected {expected}, found {found}"


@pytest.mark.parametrize(
    "field, line", [("discount", "discount = 1.0;"), ("horizon", "horizon  = 40;"), ("domain", "domain = sysadmin_mdp;")]
)
def test_a_missing_instance_field_names_the_instance(tmp_path, field, line):
    text = _repository(SYSADMIN)[1].read_text()
    head = text.rindex(line)  # the instance block's own line (the non-fluents block has a domain line too)
    domain, instance = _mutant(tmp_path, SYSADMIN, instance_edit=(text[head - 200 : head + len(line)], text[head - 200 : head]))
    start = _line_of(instance, "instance sysadmin_inst_mdp__1")
    spelled = {"discount": "discount = G;", "horizon": "horizon = STEPS;", "domain": "domain = NAME;"}[field]
    assert _refusal(domain, instance) == (
        f"{instance}: line {start} (instance sysadmin_inst_mdp__1): expected a line {spelled!r}, found no {field} line"
    )


@pytest.mark.parametrize(
    "edit, field, expected, found",
    [
        (
            ("mode : { state-fluent, grade, default = @low };", "mode : { state-fluent, grade, default = 3 };"),
            "the default of mode",
            "a value of grade (low, mid, high; mode is a grade state fluent)",
            "3",
        ),
        (
            ("mode : { state-fluent, grade, default = @low };", "mode : { state-fluent, grade, default = @lo };"),
            "the default of mode",
            "a value of grade (low, mid, high; mode is a grade state fluent)",
            "@lo (did you mean 'low'?)",
        ),
        (
            ("count : { state-fluent, int, default = 0 };", "count : { state-fluent, int, default = 2.5 };"),
            "the default of count",
            "a whole number (count is an int state fluent)",
            "2.5",
        ),
        (
            ("on(cell) : { state-fluent, bool, default = false };", "on(cell) : { state-fluent, bool, default = 2 };"),
            "the default of on",
            "true or false (on is a bool state fluent)",
            "2",
        ),
    ],
)
def test_a_wrong_default_in_the_domain_is_one_located_line(tmp_path, edit, field, expected, found):
    domain, instance = _mutant(tmp_path, "toy/1", domain_edit=edit)
    line = _line_of(domain, edit[1])
    assert _refusal(domain, instance) == f"{domain}: line {line} ({field}): expected {expected}, found {found}"


def test_an_enum_value_out_of_its_type_in_the_instance(tmp_path):
    domain, instance = _mutant(tmp_path, "toy/1", instance_edit=("on(c1) = true;", "on(c1) = true; mode = 3;"))
    line = _line_of(instance, "mode = 3")
    assert _refusal(domain, instance) == (
        f"{instance}: line {line} (init-state mode): expected a value of grade (low, mid, high; mode is a grade state fluent), found 3"
    )


@pytest.mark.parametrize(
    "edit, expected, found",
    [
        (
            ("reward = [sum_{?c : computer}", "reward = sqrt[-1.0] + [sum_{?c : computer}"),
            "finite values on every assignment of the fluents it reads",
            "NaN or infinity (sqrt, ln, pow or a division outside its domain, or an overflow)",
        ),
        (
            ("reward = [sum_{?c : computer}", "reward = ln[0.0] + [sum_{?c : computer}"),
            "finite values on every assignment of the fluents it reads",
            "NaN or infinity (sqrt, ln, pow or a division outside its domain, or an overflow)",
        ),
    ],
)
def test_a_non_finite_reward_is_one_located_line(tmp_path, edit, expected, found):
    domain, instance = _mutant(tmp_path, SYSADMIN, domain_edit=edit)
    assert _refusal(domain, instance) == f"{domain}: line {_line_of(domain, 'reward =')} (reward): expected {expected}, found {found}"


def test_a_deleted_brace_is_named_at_the_block_it_leaves_open(tmp_path):
    """pyRDDLGym's parser notices the missing '}' of the pvariables block only at cpfs, and counts
    lines of a text without comments or blank lines: fmdp names the block that stays open."""
    domain, instance = _mutant(tmp_path, SYSADMIN, domain_edit=("default = false }; \n\t};", "default = false }; \n\t;"))
    opened, cpfs = _line_of(domain, "pvariables {"), _line_of(domain, "cpfs {")
    assert (
        _refusal(domain, instance)
        == f"{domain}: line {opened}: expected a '}}' closing the block opened here before line {cpfs} (cpfs), found none"
    )


def test_a_deleted_semicolon_is_named_where_the_parser_stops(tmp_path):
    domain, instance = _mutant(tmp_path, SYSADMIN, domain_edit=("else Bernoulli(REBOOT-PROB);", "else Bernoulli(REBOOT-PROB)"))
    stop = _line_of(domain, "else Bernoulli(REBOOT-PROB)") + 1  # the '};' that follows
    assert _refusal(domain, instance) == (
        f"{domain}: line {stop}: expected RDDL syntax, found '}}' "
        "(where the parser stopped: a missing ';' or ')' just before it is noticed here)"
    )


def test_an_illegal_character_is_refused_not_skipped(tmp_path):
    domain, instance = _mutant(tmp_path, SYSADMIN, instance_edit=("running(c1);", "running(c1) # ;"))
    assert (
        _refusal(domain, instance) == f"{instance}: line {_line_of(instance, 'running(c1) #')}: expected RDDL text, found the character '#'"
    )


def test_windows_line_endings_read_as_the_same_problem(tmp_path):
    domain, instance = _repository(SYSADMIN)
    (tmp_path / "d.rddl").write_bytes(domain.read_bytes().replace(b"\n", b"\r\n"))
    (tmp_path / "i.rddl").write_bytes(instance.read_bytes().replace(b"\n", b"\r\n"))
    a, b = load_rddl(f"{tmp_path / 'd.rddl'},{tmp_path / 'i.rddl'}"), load_rddl(f"rddl:{SYSADMIN}/1")
    assert a.space.names == b.space.names and a.horizon == b.horizon == 40


def test_through_the_command_line_one_line_exit_2_no_traceback_no_warning(tmp_path):
    cases = [
        (SYSADMIN, None, ("horizon  = 40;", "horizon  = 0;")),
        (SYSADMIN, ("reward = [sum_{?c : computer}", "reward = sqrt[-1.0] + [sum_{?c : computer}"), None),
        (SYSADMIN, None, ("running(c1);", "running(c1) = 3;")),
    ]
    for k, (name, domain_edit, instance_edit) in enumerate(cases):
        folder = tmp_path / str(k)
        folder.mkdir()
        domain, instance = _mutant(folder, name, domain_edit, instance_edit)
        run = subprocess.run(
            [sys.executable, "-m", "fmdp", "check", f"{domain},{instance}", "--no-pgmpy"], capture_output=True, text=True, timeout=120
        )
        lines = run.stderr.strip().splitlines()
        assert run.returncode == 2 and len(lines) == 1 and "line " in lines[0], run.stderr
        assert "Traceback" not in run.stderr and "Warning" not in run.stderr and "site-packages" not in run.stderr, run.stderr


# --- item 3: the shared constructor's invariants, whatever the reader -------------------------------------
@pytest.mark.parametrize("spec", ["rddl:SysAdmin_MDP_ippc2011/1", "sysadmin", str(Path(__file__).parent / "data" / "tiny_rddl.spudd")])
def test_the_model_constructor_refuses_what_no_reader_may_build(spec):
    """A model from each reader, altered: the constructor that every reader goes through refuses it."""
    mdp = fmdp.make(spec) if not spec.endswith(".spudd") else fmdp.load(spec)
    action = mdp.actions[0]
    net = mdp.networks[action]
    child, cpd = next(iter(net.cpds.items()))
    bad_table = np.array(cpd.table, dtype=float, copy=True)
    bad_table[(0,) * (bad_table.ndim - 1)] *= 0.5  # a row summing to 0.5
    for change, expected in (
        (dict(discount=1.5), "discount: expected a number in [0, 1], found 1.5"),
        (dict(discount=float("nan")), "discount: expected a number in [0, 1], found nan"),
        (dict(horizon=0), "horizon: expected a whole number of steps >= 1, found 0"),
    ):
        with pytest.raises(DomainError) as info:
            dataclasses.replace(mdp, **change)
        assert expected in str(info.value) and mdp.source in str(info.value), str(info.value)
    with pytest.raises(DomainError, match="sum"):
        dataclasses.replace(cpd, table=bad_table)
    rewards = list(mdp.rewards)
    term = rewards[0]
    rewards[0] = dataclasses.replace(term, table=np.full(np.shape(term.table), np.nan) if np.ndim(term.table) else float("nan"))
    with pytest.raises(DomainError, match="finite rewards"):
        dataclasses.replace(mdp, rewards=tuple(rewards))


def test_a_repository_file_is_named_by_its_place_in_the_archive_not_the_installation_path():
    with pytest.raises(DomainError) as info:
        load_rddl("rddl:SysAdmin_POMDP_ippc2011/1")
    message = str(info.value)
    assert (
        message.startswith("rddlrepository:competitions/IPPC2011/SysAdmin/POMDP/domain.rddl: line ") and "site-packages" not in message
    ), message
