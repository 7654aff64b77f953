"""CPDs against their laws by hand, and every row of the flat export sums to one."""

import numpy as np
import pytest

import fmdp
from helpers import random_mdp


@pytest.mark.parametrize("n", [4, 10])
def test_sysadmin_cpds_are_the_ippc_law_by_hand(n):
    """Each computer's CPD against the IPPC 2011 running law computed by hand (the coffee robot's
    CPDs are checked against SPUDD's coffee.dat in test_spudd): up stays up with
    0.45 + 0.5 (1 + up neighbour) / 2, down comes back with 0.05, a reboot brings it up."""
    mdp = fmdp.make("sysadmin", n=n)
    for i in range(1, n + 1):
        running = mdp.networks["noop"].cpds[f"c{i}"]
        assert running.parents == (f"c{i}", f"c{(i - 2) % n + 1}")
        up = {(1, 1): 0.45 + 0.5 * 2 / 2, (1, 0): 0.45 + 0.5 * 1 / 2, (0, 1): 0.05, (0, 0): 0.05}
        for (me, neighbour), p_up in up.items():
            assert running.table[me, neighbour].tolist() == pytest.approx([1 - p_up, p_up], abs=1e-15)
        assert not running.table.flags.writeable
        rebooted = mdp.networks[f"reboot{i}"].cpds[f"c{i}"]
        assert np.all(rebooted.table[..., 1] == 1.0)
        assert mdp.networks[f"reboot{i % n + 1}"].cpds[f"c{i}"] is running  # one object, shared by the other actions


@pytest.mark.parametrize(
    "mdp",
    [fmdp.make("coffee_robot"), fmdp.make("sysadmin", n=5), random_mdp(7, n_features=4, n_aux=2, intra=1.0)],
    ids=["coffee", "sysadmin5", "random"],
)
def test_flat_rows_sum_to_one(mdp):
    flat = mdp.to_flat()
    assert flat.P.shape == (len(mdp.actions), mdp.space.size, mdp.space.size)
    np.testing.assert_allclose(flat.P.sum(axis=2), 1.0, rtol=0, atol=1e-12)
    assert flat.initial.sum() == pytest.approx(1.0, abs=1e-12)


def test_compiled_tables_are_frozen(coffee):
    for model in coffee.compiled:
        for node in model.nodes:
            for arr in (node.prob, node.log_prob, node.cumulative, node.argmax, node.parents, node.strides, node.block):
                assert not arr.flags.writeable


def test_flat_export_refuses_past_its_limit_with_the_size():
    mdp = fmdp.make("sysadmin", n=10)
    with pytest.raises(fmdp.DomainError) as err:
        mdp.to_flat(max_bytes=1_000_000)
    assert "92,364,800 bytes" in str(err.value) and "1,000,000" in str(err.value)
    big = fmdp.make("sysadmin", n=16)  # 11 GB: over the default limit
    with pytest.raises(fmdp.DomainError, match="need"):
        big.to_flat()
