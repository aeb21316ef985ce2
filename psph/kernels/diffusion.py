"""Density-diffusion terms D_i of the continuity equation (docs/model.md, Density diffusion, eqs. 9-18).

All formulations are evaluated once per RK4 step from the state at its start and frozen over
the four stages (eq. 6).  The sign follows docs/model.md: psi_ij uses r_ji, which makes the first
part a Laplacian and makes the renormalised form vanish on linear density fields.

Formulation codes (see :data:`FORMULATIONS`):

* ``MORRIS`` (MO, AN and HY share it, they differ only in beta):
  D_i = delta h c0 sum_j psi_ij . grad_i W_ij V_j,
  psi_ij = 2 (rho_j - rho_i) r_ji / |r_ij|^2 - (beta_i G_i + beta_j G_j),
  with G the renormalised density gradient (eq. 16); HY with ``hy_blend = "particle"``
  uses beta_i (G_i + G_j).
* ``GR`` (Groenenboom and Cartwright, eq. 9):
  D_i = 2 delta_GR dt sum_j (p_j - p_i) r_ji . grad_i W_ij / |r_ij|^2 V_j.
* ``FE`` (Ferrari et al. 2009, Rusanov-type flux with the pair sound speed c_ij = c0 for the
  linear state equation):
  D_i = delta_FE c0 sum_j (rho_j - rho_i) r_ji . grad_i W_ij / |r_ij| V_j,
  Ferrari's form has no tunable coefficient (delta_FE = 1); psph exposes it as the scene key
  ``numerics.delta_fe`` (default 1) and does not tie it to ``numerics.delta``.
"""
import math

import numpy as np
from numba import njit, prange

from .kernel import kernel_coefficients, kernel_f, kernel_support
from .neighbours import BLOCK, longest_list
from .visibility import hide_sources

NONE = 0
MORRIS = 1
GR = 2
FE = 3

#: Scene name -> kernel code.
FORMULATIONS = {"none": NONE, "MO": MORRIS, "AN": MORRIS, "HY": MORRIS, "GR": GR, "FE": FE}

#: det(B_i) below which the renormalisation matrix is treated as singular (B = I for a full
#: support; about 0.25 on a flat free surface; isolated or splashing particles fall below).
L_DET_MIN = 0.05


def delta_an_range(alpha):
    """Stable range of delta_AN for the Gaussian kernel (eq. 17, Antuono et al. 2012):

    alpha^3 / 27 < delta_AN < 9 / (2 pi^2) (alpha / 2 + 3 / (2 pi)).
    Returns ``(low, high)``.
    """
    return alpha ** 3 / 27.0, 9.0 / (2.0 * math.pi ** 2) * (alpha / 2.0 + 3.0 / (2.0 * math.pi))


@njit(parallel=True, cache=True, fastmath=True)
def renormalised_gradient(qk, nbr_start, nbr, sx, sz, srho, sV, svx, svz, sgrp, scell, walls, kernel, h,
                          gx_out, gz_out, ill):
    """Renormalised density gradient <grad rho>^L at the sorted sources ``qk`` (eq. 16).

    G_i = L_i sum_j (rho_j - rho_i) grad_i W_ij V_j,   L_i = [sum_j r_ji (x) grad_i W_ij V_j]^-1.

    ``qk`` are the sources with beta > 0 (the others need no gradient, so MO scenes never pay
    for it) and ``nbr_start, nbr`` their candidate sources
    (:func:`psph.kernels.neighbours.pair_list`); ``gx_out, gz_out, ill`` are indexed by
    source and written at ``qk`` only.  Where det(B_i) < :data:`L_DET_MIN` (too few
    neighbours to define a gradient, e.g. a detached droplet) G_i is set to zero and
    ``ill = 1``: the pair then falls back to the plain Laplacian (the MO form), which is
    diffusive and needs no gradient.  Pairs hidden by a thin solid (``svx, svz, sgrp,
    walls``: :mod:`psph.kernels.visibility`) are left out.  Gathered and summed without
    branches as the rates are (:func:`psph.kernels.rates.fluid_rates`).
    """
    nq = qk.shape[0]
    R = kernel_support(kernel) * h
    r2max = R * R
    far = 2.0 * R
    C, a = kernel_coefficients(kernel, h)
    wall_start, cell_faces, faces, allow = walls
    nmax = longest_list(nbr_start)
    for blk in prange((nq + BLOCK - 1) // BLOCK):
        buf = np.empty((4, nmax))
        brx, brz, bdr, bV = buf[0], buf[1], buf[2], buf[3]
        for q in range(blk * BLOCK, min(nq, (blk + 1) * BLOCK)):
            k = qk[q]
            xk = sx[k]
            zk = sz[k]
            rk = srho[k]
            c = scell[k]
            wlo = wall_start[c]
            whi = wall_start[c + 1]
            k0 = nbr_start[q]
            n = nbr_start[q + 1] - k0
            for m in range(n):
                j = nbr[k0 + m]
                brx[m] = xk - sx[j]
                brz[m] = zk - sz[j]
                bdr[m] = srho[j] - rk
                bV[m] = sV[j]
            if whi > wlo:
                hide_sources(svx[k], svz[k], sgrp[k], xk, zk, -1.0, nbr, k0, n, brx, brz, bV,
                             r2max, far, svx, svz, sgrp, wlo, whi, cell_faces, faces, allow)
            b11 = 0.0
            b12 = 0.0
            b22 = 0.0
            g1 = 0.0
            g2 = 0.0
            for m in range(n):
                rx = brx[m]
                rz = brz[m]
                r2 = rx * rx + rz * rz
                inside = r2 < r2max and r2 > 0.0
                Vj = bV[m] if inside else 0.0
                FV = kernel_f(kernel, r2 if inside else r2max, C, a) * Vj
                # r_ji (x) grad_i W: r_ji = -r_ij, grad_i W = F r_ij (B is symmetric)
                b11 -= rx * rx * FV
                b12 -= rx * rz * FV
                b22 -= rz * rz * FV
                g1 += bdr[m] * FV * rx
                g2 += bdr[m] * FV * rz
            det = b11 * b22 - b12 * b12
            if det < L_DET_MIN:
                gx_out[k] = 0.0
                gz_out[k] = 0.0
                ill[k] = 1
                continue
            # L = B^-1 applied to the raw gradient
            gx_out[k] = (b22 * g1 - b12 * g2) / det
            gz_out[k] = (-b12 * g1 + b11 * g2) / det
            ill[k] = 0


@njit(parallel=True, cache=True)
def diffusion_sources(sx, sz, srho, sp, sV, sbeta, sgx, sgz, mode, out):
    """The diffusion term's source table, one row per sorted source (float64[ns, 6]):
    x, z, the diffused field (p for GR, rho otherwise), beta G_x, beta G_z and V.  One row
    per source keeps a candidate's values together for the gather, as
    :func:`psph.kernels.sources.rate_sources` does for the rates."""
    for k in prange(sx.shape[0]):
        out[k, 0] = sx[k]
        out[k, 1] = sz[k]
        out[k, 2] = sp[k] if mode == GR else srho[k]
        out[k, 3] = sbeta[k] * sgx[k]
        out[k, 4] = sbeta[k] * sgz[k]
        out[k, 5] = sV[k]


@njit(parallel=True, cache=True, fastmath=True)
def diffusion_rate(x, z, rho, p, beta, cell_of, nbr_start, nbr, src, gxi, gzi, svx, svz, sgrp,
                   walls, kernel, h, c0, coef, mode, particle_blend, D):
    """Frozen diffusive term D_i for every fluid particle (writes ``D``).

    Parameters
    ----------
    src : float64[ns, 6]
        The sorted sources' table of :func:`diffusion_sources`.
    cell_of, nbr_start, nbr
        Binned cell and candidate sources of each fluid particle
        (:func:`psph.kernels.neighbours.pair_list`).
    gxi, gzi : float64[nf]
        Renormalised gradient of each fluid particle (zero where unused).
    coef : float
        ``delta h c0`` for MORRIS, ``2 delta_GR dt`` for GR, ``delta_FE c0`` for FE.
    mode : int
        One of NONE, MORRIS, GR, FE.
    particle_blend : bool
        MORRIS: the table holds G_j (not beta_j G_j) and the pair's gradient part is
        beta_i (G_i + G_j).  On a linear field the pair form's sum is
        -(grad beta) . G delta h c0 wherever beta varies (sum_j beta_j grad_i W_ij V_j is
        the SPH gradient of beta); weighing at i keeps it zero, at the price of pairs that
        are no longer antisymmetric where beta_i differs from beta_j.
    svx, svz, sgrp, walls
        Visibility across thin solids (:mod:`psph.kernels.visibility`).
    """
    nf = x.shape[0]
    R = kernel_support(kernel) * h
    r2max = R * R
    far = 2.0 * R
    C, a = kernel_coefficients(kernel, h)
    wall_start, cell_faces, faces, allow = walls
    nmax = longest_list(nbr_start)
    for blk in prange((nf + BLOCK - 1) // BLOCK):
        # gather buffers: r_ij, the density or pressure difference, beta G summed, V_j
        b = np.empty((6, nmax))
        brx, brz, bdf, bgx, bgz, bV = b[0], b[1], b[2], b[3], b[4], b[5]
        for i in range(blk * BLOCK, min(nf, (blk + 1) * BLOCK)):
            if mode == NONE:
                D[i] = 0.0
                continue
            xi = x[i]
            zi = z[i]
            fi = p[i] if mode == GR else rho[i]
            bi = beta[i]
            bgxi = bi * gxi[i]
            bgzi = bi * gzi[i]
            bj = bi if particle_blend else 1.0
            ci = cell_of[i]
            wlo = wall_start[ci]
            whi = wall_start[ci + 1]
            k0 = nbr_start[i]
            n = nbr_start[i + 1] - k0
            for k in range(n):
                j = nbr[k0 + k]
                brx[k] = xi - src[j, 0]
                brz[k] = zi - src[j, 1]
                bdf[k] = src[j, 2] - fi
                bgx[k] = bgxi + bj * src[j, 3]
                bgz[k] = bgzi + bj * src[j, 4]
                bV[k] = src[j, 5]
            if whi > wlo:
                hide_sources(xi, zi, -1, xi, zi, -1.0, nbr, k0, n, brx, brz, bV, r2max, far,
                             svx, svz, sgrp, wlo, whi, cell_faces, faces, allow)
            s = 0.0
            for k in range(n):
                rx = brx[k]
                rz = brz[k]
                r2 = rx * rx + rz * rz
                inside = r2 < r2max and r2 > 0.0
                # a source beyond R (or i itself) weighs nothing: V_j = 0 zeroes its term
                Vj = bV[k] if inside else 0.0
                r2 = r2 if inside else r2max
                FV = kernel_f(kernel, r2, C, a) * Vj
                if mode == MORRIS:
                    # psi . grad W = -2 (rho_j - rho_i) F - (bG_i + bG_j) . r_ij F
                    s += -(2.0 * bdf[k] + bgx[k] * rx + bgz[k] * rz) * FV
                elif mode == GR:
                    s += -bdf[k] * FV
                else:
                    s += -bdf[k] * FV * math.sqrt(r2)
            D[i] = coef * s
