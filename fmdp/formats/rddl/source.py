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
from fmdp.formats.rddl.check import Texts, check_parse, name_pattern, without_comments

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

    @property
    def shown_source(self) -> str:
        """:attr:`source` as messages write it (:func:`shown`)."""
        return ",".join(shown(p) for p in self.source.split(","))

    def line_of(self, pattern: str) -> tuple[str, int] | None:
        """(file, line) of the first match of the regex ``pattern``, in the domain file, then the
        instance file (None when not found); comments are not searched."""
        files = [(shown(self.domain_path), self.domain_text)]
        if self.instance_path is not None:
            files.append((shown(self.instance_path), self.instance_text))
        return Texts(files).line(pattern)

    def where(self, what: str, pattern: str | None) -> tuple[str, str]:
        """(source, field) naming the line of ``pattern`` when found: ``("d.rddl", "line 12 (cpf running')")``."""
        found = self.line_of(pattern) if pattern else None
        if found is None:
            return self.shown_source, what
        return found[0], f"line {found[1]} ({what})"


@lru_cache(maxsize=1)
def _archive() -> str | None:
    from importlib.util import find_spec

    spec = find_spec("rddlrepository")
    return str(Path(next(iter(spec.submodule_search_locations))) / "archive") + "/" if spec and spec.submodule_search_locations else None


def shown(path: str | Path) -> str:
    """A file as messages name it: a file of rddlrepository's archive by its place in the archive
    (``rddlrepository:competitions/IPPC2011/SysAdmin/MDP/domain.rddl``), not the installation's
    absolute path; any other file as given."""
    archive = _archive()
    text = str(path)
    return "rddlrepository:" + text[len(archive) :] if archive and text.startswith(archive) else text


def is_rddl_spec(target: str | Path) -> bool:
    text = str(target)
    return text.startswith(PREFIX) or any(part.strip().endswith(".rddl") for part in text.split(","))


def _require() -> None:
    from importlib.util import find_spec

    missing = [name for name in ("pyRDDLGym", "rddlrepository") if find_spec(name) is None]
    if missing:
        raise DomainError("rddl", f"pyRDDLGym and rddlrepository installed ({INSTALL})", f"{' and '.join(missing)} missing")


@lru_cache(maxsize=1)
def repository_manager():
    _require()
    from rddlrepository.core.manager import RDDLRepoManager

    with _quiet():
        return RDDLRepoManager(rebuild=False)


def repository_problems() -> list[str]:
    """Every problem name of rddlrepository."""
    return sorted(repository_manager().list_problems())


@contextlib.contextmanager
def _quiet():
    """pyRDDLGym and its parser generator print warnings; a loader prints nothing."""
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        warnings.simplefilter("ignore")
        yield


class _StoppedAt(Exception):
    """pyRDDLGym's lexer or parser stopped at ``position`` of the text it was given (None: at its end)."""

    def __init__(self, position: int | None, token: str | None, illegal: bool = False) -> None:
        super().__init__(token)
        self.position, self.token, self.illegal = position, token, illegal


@lru_cache(maxsize=1)
def _parser():
    """pyRDDLGym's parser, whose lexer and parser errors give the offset where they stopped (its
    own message counts lines of a text with comments and blank lines removed, which can be far
    from the file's line), and whose lexer refuses an illegal character instead of skipping it."""
    from ply import yacc
    from pyRDDLGym.core.parser.parser import RDDLlex, RDDLParser

    class Lexer(RDDLlex):
        def t_error(self, t):
            raise _StoppedAt(t.lexpos, t.value[0], illegal=True)

    class Parser(RDDLParser):
        def p_error(self, p):
            raise _StoppedAt(None if p is None else p.lexpos, None if p is None else str(p.value))

    with _quiet():
        parser = Parser()
        parser.lexer = Lexer()
        parser.lexer.build()
        parser.build(debug=False, write_tables=False, errorlog=yacc.NullLogger())
    return parser


def _files(spec: str) -> tuple[str, Path, Path | None]:
    """(name, domain file, instance file or None) for a spec."""
    body = spec[len(PREFIX) :] if spec.startswith(PREFIX) else spec
    parts = [p.strip() for p in body.split(",")]
    if all(p.endswith(".rddl") for p in parts) and 1 <= len(parts) <= 2:
        domain = Path(parts[0])
        instance = Path(parts[1]) if len(parts) == 2 else None
        return (instance or domain).stem, domain, instance
    if len(parts) != 1:
        raise DomainError("rddl", "rddl:Problem/instance, domain.rddl,instance.rddl or one .rddl file", repr(spec))
    name, _, instance = body.partition("/")
    manager = repository_manager()
    problems = manager.list_problems()
    if name not in problems:
        raise DomainError(
            "rddl",
            f"a problem of rddlrepository ({len(problems)}, e.g. SysAdmin_MDP_ippc2011; README, RDDL)",
            repr(name),
            did_you_mean(name, problems),
        )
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
    bad = without_comments(text).find("\ufffd")
    if bad >= 0:
        line = text.count("\n", 0, bad) + 1
        raise DomainError(f"line {line}", "UTF-8 text (other bytes only inside // comments)", "undecodable bytes", source=str(path))
    return text


def read(spec: str) -> Problem:
    """Parse the problem a spec names (pyRDDLGym's parser and lifted model), its stated values
    checked against their declarations first (:mod:`fmdp.formats.rddl.check`)."""
    _require()
    name, domain, instance = _files(spec)
    domain_text = _read_text(domain, "RDDL domain file")
    instance_text = _read_text(instance, "RDDL instance file") if instance is not None else None
    files = [(shown(domain), domain_text)] + ([(shown(instance), instance_text)] if instance is not None else [])
    texts = Texts(files)
    ast = _parse(files)
    check_parse(ast, texts)
    from pyRDDLGym.core.compiler.model import RDDLLiftedModel

    source = ",".join(path for path, _ in files)
    try:
        with _quiet():
            model = RDDLLiftedModel(ast)
    except Exception as exc:  # pyRDDLGym's own errors: undefined objects, ...
        raise _pyrddlgym_error(exc, source, files) from None
    if instance is not None and not spec.startswith(PREFIX) or instance is None:
        name = getattr(model.ast.instance, "name", None) or name
    return Problem(
        name,
        model,
        str(domain),
        str(instance) if instance is not None else None,
        domain_text,
        instance_text if instance_text is not None else domain_text,
    )


def _parse(files: list[tuple[str, str]]):
    """pyRDDLGym's AST of the files joined, or a refusal at the file and line where the parser stopped."""
    bare = [without_comments(text).replace("\r", " ") for _, text in files]  # same lengths: offsets map back
    joined = "\n\n".join(bare) + "\n"
    try:
        with _quiet():
            return _parser().parse(joined)
    except _StoppedAt as stop:
        raise _syntax_error(stop, files, bare) from None
    except RecursionError:
        raise DomainError(
            "rddl", "RDDL expressions nested less deeply", "nesting too deep to parse", source=",".join(p for p, _ in files)
        ) from None
    except KeyError as missing:  # the parse holds no such block: pyRDDLGym reads a domain, a non-fluents and an instance block
        block = str(missing.args[0]).replace("_", "-") if missing.args else "?"
        path, text = (
            files[0] if block == "domain" else files[-1]
        )  # where the block was looked for: the domain file, else the instance file's end
        line = 1 if block == "domain" else text.count("\n") + 1
        raise DomainError(
            f"line {line}", "a domain, a non-fluents and an instance block (as pyRDDLGym reads a problem)", f"no {block} block", source=path
        ) from None
    except Exception as exc:  # anything else pyRDDLGym's parser raises on a malformed text
        raise _pyrddlgym_error(exc, ",".join(p for p, _ in files), files) from None


def _syntax_error(stop: _StoppedAt, files: list[tuple[str, str]], bare: list[str]) -> DomainError:
    """Where the parser stopped, as a file and line; an unclosed or extra brace is named first (the
    parser notices one only blocks later)."""
    for (path, _), text in zip(files, bare):
        unbalanced = _unbalanced_brace(text)
        if unbalanced is not None:
            line, expected, found = unbalanced
            return DomainError(f"line {line}", expected, found, source=path)
    if stop.position is None:
        path, text = files[-1]
        return DomainError(f"line {text.count(chr(10)) + 1}", "the rest of the RDDL block", "the end of the file", source=path)
    offset = stop.position
    for (path, _), text in zip(files, bare):
        if offset <= len(text):
            line = text.count("\n", 0, offset) + 1
            if stop.illegal:
                return DomainError(f"line {line}", "RDDL text", f"the character {stop.token!r}", source=path)
            return DomainError(
                f"line {line}",
                "RDDL syntax",
                f"{stop.token!r}",
                "where the parser stopped: a missing ';' or ')' just before it is noticed here",
                source=path,
            )
        offset -= len(text) + 2
    return DomainError("rddl", "RDDL syntax", f"{stop.token!r}", source=",".join(p for p, _ in files))


_TOP = re.compile(r"(?<![\w\-])(domain|instance|non-fluents)\s+[\w\-]+\s*\{")
_SECTION = re.compile(
    r"(?<![\w\-])(types|pvariables|cpfs|cdfs|action-preconditions|state-invariants|state-action-constraints|termination|"
    r"objects|non-fluents|init-state)\s*\{"
)


def _unbalanced_brace(text: str) -> tuple[int, str, str] | None:
    """(line, expected, found) for the first brace that does not balance: a '}' that closes nothing,
    a block left open where the next section or block begins, or at the end of the file."""
    line = lambda offset: text.count("\n", 0, offset) + 1  # noqa: E731
    marks = sorted(
        [(m.start(), "top", m) for m in _TOP.finditer(text)]
        + [(m.start(), "section", m) for m in _SECTION.finditer(text)]
        + [(m.start(), m.group(0), m) for m in re.finditer(r"[{}]", text)],
        key=lambda item: item[0],
    )
    stack: list[int] = []  # offsets of the open braces
    skip = set()
    for offset, kind, match in marks:
        if kind in ("top", "section"):
            depth = 0 if kind == "top" else 1
            if len(stack) > depth and not (kind == "section" and match.group(1) == "non-fluents" and not stack):
                opened = stack[-1]
                return line(opened), f"a '}}' closing the block opened here before line {line(offset)} ({match.group(1)})", "none"
            skip.add(match.end() - 1)
            stack.append(match.end() - 1)
        elif offset in skip:
            continue
        elif kind == "{":
            stack.append(offset)
        elif not stack:
            return line(offset), "a '}' that closes an open block", "a '}' with no block open"
        else:
            stack.pop()
    if stack:
        return line(stack[-1]), "a '}' closing the block opened here", "the end of the file"
    return None


_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def _pyrddlgym_error(exc: Exception, source: str, files: list) -> DomainError:
    """pyRDDLGym's error in one line, located at the construct it names: the text its message
    marks with ``>>``, else the pvariable or object it names in ``<...>`` (a repeated declaration
    at its second occurrence), else no line (its own line numbers count a text with comments and
    blank lines removed, so they are not the file's)."""
    text = _ANSI.sub("", str(exc))
    message = f"{type(exc).__name__}: {' '.join(text.split())[:300]}"
    files = [(str(path), body) for path, body in files if path is not None]
    marked = re.search(r">>\s*([^\n]{4,})", text)
    if marked:
        words = marked.group(1).split()[:6]
        at = Texts(files).line(r"\s+".join(re.escape(w) for w in words))
        if at is not None:
            return DomainError(f"line {at[1]}", "RDDL that pyRDDLGym reads", message, source=at[0])
    for name in re.findall(r"<([^<>\s]+)>", text):
        at = _construct(files, name)
        if at is not None:
            return DomainError(f"line {at[1]} ({name}, as pyRDDLGym names it)", "RDDL that pyRDDLGym reads", message, source=at[0])
    return DomainError("rddl", "an RDDL domain and instance pyRDDLGym reads", message, source=source)


def _construct(files: list[tuple[str, str]], name: str) -> tuple[str, int] | None:
    """(file, line) of the named pvariable's declaration (its second one if repeated), else of the name's first use."""
    alone = name_pattern(name)
    declared = []
    for path, body in files:
        bare = without_comments(body)
        declared += [(path, body.count("\n", 0, m.start()) + 1) for m in re.finditer(alone + r"\s*(\([^)]*\))?\s*:\s*\{", bare)]
    if declared:
        return declared[1] if len(declared) > 1 else declared[0]
    return Texts(files).line(alone)
