"""Each kind of malformed domain file gets its own specific one-line error (file, field, expected, found)."""

import subprocess
import sys
import textwrap

import pytest

import fmdp
from helpers import run_fmdp

VALID = """
[parameters]
STAY = 0.9

[[variables]]
name = "speed"
states = ["slow", "fast"]

[[variables]]
name = "lane"
states = ["left", "mid", "right"]

[[actions]]
name = "go"

[[actions]]
name = "wait"

[[cpds]]
child = "speed"
parents = ["speed"]
table = [[0.9, 0.1], [0.2, 0.8]]

[[cpds]]
child = "lane"
parents = ["lane", "speed'"]
mechanism = "uniform"
"""


def problems(tmp_path, text, name="domain.toml"):
    """The problems raised when loading ``text`` as a file (and that the error names the file)."""
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    with pytest.raises(fmdp.DomainError) as err:
        fmdp.load(path)
    for p in err.value.problems:
        assert p.source == str(path)
        assert str(p).startswith(f"{path}: ") and "\n" not in str(p)
    return err.value.problems


def one(tmp_path, text):
    found = problems(tmp_path, text)
    assert len(found) == 1, [str(p) for p in found]
    return found[0]


def test_the_valid_base_file_loads(tmp_path):
    path = tmp_path / "domain.toml"
    path.write_text(VALID)
    mdp = fmdp.load(path)
    assert mdp.actions == ("go", "wait") and mdp.space.size == 6
    assert mdp.networks["go"].cpds["speed"] is mdp.networks["wait"].cpds["speed"]  # one shared object


def test_not_toml(tmp_path):
    p = one(tmp_path, VALID + "\nthis is = = not toml\n")
    assert p.field == "file" and p.expected == "valid TOML" and "line" in p.found


def test_missing_section(tmp_path):
    p = one(tmp_path, VALID.split("[[cpds]]")[0])
    assert p.field == "cpds" and "[[cpds]]" in p.expected


def test_missing_field(tmp_path):
    p = one(tmp_path, VALID.replace('child = "lane"\n', ""))
    assert p.field == "cpds[1].child" and p.found == "none"


def test_unknown_variable_with_near_name(tmp_path):
    p = one(tmp_path, VALID.replace('parents = ["speed"]', 'parents = ["sped"]'))
    assert p.field == "cpds[0].parents" and p.found == "'sped'" and p.hint == "did you mean 'speed'?"


def test_unknown_state_in_initial_with_near_name(tmp_path):
    p = one(tmp_path, VALID + '[[initial]]\nvariable = "speed"\nstate = "slwo"\n[[initial]]\nvariable = "lane"\nstate = "mid"\n')
    assert p.field == "initial[0].state" and p.hint == "did you mean 'slow'?"


def test_wrong_table_shape(tmp_path):
    p = one(tmp_path, VALID.replace("[[0.9, 0.1], [0.2, 0.8]]", "[[0.9, 0.1], [0.2, 0.8], [0.5, 0.5]]"))
    assert p.field == "cpds[0].table" and "[2, 2]" in p.expected and "[3, 2]" in p.found


def test_ragged_table(tmp_path):
    p = one(tmp_path, VALID.replace("[[0.9, 0.1], [0.2, 0.8]]", "[[0.9, 0.1], [1.0]]"))
    assert p.field == "cpds[0].table" and "rectangular" in p.expected


def test_row_not_summing_to_one(tmp_path):
    p = one(tmp_path, VALID.replace("[0.2, 0.8]", "[0.2, 0.7]"))
    assert p.field == "cpds[0].table" and "sum to 1" in p.expected and "row [1]" in p.found


def test_row_off_by_less_than_pgmpy_tolerates(tmp_path):
    """pgmpy's check_model accepts column sums off by 0.01; we do not."""
    p = one(tmp_path, VALID.replace("[0.2, 0.8]", "[0.2, 0.795]"))
    assert "0.995" in p.found


def test_negative_entry(tmp_path):
    p = one(tmp_path, VALID.replace("[0.9, 0.1]", "[1.1, -0.1]"))
    assert p.field == "cpds[0].table" and p.expected == "non-negative probabilities" and "-0.1" in p.found


def test_nan_entry(tmp_path):
    p = one(tmp_path, VALID.replace("[0.9, 0.1]", "[nan, 0.1]"))
    assert p.field == "cpds[0].table" and p.expected == "finite probabilities" and "nan" in p.found


def test_cycle_inside_slice_t_plus_one(tmp_path):
    text = VALID.replace('parents = ["speed"]\ntable = [[0.9, 0.1], [0.2, 0.8]]', 'parents = ["lane\'"]\nmechanism = "uniform"')
    found = problems(tmp_path, text)
    assert [p.field for p in found] == ["action 'go': arcs", "action 'wait': arcs"]
    assert all(p.found in ("the cycle speed' -> lane' -> speed'", "the cycle lane' -> speed' -> lane'") for p in found)


def test_unknown_mechanism_with_near_name(tmp_path):
    p = one(tmp_path, VALID.replace('mechanism = "uniform"', 'mechanism = "unifrom"'))
    assert p.field == "cpds[1].mechanism" and p.hint == "did you mean 'uniform'?"


def test_unknown_mechanism_argument(tmp_path):
    p = one(tmp_path, VALID.replace('mechanism = "uniform"', 'mechanism = "categorical"\nargs = { prob = [0.2, 0.3, 0.5] }'))
    assert p.field == "cpds[1].args.prob" and p.hint == "did you mean 'probs'?"


def test_unknown_parameter_reference_with_near_name(tmp_path):
    text = VALID.replace('mechanism = "uniform"', 'mechanism = "categorical"\nargs = { probs = [0.2, 0.3, 0.5] }')
    text = text.replace("[[0.9, 0.1], [0.2, 0.8]]", "[[0.9, 0.1], [0.2, 0.8]]")
    text = '[domain]\nmechanisms = ["domains.sysadmin.mechanisms"]\n' + text.replace(
        "table = [[0.9, 0.1], [0.2, 0.8]]", 'mechanism = "sysadmin_running"\nargs = { base = "STAYY", span = 0.0, restart = 0.1 }'
    )
    p = one(tmp_path, text)
    assert p.field == "cpds[0].args.base" and p.expected == "a number or the name of a parameter" and p.hint == "did you mean 'STAY'?"


def test_unknown_parameter_override(tmp_path):
    path = tmp_path / "domain.toml"
    path.write_text(VALID)
    with pytest.raises(fmdp.DomainError) as err:
        fmdp.load(path, STAAY=0.5)
    assert err.value.problem.hint == "did you mean 'STAY'?"
    with pytest.raises(fmdp.DomainError, match="a number like the declared 0.9"):
        fmdp.load(path, STAY="high")


def test_action_lacking_a_cpd(tmp_path):
    p = one(tmp_path, VALID.replace('parents = ["lane", "speed\'"]', 'parents = ["lane", "speed\'"]\nactions = ["go"]'))
    assert "under action 'wait'" in p.expected and "['lane']" in p.found


def test_two_cpds_for_one_action_and_child(tmp_path):
    p = one(tmp_path, VALID + '\n[[cpds]]\nchild = "lane"\nactions = ["wait"]\nmechanism = "uniform"\n')
    assert p.field == "cpds[2]" and "one CPD for 'lane' under action 'wait'" in p.expected and "cpds[1]" in p.found


@pytest.mark.parametrize("section,entry", [("variables", 'name = "speed"\nstates = ["a"]'), ("actions", 'name = "go"')])
def test_duplicate_names(tmp_path, section, entry):
    found = problems(tmp_path, VALID + f"\n[[{section}]]\n{entry}\n")
    assert any("twice" in p.found or "again" in p.found for p in found), [str(p) for p in found]


def test_duplicate_state_names(tmp_path):
    p = one(tmp_path, VALID.replace('["left", "mid", "right"]', '["left", "mid", "left"]'))
    assert p.field.startswith("variables[1]") and "'left' twice" in p.found


def test_unknown_section_with_near_name(tmp_path):
    p = one(tmp_path, VALID + "\n[[rewards]]\nvalue = 1\n")
    assert p.field == "rewards" and p.hint == "did you mean 'reward'?"


def test_auxiliary_node_must_be_deterministic(tmp_path):
    text = VALID.replace('mechanism = "uniform"', 'mechanism = "copy"\nargs = { of = "lane" }').replace(
        'parents = ["lane", "speed\'"]', 'parents = ["lane", "fast"]'
    )
    text += '\n[[auxiliary]]\nname = "fast"\nstates = ["no", "yes"]\n\n[[cpds]]\nchild = "fast"\nparents = ["speed\'"]\ntable = [[0.5, 0.5], [0.0, 1.0]]\n'
    p = one(tmp_path, text)
    assert "deterministic" in p.expected and p.field == "cpds[2].table"


def test_several_problems_are_reported_together(tmp_path):
    text = VALID.replace('parents = ["speed"]', 'parents = ["sped"]').replace('mechanism = "uniform"', 'mechanism = "unifrom"')
    assert {p.field for p in problems(tmp_path, text)} == {"cpds[0].parents", "cpds[1].mechanism"}


def test_cli_check_prints_one_line_per_problem_and_exits_2(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(
        VALID.replace('parents = ["speed"]', 'parents = ["sped"]')
        .replace("[0.2, 0.8]", "[0.2, 0.7]")
        .replace('mechanism = "uniform"', 'mechanism = "unifrom"')
    )
    run = subprocess.run([sys.executable, "-m", "fmdp.cli.main", "check", str(path)], capture_output=True, text=True)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 2 and all(line.startswith(f"{path}: cpds[") for line in lines), run.stderr
    assert "Traceback" not in run.stderr and run.stdout == ""


def _special(tmp_path, kind, suffix):
    """A file that is not a plain small UTF-8 declaration: each must get one line through `fmdp check`."""
    import os

    path = tmp_path / f"bad{suffix}"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "directory":
        path.mkdir()
    elif kind == "not utf-8":
        path.write_bytes(VALID.encode()[:40] + b"\xff\xfe\x80" + VALID.encode()[40:])
    elif kind == "4301-digit integer":
        path.write_text(VALID.replace("STAY = 0.9", "STAY = " + "9" * 4301))
    elif kind == "50 MB number":
        path.write_text(VALID.replace("STAY = 0.9", "STAY = 0." + "1" * 50_000_000))
    elif kind == "deep nesting":
        path.write_text(
            VALID + "\nx = " + "[" * 5000 + "]" * 5000 + "\n"
            if suffix == ".toml"
            else "(variables (a true false))\nreward " + "[+ " * 5000 + "(1.0)" + "]" * 5000
        )
    return path


@pytest.mark.parametrize("suffix", [".toml", ".spudd"])
@pytest.mark.parametrize("kind", ["fifo", "directory", "not utf-8", "4301-digit integer", "50 MB number", "deep nesting"])
def test_special_and_huge_files_get_one_line_fast(tmp_path, kind, suffix):
    path = _special(tmp_path, kind, suffix)
    run = run_fmdp("check", str(path), timeout=20)
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and "Traceback" not in run.stderr and len(lines) == 1 and lines[0].startswith(str(path)), run.stderr


@pytest.mark.parametrize(
    "edit, field, expected",
    [
        (("STAY = 0.9", "STAY = nan"), "parameters.STAY", "a finite number"),
        (("STAY = 0.9", "STAY = inf"), "parameters.STAY", "a finite number"),
        (("[[variables]]", "[domain]\ndiscount = 1.5\nhorizon = 0.5\n\n[[variables]]"), "domain.discount", "a number in [0, 1]"),
        (("[[variables]]", "[domain]\nhorizon = -3\n\n[[variables]]"), "domain.horizon", "a positive integer"),
        (("[[variables]]", "[index]\ni = { from = 1, to = 100000000 }\n\n[[variables]]"), "index.i", "at most 100,000 values"),
        (('states = ["slow", "fast"]', "states = { count = 100000000 }"), "variables[0].states.count", "at most 1,048,576 states"),
        (('name = "speed"', 'foreach = 3\nname = "speed"'), "variables[0].foreach", "an index name or a list of index names"),
    ],
)
def test_numbers_and_sizes_are_checked_before_any_work(tmp_path, edit, field, expected):
    text = VALID.replace(*edit, 1)
    assert text != VALID
    path = tmp_path / "domain.toml"
    path.write_text(text)
    with pytest.raises(fmdp.DomainError) as err:
        fmdp.load(path)
    assert any(p.field == field and expected in p.expected for p in err.value.problems), str(err.value)


def test_initial_nan_is_refused(tmp_path):
    text = (
        VALID
        + '\n[[initial]]\nvariable = "speed"\ndistribution = { slow = nan, fast = 1.0 }\n[[initial]]\nvariable = "lane"\nstate = "mid"\n'
    )
    path = tmp_path / "domain.toml"
    path.write_text(text)
    with pytest.raises(fmdp.DomainError, match="initial"):
        fmdp.load(path)


def test_a_foreach_holding_a_list_is_one_located_line(tmp_path):
    """Found by the full fuzz: ``foreach = [["i"]]`` crashed the loader (an unhashable name)."""
    path = tmp_path / "family.toml"
    path.write_text(VALID + '\n[index]\ni = { from = 1, to = 2 }\n[[reward]]\nforeach = [["i"]]\nscope = []\nvalue = 1.0\n')
    with pytest.raises(fmdp.DomainError) as err:
        fmdp.load(path)
    assert [str(p) for p in err.value.problems] == [f"{path}: reward[0].foreach: expected an index declared in [index] (i), found ['i']"]
