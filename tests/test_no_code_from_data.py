"""No code from data: a domain file never decides which Python runs, nor reads outside its folder.

Each test runs ``fmdp`` or a fresh interpreter in a subprocess, in the folder of the file, so that
the working directory and the file's folder are both on the table for an import to find.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import domains
from helpers import run_fmdp, run_python

GAME = domains.HERE / "deictic_game"

SMALL = """
[domain]
name = "small"
mechanisms = MECHANISMS

[[variables]]
name = "x"
states = ["a", "b"]

[[actions]]
name = "go"

[[cpds]]
child = "x"
parents = ["x"]
CPD
"""


def _fresh_load(path: Path, cwd: Path) -> subprocess.CompletedProcess:
    code = (
        f"import fmdp\ntry:\n    fmdp.load({str(path)!r}); print('loaded')\nexcept fmdp.DomainError as e:\n    print('refused'); print(e)\n"
    )
    return run_python(code, cwd=cwd, timeout=120)


def _write(folder: Path, mechanisms: str = "[]", cpd: str = 'mechanism = "copy"') -> Path:
    path = folder / "small.toml"
    path.write_text(SMALL.replace("MECHANISMS", mechanisms).replace("CPD", cpd))
    return path


@pytest.fixture
def payload(tmp_path: Path) -> Path:
    """A module beside the file and in the working directory that leaves a mark when imported."""
    marker = tmp_path / "RAN"
    (tmp_path / "payload.py").write_text(f"open({str(marker)!r}, 'w').write('ran')\nprint('PAYLOAD RAN')\n")
    return marker


def test_a_payload_named_by_the_file_never_runs(tmp_path, payload):
    path = _write(tmp_path, '["payload"]')
    for run in (run_fmdp("check", path.name, cwd=tmp_path), _fresh_load(path, tmp_path)):
        assert not payload.exists(), run.stdout + run.stderr
        assert "PAYLOAD" not in run.stdout + run.stderr
    check = run_fmdp("check", path.name, cwd=tmp_path)
    assert check.returncode == 2
    lines = check.stderr.strip().splitlines()
    assert len(lines) == 1 and "small.toml" in lines[0] and "domain.mechanisms[0]" in lines[0] and "'payload'" in lines[0]


def test_an_installed_module_with_side_effects_is_not_imported(tmp_path):
    path = _write(tmp_path, '["this"]')  # `import this` prints the Zen of Python
    run = run_fmdp("check", path.name, cwd=tmp_path)
    assert run.returncode == 2 and "Beautiful is better" not in run.stdout + run.stderr


def test_the_caller_may_allow_a_module(tmp_path, payload):
    """The caller's own authority (``--mechanisms``) is the one way to run a module's code."""
    (tmp_path / "noisy.py").write_text(
        "import numpy as np, fmdp\n@fmdp.mechanism('flip_test')\ndef flip(child, parents):\n    return np.array([[0.0, 1.0], [1.0, 0.0]])\n"
    )
    path = _write(tmp_path, '["noisy"]', 'mechanism = "flip_test"')
    assert run_fmdp("check", path.name, cwd=tmp_path).returncode == 2
    run = run_fmdp("--mechanisms", "noisy", "check", path.name, "--no-pgmpy", cwd=tmp_path)
    assert run.returncode == 0 and "ok" in run.stdout, run.stderr
    missing = run_fmdp("--mechanisms", "no_such_module_x", "check", path.name, cwd=tmp_path)
    assert missing.returncode == 2 and len(missing.stderr.strip().splitlines()) == 1 and "--mechanisms" in missing.stderr


@pytest.mark.parametrize("entry", ['[""]', "[1]", '[".x"]', '"a b"', "3"])
def test_malformed_provider_names_are_located(tmp_path, entry):
    path = _write(tmp_path, entry)
    run = run_fmdp("check", path.name, cwd=tmp_path)
    assert run.returncode == 2, run.stdout
    assert "Traceback" not in run.stderr and "domain.mechanisms" in run.stderr and len(run.stderr.strip().splitlines()) == 1


def test_check_gives_the_verdict_of_a_fresh_load(tmp_path):
    """Delete the game option MDP's `mechanisms` line: check (which loads every plugin) must refuse it too."""
    folder = tmp_path / "game"
    shutil.copytree(GAME, folder, ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    option = folder / "option.toml"
    option.write_text("\n".join(line for line in option.read_text().splitlines() if not line.startswith("mechanisms")))
    check = run_fmdp("check", str(option), cwd=tmp_path)
    fresh = _fresh_load(option, tmp_path)
    assert check.returncode == 2 and fresh.stdout.startswith("refused"), (check.stdout, fresh.stdout)
    assert "list it in domain.mechanisms" in check.stderr
    intact = run_fmdp("check", str(GAME / "option.toml"), "--no-pgmpy", cwd=tmp_path)
    assert intact.returncode == 0 and _fresh_load(GAME / "option.toml", tmp_path).stdout.startswith("loaded")


def test_check_accepts_a_registered_name(tmp_path):
    run = run_fmdp("check", "sysadmin", "--param", "n=3", "--no-pgmpy", cwd=tmp_path)
    assert run.returncode == 0 and "ok" in run.stdout


@pytest.mark.parametrize("where", ["absolute", "parent", "fifo", "missing", "complex", "strings", "bools"])
def test_table_files_stay_inside_the_folder_and_hold_real_numbers(tmp_path, where):
    folder = tmp_path / "domain"
    folder.mkdir()
    table = np.array([[0.9, 0.1], [0.2, 0.8]])
    outside = tmp_path / "secret.npy"
    np.save(outside, table)
    name = {"absolute": str(outside), "parent": "../secret.npy", "fifo": "pipe.npy", "missing": "none.npy"}.get(where, "t.npy")
    if where == "fifo":
        import os

        os.mkfifo(folder / "pipe.npy")
    if where in ("complex", "strings", "bools"):
        np.save(
            folder / "t.npy", {"complex": table.astype(complex), "strings": np.array([["a", "b"], ["c", "d"]]), "bools": table > 0.5}[where]
        )
    path = _write(folder, "[]", f"table_file = {name!r}")
    run = run_fmdp("check", str(path), cwd=tmp_path)
    assert run.returncode == 2, run.stdout
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "cpds[0].table_file" in lines[0] and "Traceback" not in run.stderr


def test_a_table_file_inside_the_folder_loads(tmp_path):
    np.save(tmp_path / "t.npy", np.array([[0.9, 0.1], [0.2, 0.8]]))
    (tmp_path / "sub").mkdir()
    np.save(tmp_path / "sub" / "u.npy", np.array([[0.5, 0.5], [0.2, 0.8]]))
    for name in ("t.npy", "sub/u.npy", "sub/../t.npy"):
        run = run_fmdp("check", str(_write(tmp_path, "[]", f"table_file = {name!r}")), "--no-pgmpy", cwd=tmp_path)
        assert run.returncode == 0, run.stderr


@pytest.mark.parametrize("option", ["../elsewhere/option.toml", "/tmp/option.toml"])
def test_an_option_file_stays_inside_the_folder(tmp_path, option):
    folder = tmp_path / "game"
    shutil.copytree(GAME, folder, ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    (tmp_path / "elsewhere").mkdir()
    shutil.copy(GAME / "option.toml", tmp_path / "elsewhere" / "option.toml")
    world = folder / "domain.toml"
    text = world.read_text()
    assert 'option = "option.toml"' in text
    world.write_text(text.replace('option = "option.toml"', f"option = {option!r}", 1))
    run = run_fmdp("check", str(world), "--no-pgmpy", cwd=tmp_path)
    assert run.returncode == 2 and "inside this file's folder" in run.stderr and len(run.stderr.strip().splitlines()) == 1, run.stderr
