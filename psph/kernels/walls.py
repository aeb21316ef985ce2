"""Fixed-ghost wall values from their interpolation nodes (docs/model.md, Solid walls, eq. 8).

For a ghost at distance d_s behind the wall, with unit normal n pointing from its node (the
mirror image, in the fluid, at distance d_n in front of the wall: d_n = d_s, or less in a slot
narrower than 2 d_s) into the solid, and node values (p_N, u_N) from MLS:

    p_G   = p_N + (d_s + d_n) dp/dn,    dp/dn = rho0 (g - a_w) . n
    rho_G = rho0 + p_G / c0^2                           (linear state equation)
    u_G   = u_w + (u_N - u_w) - 2 ((u_N - u_w) . n) n   (free slip: normal part mirrored)
    u_G   = 2 u_w - u_N                                 (no slip: both parts mirrored)

dp/dn is the normal pressure gradient the wall imposes on the fluid momentum equation,
grad p = rho (g - Du/Dt), with Du/Dt . n = a_w . n at the wall.  rho0 instead of rho_N keeps the
ghost a linear function of the node state; the difference is O(Mach^2).
A node with no fluid (MLS_EMPTY) gives a ghost at zero pressure moving with the wall.
"""
import numpy as np
from numba import njit, prange

from .mls import MLS_EMPTY


@njit(parallel=True, cache=True, fastmath=True)
def fill_ghosts(node_vals, node_status, ds, dn, nx, nz, uw, ww, awx, awz, gx, gz, rho0, c0,
                no_slip, p_out, rho_out, u_out, w_out):
    """Ghost pressure, density and velocity from node values ``node_vals = [p, u, w]``."""
    ng = ds.shape[0]
    inv_c2 = 1.0 / (c0 * c0)
    for g in prange(ng):
        if node_status[g] == MLS_EMPTY:
            p = 0.0
            u = uw[g]
            w = ww[g]
        else:
            dpdn = rho0 * ((gx - awx[g]) * nx[g] + (gz - awz[g]) * nz[g])
            p = node_vals[0, g] + (ds[g] + dn[g]) * dpdn
            ur = node_vals[1, g] - uw[g]
            wr = node_vals[2, g] - ww[g]
            if no_slip:
                u = uw[g] - ur
                w = ww[g] - wr
            else:
                un = ur * nx[g] + wr * nz[g]
                u = uw[g] + ur - 2.0 * un * nx[g]
                w = ww[g] + wr - 2.0 * un * nz[g]
        p_out[g] = p
        rho_out[g] = rho0 + p * inv_c2
        u_out[g] = u
        w_out[g] = w


@njit(parallel=True, cache=True)
def segment_distance(px, pz, segments):
    """Distance from each point to the nearest of ``segments`` (float64[m, 2, 2]; inf if
    m = 0): the foot of the perpendicular clipped to each segment, the least over them."""
    n = px.shape[0]
    out = np.empty(n)
    for i in prange(n):
        best = np.inf
        for s in range(segments.shape[0]):
            ax = segments[s, 0, 0]
            az = segments[s, 0, 1]
            bx = segments[s, 1, 0] - ax
            bz = segments[s, 1, 1] - az
            t = ((px[i] - ax) * bx + (pz[i] - az) * bz) / max(bx * bx + bz * bz, 1e-300)
            t = min(max(t, 0.0), 1.0)
            dx = px[i] - (ax + t * bx)
            dz = pz[i] - (az + t * bz)
            best = min(best, dx * dx + dz * dz)
        out[i] = np.sqrt(best)
    return out
