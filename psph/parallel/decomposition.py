"""1-D slab decomposition along the flume (x): tiny pure functions, no MPI.

A decomposition is the array ``cuts`` of ``size + 1`` face positions, ``cuts[0] = -inf`` and
``cuts[size] = +inf``; rank r owns the particles with ``cuts[r] <= x < cuts[r + 1]``.
"""
import math

import numpy as np


def uniform_cuts(xmin, xmax, size):
    """Faces that split [xmin, xmax] into ``size`` slabs of equal width."""
    inner = xmin + (xmax - xmin) * np.arange(1, size) / size
    return np.concatenate([[-math.inf], inner, [math.inf]])


def slab_bounds(cuts, rank):
    """``(lo, hi)`` of a rank's slab."""
    return float(cuts[rank]), float(cuts[rank + 1])


def owner_of(x, cuts):
    """Rank that owns each position (vectorised): the slab with lo <= x < hi."""
    return np.searchsorted(cuts[1:-1], x, side="right")


def balanced_cuts(edges, counts, size):
    """Faces that give every slab about the same count.

    Parameters
    ----------
    edges : float64[nb + 1]
        Bin edges along x (a face is always placed on an edge).
    counts : float64[nb]
        Particles (or measured cost) per bin, summed over all ranks.
    size : int
        Number of slabs.

    Each inner face r sits on the first edge where the cumulative count reaches r/size of
    the total; faces never coincide, so no slab is empty while there are at least ``size``
    non-empty bins.
    """
    cum = np.concatenate([[0.0], np.cumsum(counts, dtype=np.float64)])
    total = cum[-1]
    inner = []
    prev = 0
    for r in range(1, size):
        k = int(np.searchsorted(cum, total * r / size, side="left"))
        k = min(max(k, prev + 1), len(edges) - 1 - (size - r))
        inner.append(edges[k])
        prev = k
    return np.concatenate([[-math.inf], np.asarray(inner, dtype=np.float64), [math.inf]])


def imbalance(counts_per_rank):
    """max / mean of the per-rank counts (1 is perfect; 0 ranks -> 1)."""
    c = np.asarray(counts_per_rank, dtype=np.float64)
    mean = c.mean() if len(c) else 0.0
    return float(c.max() / mean) if mean > 0 else 1.0
