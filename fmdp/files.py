"""Files in and out: declarations read safely, results written atomically.

Both readers (TOML domains and SPUDD) start with :func:`read_text_file`, so that a FIFO, a
directory, a binary file, a gigabyte of text or a number of millions of digits is refused in one
located line before any parsing starts, instead of hanging or raising from deep inside a parser.
Every result file an experiment writes goes through :func:`atomic_path`, so that an interrupted
run leaves the old file or the new one, never half of one.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from fmdp.errors import DomainError

__all__ = ["MAX_FILE_BYTES", "MAX_NUMBER_TEXT", "read_text_file", "atomic_path", "write_atomically"]

MAX_FILE_BYTES = 2**26  # 64 MiB of text: big tables belong in .npy files
MAX_NUMBER_TEXT = 400  # digits in one number: a 50 MB number would take minutes to read
_LONG_NUMBER = re.compile(r"[0-9_]{%d,}" % (MAX_NUMBER_TEXT + 1))


def read_text_file(path: Path, what: str, undecodable: str = "strict") -> str:
    """The UTF-8 text of ``path``, or a DomainError naming the file and what is wrong with it.

    ``undecodable="replace"`` reads bytes that are not UTF-8 as U+FFFD (for a format whose own
    reader decides where they may be: RDDL allows them in comments)."""
    source = str(path)
    try:
        if not path.exists():
            raise DomainError("file", f"a readable {what}", "no such file", source=source)
        if not path.is_file():
            found = "a directory" if path.is_dir() else "a special file (FIFO, device or socket)"
            raise DomainError("file", f"a readable {what} (a regular file)", found, source=source)
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise DomainError(
                "file", f"a {what} of at most {MAX_FILE_BYTES:,} bytes (put big tables in .npy files)", f"{size:,} bytes", source=source
            )
        text = path.read_bytes().decode("utf-8", errors=undecodable)
    except OSError as exc:
        raise DomainError("file", f"a readable {what}", exc.strerror or str(exc), source=source) from None
    except UnicodeDecodeError as exc:
        raise DomainError("file", "UTF-8 text", f"undecodable bytes at byte {exc.start}", source=source) from None
    long_number = _LONG_NUMBER.search(text)
    if long_number:
        line = text.count("\n", 0, long_number.start()) + 1
        raise DomainError(
            f"line {line}", f"numbers of at most {MAX_NUMBER_TEXT} digits", f"a run of {len(long_number.group()):,} digits", source=source
        )
    return text


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; moved onto ``path`` only if the block succeeds."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_atomically(path: str | Path, data: str | bytes) -> Path:
    """Write text or bytes to ``path`` so that a reader sees the old file or the new one."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data.encode() if isinstance(data, str) else data)
    return Path(path)
