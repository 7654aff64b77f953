"""Declarative domain files (TOML) → :class:`~fmdp.model.mdp.StructuredMDP` (the format: docs/file-format.md).

A domain file declares, in this order of dependence::

    [domain]        name, description, source, discount, horizon, mechanisms (the providers it needs)
    [parameters]    named numbers (and strings), referenced by name and overridable at load time
    [index]         integer ranges for indexed families (see fmdp.formats.templates)
    [[variables]]   name, states                          (foreach allowed)
    [[auxiliary]]   name, states: deterministic nodes between the slices
    [[actions]]     name                                  (foreach allowed)
    [[cpds]]        child, parents, actions | except, table | table_file | mechanism + args
    [[reward]]      scope, table | value | value + when, actions | except: additive terms of
                    R(s, a, s'); a scope or condition may name next-state variables x'
                    (the expected R(s, a) is then Σ_s' P(s'|s,a) R(s, a, s'))
    [[admissible]]  actions | except, when = {var = state | [states]}   (ψ; default: everything)
    [[terminal]]    when = {...}                          (a state is terminal if any matches)
    [[initial]]     variable, state | distribution = {state = p}; or variables = [...] with a joint
                    table | mechanism + args (the initial distribution is the product of the
                    entries; default: uniform over S)
    [[picture]]     x, y (two variables), label: a thing pictures draw on a grid, at column x and row y
                    (foreach allowed; no effect on the model)
    [[schemas]]     deictic option schemas over this world: name, option (an option-MDP file
                    relative to this one, or a registered name), option_parameters = {NAME = value or
                    the name of one of this world's parameters} (the option MDP loaded with them),
                    background = {option feature =
                    world feature}, actions = {option action = world action}, subproblem, and
                    distinct (default true: pointers never bind configurations sharing a world
                    feature), reference = {option, parameters} (the background model of the ratio
                    likelihood: an option-MDP file loaded with those parameter values), and
                    [[schemas.pointers]] name, slots, configurations (lists of world features, or
                    {foreach, features, label} families), confirm = {when = {option feature = state
                    or [states]}, same = [[option feature, option feature], ...]} (the pointer's
                    confirming event; features primed for slice t+1), truth (the label of the true
                    configuration, for a teacher and for scoring; integer-parameter placeholders)

One ``[[cpds]]`` entry is one CPD object, shared by every action it applies to ("same CPD for
these actions", said once).  Each (action, child) pair must be covered by exactly one entry.
Parents use the prime notation of :mod:`fmdp.model.cpd`.  A large table may live in a ``.npy`` file
beside the domain file (``table_file = "big.npy"``, read with ``allow_pickle=False``): parsing
10^6 numbers as TOML text alone takes seconds.  A string argument that equals a parameter's
name stands for that parameter's value.  Nothing in a file is evaluated; mechanisms are Python
functions registered with :func:`fmdp.mechanism`, and ``domain.mechanisms`` only names the
providers (installed plugins, or modules the caller allowed) whose mechanisms the file uses.

Every problem found is collected and raised at the end as :class:`~fmdp.errors.DomainErrors`,
one line each, naming the file and field (e.g. ``cpds[2].parents``).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from fmdp.model.cpd import CPD
from fmdp.deixis.schema import DeicticOptionSchema, Event, Pointer
from fmdp.errors import DomainError, DomainErrors, Problem, did_you_mean
from fmdp.files import read_text_file
from fmdp.model.mdp import Condition, InitialFactor, Marker, RewardTerm, StructuredMDP
from fmdp.formats.mechanisms import get_mechanism, require_providers
from fmdp.model.network import TwoSliceTBN, is_next
from fmdp.formats.templates import IndexRange, expand, substitute
from fmdp.model.variables import StateSpace, Variable

__all__ = ["load_toml", "parse_domain"]

SECTIONS = (
    "domain",
    "parameters",
    "index",
    "variables",
    "auxiliary",
    "actions",
    "cpds",
    "reward",
    "admissible",
    "terminal",
    "initial",
    "schemas",
    "picture",
)
ENTRY_KEYS = {
    "variables": {"name", "states", "foreach"},
    "auxiliary": {"name", "states", "foreach"},
    "actions": {"name", "foreach"},
    "cpds": {"child", "parents", "actions", "except", "table", "table_file", "mechanism", "args", "foreach", "note"},
    "reward": {"scope", "table", "value", "when", "actions", "except", "foreach", "note"},
    "admissible": {"actions", "except", "when", "foreach", "note"},
    "terminal": {"when", "foreach", "note"},
    "picture": {"x", "y", "label", "foreach", "note"},
    "initial": {"variable", "variables", "state", "distribution", "table", "mechanism", "args", "foreach"},
    "schemas": {
        "name",
        "option",
        "option_parameters",
        "background",
        "actions",
        "pointers",
        "subproblem",
        "distinct",
        "reference",
        "note",
    },  # no foreach
}
POINTER_KEYS = {"name", "slots", "configurations", "confirm", "truth", "note"}
EVENT_KEYS = {"when", "same"}
REFERENCE_KEYS = {"option", "parameters"}
KIND_NAMES = {str: "a string", int: "an integer", float: "a number", bool: "a boolean", list: "a list", dict: "a table", Mapping: "a table"}
MAX_TABLE_FILE_BYTES = 2**31  # 256 M float64 entries
MAX_STATES = 2**20  # states of one variable
MAX_CPD_ENTRIES = 2**26  # entries of one CPD table (512 MiB of float64)
DOMAIN_KEYS = {"name", "description", "source", "discount", "horizon", "mechanisms"}


class _Collector:
    """Collects problems so that one pass reports all of them."""

    def __init__(self) -> None:
        self.problems: list[Problem] = []

    @contextmanager
    def attempt(self) -> Iterator[None]:
        try:
            yield
        except DomainError as exc:
            self.problems.extend(exc.problems)

    def add(self, field: str, expected: str, found: str, hint: str | None = None) -> None:
        self.problems.append(Problem(field, expected, found, hint))


def load_toml(
    path: str | Path, _ancestors: tuple[Path, ...] = (), names: Callable[[str], Path] | None = None, /, **overrides: Any
) -> StructuredMDP:
    """Read, validate and compile a domain file; parameters may be overridden by keyword.

    ``names`` finds the file of a registered domain name, for schemas whose option MDP is one
    (:func:`fmdp.load` passes the catalog's; without it only option files are accepted)."""
    path = Path(path)
    source = str(path)
    if path.resolve() in _ancestors:
        raise DomainError(
            "schemas.option",
            "an option MDP that is not one of the files loading it",
            f"the cycle {' -> '.join(map(str, (*_ancestors, path.resolve())))}",
            source=source,
        )
    text = read_text_file(path, "domain file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DomainError("file", "valid TOML", str(exc), source=source) from None
    except ValueError as exc:  # e.g. an integer of more digits than Python converts
        raise DomainError("file", "valid TOML with numbers Python can read", " ".join(str(exc).split())[:200], source=source) from None
    except RecursionError:
        raise DomainError("file", "TOML nested a few hundred levels deep at most", "deeper nesting", source=source) from None
    try:
        return _Builder(data, overrides, path.parent, (*_ancestors, path.resolve()), names).build(source)
    except DomainError as exc:
        raise exc.located(source) from None


def parse_domain(
    data: Mapping[str, Any],
    source: str = "",
    overrides: Mapping[str, Any] | None = None,
    base: Path | None = None,
    names: Callable[[str], Path] | None = None,
) -> StructuredMDP:
    """Build a StructuredMDP from an already parsed declaration (a dict shaped like the TOML).

    ``base`` is the folder that ``table_file`` paths are relative to (default: the working directory).
    """
    return _Builder(data, overrides or {}, base or Path.cwd(), (), names).build(source)


def _same_kind(declared: Any, value: Any) -> bool:
    """May ``value`` override a parameter declared as ``declared``? (an int may replace a float)"""
    if isinstance(declared, bool) or isinstance(value, bool):
        return isinstance(declared, bool) and isinstance(value, bool)
    if isinstance(declared, float):
        return isinstance(value, (int, float))
    return type(value) is type(declared)


class _Builder:
    def __init__(
        self,
        data: Mapping[str, Any],
        overrides: Mapping[str, Any],
        base: Path,
        ancestors: tuple[Path, ...] = (),
        names: Callable[[str], Path] | None = None,
    ) -> None:
        self.data = data
        self.base = base
        self.ancestors = ancestors
        self.names = names
        self.overrides = dict(overrides)
        self.out = _Collector()

    # --- the passes ----------------------------------------------------------------------
    def build(self, source: str) -> StructuredMDP:
        self._check_sections()
        domain = self._table("domain")
        self._providers(domain)
        self.parameters = self._parameters()
        self.constants = {k: v for k, v in self.parameters.items() if isinstance(v, int) and not isinstance(v, bool)}
        self.ranges = self._ranges()
        self.broken_indices = {name for name in self._table("index") if name not in self.ranges}
        self.space = self._space("variables")
        self._stop_if_problems()
        aux_space = self._space("auxiliary", allow_empty=True)
        self.auxiliary = aux_space.variables if aux_space else ()
        self.actions = self._actions()
        self._stop_if_problems()
        networks = self._networks()
        rewards = self._rewards()
        admissible = self._admissible()
        terminal = self._terminal()
        initial = self._initial()
        picture = self._picture()
        discount = self._number(domain.get("discount", 1.0), "domain.discount", 0.0, 1.0)
        horizon = domain.get("horizon")
        if horizon is not None:
            horizon = self._resolve(horizon)
            if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
                self.out.add("domain.horizon", "a positive integer", repr(horizon))
        self._stop_if_problems()
        schemas = self._schemas()
        self._stop_if_problems()
        return StructuredMDP(
            name=str(domain.get("name", Path(source).parent.name or "domain")),
            space=self.space,
            actions=self.actions,
            networks=networks,
            rewards=rewards,
            admissible=admissible,
            initial=initial,
            terminal=terminal,
            discount=discount,
            horizon=horizon,
            parameters=dict(self.parameters),
            source=source,
            schemas=schemas,
            picture=picture,
        )

    def _stop_if_problems(self) -> None:
        if self.out.problems:
            raise DomainErrors(self.out.problems)

    # --- generic readers --------------------------------------------------------------------
    def _check_sections(self) -> None:
        for key in self.data:
            if key not in SECTIONS:
                self.out.add(key, f"a section among {', '.join(SECTIONS)}", repr(key), did_you_mean(key, SECTIONS))
        for key in ("variables", "actions", "cpds"):
            if key not in self.data:
                self.out.add(key, f"a [[{key}]] section", "none")
        self._stop_if_problems()

    def _table(self, key: str) -> Mapping[str, Any]:
        value = self.data.get(key, {})
        if not isinstance(value, Mapping):
            raise DomainErrors([Problem(key, "a table", type(value).__name__)])
        if key == "domain":
            for k in value:
                if k not in DOMAIN_KEYS:
                    self.out.add(f"domain.{k}", f"a key among {', '.join(sorted(DOMAIN_KEYS))}", repr(k), did_you_mean(k, DOMAIN_KEYS))
        return value

    def _raw_entries(self, key: str) -> Iterator[tuple[str, Mapping[str, Any]]]:
        """Entries of an array of tables as written, each with its field name, keys checked."""
        raw = self.data.get(key, [])
        if not isinstance(raw, list) or not all(isinstance(e, Mapping) for e in raw):
            self.out.add(key, f"an array of tables ([[{key}]])", type(raw).__name__)
            return
        for k, entry in enumerate(raw):
            field = f"{key}[{k}]"
            for name in entry:
                if name not in ENTRY_KEYS[key]:
                    self.out.add(
                        f"{field}.{name}",
                        f"a key among {', '.join(sorted(ENTRY_KEYS[key]))}",
                        repr(name),
                        did_you_mean(name, ENTRY_KEYS[key]),
                    )
            yield field, entry

    def _entries(self, key: str) -> Iterator[tuple[str, dict[str, Any]]]:
        """Entries of an array of tables with their ``foreach`` families expanded."""
        for field, entry in self._raw_entries(key):
            over = entry.get("foreach", [])
            names = [over] if isinstance(over, str) else over if isinstance(over, list) else []
            if {name for name in names if isinstance(name, str)} & self.broken_indices:  # expand() refuses the other kinds
                continue  # a family over an index already reported as broken: one line says it, not one per family
            try:
                yield from expand(entry, self.ranges, field, self.constants)
            except DomainError as exc:
                self.out.problems.extend(exc.problems)

    def _resolve(self, value: Any) -> Any:
        """A parameter's value for a string naming one, else the value itself."""
        if isinstance(value, str) and value in self.parameters:
            return self.parameters[value]
        return value

    def _number(self, value: Any, field: str, low: float = -math.inf, high: float = math.inf) -> float:
        """A finite number in [low, high], or the value of the parameter a string names."""
        value = self._resolve(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.out.add(
                field,
                "a number or the name of a parameter",
                repr(value),
                did_you_mean(str(value), self.parameters) if isinstance(value, str) else None,
            )
            return 0.0
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number) or not low <= number <= high:
            bounds = "a finite number" if (low, high) == (-math.inf, math.inf) else f"a number in [{low:g}, {high:g}]"
            self.out.add(field, bounds, repr(value) if len(repr(value)) < 40 else f"a {len(str(value))}-digit number")
            return 0.0
        return number

    def _required(self, entry: Mapping[str, Any], key: str, field: str, kind: type | tuple[type, ...]) -> Any:
        if key not in entry:
            raise DomainError(f"{field}.{key}", f"a {key!r} key", "none")
        value = entry[key]
        if not isinstance(value, kind):
            names = " or ".join(KIND_NAMES.get(k, k.__name__) for k in (kind if isinstance(kind, tuple) else (kind,)))
            raise DomainError(f"{field}.{key}", names, f"{KIND_NAMES.get(type(value), type(value).__name__)} {value!r}")
        return value

    # --- domain, parameters, indices -------------------------------------------------------
    def _providers(self, domain: Mapping[str, Any]) -> None:
        """The providers ``domain.mechanisms`` names (installed or allowed by the caller; see fmdp.formats.mechanisms)."""
        self.providers: frozenset[str] = frozenset()
        with self.out.attempt():
            self.providers = require_providers(domain.get("mechanisms", []))

    def _parameters(self) -> dict[str, Any]:
        params = dict(self._table("parameters"))
        for name, value in params.items():
            if not isinstance(value, (int, float, str, bool)):
                self.out.add(f"parameters.{name}", "a number, string or boolean", type(value).__name__)
            elif isinstance(value, float) and not math.isfinite(value):
                self.out.add(f"parameters.{name}", "a finite number", repr(value))
        for name, value in self.overrides.items():
            if name not in params:
                self.out.add(
                    f"parameter override {name!r}",
                    f"a declared parameter ({', '.join(params) or 'none'})",
                    repr(name),
                    did_you_mean(name, params),
                )
                continue
            old = params[name]
            if not _same_kind(old, value):
                self.out.add(
                    f"parameter override {name!r}",
                    f"{KIND_NAMES.get(type(old), type(old).__name__)} like the declared {old!r}",
                    f"{KIND_NAMES.get(type(value), type(value).__name__)} {value!r}",
                )
                continue
            if isinstance(value, float) and not math.isfinite(value):
                self.out.add(f"parameter override {name!r}", "a finite number", repr(value))
                continue
            params[name] = float(value) if isinstance(old, float) else value
        return params

    def _ranges(self) -> dict[str, IndexRange]:
        ranges = {}
        for name, spec in self._table("index").items():
            field = f"index.{name}"
            with self.out.attempt():
                if not isinstance(spec, Mapping) or "from" not in spec or "to" not in spec:
                    raise DomainError(field, "a table {from = ..., to = ..., cyclic = false}", repr(spec))
                bounds = [self._resolve(spec[k]) for k in ("from", "to")]
                for key, b in zip(("from", "to"), bounds):
                    if isinstance(b, bool) or not isinstance(b, int):
                        raise DomainError(
                            f"{field}.{key}",
                            "an integer or the name of an integer parameter",
                            repr(spec[key]),
                            did_you_mean(str(spec[key]), self.parameters),
                        )
                if bounds[1] < bounds[0]:
                    named = ", ".join(f"{k} = {spec[k]!r} = {b}" for k, b in zip(("from", "to"), bounds) if isinstance(spec[k], str))
                    raise DomainError(field, "'to' at least 'from'", f"{bounds[0]}..{bounds[1]}" + (f" ({named})" if named else ""))
                skip = [self._resolve(v) for v in spec.get("skip", [])]
                if not all(isinstance(v, int) and not isinstance(v, bool) for v in skip):
                    raise DomainError(f"{field}.skip", "a list of integers or integer parameters", repr(spec.get("skip")))
                ranges[name] = IndexRange(name, bounds[0], bounds[1], bool(spec.get("cyclic", False)), frozenset(skip))
        return ranges

    # --- variables and actions -------------------------------------------------------------
    def _space(self, key: str, allow_empty: bool = False) -> StateSpace | None:
        variables: list[Variable] = []
        seen: dict[str, str] = {}
        for field, entry in self._entries(key):
            with self.out.attempt():
                name = self._required(entry, "name", field, str)
                states = self._states(self._required(entry, "states", field, (list, Mapping)), f"{field}.states")
                if name in seen or (key == "auxiliary" and name in self.space.names):
                    raise DomainError(
                        f"{field}.name", "a name not declared before", f"{name!r} again (first at {seen.get(name, 'variables')})"
                    )
                seen[name] = field
                if len(states) > MAX_STATES:
                    raise DomainError(f"{field}.states", f"at most {MAX_STATES:,} states", f"{len(states):,}")
                if not all(isinstance(s, (str, int)) and not isinstance(s, bool) for s in states):
                    raise DomainError(f"{field}.states", "a list of state names", repr(states))
                try:
                    variables.append(Variable(name, tuple(str(s) for s in states)))
                except DomainError as exc:
                    p = exc.problem
                    raise DomainError(f"{field}: {p.field}", p.expected, p.found, p.hint) from None
        if not variables:
            if not allow_empty:
                self.out.add(key, "at least one variable", "none")
            return None
        return StateSpace(tuple(variables))

    def _states(self, spec: list | Mapping[str, Any], field: str) -> list:
        """A list of state names, or ``{count = n, prefix = ""}`` for the names prefix0..prefix{n-1}."""
        if isinstance(spec, list):
            return spec
        unknown = [k for k in spec if k not in ("count", "prefix")]
        if unknown:
            raise DomainError(
                f"{field}.{unknown[0]}", "'count' and an optional 'prefix'", repr(unknown[0]), did_you_mean(unknown[0], ("count", "prefix"))
            )
        count = self._resolve(spec.get("count"))
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise DomainError(f"{field}.count", "a positive integer or integer parameter", repr(spec.get("count")))
        if count > MAX_STATES:
            raise DomainError(f"{field}.count", f"at most {MAX_STATES:,} states", f"{count:,}")
        return [f"{spec.get('prefix', '')}{k}" for k in range(count)]

    def _actions(self) -> tuple[str, ...]:
        actions: list[str] = []
        for field, entry in self._entries("actions"):
            with self.out.attempt():
                name = self._required(entry, "name", field, str)
                if name in actions:
                    raise DomainError(f"{field}.name", "distinct action names", f"{name!r} twice")
                actions.append(name)
        if not actions:
            self.out.add("actions", "at least one action", "none")
        return tuple(actions)

    def _action_set(self, entry: Mapping[str, Any], field: str) -> list[str]:
        """The actions an entry applies to: ``actions`` (default all) minus ``except``."""
        chosen = entry.get("actions", list(self.actions))
        excluded = entry.get("except", [])
        for key, names in (("actions", chosen), ("except", excluded)):
            if not isinstance(names, list):
                raise DomainError(f"{field}.{key}", "a list of action names", repr(names))
            for a in names:
                if a not in self.actions:
                    raise DomainError(
                        f"{field}.{key}", f"a declared action ({', '.join(self.actions)})", repr(a), did_you_mean(str(a), self.actions)
                    )
        return [a for a in self.actions if a in chosen and a not in excluded]

    # --- CPDs and networks -------------------------------------------------------------------
    def _node_variable(self, ref: str, field: str) -> Variable:
        aux = {a.name: a for a in self.auxiliary}
        base = ref[:-1] if is_next(ref) else ref
        if base in aux:
            if is_next(ref):
                raise DomainError(field, f"auxiliary node {base!r} named bare", repr(ref))
            return aux[base]
        if base in self.space.names:
            return self.space.variable(base)
        known = list(self.space.names) + [n + "'" for n in self.space.names] + list(aux)
        raise DomainError(field, "a variable x, a next-slice variable x' or an auxiliary node", repr(ref), did_you_mean(ref, known))

    def _cpd(self, entry: Mapping[str, Any], field: str) -> CPD:
        child = self._required(entry, "child", field, str)
        child_var = self._node_variable(child, f"{field}.child")
        parents = entry.get("parents", [])
        if not isinstance(parents, list) or not all(isinstance(p, str) for p in parents):
            raise DomainError(f"{field}.parents", "a list of node names", repr(parents))
        parent_vars = [self._node_variable(p, f"{field}.parents") for p in parents]
        given = [k for k in ("table", "table_file", "mechanism") if k in entry]
        if len(given) > 1:
            raise DomainError(field, "one of 'table', 'table_file' or 'mechanism'", " and ".join(given))
        if "table" in entry:
            name, args = "table", {"values": entry["table"]}
        elif "table_file" in entry:
            name, args = "table", {"values": self._table_file(entry["table_file"], f"{field}.table_file")}
        elif "mechanism" in entry:
            name = self._required(entry, "mechanism", field, str)
            args = entry.get("args", {})
            if not isinstance(args, Mapping):
                raise DomainError(f"{field}.args", "a table of mechanism arguments", repr(args))
            args = {k: self._resolve(v) for k, v in args.items()}
        else:
            raise DomainError(field, "a 'table', a 'table_file' or a 'mechanism'", "none of them")
        mech = get_mechanism(name, f"{field}.mechanism", self.providers)
        where = f"{field}.{given[0]}" if name == "table" else f"{field}.args"
        entries = math.prod(v.card for v in (*parent_vars, child_var))
        if entries > MAX_CPD_ENTRIES:
            raise DomainError(
                f"{field}.parents",
                f"a CPD of at most {MAX_CPD_ENTRIES:,} entries",
                f"{entries:,} ({' x '.join(str(v.card) for v in (*parent_vars, child_var))})",
            )
        try:
            table = mech(child_var, parent_vars, args, where, tuple(self.parameters))
        except DomainError as exc:
            p = exc.problem
            inner = p.field if p.field.startswith(field) else where if name == "table" else f"{where}.{p.field}"
            raise DomainError(inner, p.expected, p.found, p.hint) from None
        expected = (*(v.card for v in parent_vars), child_var.card)
        if table.shape != expected:
            what = "table" if name == "table" else f"mechanism {name!r} to return a table of"
            raise DomainError(
                where if name == "table" else f"{field}.mechanism",
                f"{what} shape {list(expected)} ([*parents, child])",
                f"shape {list(table.shape)}",
            )
        cpd = CPD(child, tuple(parents), table, origin=field)
        if child in {a.name for a in self.auxiliary} and not cpd.is_deterministic:
            raise DomainError(
                where if name == "table" else f"{field}.mechanism",
                "a deterministic table (auxiliary nodes are functions of their parents)",
                "a row with no entry equal to 1",
            )
        return cpd

    def _table_file(self, name: Any, field: str) -> np.ndarray:
        """A ``.npy`` table beside the domain file: inside its folder, a regular file, real numbers."""
        if not isinstance(name, str) or not name.endswith(".npy"):
            raise DomainError(field, "the name of a .npy file (numpy.save)", repr(name))
        folder = self.base.resolve()
        path = (folder / name).resolve()
        if Path(name).is_absolute() or not path.is_relative_to(folder):
            raise DomainError(field, "a .npy file inside the domain file's folder", repr(name))
        if not path.is_file():
            raise DomainError(field, "a regular .npy file", f"{name!r}: " + ("not a regular file" if path.exists() else "no such file"))
        if path.stat().st_size > MAX_TABLE_FILE_BYTES:
            raise DomainError(field, f"a .npy file of at most {MAX_TABLE_FILE_BYTES:,} bytes", f"{path.stat().st_size:,} bytes")
        try:
            table = np.load(path, allow_pickle=False)
        except (OSError, EOFError) as exc:
            raise DomainError(field, "a readable .npy file", f"{name!r}: {getattr(exc, 'strerror', None) or exc}") from None
        except ValueError as exc:
            raise DomainError(field, "a numeric .npy array (no pickled objects)", f"{name!r}: {exc}") from None
        if not isinstance(table, np.ndarray) or table.dtype.kind not in "iuf":
            raise DomainError(
                field, "an array of real numbers (integer or float dtype)", f"dtype {getattr(table, 'dtype', type(table).__name__)}"
            )
        return table.astype(np.float64)

    def _networks(self) -> dict[str, TwoSliceTBN]:
        per_action: dict[str, dict[str, CPD]] = {a: {} for a in self.actions}
        for field, entry in self._entries("cpds"):
            with self.out.attempt():
                actions = self._action_set(entry, field)
                cpd = self._cpd(entry, field)
                for a in actions:
                    if cpd.child in per_action[a]:
                        first = per_action[a][cpd.child].origin
                        raise DomainError(field, f"one CPD for {cpd.child!r} under action {a!r}", f"a second one (first at {first})")
                    per_action[a][cpd.child] = cpd
        self._stop_if_problems()
        children = list(self.space.names) + [a.name for a in self.auxiliary]
        for a, cpds in per_action.items():
            missing = [c for c in children if c not in cpds]
            if missing:
                self.out.add("cpds", f"a CPD for every variable under action {a!r}", f"none for {missing}")
        self._stop_if_problems()
        networks = {}
        for a, cpds in per_action.items():
            with self.out.attempt():
                networks[a] = TwoSliceTBN(a, self.space, {c: cpds[c] for c in children}, self.auxiliary)
        return networks

    # --- reward, ψ, termination, initial state -----------------------------------------------
    def _reward_position(self, name: Any, field: str) -> int:
        """Position of a reward variable in the transition (s, s'): ``x`` in slice t, ``x'`` in t+1."""
        base = name[:-1] if isinstance(name, str) and is_next(name) else name
        if base not in self.space.names:
            known = [*self.space.names, *(n + "'" for n in self.space.names)]
            raise DomainError(field, "a state variable x or a next-state variable x'", repr(name), did_you_mean(str(name), known))
        return self.space.position(base) + (len(self.space) if base != name else 0)

    def _rewards(self) -> tuple[RewardTerm, ...]:
        """Additive terms of R(s, a, s'): a table over a scope, a constant, or a value ``when`` a condition holds."""
        terms = []
        m = len(self.space)
        for field, entry in self._entries("reward"):
            with self.out.attempt():
                actions = self._action_indices(self._action_set(entry, field))
                if ("table" in entry) == ("value" in entry):
                    raise DomainError(field, "exactly one of 'table' or 'value'", "both" if "table" in entry else "neither")
                if "when" in entry and ("value" not in entry or "scope" in entry):
                    raise DomainError(f"{field}.when", "a 'value' (and no 'scope') with a condition", "a table or a scope")
                if "when" in entry:
                    when = entry["when"]
                    if not isinstance(when, Mapping) or not when:
                        raise DomainError(f"{field}.when", "a table {variable = state or [states]}", repr(when))
                    scope = tuple(self._reward_position(n, f"{field}.when") for n in when)
                    table = np.full((), self._number(entry["value"], f"{field}.value"))
                    for (name, states), position in zip(when.items(), scope):
                        var = self.space.variables[position % m]
                        allowed = np.zeros(var.card)
                        for state in states if isinstance(states, list) else [states]:
                            try:
                                allowed[var.index(str(state))] = 1.0
                            except DomainError as exc:
                                raise DomainError(
                                    f"{field}.when.{name}", exc.problem.expected, exc.problem.found, exc.problem.hint
                                ) from None
                        table = np.multiply.outer(table, allowed)
                    terms.append(RewardTerm(scope, table, actions))
                    continue
                names = entry.get("scope", [])
                if not isinstance(names, list):
                    raise DomainError(f"{field}.scope", "a list of variable names", repr(names))
                scope = tuple(self._reward_position(n, f"{field}.scope") for n in names)
                shape = tuple(int(self.space.cards[i % m]) for i in scope)
                if "value" in entry:
                    table = np.full(shape, self._number(entry["value"], f"{field}.value"))
                else:
                    try:
                        table = np.array(entry["table"], dtype=np.float64)
                    except (ValueError, TypeError):
                        raise DomainError(f"{field}.table", "a rectangular array of numbers", "a ragged or non-numeric list") from None
                    if table.shape != shape:
                        raise DomainError(
                            f"{field}.table", f"shape {list(shape)} (one axis per scope variable)", f"shape {list(table.shape)}"
                        )
                    if not np.isfinite(table).all():
                        raise DomainError(f"{field}.table", "finite rewards", "NaN or infinity")
                terms.append(RewardTerm(scope, table, actions))
        return tuple(terms)

    def _action_indices(self, actions: list[str]) -> frozenset[int] | None:
        """Action indices of a subset, None when it is every action."""
        return None if len(actions) == len(self.actions) else frozenset(self.actions.index(a) for a in actions)

    def _condition(self, when: Any, field: str) -> Condition:
        if not isinstance(when, Mapping) or not when:
            raise DomainError(field, "a table {variable = state or [states]}", repr(when))
        reqs = []
        for name, states in when.items():
            if name not in self.space.names:
                raise DomainError(f"{field}.{name}", "a state variable", repr(name), did_you_mean(name, self.space.names))
            var = self.space.variable(name)
            states = states if isinstance(states, list) else [states]
            allowed = []
            for s in states:
                if str(s) not in var.states:
                    raise DomainError(
                        f"{field}.{name}", f"a state of {name!r} ({', '.join(var.states)})", repr(s), did_you_mean(str(s), var.states)
                    )
                allowed.append(var.states.index(str(s)))
            reqs.append((self.space.position(name), frozenset(allowed)))
        return Condition(tuple(reqs))

    def _admissible(self) -> dict[str, tuple[Condition, ...]]:
        rules: dict[str, list[Condition]] = {}
        for field, entry in self._entries("admissible"):
            with self.out.attempt():
                cond = self._condition(entry.get("when"), f"{field}.when")
                for a in self._action_set(entry, field):
                    rules.setdefault(a, []).append(cond)
        return {a: tuple(c) for a, c in rules.items()}

    def _terminal(self) -> tuple[Condition, ...]:
        conds = []
        for field, entry in self._entries("terminal"):
            with self.out.attempt():
                conds.append(self._condition(entry.get("when"), f"{field}.when"))
        return tuple(conds)

    def _picture(self) -> tuple[Marker, ...]:
        markers = []
        for field, entry in self._entries("picture"):
            with self.out.attempt():
                x, y = (self._required(entry, key, field, str) for key in ("x", "y"))
                label = self._required(entry, "label", field, str) if "label" in entry else ""
                positions = []
                for key, name in (("x", x), ("y", y)):
                    if name not in self.space.names:
                        raise DomainError(f"{field}.{key}", "a variable of this domain", repr(name), did_you_mean(name, self.space.names))
                    positions.append(self.space.names.index(name))
                markers.append(Marker(positions[0], positions[1], label))
        return tuple(markers)

    # --- deictic option schemas --------------------------------------------------------------
    def _schemas(self) -> dict[str, DeicticOptionSchema]:
        schemas: dict[str, DeicticOptionSchema] = {}
        for field, entry in self._raw_entries("schemas"):  # families expand inside, per configuration
            with self.out.attempt():
                name = self._required(entry, "name", field, str)
                if name in schemas:
                    raise DomainError(f"{field}.name", "distinct schema names", f"{name!r} twice")
                overrides = (
                    self._option_parameters(entry["option_parameters"], f"{field}.option_parameters")
                    if "option_parameters" in entry
                    else {}
                )
                option = self._option_with(
                    self._required(entry, "option", field, str), f"{field}.option", f"{field}.option_parameters", overrides
                )
                background = self._required(entry, "background", field, Mapping) if "background" in entry else {}
                actions = self._required(entry, "actions", field, Mapping) if "actions" in entry else {}
                subproblem = self._required(entry, "subproblem", field, list) if "subproblem" in entry else []
                raw = self._required(entry, "pointers", field, list)
                pointers = [self._pointer(p, f"{field}.pointers[{k}]") for k, p in enumerate(raw)]
                distinct = self._required(entry, "distinct", field, bool) if "distinct" in entry else True
                reference = self._reference(entry["reference"], f"{field}.reference") if "reference" in entry else None
                try:
                    schemas[name] = DeicticOptionSchema(
                        name, option, self.space, self.actions, tuple(pointers), background, actions, tuple(subproblem), distinct, reference
                    )
                except DomainError as exc:
                    raise DomainErrors([Problem(f"{field}: {p.field}", p.expected, p.found, p.hint) for p in exc.problems]) from None
        return schemas

    def _option_mdp(self, target: str, field: str, **overrides: Any) -> StructuredMDP:
        if target.endswith(".toml"):
            folder = self.base.resolve()
            path = (folder / target).resolve()
            if Path(target).is_absolute() or not path.is_relative_to(folder):
                raise DomainError(field, "an option-MDP file inside this file's folder, or a registered domain", repr(target))
            if not path.is_file():
                raise DomainError(field, "an option-MDP file (relative to this file) or a registered domain", f"no file {target!r}")
            return load_toml(
                self.base / target, self.ancestors, self.names, **overrides
            )  # named as the user spelt it (checked inside above)
        if self.names is None:
            raise DomainError(field, "an option-MDP file (a registered name needs fmdp.load, which knows the names)", repr(target))
        return load_toml(self.names(target), self.ancestors, self.names, **overrides)

    def _option_parameters(self, entry: Any, field: str) -> dict[str, Any]:
        """``option_parameters = {CHASE = "OPTION_CHASE", SLIP = 0.1}``: a value, or the name of one of
        this world's parameters (so that ``fmdp.make(world, OPTION_CHASE=0.8)`` reaches the option MDP)."""
        if not isinstance(entry, Mapping):
            raise DomainError(field, "a table {NAME = value or a parameter of this world}", type(entry).__name__)
        return {
            name: self.parameters[value] if isinstance(value, str) and value in self.parameters else value for name, value in entry.items()
        }

    @staticmethod
    def _check_table(entry: Any, field: str, expected: str, keys: set[str]) -> None:
        """A sub-table of a schema: a table, with no key but ``keys``."""
        if not isinstance(entry, Mapping):
            raise DomainError(field, expected, type(entry).__name__)
        for key in entry:
            if key not in keys:
                raise DomainError(f"{field}.{key}", f"a key among {', '.join(sorted(keys))}", repr(key), did_you_mean(key, keys))

    def _reference(self, entry: Any, field: str) -> StructuredMDP:
        """``reference = {option = FILE, parameters = {NAME = value or a parameter of this world}}``: the
        ratio's background model (parameters read as ``option_parameters`` are)."""
        self._check_table(entry, field, "a table {option = file, parameters = {...}}", REFERENCE_KEYS)
        target = self._required(entry, "option", field, str)
        parameters = self._option_parameters(entry["parameters"], f"{field}.parameters") if "parameters" in entry else {}
        return self._option_with(target, f"{field}.option", f"{field}.parameters", parameters)

    def _option_with(self, target: str, field: str, overrides_field: str, overrides: dict[str, Any]) -> StructuredMDP:
        """An option MDP loaded with parameter overrides; an error the overrides cause is located at ``overrides_field``."""
        if not overrides:
            return self._option_mdp(target, field)
        try:
            return self._option_mdp(target, field, **overrides)
        except DomainError as exc:  # the option file loads on its own (as the schema's option): the overrides are this file's mistake

            def here(p: Problem) -> Problem:
                inside = "" if p.field.startswith("parameter override") else f"{Path(p.source).name if p.source else target}: "
                return Problem(f"{overrides_field}: {inside}{p.field}", p.expected, p.found, p.hint)

            raise DomainErrors([here(p) for p in exc.problems]) from None

    def _event(self, entry: Any, field: str) -> Event:
        self._check_table(entry, field, "a table {when = {...}, same = [[a, b], ...]}", EVENT_KEYS)
        when = self._required(entry, "when", field, Mapping) if "when" in entry else {}
        same = self._required(entry, "same", field, list) if "same" in entry else []
        states = {}
        for name, value in when.items():
            value = value if isinstance(value, list) else [value]
            if not all(isinstance(v, (str, int)) and not isinstance(v, bool) for v in value):
                raise DomainError(f"{field}.when.{name}", "a state name or a list of them", repr(value))
            states[name] = tuple(str(v) for v in value)
        for k, pair in enumerate(same):
            if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(f, str) for f in pair)):
                raise DomainError(f"{field}.same[{k}]", "a pair [option feature, option feature]", repr(pair))
        return Event(states, tuple(tuple(pair) for pair in same))

    def _pointer(self, entry: Any, field: str) -> Pointer:
        self._check_table(entry, field, "a table (name, slots, configurations)", POINTER_KEYS)
        name = self._required(entry, "name", field, str)
        slots = self._required(entry, "slots", field, list)
        configurations, labels = [], []
        for k, item in enumerate(self._required(entry, "configurations", field, list)):
            where = f"{field}.configurations[{k}]"
            if isinstance(item, list):
                configurations.append(tuple(item))
                labels.append("+".join(map(str, item)))
                continue
            if not isinstance(item, Mapping):
                raise DomainError(where, "a list of world features or a {foreach, features, label} table", type(item).__name__)
            for sub_field, sub in expand(item, self.ranges, where, self.constants):
                features = self._required(sub, "features", sub_field, list)
                configurations.append(tuple(features))
                labels.append(str(sub.get("label", "+".join(map(str, features)))))
        confirm = self._event(entry["confirm"], f"{field}.confirm") if "confirm" in entry else None
        truth = None
        if "truth" in entry:  # the label of the true configuration: the teacher's and the scores' (placeholders: integer parameters)
            truth = substitute(self._required(entry, "truth", field, str), {}, self.ranges, f"{field}.truth", self.constants)
            if truth not in labels:
                raise DomainError(
                    f"{field}.truth",
                    f"the label of one of the pointer's configurations ({', '.join(labels[:8])}{', ...' if len(labels) > 8 else ''})",
                    repr(truth),
                    did_you_mean(truth, labels),
                )
        return Pointer(name, tuple(slots), tuple(configurations), tuple(labels), confirm, truth)

    def _initial(self) -> tuple[InitialFactor, ...] | None:
        """Initial factors from ``[[initial]]`` entries (None: uniform over S).

        An entry names one ``variable`` with a ``state`` or a ``distribution``, or several
        ``variables`` with a joint ``table`` or a ``mechanism`` returning one (the mechanism is
        called with the last variable as the child and the others as parents, and its table
        must sum to one as a whole).
        """
        if "initial" not in self.data:
            return None
        factors: list[InitialFactor] = []
        seen: set[str] = set()
        for field, entry in self._entries("initial"):
            with self.out.attempt():
                names = (
                    [self._required(entry, "variable", field, str)]
                    if "variable" in entry
                    else self._required(entry, "variables", field, list)
                )
                for name in names:
                    if name not in self.space.names:
                        raise DomainError(f"{field}.variable", "a state variable", repr(name), did_you_mean(str(name), self.space.names))
                    if name in seen:
                        raise DomainError(f"{field}.variable", "one [[initial]] entry per variable", f"{name!r} again")
                seen.update(names)
                variables = [self.space.variable(n) for n in names]
                table = (
                    self._initial_distribution(variables[0], entry, field)
                    if "variable" in entry
                    else self._initial_joint(variables, entry, field)
                )
                factors.append(InitialFactor(tuple(self.space.position(n) for n in names), table))
        missing = [n for n in self.space.names if n not in seen]
        if missing and not self.out.problems:
            self.out.add("initial", "an entry for every variable (or no [[initial]] for uniform)", f"none for {missing}")
        return tuple(factors)

    def _initial_joint(self, variables: list[Variable], entry: Mapping[str, Any], field: str) -> np.ndarray:
        shape = tuple(v.card for v in variables)
        if "table" in entry:
            table = get_mechanism("table")(variables[-1], variables[:-1], {"values": entry["table"]}, f"{field}.table")
        elif "mechanism" in entry:
            mech = get_mechanism(self._required(entry, "mechanism", field, str), f"{field}.mechanism", self.providers)
            args = {k: self._resolve(v) for k, v in entry.get("args", {}).items()}
            table = mech(variables[-1], variables[:-1], args, f"{field}.args", tuple(self.parameters))
        else:
            raise DomainError(field, "a joint 'table' or a 'mechanism' for several variables", "neither")
        if table.shape != shape or not np.isfinite(table).all() or (table < 0).any() or abs(table.sum() - 1.0) > 1e-12:
            raise DomainError(
                field,
                f"a joint distribution of shape {list(shape)} summing to 1",
                f"shape {list(table.shape)} summing to {float(table.sum())!r}",
            )
        return table

    def _initial_distribution(self, var: Variable, entry: Mapping[str, Any], field: str) -> np.ndarray:
        if ("state" in entry) == ("distribution" in entry):
            raise DomainError(field, "exactly one of 'state' or 'distribution'", "both" if "state" in entry else "neither")
        dist = np.zeros(var.card)
        if "state" in entry:
            try:
                dist[var.index(entry["state"])] = 1.0
            except DomainError as exc:
                raise DomainError(f"{field}.state", exc.problem.expected, exc.problem.found, exc.problem.hint) from None
            return dist
        spec = entry["distribution"]
        if not isinstance(spec, Mapping):
            raise DomainError(f"{field}.distribution", "a table {state = probability}", repr(spec))
        for state, p in spec.items():
            try:
                dist[var.index(state)] = self._number(p, f"{field}.distribution.{state}", 0.0, 1.0)
            except DomainError as exc:
                raise DomainError(f"{field}.distribution", exc.problem.expected, exc.problem.found, exc.problem.hint) from None
        if abs(dist.sum() - 1.0) > 1e-12 or (dist < 0).any():
            raise DomainError(
                f"{field}.distribution", "non-negative probabilities summing to 1", f"{dist.tolist()} summing to {float(dist.sum())!r}"
            )
        return dist
