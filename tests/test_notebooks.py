"""Every notebook runs top to bottom (nbclient), shows each figure it draws, and prints the right numbers."""

import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
FIGURE = re.compile(r"\bplt\.(subplots|figure)\(")


def test_there_are_notebooks():
    assert [p.name for p in NOTEBOOKS] == [
        "01_declare_a_domain.ipynb",
        "02_weight_posteriors.ipynb",
        "03_likelihood_math.ipynb",
        "04_your_own_domain.ipynb",
        "05_parameter_posteriors.ipynb",
    ]


def executed(path: Path) -> nbformat.NotebookNode:
    book = nbformat.read(path, as_version=4)
    assert all(not cell.get("outputs") for cell in book.cells if cell.cell_type == "code"), "commit notebooks without outputs"
    NotebookClient(book, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}).execute()
    return book


def printed(book: nbformat.NotebookNode) -> str:
    return "".join(
        out.get("text", "") for cell in book.cells if cell.cell_type == "code" for out in cell.outputs if out.output_type == "stream"
    )


def check_01(text: str, book: nbformat.NotebookNode) -> None:
    """fmdp against pgmpy on every next state (the two columns agree and each sums to one), and sampling near exact."""
    rows = [tuple(map(float, m)) for m in re.findall(r"\}\s+(\d\.\d{4})\s+(\d\.\d{4})\s*$", text, re.M)]
    assert len(rows) == 6 and all(a == b for a, b in rows) and abs(sum(a for a, _ in rows) - 1) < 1e-3
    draws = [tuple(map(float, m)) for m in re.findall(r"sampled (\d\.\d{4})\s+exact (\d\.\d{4})", text)]
    assert len(draws) == 6 and max(abs(a - b) for a, b in draws) < 0.02


def check_02(text: str, book: nbformat.NotebookNode) -> None:
    """Domain knowledge identifies both roles (DELAYER=3, RETRIEVER=6) within the 3,000 random steps."""
    found = re.search(r"knowledge identified the delayer and the retriever at updates [\[(](-?\d+), (-?\d+)[\])]", text)
    assert found and all(int(g) >= 0 for g in found.groups()), text[-500:]
    assert "truth [3, 6]" in text


def check_03(text: str, book: nbformat.NotebookNode) -> None:
    """The coffee robot's eq. 2 product by hand: 0.75 (huc') × 0.9 (hrc') × 0.63 (r'), the other factors 1."""
    found = re.search(r"product by hand: ([0-9.e-]+)\s+library: ([0-9.e-]+)", text)
    assert found and float(found.group(1)) == pytest.approx(0.75 * 0.9 * 0.63, abs=1e-12) == float(found.group(2))
    weights = re.findall(r"weights after one update, by hand: \[([^\]]*)\]\s*library:\s*\[([^\]]*)\]", text)
    assert weights and weights[0][0].split() == weights[0][1].split()


def garden_value(book: nbformat.NotebookNode) -> float:
    """V*(s0) of notebook 04's garden, from its TOML tables by plain numpy (no fmdp): P, R, value iteration."""
    import tomllib

    import numpy as np

    source = next(cell.source for cell in book.cells if 'GARDEN = textwrap.dedent("""' in cell.source)
    data = tomllib.loads(source.split('"""')[1])
    weather = np.array(data["cpds"][0]["table"])  # [w, w']
    soil = {entry["actions"][0]: np.array(entry["table"]) for entry in data["cpds"][1:]}  # [soil, w', soil']
    actions = ["water", "wait"]
    # states in declaration order (soil, weather), the last variable fastest
    P = np.zeros((2, 6, 6))
    R = np.zeros((2, 6))
    for a, name in enumerate(actions):
        for s_soil in range(3):
            for s_w in range(2):
                for n_soil in range(3):
                    for n_w in range(2):
                        P[a, 2 * s_soil + s_w, 2 * n_soil + n_w] = weather[s_w, n_w] * soil[name][s_soil, n_w, n_soil]
                R[a, 2 * s_soil : 2 * s_soil + 2] = data["reward"][0]["table"][s_soil] + (
                    data["reward"][1]["value"] if name == "water" else 0.0
                )
    v = np.zeros(6)
    for _ in range(2000):
        v = (R + 0.9 * P @ v).max(axis=0)
    return float(v.mean())


def check_04(text: str, book: nbformat.NotebookNode) -> None:
    """The garden's V*(s0) against plain value iteration on its own tables; the greedy rollout near it."""
    value = float(re.search(r"V\*\(s0\) = (-?[0-9.]+)  \(s0 uniform", text).group(1))
    assert value == pytest.approx(garden_value(book), abs=2e-6)
    assert "P by hand: 0.24  library: 0.24" in text
    mean, se = map(float, re.search(r"greedy: mean discounted return (-?[0-9.]+) \+- ([0-9.]+)", text).groups())
    assert abs(mean - value) < 4 * se
    random = float(re.search(r"random: mean discounted return (-?[0-9.]+)", text).group(1))
    assert random < mean


def check_05(text: str, book: nbformat.NotebookNode) -> None:
    """CHASE and HOLD of the delayer near the world's 0.8 and 0.7; adversary 3 alone scores a high
    CHASE as the delayer; the model-based posterior ends sure of it; the watched retriever moves
    only on the carrying transitions and ends on the truth; a salient prior on the diamond learns faster;
    the compiled model-based reading finds the delayer and its CHASE."""
    for name, truth in (("CHASE", 0.8), ("HOLD", 0.7)):
        mean, sd = map(float, re.search(rf"{name} of the delayer: ([0-9.]+) \+- ([0-9.]+) \(truth {truth}\)", text).groups())
        assert abs(mean - truth) < max(3 * sd, 0.02)
    scores = [float(v) for v in re.search(r"CHASE of each adversary scored as the delayer: ([0-9. ]+)", text).group(1).split()]
    assert len(scores) == 8 and scores[2] > 0.6 and max(scores[:2] + scores[3:]) < 0.2
    assert float(re.search(r"model-based: P\(adversary 3 delays\) = ([0-9.]+)", text).group(1)) > 0.99
    period = {
        name: re.search(
            rf"period, {name}: (\d+) retriever updates \((\d+) carrying transitions of (\d+)\); P\(true retriever\) = ([0-9.]+)", text
        ).groups()
        for name in ("watched", "plain")
    }
    assert period["watched"][0] == period["watched"][1] and int(period["plain"][0]) == int(period["plain"][2])  # updates only in the period
    assert float(period["watched"][3]) > 0.99 and abs(float(period["watched"][3]) - float(period["plain"][3])) < 0.01
    salient = dict(
        re.findall(r"(none|held=yes|has=yes:\+1|both) ([0-9.]+)", text.split("salient features, mean return")[1].splitlines()[0])
    )
    assert float(salient["has=yes:+1"]) > float(salient["none"]) + 0.05 and float(salient["both"]) > float(salient["none"]) + 0.05
    assert float(re.search(r"compiled, CHASE unknown: P\(adversary 3 delays\) = ([0-9.]+)", text).group(1)) > 0.99
    compiled = [float(v) for v in re.search(r"each candidate's CHASE as the delayer \(compiled\): ([0-9. ]+)", text).group(1).split()]
    assert abs(compiled[2] - 0.8) < 0.1 and max(compiled[:2] + compiled[3:]) < 0.2  # the delayer's own CHASE; the others look like walkers


CHECKS = {
    "01_declare_a_domain": check_01,
    "02_weight_posteriors": check_02,
    "03_likelihood_math": check_03,
    "04_your_own_domain": check_04,
    "05_parameter_posteriors": check_05,
}


@pytest.mark.parametrize(
    "path", [pytest.param(p, marks=pytest.mark.slow) if p.stem[:2] in ("02", "04", "05") else p for p in NOTEBOOKS], ids=lambda p: p.stem
)
def test_notebook_executes_shows_its_figures_and_prints_the_right_numbers(path):
    book = executed(path)
    drawn = sum(len(FIGURE.findall(cell.source)) for cell in book.cells if cell.cell_type == "code")
    shown = sum("image/png" in out.get("data", {}) for cell in book.cells if cell.cell_type == "code" for out in cell.outputs)
    assert drawn > 0 and shown == drawn, f"{path.name}: {drawn} figures drawn, {shown} displayed"
    CHECKS[path.stem](printed(book), book)
