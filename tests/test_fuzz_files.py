"""Seeded mutation fuzzing of domain files: a mutant loads a valid model or is refused in located lines.

Mutants of the project's own TOML domains, of SPUDD files (the test data and the IPPC/classic
files shipped beside the project) and of the toy RDDL problem go through :func:`fmdp.load`.  Each must either give a model
that passes an independent validity check (every CPD row a distribution, finite rewards, an
initial distribution, a discount in [0, 1], a whole horizon) or raise :class:`fmdp.DomainError`
whose every line names the mutant file — never another exception, never more than a few seconds.
"""

from __future__ import annotations

import re
import shutil
import signal
from collections import Counter
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

import domains
import fmdp

from helpers import ROOT, SPUDD_DATA

TOML_FILES = [
    "sysadmin/domain.toml",
    "coffee_robot/domain.toml",
    "pursuit/domain.toml",
    "pursuit/option.toml",
    "deictic_game/domain.toml",
    "deictic_game/option.toml",
]
SPUDD_FILES = [
    ROOT / "tests/data/tiny_rddl.spudd",
    ROOT / "tests/data/tiny_classic.dat",
    SPUDD_DATA / "classic/coffee.dat",
    SPUDD_DATA / "ippc2011/navigation_inst_mdp__1.spudd",
]
HANG_SECONDS = 10
NUMBER = re.compile(r"(?<![\w.\"'])-?\d+(\.\d+)?([eE][-+]?\d+)?(?![\w.])")
STRING = re.compile(r'"[^"\n]*"')
VALUES = [
    "nan",
    "inf",
    "-1",
    "1.5",
    "0",
    "100000000",
    "true",
    '"x"',
    '""',
    "[]",
    "{}",
    "[1, 2]",
    '["a", "b"]',
    "{ a = 1 }",
    "[[0.5, 0.5], [0.5, 0.5]]",
    '{ foreach = "i" }',
    "3",
    '"../../x.npy"',
    '"/dev/zero"',
    '"n"',
    "[[1]]",
    "-0.0",
    "1e308",
]
REPLACEMENTS = [
    "nan",
    "inf",
    "-inf",
    "-1",
    "1.5",
    "0",
    "2",
    "1e999",
    "1" * 5000,
    "100000000",
    "0.5",
    "true",
    '"x"',
    "[]",
    "{}",
    "-0.0",
    "3.7",
]


class Hang(Exception):
    pass


def _alarm(signum, frame):
    raise Hang()


def mutate(text: str, rng: np.random.Generator) -> str | bytes:
    """One random mutation of a declaration's text (or raw bytes for an encoding mutant)."""
    kind = rng.integers(10)
    lines = text.split("\n")
    if kind == 9:  # give a random `key = value` line another value of any type
        spots = [k for k, line in enumerate(lines) if re.match(r"\s*\w+\s*=", line)]
        if spots:
            k = spots[rng.integers(len(spots))]
            key = lines[k].split("=", 1)[0]
            lines[k] = key + "= " + VALUES[rng.integers(len(VALUES))]
            return "\n".join(lines)
    if kind == 0 or kind == 1:  # replace a number
        spots = list(NUMBER.finditer(text))
        if spots:
            m = spots[rng.integers(len(spots))]
            return text[: m.start()] + REPLACEMENTS[rng.integers(len(REPLACEMENTS))] + text[m.end() :]
    if kind == 2:  # replace a string by another of the file, an empty one or a path outside
        spots = list(STRING.finditer(text))
        if spots:
            m = spots[rng.integers(len(spots))]
            other = (
                spots[rng.integers(len(spots))].group()
                if rng.random() < 0.6
                else rng.choice(['""', '"../x.npy"', '"/etc/passwd"', '"payload"', '"{i+9}"'])
            )
            return text[: m.start()] + other + text[m.end() :]
    if kind == 3:  # delete a line
        del lines[rng.integers(len(lines))]
        return "\n".join(lines)
    if kind == 4:  # duplicate a line
        k = rng.integers(len(lines))
        lines.insert(k, lines[k])
        return "\n".join(lines)
    if kind == 5:  # truncate
        return text[: rng.integers(len(text))]
    if kind == 6:  # bytes that are not UTF-8
        k = rng.integers(len(text))
        return text[:k].encode() + bytes(rng.integers(128, 256, 3).tolist()) + text[k:].encode()
    if kind == 7:  # swap two lines
        a, b = rng.integers(len(lines), size=2)
        lines[a], lines[b] = lines[b], lines[a]
        return "\n".join(lines)
    depth = int(rng.choice([50, 300, 3000]))  # deep nesting
    k = rng.integers(len(text))
    return text[:k] + "(" * depth + ")" * depth + text[k:] if rng.random() < 0.5 else text + "\nx = " + "[" * depth + "]" * depth + "\n"


def check_model(mdp: fmdp.StructuredMDP) -> None:
    """Independent validity of a loaded model (not the constructors' own checks re-read)."""
    assert set(mdp.networks) == set(mdp.actions)
    for network in mdp.networks.values():
        for cpd in network.cpds.values():
            t = np.asarray(cpd.table)
            assert np.isfinite(t).all() and (t >= 0).all(), cpd.origin
            assert np.allclose(t.sum(axis=-1), 1.0, atol=1e-6), cpd.origin
    for term in mdp.rewards:
        assert np.isfinite(term.table).all()
    total = 1.0
    for factor in mdp.initial:
        assert np.isfinite(factor.table).all() and (factor.table >= 0).all()
        total *= factor.table.sum()
    assert abs(total - 1.0) < 1e-6
    assert 0.0 <= mdp.discount <= 1.0
    assert mdp.horizon is None or (isinstance(mdp.horizon, int) and mdp.horizon >= 1)


@contextmanager
def within(seconds: int, what: str):
    """Fail the test if the block takes longer than ``seconds`` (SIGALRM; the main thread only)."""
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(seconds)
    try:
        yield
    except Hang:
        pytest.fail(f"{what}: no verdict after {seconds} s")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def outcome(path: Path) -> str:
    """'loaded' or 'refused' for one mutant; any other behaviour fails the test."""
    try:
        with within(HANG_SECONDS, str(path)):
            mdp = fmdp.load(path)
    except fmdp.DomainError as exc:
        lines = str(exc).splitlines()
        assert lines and all(line.startswith(str(path)) for line in lines), f"unlocated error for {path}: {exc}"
        return "refused"
    check_model(mdp)
    return "loaded"


def _write(path: Path, mutant: str | bytes) -> None:
    path.write_bytes(mutant if isinstance(mutant, bytes) else mutant.encode())


def toml_mutants(tmp_path: Path, name: str, count: int, seed: int) -> Counter:
    """Verdicts on ``count`` mutants of one domain file, in a copy of its folder (so option files and tables resolve)."""
    source = domains.HERE / name
    folder = tmp_path / source.parent.name
    shutil.copytree(source.parent, folder, ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    rng = np.random.default_rng(seed)
    text = source.read_text()
    counts = Counter()
    for k in range(count):
        target = folder / f"mutant{k}.toml" if "option" not in name else folder / "option.toml"
        _write(target, mutate(text, rng))
        counts[outcome(target)] += 1
    return counts


def spudd_mutants(tmp_path: Path, source: Path, count: int, seed: int) -> Counter:
    rng = np.random.default_rng(seed)
    text = source.read_text()
    counts = Counter()
    for k in range(count):
        target = tmp_path / f"mutant{k}{source.suffix}"
        _write(target, mutate(text, rng))
        counts[outcome(target)] += 1
    return counts


@pytest.mark.parametrize("name", TOML_FILES)
def test_toml_mutants(tmp_path, name):
    counts = toml_mutants(tmp_path, name, 25 if "deictic" in name else 40, seed=TOML_FILES.index(name))
    assert counts["refused"] > 0, counts


@pytest.mark.parametrize("source", SPUDD_FILES, ids=lambda p: p.name)
def test_spudd_mutants(tmp_path, source):
    counts = spudd_mutants(tmp_path, source, 40, seed=SPUDD_FILES.index(source) + 100)
    assert counts["refused"] > 0, counts


# The full fuzz: five times the mutants, from other seeds (the quick suite runs the sample above).
@pytest.mark.slow
@pytest.mark.parametrize("name", TOML_FILES)
def test_toml_mutants_in_full(tmp_path, name):
    counts = toml_mutants(tmp_path, name, 125 if "deictic" in name else 200, seed=1000 + TOML_FILES.index(name))
    assert counts["refused"] > 0, counts


@pytest.mark.slow
@pytest.mark.parametrize("source", SPUDD_FILES, ids=lambda p: p.name)
def test_spudd_mutants_in_full(tmp_path, source):
    counts = spudd_mutants(tmp_path, source, 200, seed=1100 + SPUDD_FILES.index(source))
    assert counts["refused"] > 0, counts


def test_rddl_mutants(tmp_path):
    """Mutants of the toy RDDL domain and instance, as one .rddl file (read through pyRDDLGym's parser)."""
    data = ROOT / "tests/data/rddl"
    text = (data / "toy_domain.rddl").read_text() + "\n" + (data / "toy_instance.rddl").read_text()
    rng = np.random.default_rng(200)
    counts = Counter()
    for k in range(60):
        target = tmp_path / f"mutant{k}.rddl"
        _write(target, mutate(text, rng))
        counts[outcome(target)] += 1
    assert counts["refused"] > 0 and counts["loaded"] > 0, counts


@pytest.mark.slow
def test_mutants_through_the_command_line(tmp_path):
    """A sample of mutants through `fmdp check`: exit 0 with one ok line, or exit 2 with located lines only."""
    import subprocess
    import sys

    rng = np.random.default_rng(7)
    folder = tmp_path / "pursuit"
    shutil.copytree(domains.HERE / "pursuit", folder, ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    sources = [domains.HERE / "pursuit" / "domain.toml", SPUDD_FILES[0], SPUDD_FILES[2]]
    verdicts = Counter()
    for k in range(24):
        source = sources[k % len(sources)]
        target = (folder if source.suffix == ".toml" else tmp_path) / f"m{k}{source.suffix}"
        _write(target, mutate(source.read_text(), rng))
        run = subprocess.run(
            [sys.executable, "-m", "fmdp", "check", str(target), "--no-pgmpy"], capture_output=True, text=True, timeout=20 + HANG_SECONDS
        )
        lines = run.stderr.strip().splitlines()
        if run.returncode == 0:
            assert "ok" in run.stdout and not lines, run.stderr
        else:
            assert run.returncode == 2 and lines and all(line.startswith(str(target)) for line in lines), run.stderr
        verdicts[run.returncode] += 1
    assert verdicts[2] > 0
