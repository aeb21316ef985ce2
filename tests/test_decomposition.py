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
