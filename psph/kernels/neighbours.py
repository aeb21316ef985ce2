"""Cell-linked-list neighbour search on plain arrays.

Particles are binned into square cells of side ``cell`` (>= the support radius 3h) on a grid
of ``ncx`` x ``ncz`` cells whose lower-left corner is ``(xmin, zmin)``.  A counting sort gives
``order`` (particle indices in cell order, x fastest) and ``cell_start`` (CSR offsets, length
``ncx*ncz + 1``).  Because cells are numbered row by row, the three cells ``cx-1..cx+1`` of one
row are contiguous in sorted order, so a pair loop visits three contiguous index ranges.
"""
import math

import numpy as np
from numba import njit


def grid_for(x, z, cell, pad=1):
    """Grid origin and size covering all points with ``pad`` empty cells around them.

    Returns ``(xmin, zmin, ncx, ncz)``.
    """
    xmin = float(np.min(x)) - pad * cell
    zmin = float(np.min(z)) - pad * cell
    ncx = int(math.floor((float(np.max(x)) - xmin) / cell)) + 1 + pad
    ncz = int(math.floor((float(np.max(z)) - zmin) / cell)) + 1 + pad
    return xmin, zmin, ncx, ncz


@njit(cache=True)
def bin_particles(x, z, xmin, zmin, cell, ncx, ncz):
    """Counting sort of particles into cells.

    Returns
    -------
    order : int64[n]
        Particle indices sorted by cell (stable within a cell).
    cell_start : int64[ncx*ncz + 1]
        ``order[cell_start[c]:cell_start[c+1]]`` are the particles in cell ``c``.
    cell_of : int64[n]
        Cell index of each particle (in input order).
    """
    n = x.shape[0]
    nc = ncx * ncz
    cell_of = np.empty(n, dtype=np.int64)
    counts = np.zeros(nc + 1, dtype=np.int64)
    for i in range(n):
        cx = int((x[i] - xmin) / cell)
        cz = int((z[i] - zmin) / cell)
        if cx < 0:
            cx = 0
        elif cx >= ncx:
            cx = ncx - 1
        if cz < 0:
            cz = 0
        elif cz >= ncz:
            cz = ncz - 1
        c = cz * ncx + cx
        cell_of[i] = c
        counts[c + 1] += 1
    cell_start = np.empty(nc + 1, dtype=np.int64)
    cell_start[0] = 0
    for c in range(nc):
        cell_start[c + 1] = cell_start[c] + counts[c + 1]
    fill = cell_start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cell_of[i]
        order[fill[c]] = i
        fill[c] += 1
    return order, cell_start, cell_of


@njit(cache=True)
def row_range(cx, cz, ncx, ncz, cell_start):
    """Sorted-index range [lo, hi) of the cells (cx-1..cx+1, cz) of one row, clipped to the grid."""
    if cz < 0 or cz >= ncz:
        return 0, 0
    c0 = cx - 1
    c1 = cx + 1
    if c0 < 0:
        c0 = 0
    if c1 > ncx - 1:
        c1 = ncx - 1
    base = cz * ncx
    return cell_start[base + c0], cell_start[base + c1 + 1]


@njit(cache=True)
def cell_coords(xq, zq, xmin, zmin, cell, ncx, ncz):
    """Integer cell coordinates of a query point, clipped to the grid."""
    cx = int((xq - xmin) / cell)
    cz = int((zq - zmin) / cell)
    cx = min(max(cx, 0), ncx - 1)
    cz = min(max(cz, 0), ncz - 1)
    return cx, cz


@njit(cache=True)
def neighbour_lists(xq, zq, sx, sz, radius, xmin, zmin, cell, ncx, ncz, cell_start):
    """All sorted-source indices within ``radius`` of each query point (testing aid).

    Returns CSR ``(offsets, idx)``; excludes exact coincidence only when the query is a source
    at the same location (distance 0 is kept, as the pair loops skip it themselves).
    """
    nq = xq.shape[0]
    r2max = radius * radius
    counts = np.zeros(nq + 1, dtype=np.int64)
    for q in range(nq):
        cx, cz = cell_coords(xq[q], zq[q], xmin, zmin, cell, ncx, ncz)
        for dz in range(-1, 2):
            lo, hi = row_range(cx, cz + dz, ncx, ncz, cell_start)
            for j in range(lo, hi):
                ddx = xq[q] - sx[j]
                ddz = zq[q] - sz[j]
                if ddx * ddx + ddz * ddz < r2max:
                    counts[q + 1] += 1
    offsets = np.cumsum(counts)
    idx = np.empty(offsets[-1], dtype=np.int64)
    fill = offsets[:-1].copy()
    for q in range(nq):
        cx, cz = cell_coords(xq[q], zq[q], xmin, zmin, cell, ncx, ncz)
        for dz in range(-1, 2):
            lo, hi = row_range(cx, cz + dz, ncx, ncz, cell_start)
            for j in range(lo, hi):
                ddx = xq[q] - sx[j]
                ddz = zq[q] - sz[j]
                if ddx * ddx + ddz * ddz < r2max:
                    idx[fill[q]] = j
                    fill[q] += 1
    return offsets, idx


def cell_size(h):
    """Cell side for a support of 3h: a hair (1e-9 relative) above it, so that round-off in
    the cell index never puts two particles closer than 3h two cells apart."""
    from .kernel import SUPPORT
    return SUPPORT * h * (1.0 + 1e-9)
