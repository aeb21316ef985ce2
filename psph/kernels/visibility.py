"""Which pairs see each other across thin solids (docs/model.md, "Visibility").

A solid thinner than the ghost depth has fluid, or another face's ghosts, within one kernel
support of the far side.  Such pairs must not interact: the rule, applied in every gather
(rates, diffusion, renormalised gradient, MLS at ghost nodes and gauges), is

* every source j has a view point v_j and a group g_j: a fluid particle is seen from its
  position (g = -1); a ghost from its *anchor*, the foot of its face (or the vertex of its
  wedge) a hair inside the fluid it serves, with the group of that face or wedge;
* a pair of a fluid particle and a ghost is hidden when the segment v_i v_j properly
  crosses a tested face the ghost's group may not cross (``allow[g, 0:2]``: a face group
  its own face, a wedge its two faces), and when the fluid particle is nearer to a *rival*
  of the ghost's face (``allow[g, 3:5]``: its neighbours across salient vertices) than to
  the face itself: where two faces' layers overlap behind a salient corner or the end of a
  thin plate, each viewer sees one face's copy (ties: the lower face index).  The switch
  is a step at the bisector: blending the two copies smoothly instead leaves the region
  behind a thin plate's end, which only one face's layers cover, part-empty (measured: the
  kernel sum 7.7 % short beside a slot's lip); and when the ghost is a *stand-in*
  (``allow[g, 5]``: a thin face's layer past the solid's far face, where the far side's
  water is) and the fluid particle sees the ghost's own position as it would see a fluid
  particle there (:func:`blocked` is false): it takes the water on that spot instead;
* a pair of two ghosts is hidden when the segment crosses a face not both may cross;
* a pair of two fluid points is hidden when the segment crosses a tested face, except
  once through a corner (two faces sharing a vertex): the water on both sides of a corner
  sees round it, the water on the two sides of a plate does not.

Tested are the thin faces and the faces with a salient vertex, and only from the cells near
them: ``cell_start[c] ..
cell_start[c + 1]`` indexes ``cell_faces``, the thin faces within reach of cell c.  Cells far
from thin solids have empty lists, so the interior of the flow pays one comparison per
particle.  ``faces`` is float64[m, 4] (x_a, z_a, x_b, z_b) of every face.
"""
import numpy as np
from numba import njit

#: Columns of a group's row in the visibility table ``allow`` (built by
#: :func:`psph.geometry.face_ghosts`): 0-1 the faces it may cross, 2 its own face, 3-4 its
#: rivals, 5 the stand-in mark.
ALLOW_COLUMNS = 6
#: Column of the visibility table that marks a *stand-in* group (1) or not (0).
STAND_IN = 5


def no_walls(ncells):
    """The visibility tables of a scene without thin faces on a grid of ``ncells`` cells."""
    return (np.zeros(ncells + 1, dtype=np.int64), np.zeros(0, dtype=np.int64),
            np.zeros((0, 4)), np.zeros((0, 3), dtype=np.int64))


@njit(cache=True, inline="always")
def _orient(ax, az, bx, bz, cx, cz):
    return (bx - ax) * (cz - az) - (bz - az) * (cx - ax)


@njit(cache=True, inline="always")
def segments_cross(px, pz, qx, qz, ax, az, bx, bz):
    """True when segment p-q properly crosses segment a-b (touching does not count)."""
    d1 = _orient(ax, az, bx, bz, px, pz)
    d2 = _orient(ax, az, bx, bz, qx, qz)
    if d1 * d2 >= 0.0:
        return False
    d3 = _orient(px, pz, qx, qz, ax, az)
    d4 = _orient(px, pz, qx, qz, bx, bz)
    return d3 * d4 < 0.0


@njit(cache=True, inline="always")
def _may_cross(o, g, allow):
    if g < 0:
        return False
    return allow[g, 0] == o or allow[g, 1] == o


@njit(cache=True, inline="always")
def _dist2(px, pz, faces, o):
    """Squared distance from (px, pz) to face o.  Where the nearest point is an end point it
    is measured to that vertex's stored coordinates, so two faces sharing a vertex give a
    viewer beyond it (in the wedge where both are nearest at the vertex) the same value to
    the last bit: the rival rule's tie there is exact, not decided by round-off."""
    ax = faces[o, 0]
    az = faces[o, 1]
    ex = faces[o, 2] - ax
    ez = faces[o, 3] - az
    s = ((px - ax) * ex + (pz - az) * ez) / (ex * ex + ez * ez)
    if s <= 0.0:
        dx = px - ax
        dz = pz - az
    elif s >= 1.0:
        dx = px - faces[o, 2]
        dz = pz - faces[o, 3]
    else:
        dx = px - ax - s * ex
        dz = pz - az - s * ez
    return dx * dx + dz * dz


@njit(cache=True, inline="always")
def _outranked(px, pz, g, faces, allow):
    """A ghost of group g is hidden from a fluid viewer nearer to a rival of its face."""
    own = allow[g, 2]
    if own < 0 or allow[g, 3] < 0:
        return False
    d_own = _dist2(px, pz, faces, own)
    # ties within 1e-12 of the face's squared length go to the lower face index
    tol = 1e-12 * ((faces[own, 2] - faces[own, 0]) ** 2 + (faces[own, 3] - faces[own, 1]) ** 2)
    for c in range(3, 5):
        r = allow[g, c]
        if r < 0:
            continue
        d_r = _dist2(px, pz, faces, r)
        if d_r < d_own - tol or (abs(d_r - d_own) <= tol and r < own):
            return True
    return False


@njit(cache=True, inline="always")
def _shared_vertex(o1, o2, faces):
    return ((faces[o1, 2] == faces[o2, 0] and faces[o1, 3] == faces[o2, 1])
            or (faces[o2, 2] == faces[o1, 0] and faces[o2, 3] == faces[o1, 1]))


@njit(cache=True)
def blocked(xi, zi, xj, zj, lo, hi, cell_faces, faces):
    """True when two fluid points (xi, zi), (xj, zj) do not see each other: the segment
    crosses a tested face of ``cell_faces[lo:hi]``, other than once through a corner (two
    faces meeting at a vertex: the water on both sides of a corner sees round it)."""
    first = -1
    count = 0
    for k in range(lo, hi):
        o = cell_faces[k]
        if segments_cross(xi, zi, xj, zj, faces[o, 0], faces[o, 1], faces[o, 2], faces[o, 3]):
            count += 1
            if count == 1:
                first = o
            elif count > 2 or not _shared_vertex(first, o, faces):
                return True
    return False


@njit(cache=True)
def hidden(xi, zi, gi, xj, zj, gj, px, pz, lo, hi, cell_faces, faces, allow):
    """True when the pair (i, j), seen from (xi, zi) and (xj, zj) with groups gi, gj, is
    hidden (see the module docstring); ``cell_faces[lo:hi]`` are the tested faces near i.
    ``(px, pz)`` is where source j stands (for a stand-in ghost, the spot whose direct view
    hides it)."""
    if gi < 0 and gj < 0:
        return blocked(xi, zi, xj, zj, lo, hi, cell_faces, faces)
    if gi < 0:
        if _outranked(xi, zi, gj, faces, allow):
            return True
        if allow[gj, STAND_IN] != 0 and not blocked(xi, zi, px, pz, lo, hi, cell_faces, faces):
            return True
    for k in range(lo, hi):
        o = cell_faces[k]
        if segments_cross(xi, zi, xj, zj, faces[o, 0], faces[o, 1], faces[o, 2], faces[o, 3]):
            ok_i = gi < 0 or _may_cross(o, gi, allow)
            ok_j = gj < 0 or _may_cross(o, gj, allow)
            if not (ok_i and ok_j):
                return True
    return False


@njit(cache=True, inline="always")
def hide_sources(vx, vz, g, ox, oz, sign, nbr, k0, n, brx, brz, bV, r2max, far, svx, svz, sgrp,
                 lo, hi, cell_faces, faces, allow):
    """Move the gathered sources that a viewer at (vx, vz) of group g cannot see beyond the
    support: ``brx[k] = far`` for every candidate k < n within r2max, with ``bV[k] != 0``,
    that :func:`hidden` hides (source j = ``nbr[k0 + k]``, seen from ``svx, svz`` with group
    ``sgrp``, standing at ``(ox, oz) + sign (brx[k], brz[k])``: the gathers store r_i - r_j,
    sign -1, or r_j - r_q, sign +1).  The one visibility step of the four gathered loops
    (rates, diffusion, the renormalised gradient, MLS moments); the caller calls it only
    when ``lo < hi``, i.e. near a tested face, so the interior of the flow never enters it."""
    for k in range(n):
        if bV[k] != 0.0 and brx[k] * brx[k] + brz[k] * brz[k] < r2max:
            j = nbr[k0 + k]
            if hidden(vx, vz, g, svx[j], svz[j], sgrp[j], ox + sign * brx[k],
                      oz + sign * brz[k], lo, hi, cell_faces, faces, allow):
                brx[k] = far
