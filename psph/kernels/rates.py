"""Non-diffusive rates of weakly compressible SPH (docs/model.md, Fluid, the paper's eqs. 1-4).

For every fluid particle i (a gather over the sorted sources j = fluid and wall ghosts):

    Drho_i/Dt = - rho_i sum_j (u_j - u_i) . grad_i W_ij V_j
    Du_i/Dt   = - 1/rho_i sum_j (p_i + p_j) grad_i W_ij V_j + g
                + alpha h c0 rho0 / rho_i sum_j pi_ij grad_i W_ij V_j,
                pi_ij = (u_j - u_i) . (r_j - r_i) / |r_ij|^2
    Dr_i/Dt   = u_i + eps_X sum_j (u_j - u_i) W_ij V_j          (XSPH)

with grad_i W_ij = F(r) r_ij and F = W'/r (:func:`psph.kernels.kernel.kernel_wf`).
``pimax_i = max_j |pi_ij|`` feeds the time-step rule lambda = max_i (|u_i| + h pimax_i).

The sources of particle i are its neighbour list (:func:`psph.kernels.neighbours.pair_list`),
of which about 80 % lie within the support R; a source beyond R gets V_j = 0, which zeroes all its
terms, so the sum has no branch (docs/performance.md).
"""
import numpy as np
from numba import njit, prange

from .kernel import kernel_coefficients, kernel_support, kernel_wf
from .neighbours import BLOCK, longest_list
from .visibility import hide_sources


@njit(parallel=True, cache=True, fastmath=True)
def fluid_rates(x, z, u, w, rho, p, cell_of, nbr_start, nbr, src, svx, svz,
                sgrp, walls, kernel, h, c0, rho0, alpha, eps_xsph, gx, gz, drho, ax, az, vx, vz, pimax):
    """Evaluate the non-diffusive rates for all fluid particles (writes the output arrays).

    Each particle's sources are first gathered into a contiguous buffer of the thread
    (relative position, velocity difference, p_i + p_j, V_j; a source hidden by a thin
    solid is placed beyond the support), then summed by a loop without branches or
    indirection that the compiler turns into SIMD code (docs/performance.md).

    Parameters
    ----------
    x, z, u, w, rho, p : float64[nf]
        Fluid state, in fluid order.
    cell_of : int64[nf]
        Cell of each fluid particle (row-major, x fastest) when the sources were binned.
    nbr_start, nbr : int64[nf + 1], int32[:]
        Each particle's candidate sources (:func:`psph.kernels.neighbours.pair_list`, built
        with the skin at the step's start); the loop keeps those within the support R now.
    src : float64[ns, 6]
        Sources (fluid, halo and ghosts) sorted by cell, one row each: x, z, u, w, p and
        V = m / rho (:func:`psph.kernels.sources.rate_sources`).
    svx, svz, sgrp : float64[ns], float64[ns], int64[ns]
        View points and groups of the sources (:mod:`psph.kernels.visibility`).
    walls : tuple
        ``(wall_start, cell_faces, faces, allow)``: the thin faces near each cell
        (:mod:`psph.kernels.visibility`).
    kernel, h : int, float
        Kernel id (:data:`psph.kernels.kernel.KERNELS`) and smoothing length.
    eps_xsph : float or None
        XSPH coefficient; None (a scene with eps_X = 0) compiles a variant without the XSPH
        sums, whose v = u is the same to the bit as eps_X = 0.0 gives.
    drho, ax, az, vx, vz : float64[nf]
        Outputs.
    pimax : float64[nf] or float64[0]
        ``max_j |pi_ij|`` (the time step's lambda, eq. 10), written when not empty.

    Returns
    -------
    int
        Number of pair interactions evaluated (pairs within the support R, both orders counted).
    """
    nf = x.shape[0]
    R = kernel_support(kernel) * h
    r2max = R * R
    far = 2.0 * R
    C, a = kernel_coefficients(kernel, h)
    visc = alpha * h * c0 * rho0
    want_pimax = pimax.shape[0] > 0
    wall_start, cell_faces, faces, allow = walls
    nmax = longest_list(nbr_start)
    npairs = 0
    for blk in prange((nf + BLOCK - 1) // BLOCK):
        b = np.empty((6, nmax))
        brx, brz, bdu, bdw, bps, bV = b[0], b[1], b[2], b[3], b[4], b[5]
        for i in range(blk * BLOCK, min(nf, (blk + 1) * BLOCK)):
            xi = x[i]
            zi = z[i]
            ui = u[i]
            wi = w[i]
            pi_ = p[i]
            ci = cell_of[i]
            wlo = wall_start[ci]
            whi = wall_start[ci + 1]
            k0 = nbr_start[i]
            n = nbr_start[i + 1] - k0
            for k in range(n):
                j = nbr[k0 + k]
                brx[k] = xi - src[j, 0]
                brz[k] = zi - src[j, 1]
                bdu[k] = src[j, 2] - ui
                bdw[k] = src[j, 3] - wi
                bps[k] = pi_ + src[j, 4]
                bV[k] = src[j, 5]
            if whi > wlo:
                hide_sources(xi, zi, -1, xi, zi, -1.0, nbr, k0, n, brx, brz, bV, r2max, far,
                             svx, svz, sgrp, wlo, whi, cell_faces, faces, allow)
            s_cont = 0.0
            s_ax = 0.0
            s_az = 0.0
            s_vx = 0.0
            s_vz = 0.0
            cnt = 0
            for k in range(n):
                rx = brx[k]
                rz = brz[k]
                r2 = rx * rx + rz * rz
                inside = r2 < r2max and r2 > 0.0
                cnt += 1 if inside else 0
                # a source beyond R (or i itself) weighs nothing: V_j = 0 zeroes its terms
                Vj = bV[k] if inside else 0.0
                r2 = r2 if inside else r2max
                du = bdu[k]
                dw = bdw[k]
                Wij, Fij = kernel_wf(kernel, r2, C, a)
                FV = Fij * Vj
                udotr = du * rx + dw * rz
                # (u_j - u_i) . grad_i W = F (u_j - u_i) . r_ij
                s_cont += udotr * FV
                pij = -udotr / r2
                coef = (-bps[k] + visc * pij) * FV
                s_ax += coef * rx
                s_az += coef * rz
                # pruned at compile time for eps_xsph None (then W is not computed either)
                if eps_xsph is not None:
                    s_vx += du * Wij * Vj
                    s_vz += dw * Wij * Vj
                bps[k] = abs(pij) if inside else 0.0
            if want_pimax:
                pim = 0.0
                for k in range(n):
                    pim = max(pim, bps[k])
                pimax[i] = pim
            rhoi = rho[i]
            drho[i] = -rhoi * s_cont
            ax[i] = s_ax / rhoi + gx
            az[i] = s_az / rhoi + gz
            if eps_xsph is not None:
                vx[i] = ui + eps_xsph * s_vx
                vz[i] = wi + eps_xsph * s_vz
            else:
                vx[i] = ui
                vz[i] = wi
            npairs += cnt
    return npairs
