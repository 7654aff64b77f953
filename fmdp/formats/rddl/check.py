"""What an RDDL problem states, checked against its declarations before any model is built.

pyRDDLGym's parser keeps whatever value a file writes and its lifted model checks little of it
(a bool fluent given ``3`` is read as true, a bool non-fluent given ``2.5`` enters the arithmetic,
an instance without ``discount`` fails with an ``AttributeError``).  :func:`check_parse` reads the
parse (pyRDDLGym's AST) and refuses, in one line naming the file and the line:

- **the instance's fields**: ``domain``, ``horizon`` and ``discount`` present; the horizon a whole
  number of steps >= 1 (``0`` is refused, not read as "no horizon"; ``pos-inf`` and
  ``terminate-when`` are not read: pyRDDLGym reads neither); the discount a number in [0, 1];
  ``max-nondef-actions`` a whole number >= 1 or ``pos-inf``;
- **every value a file writes** — a pvariable's ``default`` in the domain, each entry of the
  ``non-fluents`` and ``init-state`` blocks — against the fluent's declaration: the fluent declared
  (a non-fluent in ``non-fluents``, a state fluent in ``init-state``), as many objects as it has
  parameters, each an object of its parameter's type, and a value of its range.  The ranges admit
  what RDDL's promotions (and pyRDDLGym's simulator) admit: ``bool`` only ``true`` or ``false``;
  ``int`` a whole number written as one (or a bool); ``real`` any number (or a bool); an enumerated
  or object type one of its objects.  RDDL declares no bounds for an ``int`` fluent: fmdp bounds
  one by the values its CPFs reach (``MAX_INT_VALUES``).  A ground fluent given two different values
  is refused.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

from fmdp.errors import DomainError, did_you_mean

__all__ = ["check_parse", "Texts", "without_comments", "name_pattern"]

NUMBER_RANGES = ("bool", "int", "real")


class Texts:
    """The files of a problem and how to find a line in them (// comments are not searched)."""

    def __init__(self, files: Sequence[tuple[str, str]]) -> None:
        self.files = [(path, text, without_comments(text)) for path, text in files]

    def line(self, pattern: str, block: str | None = None) -> tuple[str, int] | None:
        """(file, line) of the first match of ``pattern``, inside the block opened by the regex
        ``block`` when given (``init-state``, ``non-fluents``, ``pvariables``), in file order."""
        for path, text, bare in self.files:
            start, stop = 0, len(bare)
            if block is not None:
                opened = re.search(block + r"\s*\{", bare)
                if not opened:
                    continue
                start, stop = opened.end(), _closing(bare, opened.end())
            found = re.compile(pattern).search(bare, start, stop)
            if found:
                return path, text.count("\n", 0, found.start()) + 1
        return None

    def error(
        self,
        what: str,
        expected: str,
        found: str,
        pattern: str | None,
        block: str | None = None,
        fallback: str | None = None,
        hint: str | None = None,
    ) -> DomainError:
        """The refusal of ``what`` at the line of ``pattern`` (in ``block``), else of ``fallback``, else of no line."""
        at = self.line(pattern, block) if pattern else None
        if at is None and fallback:
            at = self.line(fallback)
        if at is None:
            return DomainError(what, expected, found, hint, source=",".join(path for path, _, _ in self.files))
        return DomainError(f"line {at[1]} ({what})", expected, found, hint, source=at[0])


def without_comments(text: str) -> str:
    """The text with // comments blanked (same length, so offsets keep their lines)."""
    return re.sub(r"//[^\n]*", lambda m: " " * len(m.group(0)), text)


def _closing(text: str, start: int) -> int:
    """The offset of the brace that closes the block whose body starts at ``start`` (the text's end if none)."""
    depth = 1
    for match in re.finditer(r"[{}]", text[start:]):
        depth += 1 if match.group(0) == "{" else -1
        if depth == 0:
            return start + match.start()
    return len(text)


def name_pattern(name: str) -> str:
    """A regex for an RDDL name standing alone (names may hold '-')."""
    return rf"(?<![\w\-']){re.escape(name)}(?![\w\-'])"


def _entry(name: str, params) -> str:
    """A regex for a ground fluent as a block's entry names it: ``CONNECTED(c1, c4)``, ``running``."""
    if not params:
        return name_pattern(name) + r"(?!\s*\()"
    objects = r"\s*,\s*".join(rf"@?{re.escape(str(p).lstrip('@'))}" for p in params)
    return name_pattern(name) + rf"\s*\(\s*{objects}\s*\)"


def _spelled(value) -> str:
    """A value as the file writes it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value
    return repr(value) if isinstance(value, float) else str(value)


def _whole(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def check_parse(ast, texts: Texts) -> None:
    """Refuse, in one located line, the first field or value of the parse that its declarations do not admit."""
    domain, instance, non_fluents = ast.domain, ast.instance, getattr(ast, "non_fluents", None)
    if instance is None:
        raise texts.error("instance", "an instance block (instance NAME { domain = ...; horizon = ...; discount = ...; })", "none", None)
    _check_instance(instance, texts)
    declared = {p.name: p for p in domain.pvariables}
    objects = _objects(domain, instance, non_fluents)
    for p in domain.pvariables:
        if p.default is not None and p.fluent_type in ("non-fluent", "state-fluent", "action-fluent"):
            pattern = name_pattern(p.name) + r"\s*(\([^)]*\))?\s*:\s*\{[^}]*default"
            _check_value(p, p.default, f"the default of {p.name}", objects, texts, pattern, r"\bpvariables")
    if non_fluents is not None:
        _check_block(
            getattr(non_fluents, "init_non_fluent", None) or [], "non-fluent", r"\bnon-fluents(\s+[\w\-]+)?", declared, objects, texts
        )
    _check_block(getattr(instance, "init_state", None) or [], "state-fluent", r"\binit-state", declared, objects, texts)


def _check_instance(instance, texts: Texts) -> None:
    name = getattr(instance, "name", "")
    head = rf"\binstance\s+{re.escape(name)}\s*\{{" if name else r"\binstance\b"
    for field, line in (("domain", "domain = NAME;"), ("horizon", "horizon = STEPS;"), ("discount", "discount = G;")):
        if getattr(instance, field, None) is None:
            raise texts.error(f"instance {name}", f"a line {line!r}", f"no {field} line", head)
    horizon = instance.horizon
    if not _whole(horizon) or horizon < 1:
        found = "terminate-when(...)" if not isinstance(horizon, (int, float, str)) else _spelled(horizon)
        raise texts.error("horizon", "a whole number of steps >= 1 (pos-inf and terminate-when are not read)", found, r"\bhorizon\s*=")
    discount = instance.discount
    if isinstance(discount, bool) or not isinstance(discount, (int, float)) or not math.isfinite(discount) or not 0.0 <= discount <= 1.0:
        raise texts.error("discount", "a number in [0, 1]", _spelled(discount), r"\bdiscount\s*=")
    limit = getattr(instance, "max_nondef_actions", "pos-inf")
    if limit != "pos-inf" and (not _whole(limit) or limit < 1):
        raise texts.error("max-nondef-actions", "a whole number >= 1 or pos-inf", _spelled(limit), r"\bmax-nondef-actions\s*=")


def _objects(domain, instance, non_fluents) -> dict[str, list[str]]:
    """The objects of each type: an enumerated type's values, an object type's declared objects."""
    out: dict[str, list[str]] = {}
    for name, values in domain.types:
        if isinstance(values, list):
            out[name] = [str(v).lstrip("@") for v in values]
    for block in (domain, non_fluents, instance):
        for name, values in getattr(block, "objects", None) or []:
            out.setdefault(name, []).extend(str(v).lstrip("@") for v in values)
    return out


def _check_block(entries, kind: str, block: str, declared: dict, objects: dict, texts: Texts) -> None:
    """The entries of a non-fluents or init-state block: declared fluents of ``kind``, their objects and values, each ground fluent once."""
    where = "non-fluents" if kind == "non-fluent" else "init-state"
    seen: dict[tuple, object] = {}
    for (name, params), value in entries:
        pattern = _entry(name, params)
        p = declared.get(name)
        if p is None or p.fluent_type != kind:
            same_kind = [n for n, q in declared.items() if q.fluent_type == kind]
            found = f"{name!r}" + (f" (a {p.fluent_type})" if p is not None else "")
            raise texts.error(
                f"{where} {name}",
                f"a {kind} the domain declares ({', '.join(same_kind[:6]) or 'none'})",
                found,
                name_pattern(name),
                block,
                hint=did_you_mean(name, same_kind),
            )
        types = p.param_types or []
        given = [str(o).lstrip("@") for o in params or []]
        what = f"{where} {name}({', '.join(given)})" if given else f"{where} {name}"
        if len(given) != len(types):
            raise texts.error(
                what,
                f"{len(types)} object{'s' if len(types) != 1 else ''} ({', '.join(types) or 'none'})",
                f"{len(given)}",
                pattern,
                block,
                name_pattern(name),
            )
        for obj, type_ in zip(given, types):
            if type_ in objects and obj not in objects[type_]:
                raise texts.error(
                    what,
                    f"an object of type {type_} ({', '.join(objects[type_][:6])})",
                    repr(obj),
                    pattern,
                    block,
                    name_pattern(name),
                    hint=did_you_mean(obj, objects[type_]),
                )
        _check_value(p, value, what, objects, texts, pattern, block, name_pattern(name))
        key = (name, tuple(given))
        if key in seen and seen[key] != value:
            raise texts.error(what, "one value for each ground fluent", f"{_spelled(seen[key])} and {_spelled(value)}", pattern, block)
        seen[key] = value


def _check_value(p, value, what: str, objects: dict, texts: Texts, pattern: str, block: str | None, fallback: str | None = None) -> None:
    """``value`` against ``p``'s range (module docstring): one located line if it is not admitted."""
    prange = p.range
    kind = {"state-fluent": "state fluent", "action-fluent": "action fluent"}.get(p.fluent_type, p.fluent_type)
    if prange == "bool":
        ok, expected = isinstance(value, bool), f"true or false ({p.name} is a bool {kind})"
    elif prange == "int":
        ok, expected = isinstance(value, int), f"a whole number ({p.name} is an int {kind})"
    elif prange == "real":
        ok = isinstance(value, (int, float)) and math.isfinite(float(value))
        expected = f"a finite number ({p.name} is a real {kind})"
    elif prange in objects:
        ok = isinstance(value, str) and value.lstrip("@") in objects[prange]
        expected = f"a value of {prange} ({', '.join(objects[prange][:8])}; {p.name} is a {prange} {kind})"
    else:
        return  # a range pyRDDLGym refuses itself
    if not ok:
        hint = did_you_mean(value.lstrip("@"), objects[prange]) if prange in objects and isinstance(value, str) else None
        raise texts.error(what, expected, _spelled(value), pattern, block, fallback, hint=hint)
