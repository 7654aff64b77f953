"""docs/testing-your-domain.md, run as written: its domain file and its pytest file, in an empty folder."""

import re
import subprocess
import sys
from pathlib import Path

PAGE = Path(__file__).resolve().parents[1] / "docs" / "testing-your-domain.md"
FILE_BLOCK = re.compile(r"^```(?:toml|python)\n# file: (\S+)\n(.*?)^```$", re.M | re.S)


def test_the_testing_page_runs_as_written(tmp_path):
    files = {name: f"# file: {name}\n{body}" for name, body in FILE_BLOCK.findall(PAGE.read_text(encoding="utf-8"))}
    assert sorted(files) == ["robot.toml", "test_robot.py"]
    for name, text in files.items():
        (tmp_path / name).write_text(text, encoding="utf-8")
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "test_robot.py"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    assert re.search(r"\b4 passed\b", run.stdout), run.stdout[-500:]
