"""Indexed families: foreach, placeholders, cyclic offsets, and their errors."""

import pytest

from fmdp import DomainError
from fmdp.formats.templates import IndexRange, expand, substitute

RANGES = {"i": IndexRange("i", 1, 4, cyclic=True), "k": IndexRange("k", 0, 2)}


def test_cyclic_offsets_wrap_around_the_ring():
    assert [substitute("c{i-1}", {"i": i}, RANGES, "f") for i in (1, 2, 4)] == ["c4", "c1", "c3"]
    assert substitute("c{ i + 1 }", {"i": 4}, RANGES, "f") == "c1"


def test_non_cyclic_offsets_must_stay_in_range():
    assert substitute("x{k+2}", {"k": 0}, RANGES, "f") == "x2"
    with pytest.raises(DomainError, match="declare the index cyclic"):
        substitute("x{k+1}", {"k": 2}, RANGES, "f")


def test_foreach_expands_every_string_and_the_product():
    out = list(expand({"foreach": ["i", "k"], "name": "a{i}_{k}", "parents": ["c{i}"], "args": {"of": "c{i+1}"}}, RANGES, "cpds[0]"))
    assert len(out) == 12
    field, entry = out[0]
    assert field == "cpds[0]{i=1,k=0}" and entry == {"name": "a1_0", "parents": ["c1"], "args": {"of": "c2"}}


def test_unknown_index_and_placeholder():
    with pytest.raises(DomainError, match="did you mean 'i'"):
        list(expand({"foreach": "ii", "name": "x"}, RANGES, "f"))
    with pytest.raises(DomainError, match="placeholder"):
        list(expand({"foreach": "i", "name": "x{j}"}, RANGES, "f"))


def test_skipped_values_and_parameter_placeholders():
    ranges = {"k": IndexRange("k", 1, 5, skip=frozenset({2, 4}))}
    out = [entry["name"] for _, entry in expand({"foreach": "k", "name": "o{k}", "after": "o{CHASER+1}"}, ranges, "f", {"CHASER": 2})]
    assert out == ["o1", "o3", "o5"]
    assert substitute("o{CHASER}", {}, ranges, "f", {"CHASER": 2}) == "o2"
    with pytest.raises(DomainError, match="did you mean 'CHASER'"):
        substitute("o{CHASR}", {}, ranges, "f", {"CHASER": 2})
