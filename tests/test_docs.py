"""The project documents itself: its pages link to files that exist and cite nothing outside it."""

import re
from helpers import ROOT

PAGES = [ROOT / "README.md", ROOT / "REPRODUCTION.md", *sorted((ROOT / "docs").glob("*.md"))]
SOURCES = [p for folder in ("fmdp", "inference", "domains", "tests") for p in (ROOT / folder).rglob("*") if p.suffix in (".py", ".toml")]
# a citation of the design card, a path to the folder beside a clone, or a path built to reach it
OUTSIDE = re.compile(r"DESIGN(\.md| §)|\.\./shared|shared/(paper|data)|/ *[\"']shared[\"'] */")
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def test_the_docs_pages_exist():
    names = {p.name for p in PAGES}
    assert {"tutorial.md", "file-format.md", "design.md", "deictic-game.md"} <= names, names


def test_every_relative_link_resolves():
    broken = [
        f"{page.relative_to(ROOT)}: {target}"
        for page in PAGES
        for target in LINK.findall(page.read_text(encoding="utf-8"))
        if "://" not in target and not (page.parent / target).exists()
    ]
    assert broken == []


def test_nothing_cites_a_file_outside_the_repository():
    cited = [
        f"{p.relative_to(ROOT)}: {m.group(0)}"
        for p in [*PAGES, *SOURCES, ROOT / "pyproject.toml", ROOT / ".ci" / "run"]
        for m in OUTSIDE.finditer(p.read_text(encoding="utf-8"))
    ]
    assert cited == []


def test_the_pgmpy_node_names_are_documented():
    design = (ROOT / "docs" / "design.md").read_text(encoding="utf-8")
    assert "lane_t" in design and "lane_tp1" in design and "pgmpy_node" in design


def test_the_file_format_mechanism_example_registers_a_valid_mechanism(tmp_path):
    code = re.search(r"```python\n(.*?)```", (ROOT / "docs" / "file-format.md").read_text(encoding="utf-8"), re.S).group(1)
    exec(code, {})
    import fmdp

    path = tmp_path / "leaky.toml"
    path.write_text(
        '[[variables]]\nname = "b"\nstates = ["empty", "half", "full"]\n[[actions]]\nname = "wait"\n'
        '[[cpds]]\nchild = "b"\nparents = ["b"]\nmechanism = "leak"\nargs = { p = 0.8 }\n'
    )
    mdp = fmdp.load(path)
    assert mdp.probability(next_state={"b": "half"}, state={"b": "full"}, action="wait") == 0.8
    assert mdp.probability(next_state={"b": "empty"}, state={"b": "empty"}, action="wait") == 1.0


def test_every_source_path_the_pages_name_exists():
    named = {
        m
        for page in PAGES
        for m in re.findall(
            r"\b(?:fmdp|inference|domains|tests|notebooks)/[\w/.-]+\.(?:py|toml|md|ipynb)", page.read_text(encoding="utf-8")
        )
    }
    assert named and sorted(p for p in named if not (ROOT / p).exists()) == []
