"""Seeded RDDL-aware mutations of rddlrepository problems: each mutant is refused in one located line
(the file and the line), or it loads a model that pyRDDLGym's own simulator agrees with on sampled
steps (every reward equal, every sampled next state possible under fmdp's exact probabilities).

The mutations are the mistakes RDDL files are made with: a value of the wrong type in ``init-state``,
``non-fluents`` or a pvariable's ``default``; horizons, discounts and ``max-nondef-actions`` out of
range; a missing instance field; a deleted brace or semicolon; a reward that is not finite; and, for
the generic case, a random line deleted or duplicated.
"""

from __future__ import annotations

import re
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

import fmdp
from fmdp.formats.rddl import import_rddl

from test_fuzz_files import within
from test_rddl import _observed_probability, _walk

PROBLEMS = ["SysAdmin_MDP_ippc2011", "GameOfLife_MDP_ippc2011", "Navigation_MDP_ippc2011", "AcademicAdvising_MDP_ippc2014"]
VALUES = ["3", "2.5", "-1", "0", "1", "true", "false", "@x", "c1", "x11", "1e309", "0.5", "-0.0"]
HORIZONS = ["0", "-1", "2.5", "pos-inf", "1", "7", "true"]
DISCOUNTS = ["2.0", "-0.5", "1.5", "1.0", "0.0", "0.95", "1", "nan"]
FIELDS = [r"\s*horizon\s*=", r"\s*discount\s*=", r"\s*domain\s*=", r"\s*max-nondef-actions\s*=", r"\s*non-fluents\s*="]
REWARDS = ["sqrt[-1.0] + ", "ln[0.0] + ", "(1 / 0) + ", "exp[1000.0] + ", "0.5 * "]
SECONDS = 30


def _repository(name: str) -> tuple[Path, Path]:
    from rddlrepository.core.manager import RDDLRepoManager

    info = RDDLRepoManager(rebuild=False).get_problem(name)
    return Path(info.get_domain()), Path(info.get_instance("1"))


def _entries(text: str, block: str) -> list[re.Match]:
    """The entries ``NAME(args)[ = value];`` of a block (init-state, non-fluents { ... })."""
    opened = re.search(block + r"\s*\{", text)
    if not opened:
        return []
    close = text.find("};", opened.end())
    return list(re.compile(r"([\w\-]+\s*(\([^)]*\))?)(\s*=\s*[^;]+)?;").finditer(text, opened.end(), close))


def mutate(domain: str, instance: str, rng: np.random.Generator) -> tuple[str, str]:
    """One RDDL-aware mutation of a problem's two texts."""
    kind = int(rng.integers(9))
    pick = lambda options: options[int(rng.integers(len(options)))]  # noqa: E731
    if kind <= 1:  # a value of any type for an init-state or non-fluents entry
        spots = _entries(instance, r"\binit-state") + _entries(instance, r"\bnon-fluents")
        if spots:
            m = pick(spots)
            return domain, instance[: m.start()] + f"{m.group(1)} = {pick(VALUES)};" + instance[m.end() :]
    if kind == 2:
        return domain, re.sub(r"horizon\s*=\s*[^;]+;", f"horizon = {pick(HORIZONS)};", instance, count=1)
    if kind == 3:
        return domain, re.sub(r"discount\s*=\s*[^;]+;", f"discount = {pick(DISCOUNTS)};", instance, count=1)
    if kind == 4:  # a missing instance field
        lines = instance.split("\n")
        field = re.compile(pick(FIELDS))
        spots = [k for k, line in enumerate(lines) if field.match(line)]
        if spots:
            del lines[spots[-1]]
            return domain, "\n".join(lines)
    if kind == 5:  # a deleted brace or semicolon, in either file
        which = int(rng.integers(2))
        text = (domain, instance)[which]
        spots = [m.start() for m in re.finditer(r"[{};]", text)]
        k = pick(spots)
        text = text[:k] + text[k + 1 :]
        return (text, instance) if which == 0 else (domain, text)
    if kind == 6:  # a reward that is not finite (or, for the last, still fine)
        return re.sub(r"\breward\s*=\s*", lambda m: m.group(0) + pick(REWARDS), domain, count=1), instance
    if kind == 7:  # a pvariable's default of any type
        spots = list(re.finditer(r"default\s*=\s*[^}\s]+", domain))
        if spots:
            m = pick(spots)
            return domain[: m.start()] + f"default = {pick(VALUES)}" + domain[m.end() :], instance
    which = int(rng.integers(2))  # a line deleted or duplicated
    lines = (domain, instance)[which].split("\n")
    k = int(rng.integers(len(lines)))
    lines[k : k + 1] = [] if rng.random() < 0.5 else [lines[k], lines[k]]
    text = "\n".join(lines)
    return (text, instance) if which == 0 else (domain, text)


def verdict(domain: Path, instance: Path, seed: int) -> str:
    """'refused' (one line, naming a mutant file and a line) or 'loaded' (and agreeing with pyRDDLGym)."""
    try:
        with within(SECONDS, f"{domain},{instance}"), warnings.catch_warnings():
            warnings.simplefilter("error")  # no warning may escape the reader
            mdp, problem, grounding = import_rddl(f"{domain},{instance}")
    except fmdp.DomainError as exc:
        message = str(exc)
        assert "\n" not in message, message
        assert re.match(rf"({re.escape(str(domain))}|{re.escape(str(instance))}): line \d+", message), f"unlocated: {message}"
        return "refused"
    _agrees_with_pyrddlgym(mdp, problem, grounding, seed)
    return "loaded"


def _agrees_with_pyrddlgym(mdp, problem, grounding, seed: int, steps: int = 60) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from pyRDDLGym.core.env import RDDLEnv

        env = RDDLEnv(problem.domain_path, problem.instance_path)
        states, actions, next_states, rewards = _walk(mdp, grounding, env, steps=steps, seed=seed)
    mine = mdp.reward_batch(states, actions, next_states) if mdp.reward_reads_next_state else mdp.reward_batch(states, actions)
    np.testing.assert_allclose(mine, rewards, rtol=0, atol=1e-9)
    assert (_observed_probability(mdp, grounding, next_states, states, actions) > 0).all()
    assert env.horizon == mdp.horizon and env.discount == pytest.approx(mdp.discount)


def rddl_mutants(tmp_path: Path, name: str, count: int, seed: int) -> Counter:
    domain, instance = _repository(name)
    texts = domain.read_text(), instance.read_text()
    rng = np.random.default_rng(seed)
    counts = Counter()
    for k in range(count):
        folder = tmp_path / f"m{k}"
        folder.mkdir()
        d, i = mutate(*texts, rng)
        (folder / "domain.rddl").write_text(d)
        (folder / "instance.rddl").write_text(i)
        counts[verdict(folder / "domain.rddl", folder / "instance.rddl", seed + k)] += 1
    return counts


@pytest.mark.parametrize("name", PROBLEMS)
def test_rddl_repository_mutants(tmp_path, name):
    counts = rddl_mutants(tmp_path, name, 12, seed=300 + PROBLEMS.index(name))
    assert counts["refused"] > 0, counts


@pytest.mark.slow
@pytest.mark.parametrize("name", PROBLEMS)
def test_rddl_repository_mutants_in_full(tmp_path, name):
    counts = rddl_mutants(tmp_path, name, 60, seed=3000 + PROBLEMS.index(name))
    assert counts["refused"] > 0 and counts["loaded"] > 0, counts
