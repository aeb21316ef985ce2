"""Slab decomposition: the pure functions of psph/parallel/decomposition.py."""
import math

import numpy as np
import pytest

from psph.parallel.decomposition import (balanced_cuts, imbalance, owner_of, slab_bounds,
                                         uniform_cuts)


def test_uniform_cuts_and_owner():
    cuts = uniform_cuts(0.0, 3.0, 3)
    assert cuts[0] == -math.inf and cuts[-1] == math.inf
    assert np.allclose(cuts[1:-1], [1.0, 2.0])
    x = np.array([-5.0, 0.0, 0.999, 1.0, 1.5, 2.0, 9.0])
    assert owner_of(x, cuts).tolist() == [0, 0, 0, 1, 1, 2, 2]
    assert slab_bounds(cuts, 1) == (1.0, 2.0)


def test_one_rank_owns_everything():
    cuts = uniform_cuts(0.0, 1.0, 1)
    assert owner_of(np.array([-1e9, 0.5, 1e9]), cuts).tolist() == [0, 0, 0]


def test_balanced_cuts_equalise_a_skewed_flume():
    """Most particles in the first metre (a caisson's chamber, a dense region)."""
    edges = np.linspace(0.0, 10.0, 101)
    counts = np.where(edges[:-1] < 1.0, 50.0, 5.0)
    cuts = balanced_cuts(edges, counts, 4)
    per_rank = [counts[(edges[:-1] >= cuts[r]) & (edges[:-1] < cuts[r + 1])].sum()
                for r in range(4)]
    assert sum(per_rank) == counts.sum()
    assert imbalance(per_rank) < 1.1
    assert np.all(np.diff(cuts) > 0)
    assert np.all(np.isin(cuts[1:-1], edges))


def test_balanced_cuts_never_leave_a_slab_empty_of_bins():
    edges = np.linspace(0.0, 1.0, 11)
    counts = np.zeros(10)
    counts[0] = 100.0  # everything in one bin
    cuts = balanced_cuts(edges, counts, 3)
    assert np.all(np.diff(cuts) > 0)


@pytest.mark.parametrize("counts, expect", [([10, 10], 1.0), ([30, 10], 1.5), ([0, 0], 1.0)])
def test_imbalance(counts, expect):
    assert imbalance(counts) == pytest.approx(expect)


def test_particle_state_columns_round_trip_every_id_bit():
    """Migration moves a particle as float64 columns: the id (63 bits) and every field come
    back bitwise, and take() keeps rows in the order given."""
    from psph.particles import FIELDS, ParticleState, join_id, split_id
    rng = np.random.default_rng(3)
    ids = np.array([0, 1, (1 << 26) - 1, 1 << 26, (1 << 62) + 12345, (1 << 63) - 1],
                   dtype=np.int64)
    assert np.array_equal(join_id(*split_id(ids)), ids)
    n = len(ids)
    state = ParticleState(ids, **{name: rng.standard_normal(n) for name in FIELDS})
    before = {k: v.copy() for k, v in state.arrays().items()}
    cols = state.columns()
    assert cols.shape == (len(FIELDS) + 2, n)
    other = ParticleState(np.zeros(0, np.int64), **{name: np.zeros(0) for name in FIELDS})
    other.set_columns(cols)
    for k, v in before.items():
        assert np.array_equal(other.arrays()[k], v), k
    order = np.array([5, 0, 3])
    other.take(order)
    assert np.array_equal(other.id, ids[order])
    assert np.array_equal(other.rho, before["rho"][order])
    # a stage's packed rows replace the leading fields only
    stage = tuple(np.full(len(order), float(i)) for i in range(5))
    packed = other.packed(stage)
    assert np.array_equal(packed[:5], np.array(stage))
    assert np.array_equal(packed[5], other.m) and np.array_equal(packed[6], other.beta)
