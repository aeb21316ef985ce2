"""First-order moving-least-squares interpolation of fluid values at arbitrary points.

Used for the ghost particles' interpolation nodes (docs/model.md, Solid walls) and for pressure gauges
(section 6).  At a point x0 with fluid neighbours j inside the support R, with P_j = [1, x_j - x0, z_j - z0]:

    M = sum_j W_j V_j P_j P_j^T,     f(x0) = e_1^T M^-1 sum_j W_j V_j P_j f_j
                                          = sum_j (M^-1 e_1) . P_j W_j V_j f_j

(Belytschko et al. 1998), which reproduces constant and linear fields exactly.

Fallbacks, in order, when M is ill-conditioned (too few or collinear neighbours: a node above
the free surface, in a corner, behind a droplet):

* ``MLS_LINEAR`` (0): the neighbours spread in both directions (``SPREAD_MIN``) and the
  reciprocal 1-norm condition estimate of the scaled M >= ``RCOND_MIN``;
* ``MLS_SHEPARD`` (1): zeroth order, f = sum W V f / sum W V, when the sum of weights
  sum W V >= ``SHEPARD_MIN`` (a few per cent of a full support);
* ``MLS_EMPTY`` (2): no usable neighbours; the value is 0 (pressure zero, fluid at rest).

The work is split in two so that a point near a slab face is exact in parallel: every rank
sums the moments of its own particles (:func:`mls_moments`), the sums are added across ranks,
and :func:`mls_solve` turns them into values.  :func:`mls_interpolate` does both in one rank.
"""
import numpy as np
from numba import njit, prange

from .kernel import kernel_coefficients, kernel_support, kernel_w
from .neighbours import BLOCK, longest_list, pair_list, query_cells
from .visibility import hide_sources

MLS_LINEAR = 0
MLS_SHEPARD = 1
MLS_EMPTY = 2

#: Smallest reciprocal condition number of the h-scaled moment matrix accepted for linear MLS.
RCOND_MIN = 1e-3
#: Smallest Shepard sum sum_j W_j V_j (dimensionless; about 1 for a full support).
SHEPARD_MIN = 0.02
#: Smallest spread of the neighbours across their thinnest direction accepted for linear MLS:
#: the least eigenvalue of their weighted covariance in h units (about 0.3-0.5 for a full or
#: a half support, 0 for one neighbour or a row of them).  Below it det M and its cofactors
#: are both round-off, and so is the condition estimate built from them.
SPREAD_MIN = 1e-6


@njit(cache=True)
def _inv3_sym(a, b, c, d, e, f):
    """Inverse of the symmetric 3x3 matrix [[a,b,c],[b,d,e],[c,e,f]] and its determinant.

    Returns the six distinct entries of the inverse followed by the determinant.
    """
    A = d * f - e * e
    B = -(b * f - c * e)
    Cc = b * e - c * d
    det = a * A + b * B + c * Cc
    if det == 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    D = a * f - c * c
    E = -(a * e - b * c)
    F = a * d - b * b
    inv = 1.0 / det
    return A * inv, B * inv, Cc * inv, D * inv, E * inv, F * inv, det


#: Columns of a moment row: M's six entries, then (sum wv f, sum wv px f, sum wv pz f) per field.
N_MATRIX = 6


#: Fields one MLS call interpolates at most (pressure and the two velocity components).
MAX_FIELDS = 3


@njit(parallel=True, cache=True, fastmath=True)
def mls_moments(qx, qz, qvx, qvz, qcell, nbr_start, nbr, sx, sz, sV, skind, svx, svz, sgrp,
                fields, walls, kernel, h, mom):
    """MLS moment sums at the query points over the listed sources with ``skind == 0``.

    With P_j = [1, px, pz] = [1, (x_j - x0)/h, (z_j - z0)/h] and wv = W_j V_j, row q of
    ``mom`` (float64[nq, 6 + 3 nfield]) receives the upper triangle of M = sum wv P P^T
    (m00, m01, m02, m11, m12, m22) and, for each field f, sum wv P f_j.  Moments add across
    disjoint source sets, which is what makes the parallel gauge exact.  A query is seen from
    ``(qvx, qvz)`` (a gauge on a face: a hair into the fluid), and sources hidden from it by a
    thin solid are left out (:mod:`psph.kernels.visibility`).  ``qcell`` is each query's
    cell and ``nbr_start, nbr`` its candidate sources
    (:func:`psph.kernels.neighbours.pair_list`); at most :data:`MAX_FIELDS` fields.
    As in the rate loops the candidates are gathered first and a source that does not count
    (beyond R, not fluid, hidden) weighs nothing, so the sums have no branch.
    """
    nq = qx.shape[0]
    nfield = fields.shape[0]
    if nfield > MAX_FIELDS:
        raise ValueError("mls_moments: at most 3 fields")
    R = kernel_support(kernel) * h
    r2max = R * R
    far = 2.0 * R
    inv_h = 1.0 / h
    C, a = kernel_coefficients(kernel, h)
    wall_start, cell_faces, faces, allow = walls
    nmax = longest_list(nbr_start)
    for blk in prange((nq + BLOCK - 1) // BLOCK):
        b = np.zeros((3 + MAX_FIELDS, nmax))
        brx, brz, bV = b[0], b[1], b[2]
        for q in range(blk * BLOCK, min(nq, (blk + 1) * BLOCK)):
            x0 = qx[q]
            z0 = qz[q]
            cq = qcell[q]
            wlo = wall_start[cq]
            whi = wall_start[cq + 1]
            k0 = nbr_start[q]
            n = nbr_start[q + 1] - k0
            for k in range(n):
                j = nbr[k0 + k]
                brx[k] = sx[j] - x0
                brz[k] = sz[j] - z0
                bV[k] = sV[j] if skind[j] == 0 else 0.0
                for f in range(nfield):
                    b[3 + f, k] = fields[f, j]
            if whi > wlo:
                hide_sources(qvx[q], qvz[q], -1, x0, z0, 1.0, nbr, k0, n, brx, brz, bV, r2max,
                             far, svx, svz, sgrp, wlo, whi, cell_faces, faces, allow)
            m0 = 0.0
            m1 = 0.0
            m2 = 0.0
            m3 = 0.0
            m4 = 0.0
            m5 = 0.0
            f0 = 0.0
            f1 = 0.0
            f2 = 0.0
            g0 = 0.0
            g1 = 0.0
            g2 = 0.0
            e0 = 0.0
            e1 = 0.0
            e2 = 0.0
            bf0, bf1, bf2 = b[3], b[3 + min(1, nfield - 1)], b[3 + min(2, nfield - 1)]
            for k in range(n):
                rx = brx[k]
                rz = brz[k]
                r2 = rx * rx + rz * rz
                inside = r2 < r2max
                wv = kernel_w(kernel, r2 if inside else r2max, C, a) * (bV[k] if inside else 0.0)
                px = rx * inv_h
                pz = rz * inv_h
                m0 += wv
                m1 += wv * px
                m2 += wv * pz
                m3 += wv * px * px
                m4 += wv * px * pz
                m5 += wv * pz * pz
                v = wv * bf0[k]
                f0 += v
                f1 += v * px
                f2 += v * pz
                v = wv * bf1[k]
                g0 += v
                g1 += v * px
                g2 += v * pz
                v = wv * bf2[k]
                e0 += v
                e1 += v * px
                e2 += v * pz
            mom[q, 0] = m0
            mom[q, 1] = m1
            mom[q, 2] = m2
            mom[q, 3] = m3
            mom[q, 4] = m4
            mom[q, 5] = m5
            sums = (f0, f1, f2, g0, g1, g2, e0, e1, e2)
            for c in range(3 * nfield):
                mom[q, N_MATRIX + c] = sums[c]


@njit(parallel=True, cache=True)
def mls_solve(mom, out, status):
    """Values ``out[f, q]`` and ``status[q]`` from summed moments (see :func:`mls_moments`).

    f = a . (sum wv P f) with a = M^-1 e_1 when the neighbours' weighted covariance about
    their centroid, C = (M_11 - m m^T / m00) / m00 (m = (m01, m02), h units), has its least
    eigenvalue at least ``SPREAD_MIN`` and the reciprocal 1-norm condition number of the
    h-scaled M is at least ``RCOND_MIN``; else Shepard, a = e_1 / m00, when m00 >=
    ``SHEPARD_MIN``; else 0 with ``MLS_EMPTY``.

    The spread comes first because one neighbour, or several on a line, make M singular in
    exact arithmetic, and then det M and its cofactors are both round-off: the condition
    estimate comes out anywhere (reciprocal condition 1e-4 to 0.5 for a single neighbour).
    A single neighbour then took the linear branch in about 70 % of cases, by the last bits;
    that branch returns the neighbour's value too, but has no weight floor, so a node whose
    only neighbour sat at its support's edge was that value or empty by round-off
    (docs/model.md, Solid walls, "When the MLS is linear").
    """
    nq = mom.shape[0]
    nfield = out.shape[0]
    for q in prange(nq):
        m00 = mom[q, 0]
        m01 = mom[q, 1]
        m02 = mom[q, 2]
        m11 = mom[q, 3]
        m12 = mom[q, 4]
        m22 = mom[q, 5]
        i00, i01, i02, i11, i12, i22, det = _inv3_sym(m00, m01, m02, m11, m12, m22)
        # 1-norm condition estimate: ||M||_1 ||M^-1||_1
        n1 = max(abs(m00) + abs(m01) + abs(m02), abs(m01) + abs(m11) + abs(m12),
                 abs(m02) + abs(m12) + abs(m22))
        ni = max(abs(i00) + abs(i01) + abs(i02), abs(i01) + abs(i11) + abs(i12),
                 abs(i02) + abs(i12) + abs(i22))
        spread = 0.0
        if m00 > 0.0:
            cxx = (m11 - m01 * m01 / m00) / m00
            cxz = (m12 - m01 * m02 / m00) / m00
            czz = (m22 - m02 * m02 / m00) / m00
            spread = 0.5 * (cxx + czz) - np.sqrt(0.25 * (cxx - czz) ** 2 + cxz * cxz)
        if (spread >= SPREAD_MIN and det != 0.0 and n1 * ni > 0.0
                and 1.0 / (n1 * ni) >= RCOND_MIN):
            st = MLS_LINEAR
            a0 = i00
            a1 = i01
            a2 = i02
        elif m00 >= SHEPARD_MIN:
            st = MLS_SHEPARD
            a0 = 1.0 / m00
            a1 = 0.0
            a2 = 0.0
        else:
            st = MLS_EMPTY
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
        for f in range(nfield):
            k = N_MATRIX + 3 * f
            out[f, q] = a0 * mom[q, k] + a1 * mom[q, k + 1] + a2 * mom[q, k + 2]
        status[q] = st


def mls_interpolate(qx, qz, qvx, qvz, sx, sz, sV, skind, svx, svz, sgrp, fields, xmin, zmin,
                    cell, ncx, cell_start, walls, kernel, h, out, status, lists=None):
    """Interpolate ``fields`` (float64[nfield, ns], sorted-source order) at the query points.

    Only sources with ``skind == 0`` (fluid, including halo fluid) contribute; moments and
    solve in one go (:func:`mls_moments`, :func:`mls_solve`).

    Parameters
    ----------
    qx, qz : float64[nq]
        Query points.
    out : float64[nfield, nq]
        Interpolated values (output).
    status : int64[nq]
        MLS_LINEAR, MLS_SHEPARD or MLS_EMPTY per point (output).
    lists : tuple, optional
        ``(qcell, nbr_start, nbr)`` of the queries, when the caller has them (a step keeps
        the ghost nodes' lists over its stages); else they are built here.
    """
    if lists is None:
        ncz = (len(cell_start) - 1) // ncx
        qcell = query_cells(qx, qz, xmin, zmin, cell, ncx, ncz)
        lists = (qcell,) + pair_list(qx, qz, qcell, sx, sz, kernel_support(kernel) * h, ncx,
                                        cell_start)
    qcell, nbr_start, nbr = lists
    mom = np.empty((len(qx), N_MATRIX + 3 * fields.shape[0]))
    mls_moments(qx, qz, qvx, qvz, qcell, nbr_start, nbr, sx, sz, sV, skind, svx, svz, sgrp,
                fields, walls, kernel, h, mom)
    mls_solve(mom, out, status)
