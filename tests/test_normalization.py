"""Every CPD row and every row of the flat export sums to one."""

import numpy as np
import pytest

import fmdp
from conftest import random_mdp


@pytest.mark.parametrize("name,params", [("coffee_robot", {}), ("sysadmin", {"n": 4}), ("sysadmin", {"n": 10})])
def test_cpd_rows_sum_to_one(name, params):
    mdp = fmdp.make(name, **params)
    for net in mdp.networks.values():
        for cpd in net.cpds.values():
            np.testing.assert_allclose(cpd.table.sum(axis=-1), 1.0, rtol=0, atol=1e-12)
            assert not cpd.table.flags.writeable


@pytest.mark.parametrize("mdp", [fmdp.make("coffee_robot"), fmdp.make("sysadmin", n=5), random_mdp(7, n_features=4, n_aux=2, intra=1.0)], ids=["coffee", "sysadmin5", "random"])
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
