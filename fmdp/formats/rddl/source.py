"""Where an RDDL problem comes from, and pyRDDLGym's parse of it.

A problem is named by a *spec*: ``rddl:Name/1`` (a problem of rddlrepository and an instance id;
``rddl:Name`` takes instance 1, or the problem's only instance), ``domain.rddl,instance.rddl``
(two files, optionally after ``rddl:``) or one ``.rddl`` file holding both.  :func:`read` returns
the parsed :class:`Problem`: pyRDDLGym's lifted model plus the texts, so that errors can name the
file and line of a CPF, pvariable or keyword.  pyRDDLGym and rddlrepository are the optional
``fmdp[rddl]`` extra; without them a spec is refused in one line saying how to install them.
"""

from __future__ import annotations

import contextlib
import io
import re
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from fmdp.errors import DomainError, did_you_mean
from fmdp.files import read_text_file

__all__ = ["PREFIX", "Problem", "is_rddl_spec", "read", "repository_problems"]

PREFIX = "rddl:"
INSTALL = "pip install 'fmdp[rddl]' (pyRDDLGym and rddlrepository)"


@dataclass(frozen=True, eq=False)
class Problem:
    """A parsed RDDL domain and instance."""

    name: str  # "SysAdmin_MDP_ippc2011/1" or the instance's name
    model: object  # pyRDDLGym's RDDLLiftedModel
    domain_path: str
    instance_path: str | None
    domain_text: str
    instance_text: str

    @property
    def source(self) -> str:
        return self.domain_path if self.instance_path is None else f"{self.domain_path},{self.instance_path}"

    def line_of(self, pattern: str) -> tuple[str, int] | None:
        """(file, line) of the first match of the regex ``pattern``, in the domain file, then the
        instance file (None when not found); comments are not searched."""
        files = [(self.domain_path, self.domain_text)]
        if self.instance_path is not None:
            files.append((self.instance_path, self.instance_text))
        for path, text in files:
            match = re.search(pattern, _without_comments(text))
            if match:
                return path, text.count("\n", 0, match.start()) + 1
        return None

    def where(self, what: str, pattern: str | None) -> tuple[str, str]:
        """(source, field) naming the line of ``pattern`` when found: ``("d.rddl", "line 12 (cpf running')")``."""
        found = self.line_of(pattern) if pattern else None
        if found is None:
            return self.source, what
        return found[0], f"line {found[1]} ({what})"


def _without_comments(text: str) -> str:
    """The text with // comments blanked (same length, so offsets keep their lines)."""
    return re.sub(r"//[^\n]*", lambda m: " " * len(m.group(0)), text)


def is_rddl_spec(target: str | Path) -> bool:
    text = str(target)
    return text.startswith(PREFIX) or any(part.strip().endswith(".rddl") for part in text.split(","))


def _require() -> None:
    from importlib.util import find_spec

    missing = [name for name in ("pyRDDLGym", "rddlrepository") if find_spec(name) is None]
    if missing:
        raise DomainError("rddl", f"pyRDDLGym and rddlrepository installed ({INSTALL})", f"{' and '.join(missing)} missing")


@lru_cache(maxsize=1)
def _manager():
    _require()
    from rddlrepository.core.manager import RDDLRepoManager

    with _quiet():
        return RDDLRepoManager(rebuild=False)


def repository_problems() -> list[str]:
    """Every problem name of rddlrepository."""
    return sorted(_manager().list_problems())


@contextlib.contextmanager
def _quiet():
    """pyRDDLGym and its parser generator print warnings; a loader prints nothing."""
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        warnings.simplefilter("ignore")
        yield


@lru_cache(maxsize=1)
def _parser():
    from ply import yacc
    from pyRDDLGym.core.parser.parser import RDDLParser

    with _quiet():
        parser = RDDLParser()
        parser.build(debug=False, write_tables=False, errorlog=yacc.NullLogger())
    return parser


def _files(spec: str) -> tuple[str, Path, Path | None]:
    """(name, domain file, instance file or None) for a spec."""
    body = spec[len(PREFIX):] if spec.startswith(PREFIX) else spec
    parts = [p.strip() for p in body.split(",")]
    if all(p.endswith(".rddl") for p in parts) and 1 <= len(parts) <= 2:
        domain = Path(parts[0])
        instance = Path(parts[1]) if len(parts) == 2 else None
        return (instance or domain).stem, domain, instance
    if len(parts) != 1:
        raise DomainError("rddl", "rddl:Problem/instance, domain.rddl,instance.rddl or one .rddl file", repr(spec))
    name, _, instance = body.partition("/")
    manager = _manager()
    problems = manager.list_problems()
    if name not in problems:
        raise DomainError("rddl", f"a problem of rddlrepository ({len(problems)}, e.g. SysAdmin_MDP_ippc2011; README, RDDL)", repr(name), did_you_mean(name, problems))
    info = manager.get_problem(name)
    instances = [str(i) for i in info.list_instances()]
    if not instance:
        instance = "1" if "1" in instances else instances[0]
    if instance not in instances:
        raise DomainError(f"rddl {name}", f"an instance of {name} ({', '.join(instances)})", repr(instance))
    return f"{name}/{instance}", Path(info.get_domain()), Path(info.get_instance(instance))


def _read_text(path: Path, what: str) -> str:
    """The file's text; bytes that are not UTF-8 are allowed in // comments only (as pyRDDLGym reads them)."""
    text = read_text_file(path, what, undecodable="replace")
    bad = _without_comments(text).find("\ufffd")
    if bad >= 0:
        line = text.count("\n", 0, bad) + 1
        raise DomainError(f"line {line}", "UTF-8 text (other bytes only inside // comments)", "undecodable bytes", source=str(path))
    return text


def read(spec: str) -> Problem:
    """Parse the problem a spec names (pyRDDLGym's reader, parser and lifted model)."""
    _require()
    name, domain, instance = _files(spec)
    domain_text = _read_text(domain, "RDDL domain file")
    instance_text = _read_text(instance, "RDDL instance file") if instance is not None else domain_text
    from pyRDDLGym.core.compiler.model import RDDLLiftedModel
    from pyRDDLGym.core.parser.reader import RDDLReader

    source = str(domain) if instance is None else f"{domain},{instance}"
    try:
        with _quiet():
            text = RDDLReader(str(domain), str(instance) if instance is not None else None).rddltxt
            ast = _parser().parse(text)
            model = RDDLLiftedModel(ast)
    except Exception as exc:  # pyRDDLGym's own errors: parse errors, undefined objects, ...
        raise _pyrddlgym_error(exc, source, [(domain, domain_text), (instance, instance_text)]) from None
    if instance is not None and not spec.startswith(PREFIX) or instance is None:
        name = getattr(model.ast.instance, "name", None) or name
    return Problem(name, model, str(domain), str(instance) if instance is not None else None, domain_text, instance_text)


_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def _pyrddlgym_error(exc: Exception, source: str, files: list) -> DomainError:
    """pyRDDLGym's error in one line, located in the file and line of the text it points at
    (its own line numbers count the domain and instance joined, comments removed)."""
    text = _ANSI.sub("", str(exc))
    message = " ".join(text.split())[:300] or type(exc).__name__
    marked = re.search(r">>\s*([^\n]{4,})", text)
    if marked:
        words = marked.group(1).split()[:6]
        pattern = r"\s+".join(re.escape(w) for w in words)
        for path, body in files:
            if path is None:
                continue
            found = re.search(pattern, _without_comments(body))
            if found:
                line = body.count("\n", 0, found.start()) + 1
                return DomainError(f"line {line}", "RDDL that pyRDDLGym reads", f"{type(exc).__name__}: {message}", source=str(path))
    return DomainError("rddl", "an RDDL domain and instance pyRDDLGym reads", f"{type(exc).__name__}: {message}", source=source)
