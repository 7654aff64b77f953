"""docs/tutorial.md, run as written: its files, its shell commands and its Python session.

The page is executed top to bottom in an empty folder. A ``toml`` block whose first line is
``# file: NAME`` is written to NAME (``# append to: NAME`` appends to it); a ``console`` block is
shell commands (``$ ...``) each followed by its expected output (stdout and stderr together);
the ``pycon`` blocks are one doctest session. Outputs are compared as doctest does, with ``...``
matching anything (used for timings only).
"""

from __future__ import annotations

import doctest
import os
import re
import subprocess
import sys
from pathlib import Path

TUTORIAL = Path(__file__).resolve().parents[1] / "docs" / "tutorial.md"
FENCE = re.compile(r"^```(\w+)\n(.*?)^```$", re.M | re.S)
CHECKER = doctest.OutputChecker()
FLAGS = doctest.ELLIPSIS


def blocks() -> list[tuple[str, str]]:
    return [(m.group(1), m.group(2)) for m in FENCE.finditer(TUTORIAL.read_text(encoding="utf-8"))]


def write_file(block: str, folder: Path) -> None:
    first, _, rest = block.partition("\n")
    if first.startswith("# file: "):
        (folder / first.removeprefix("# file: ")).write_text(block, encoding="utf-8")
    elif first.startswith("# append to: "):
        with open(folder / first.removeprefix("# append to: "), "a", encoding="utf-8") as f:
            f.write(rest)
    else:
        raise AssertionError(f"a toml block of the tutorial names no file: {first!r}")


def commands(block: str) -> list[tuple[str, str]]:
    """(command, expected output) pairs of a console block."""
    out: list[tuple[str, list[str]]] = []
    for line in block.splitlines():
        if line.startswith("$ "):
            out.append((line[2:], []))
        else:
            out[-1][1].append(line)
    return [(cmd, "\n".join(lines) + "\n" if lines else "") for cmd, lines in out]


def run_console(block: str, folder: Path) -> list[str]:
    failures = []
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    status = 0
    for command, expected in commands(block):
        command = command.replace("$?", str(status))  # `echo $?` reports the previous command's status
        done = subprocess.run(["bash", "-c", command + " 2>&1"], cwd=folder, env=env, capture_output=True, text=True, timeout=300)
        status = done.returncode
        if not CHECKER.check_output(expected, done.stdout, FLAGS):
            failures.append(f"$ {command}\nexpected:\n{expected}got:\n{done.stdout}")
    return failures


def test_the_tutorial_runs_as_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    globs: dict = {}
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    failures: list[str] = []
    for k, (kind, block) in enumerate(blocks()):
        if kind == "toml":
            write_file(block, tmp_path)
        elif kind == "console":
            failures += run_console(block, tmp_path)
        elif kind == "pycon":  # one session: the blocks share their names, in page order
            test = doctest.DocTestParser().get_doctest(block, globs, f"docs/tutorial.md block {k}", str(TUTORIAL), 0)
            runner.run(test, out=failures.append, clear_globs=False)
            globs = test.globs  # a DocTest works on a copy of the names it is given
    assert not failures, "\n\n".join(failures)
    assert runner.tries >= 20  # the session really ran (every example counts)
