"""The solids of a scene as the simulation sees them: faces, ghosts, visibility, the piston.

One home for the wall treatment (docs/model.md, "Solid walls"; docs/architecture.md):
:class:`Boundaries` turns the scene's solid polygons into wall faces
(:func:`psph.geometry.wall_faces`), builds the ghost particles of a rank's window
(:func:`psph.geometry.face_ghosts`), places the piston's ghosts at a stage time, and builds
the per-cell tables of the visibility rule (:mod:`psph.kernels.visibility`) for a grid.
Fixed solids and the piston share the machinery; the piston's faces are a second face table
whose ghosts move rigidly with the prescribed stroke.
"""
import math

import numpy as np

from . import geometry
from .kernels.kernel import SUPPORT


def _polygon(entry):
    if entry["type"] == "rectangle":
        return geometry.rectangle(entry["x"][0], entry["x"][1], entry["z"][0], entry["z"][1])
    return np.asarray(entry["vertices"], dtype=np.float64)


def scene_polygons(scene):
    """The fluid regions and solids as polygons, and the wet box ``(xmin, xmax, zmin)``: the
    x-range of everything drawn, open upwards from its lowest point (geometry.wet_segments)."""
    regions = [_polygon(f) for f in scene["fluid"]]
    solids = [_polygon(s) for s in scene["solid"]]
    extent = np.concatenate(regions + solids)
    return regions, solids, (extent[:, 0].min(), extent[:, 0].max(), extent[:, 1].min())


class Boundaries:
    """Wall faces, ghosts and visibility tables of a scene's solids.

    Parameters
    ----------
    solids : list of polygons
        All solids of the scene, in scene order.
    wet_box : (xmin, xmax, zmin)
        Where fluid can be (:func:`psph.geometry.wet_segments`).
    dx, h : float
        Particle spacing and smoothing length; ghosts fill a depth of 3h behind each face.
    piston_index : int or None
        The solid that moves as the piston (its faces come after the fixed ones).
    stroke : float
        Largest piston excursion from rest (to know which ranks need its ghosts).
    """

    def __init__(self, solids, wet_box, dx, h, piston_index=None, stroke=0.0):
        self.dx = dx
        self.h = h
        self.depth = SUPPORT * h
        self.piston_index = piston_index
        self.stroke = stroke
        self.fixed = [p for i, p in enumerate(solids) if i != piston_index]
        tables = [geometry.wall_faces(self.fixed, wet_box, dx, self.depth)]
        if piston_index is not None:
            tables.append(geometry.wall_faces([solids[piston_index]], wet_box, dx, self.depth,
                                              neighbours=self.fixed))
        self.n_fixed_faces = len(tables[0]["length"])
        self._tables = tables
        self.faces = geometry.concat_faces(*tables)
        # the piston's faces are never tested for visibility: it is a thick paddle
        self.thin = self.faces["thin"].copy()
        self.thin[self.n_fixed_faces:] = False
        self.segments = np.stack([self.faces["a"], self.faces["b"]], axis=1)

    @property
    def face_array(self):
        """float64[m, 4]: (x_a, z_a, x_b, z_b) of every face (fixed, then piston)."""
        return np.ascontiguousarray(np.concatenate([self.faces["a"], self.faces["b"]], axis=1))

    def ghosts(self, window):
        """The ghosts a rank keeps for ``window = (xlo, xhi)``, and the visibility groups.

        Fixed ghosts inside the window; the piston's ghosts whole, on every rank whose window
        its stroke can reach.  Returns ``(ghosts, moving, allow)``: the ghost dict
        (:func:`psph.geometry.face_ghosts`), a mask of the piston's ghosts, and the allow
        table of every group (fixed groups first, then the piston's, renumbered).
        """
        parts = []
        allows = []
        fixed_gh, fixed_allow = geometry.face_ghosts(self._tables[0], self.dx, self.depth,
                                                     window=window, solids=self.fixed)
        parts.append(fixed_gh)
        allows.append(fixed_allow)
        moving = [np.zeros(len(fixed_gh["x"]), dtype=bool)]
        if self.piston_index is not None:
            table = self._tables[1]
            reach = self.stroke + self.depth + self.dx
            lo = min(table["a"][:, 0].min(), table["b"][:, 0].min()) if len(table["a"]) else 0.0
            hi = max(table["a"][:, 0].max(), table["b"][:, 0].max()) if len(table["a"]) else 0.0
            if len(table["a"]) and hi + reach >= window[0] and lo - reach < window[1]:
                ids = np.arange(len(table["length"])) + self.n_fixed_faces
                gh, allow = geometry.face_ghosts(table, self.dx, self.depth, face_ids=ids)
                gh["group"] = gh["group"] + len(fixed_allow)
                gh["id"] = gh["id"] + (np.int64(len(fixed_allow)) << np.int64(24))
                parts.append(gh)
                allows.append(allow)
                moving.append(np.ones(len(gh["x"]), dtype=bool))
        ghosts = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        return ghosts, np.concatenate(moving), np.ascontiguousarray(np.concatenate(allows))

    def cell_faces(self, grid, cell):
        """CSR tables of the thin faces within reach of each cell of ``grid``.

        A face is listed for a cell when it comes within 2 x 3h + dx of the cell's box: the
        farthest a pair's view points (a fluid particle and a ghost's anchor, up to 3h + the
        ghost depth apart) can reach.  Returns ``(wall_start, cell_faces)``.
        """
        xmin, zmin, ncx, ncz = grid
        margin = 2 * self.depth + self.dx
        lists = [[] for _ in range(ncx * ncz)]
        for f in np.flatnonzero(self.thin):
            a = self.faces["a"][f]
            b = self.faces["b"][f]
            c0x = max(int(math.floor((min(a[0], b[0]) - margin - xmin) / cell)), 0)
            c1x = min(int(math.floor((max(a[0], b[0]) + margin - xmin) / cell)), ncx - 1)
            c0z = max(int(math.floor((min(a[1], b[1]) - margin - zmin) / cell)), 0)
            c1z = min(int(math.floor((max(a[1], b[1]) + margin - zmin) / cell)), ncz - 1)
            for cz in range(c0z, c1z + 1):
                for cx in range(c0x, c1x + 1):
                    lists[cz * ncx + cx].append(f)
        counts = np.array([len(x) for x in lists], dtype=np.int64)
        start = np.zeros(ncx * ncz + 1, dtype=np.int64)
        np.cumsum(counts, out=start[1:])
        flat = np.array([f for x in lists for f in x], dtype=np.int64)
        return start, flat

    def gauge_anchors(self, x, z):
        """Where gauges look from: a point on (or within dx/100 of) a face moves
        ANCHOR_EPS dx off it into the fluid, so a gauge on a thin plate reads its own side."""
        ax = np.array(x, dtype=np.float64)
        az = np.array(z, dtype=np.float64)
        if len(self.faces["length"]) == 0 or len(ax) == 0:
            return ax, az
        _, dist, seg = geometry.nearest_on_segments(ax, az, self.segments)
        on = dist < 0.01 * self.dx
        eps = geometry.ANCHOR_EPS * self.dx
        ax[on] -= eps * self.faces["n"][seg[on], 0]
        az[on] -= eps * self.faces["n"][seg[on], 1]
        return ax, az
