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


@njit(cache=True, inline="always")
def _face_frame(px, pz, faces, normals, f):
    """A point's place relative to face f: ``(tx, tz, rx, rz, s, behind)`` with (tx, tz) the
    face's vector a -> b, (rx, rz) the point's from a, s its foot's parameter along the face
    (0 at a, 1 at b) and ``behind`` its distance past the face along the normal n (into
    the solid; negative on the wet side)."""
    xa = faces[f, 0]
    za = faces[f, 1]
    tx = faces[f, 2] - xa
    tz = faces[f, 3] - za
    rx = px - xa
    rz = pz - za
    s = (rx * tx + rz * tz) / max(tx * tx + tz * tz, 1e-300)
    behind = rx * normals[f, 0] + rz * normals[f, 1]
    return tx, tz, rx, rz, s, behind


@njit(cache=True, inline="always")
def _contact_push(q, ur, wr, ex, ez, k_s, k_d):
    """The contact's push along e at depth q = 1 - d/r0 (past a face, 1 + b/r0) for a particle
    moving at (ur, wr) relative to the face: k_s q^2 - k_d q min(v_n, 0), v_n = (ur, wr) . e."""
    vn = ur * ex + wr * ez
    return k_s * q * q - k_d * q * min(vn, 0.0)


@njit(parallel=True, cache=True)
def contact_acceleration(x, z, u, w, cell_of, contact_start, contact_faces, faces, normals,
                         end_weight, face_u, face_w, r0, k_s, k_d, ax, az):
    """Add the wall contact acceleration to ``ax, az``; returns how many particles felt it.

    The ghost layers hold the wall's normal pressure gradient, not its kinematic condition:
    where the pressure is near zero (a free surface at a moving paddle, a jet past a slot's
    lip) nothing stops a particle drifting onto a face (docs/model.md, Solid walls, wall
    contact).  Within r0 of a face, at distance d from its nearest point along the unit
    vector e from that point to the particle, with the particle's velocity relative to the
    face v_n = (u - u_f) . e,

        a = [k_s (1 - d/r0)^2 - k_d (1 - d/r0) min(v_n, 0)] e,

    a stiff spring that is zero at d >= r0 plus a dashpot on the approach only.  A face
    counts for a particle on its wet side ((x - a) . n < 0, n into the solid) whose foot is
    inside the face; a foot clipped to an end counts with ``end_weight`` of that end (1/2 at
    a salient vertex or a free end, where the two faces meeting there each add half of the
    vertex's push; 0 at a re-entrant vertex, where the particle is in front of the other
    face).  A particle up to r0 past a face, its foot inside it (an RK stage that crossed
    the face; nothing but the solid lies there, which is at least 2 dx thick), feels the
    same law with d = -b, b its depth past the face, and e = -n: the spring goes on growing,
    k_s (1 + b/r0)^2, instead of letting go where only the ghosts are.
    ``contact_start[c] .. contact_start[c + 1]`` indexes ``contact_faces``, the
    faces within reach of cell c (:meth:`psph.boundaries.Boundaries.near_faces`);
    ``faces`` float64[m, 4] are the faces now (the piston displaced), ``normals`` float64[m,
    2], ``end_weight`` float64[m, 2] (end a, end b), ``face_u, face_w`` the faces' velocity.
    """
    n = x.shape[0]
    hits = np.zeros(n, dtype=np.int64)
    for i in prange(n):
        c = cell_of[i]
        fx = 0.0
        fz = 0.0
        for k in range(contact_start[c], contact_start[c + 1]):
            f = contact_faces[k]
            tx, tz, rx, rz, s, behind = _face_frame(x[i], z[i], faces, normals, f)
            if behind >= 0.0:
                # past the face (an RK stage that crossed it): the spring goes on growing
                # along the outward normal instead of letting go among the ghosts
                if behind >= r0 or s <= 0.0 or s >= 1.0:
                    continue
                ex = -normals[f, 0]
                ez = -normals[f, 1]
                a = _contact_push(1.0 + behind / r0, u[i] - face_u[f], w[i] - face_w[f], ex,
                                  ez, k_s, k_d)
                fx += a * ex
                fz += a * ez
                hits[i] = 1
                continue
            weight = 1.0
            if s <= 0.0:
                s = 0.0
                weight = end_weight[f, 0]
            elif s >= 1.0:
                s = 1.0
                weight = end_weight[f, 1]
            if weight == 0.0:
                continue
            ex = rx - s * tx
            ez = rz - s * tz
            d = np.sqrt(ex * ex + ez * ez)
            if d >= r0 or d == 0.0:
                continue
            ex /= d
            ez /= d
            a = _contact_push(1.0 - d / r0, u[i] - face_u[f], w[i] - face_w[f], ex, ez, k_s,
                              k_d)
            fx += weight * a * ex
            fz += weight * a * ez
            hits[i] = 1
        ax[i] += fx
        az[i] += fz
    return hits.sum()


#: von Karman's constant and the smooth wall's log-law intercept B: u+ = ln(y+) / KAPPA + B
#: (Pope 2000, Turbulent Flows, sec. 7.1.4)
KAPPA = 0.41
LOG_B = 5.2
#: the y+ below which the viscous sublayer's u+ = y+ holds; where it meets the log law
Y_PLUS_SUBLAYER = 11.0


@njit(cache=True, inline="always")
def friction_velocity(ut, y, nu):
    """u_tau of a smooth wall for the tangential speed ``ut`` >= 0 at distance ``y`` from it:
    the viscous sublayer's u_tau^2 = nu ut / y where that gives y+ = y u_tau / nu below
    :data:`Y_PLUS_SUBLAYER`, else the log law ut / u_tau = ln(y u_tau / nu) / KAPPA + B
    solved by Newton's method from the sublayer's value (at most 20 steps, to 1e-10)."""
    if ut <= 0.0:
        return 0.0
    us = np.sqrt(nu * ut / y)
    if y * us / nu <= Y_PLUS_SUBLAYER:
        return us
    # f(us) = us (ln(y us / nu) / KAPPA + B) - ut, increasing in us for y+ > e^(-KAPPA B)
    for _ in range(20):
        lg = np.log(y * us / nu) / KAPPA + LOG_B
        step = (us * lg - ut) / (lg + 1.0 / KAPPA)
        us -= step
        if abs(step) <= 1e-10 * us:
            break
    return us


@njit(parallel=True, cache=True)
def friction_acceleration(x, z, u, w, cell_of, start, near_faces, faces, normals, face_u,
                          face_w, nu, band, ax, az):
    """Add a smooth wall's shear stress to ``ax, az`` (docs/model.md, Solid walls, wall
    friction); returns how many particles felt it.

    The ghosts make a wall free-slip; at a real wall the water slides over a boundary layer
    far thinner than dx whose shear stress tau = rho u_tau^2 follows the log law of the
    wall (:func:`friction_velocity`) from the tangential speed u_t = (u - u_f) . t of the
    particle at distance d from the face (y = max(d, band / 4), the first layer's nominal
    distance).  The stress is spread over the band 0 <= d < ``band`` with the weight
    phi(d) = (2 / band) (1 - d / band), whose integral across the band is 1, so that the
    particles next to a length L of wall, of mass rho L dd per depth dd, take the force
    tau L between them:

        a = -u_tau^2 phi(d) sign(u_t) t.

    A face counts for a particle on its wet side whose foot lies inside it (0 < s < 1); a
    particle in a corner feels both faces.  ``start, near_faces``: CSR of the faces within
    reach of each cell (:meth:`psph.boundaries.Boundaries.near_faces`); ``faces``
    float64[m, 4] (the piston's displaced), ``normals`` float64[m, 2] (into the solid),
    ``face_u, face_w`` the faces' velocity.
    """
    n = x.shape[0]
    hits = np.zeros(n, dtype=np.int64)
    y_min = 0.25 * band
    for i in prange(n):
        c = cell_of[i]
        fx = 0.0
        fz = 0.0
        for k in range(start[c], start[c + 1]):
            f = near_faces[k]
            tx, tz, _, _, s, behind = _face_frame(x[i], z[i], faces, normals, f)
            d = -behind
            if d <= 0.0 or d >= band or s <= 0.0 or s >= 1.0:
                continue
            inv = 1.0 / np.sqrt(tx * tx + tz * tz)
            tx *= inv
            tz *= inv
            ut = (u[i] - face_u[f]) * tx + (w[i] - face_w[f]) * tz
            us = friction_velocity(abs(ut), max(d, y_min), nu)
            a = us * us * (2.0 / band) * (1.0 - d / band)
            if ut < 0.0:
                a = -a
            fx -= a * tx
            fz -= a * tz
            hits[i] = 1
        ax[i] += fx
        az[i] += fz
    return hits.sum()
