"""The committed Figure 2 reproduction is what its commands write: every summary text under
``docs/figure2`` is what the summary code prints from the summary data beside it, its panels are
there, and the numbers REPRODUCTION.md's readings table quotes are in the summary it names."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from domains.deictic_game.analysis import format_summary
from fmdp.cli.sweep import summary_lines
from helpers import ROOT

FIGURE2 = ROOT / "docs" / "figure2"
SUMMARIES = sorted(FIGURE2.rglob("summary.json"))
PANELS = ("figure2.png", "figure2a.png", "figure2b.png", "figure2c.png")


def test_the_headline_and_its_readings_are_committed():
    assert FIGURE2 / "summary.json" in SUMMARIES and len(SUMMARIES) >= 6


@pytest.mark.parametrize("path", SUMMARIES, ids=lambda p: str(p.parent.relative_to(FIGURE2)) or "headline")
def test_a_committed_summary_is_what_its_data_prints(path):
    summary = json.loads(path.read_text(encoding="utf-8"))
    assert (path.parent / "summary.txt").read_text(encoding="utf-8") == format_summary(summary) + "\n"
    if "sensitivity" not in path.parts:  # a sweep's settings: their summaries only (the sweep draws them together)
        for panel in PANELS:
            assert (path.parent / panel).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", panel


@pytest.mark.parametrize("sweep", ["instruction-prob", "room"])
def test_the_committed_sensitivity_table_is_what_its_data_prints(sweep):
    folder = FIGURE2 / "sensitivity" / sweep
    lines = summary_lines(*_read_summary_csv(folder / "summary.csv"))
    assert (folder / "summary.txt").read_text(encoding="utf-8") == "\n".join(lines)
    assert (folder / "summary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _read_summary_csv(path: Path):
    import csv

    from inference.run_statistics import Estimate

    with open(path, encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f))
    measures = list(dict.fromkeys(c[: -len(" mean")] for c in rows[0] if c.endswith(" mean")))
    keys = [c for c in rows[0] if not any(c.startswith(m + " ") for m in measures)]
    number = lambda text: float(text) if text else float("nan")
    points = [tuple((k, row[k]) for k in keys) for row in rows]
    estimates = [
        {m: Estimate(number(row[f"{m} mean"]), number(row[f"{m} low"]), number(row[f"{m} high"]), 0) for m in measures} for row in rows
    ]
    return points, estimates


def test_the_readings_table_quotes_the_summaries_it_names():
    """Each row of REPRODUCTION.md's readings table names its summary; every figure with an
    interval in the row is printed, as written, in that summary."""
    text = (ROOT / "REPRODUCTION.md").read_text(encoding="utf-8")
    rows = [line for line in text.splitlines() if line.startswith("|") and "docs/figure2" in line and "summary.txt" in line]
    assert len(rows) >= 6
    for row in rows:
        target = re.search(r"\((docs/figure2[^)]*summary\.txt)\)", row).group(1)
        summary = (ROOT / target).read_text(encoding="utf-8")
        figures = re.findall(r"-?\d+\.\d+ \[-?\d+\.\d+, -?\d+\.\d+\]", row)
        assert figures, row
        for figure in figures:
            assert figure in summary, f"{figure} (REPRODUCTION.md) is not in {target}"


@pytest.mark.parametrize("folder", ["kinds", "teacher"])
def test_the_committed_instruction_summaries_are_what_their_data_prints(folder):
    from domains.deictic_game.instruction_kinds import format_summary as instructions_summary

    path = ROOT / "docs" / "instructions" / folder
    summary = json.loads((path / "summary.json").read_text(encoding="utf-8"))
    assert (path / "summary.txt").read_text(encoding="utf-8") == instructions_summary(summary) + "\n"
    assert (path / "instructions.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


FIGURE = re.compile(r"-?\d+\.\d+ \[-?\d+\.\d+, -?\d+\.\d+\]")


def _printed_figures() -> str:
    """Every committed summary text (Figure 2's readings and sweeps, the instruction experiments,
    ``fmdp learn``'s pursuit runs, and the summary of commit 57a8b9f kept under docs/figure2/history
    with its command)."""
    docs = ROOT / "docs"
    paths = [
        *(docs / "figure2").rglob("summary.txt"),
        *(docs / "instructions").rglob("summary.txt"),
        *(docs / "learn").rglob("summary.txt"),
        *(docs / "figure2" / "history").glob("*.txt"),
    ]
    return "\n".join(p.read_text(encoding="utf-8") for p in paths)


@pytest.mark.parametrize("page", ["REPRODUCTION.md", "README.md", "docs/agents.md"])
def test_every_interval_a_page_quotes_is_printed_by_a_committed_summary(page):
    """A figure with its interval ("0.38 [0.24, 0.52]") on a page is one a command printed:
    it is in a committed summary text (minus signs written as − count as -)."""
    printed = _printed_figures()
    text = (ROOT / page).read_text(encoding="utf-8").replace("−", "-")
    missing = [f for f in dict.fromkeys(FIGURE.findall(text)) if f not in printed]
    assert not missing, f"{page} quotes figures no committed summary prints: {missing}"
