"""Encode/decode between assignments, value vectors and flat indices."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fmdp import DomainError, StateSpace, Variable


@given(st.lists(st.integers(1, 5), min_size=1, max_size=6))
def test_encode_decode_round_trip(cards):
    space = StateSpace(tuple(Variable(f"v{i}", tuple(map(str, range(c)))) for i, c in enumerate(cards)))
    flat = np.arange(space.size)
    values = space.decode(flat)
    assert (space.encode(values) == flat).all()
    assert len({tuple(v) for v in values}) == space.size
    if cards[-1] > 1:  # the last variable varies fastest
        assert values[1, -1] == 1 and (values[1, :-1] == 0).all()


def test_assignment_round_trip_and_errors():
    space = StateSpace((Variable("a", ("x", "y")), Variable("b", ("p", "q", "r"))))
    v = space.values({"a": "y", "b": "r"})
    assert space.encode(v) == 5 and space.assignment(v) == {"a": "y", "b": "r"}
    with pytest.raises(DomainError, match="did you mean 'b'"):
        space.values({"a": "y", "bb": "r"})
    with pytest.raises(DomainError, match="no value for"):
        space.values({"a": "y"})
    with pytest.raises(DomainError, match="did you mean 'r'"):
        space.values({"a": "y", "b": "rr"})
    with pytest.raises(DomainError, match="an index in 0..2"):
        space.encode([0, 3])
    with pytest.raises(DomainError, match="distinct variable names"):
        StateSpace((Variable("a", ("x",)), Variable("a", ("y",))))
