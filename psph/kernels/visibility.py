"""Which pairs see each other across thin solids (docs/model.md, "Visibility").

A solid thinner than the ghost depth has fluid, or another face's ghosts, within one kernel
support of the far side.  Such pairs must not interact: the rule, applied in every gather
(rates, diffusion, renormalised gradient, MLS at ghost nodes and gauges), is

* every source j has a view point v_j and a group g_j: a fluid particle is seen from its
  position (g = -1); a ghost from its *anchor*, the foot of its face (or the vertex of its
  wedge) a hair inside the fluid it serves, with the group of that face or wedge;
* the pair (i, j) is hidden when the segment v_i v_j properly crosses a thin face o that
  neither end may cross; a ghost's group may cross the faces listed in ``allow[g]`` (its own
  face and its neighbours across salient vertices), a pair of two ghosts only faces both
  may cross, a fluid particle none.

Only thin faces are tested, and only from the cells near them: ``cell_start[c] ..
cell_start[c + 1]`` indexes ``cell_faces``, the thin faces within reach of cell c.  Cells far
from thin solids have empty lists, so the interior of the flow pays one comparison per
particle.  ``faces`` is float64[m, 4] (x_a, z_a, x_b, z_b) of every face.
"""
import numpy as np
from numba import njit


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
    return allow[g, 0] == o or allow[g, 1] == o or allow[g, 2] == o


@njit(cache=True)
def hidden(xi, zi, gi, xj, zj, gj, lo, hi, cell_faces, faces, allow):
    """True when the pair (i, j), seen from (xi, zi) and (xj, zj) with groups gi, gj, is
    separated by one of the thin faces ``cell_faces[lo:hi]`` (see the module docstring)."""
    for k in range(lo, hi):
        o = cell_faces[k]
        if segments_cross(xi, zi, xj, zj, faces[o, 0], faces[o, 1], faces[o, 2], faces[o, 3]):
            if gi < 0 and gj < 0:
                return True
            ok_i = gi < 0 or _may_cross(o, gi, allow)
            ok_j = gj < 0 or _may_cross(o, gj, allow)
            if not (ok_i and ok_j):
                return True
    return False
