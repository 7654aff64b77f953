"""A clean clone tests itself: the data the suite reads is inside the repository.

The repository is copied into a fresh temporary folder with nothing beside it, and a test that
reads the vendored SPUDD files runs there: were any path to reach out of the repository (a
folder beside the clone), the copy would fail while the original passes.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path
from helpers import ROOT

NOT_COPIED = shutil.ignore_patterns(".venv", ".git", "__pycache__", ".pytest_cache", ".hypothesis", "*.egg-info", "results", "out")


def test_a_copy_with_nothing_beside_it_runs_a_spudd_test(tmp_path):
    lonely = tmp_path / "alone" / "fmdp"
    shutil.copytree(ROOT, lonely, ignore=NOT_COPIED)
    assert sorted(p.name for p in lonely.parent.iterdir()) == ["fmdp"]
    env = {k: v for k, v in os.environ.items() if k not in ("FMDP_SPUDD_DATA", "PYTHONPATH")}
    where = subprocess.run(
        [sys.executable, "-c", "import fmdp, helpers; print(fmdp.__file__); print(helpers.SPUDD_DATA)"],
        cwd=lonely,
        env={**env, "PYTHONPATH": str(lonely / "tests")},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert where.returncode == 0, where.stderr
    assert all(Path(line).is_relative_to(lonely) for line in where.stdout.split()), where.stdout  # the copy's code and data
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-p",
            "no:cacheprovider",
            "tests/test_spudd.py::test_coffee_dat_is_the_toml_coffee_robot",
            "tests/test_spudd.py::test_every_vendored_file_parses_with_normalised_cpts",
        ],
        cwd=lonely,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert "11 passed" in run.stdout, run.stdout[-500:]


def test_the_vendored_files_are_the_recorded_copies():
    import hashlib

    folder = ROOT / "tests" / "data" / "spudd"
    recorded = dict(reversed(line.split(maxsplit=1)) for line in (folder / "SHA256SUMS").read_text().splitlines())
    assert len(recorded) == 10 and (folder / "README.md").exists()
    for name, digest in recorded.items():
        assert hashlib.sha256((folder / name).read_bytes()).hexdigest() == digest, name
