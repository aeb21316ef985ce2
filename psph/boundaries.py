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
from .kernels.neighbours import grid_for
from .structures import fluid_entries, solid_entries


def _polygon(entry):
    if entry["type"] == "rectangle":
        return geometry.rectangle(entry["x"][0], entry["x"][1], entry["z"][0], entry["z"][1])
    return np.asarray(entry["vertices"], dtype=np.float64)


def scene_polygons(scene):
    """The fluid regions and solids as polygons, and the wet box ``(xmin, xmax, zmin)``: the
    x-range of everything drawn, open upwards from its lowest point (geometry.wet_segments)."""
    regions = [_polygon(f) for f in fluid_entries(scene)]
    solids = [_polygon(s) for s in solid_entries(scene)]
    extent = np.concatenate(regions + solids)
    return regions, solids, (extent[:, 0].min(), extent[:, 0].max(), extent[:, 1].min())


def _cells_near(grid, cell, lo, hi, margin):
    """Indices of the cells of ``grid`` within ``margin = (mx, mz)`` of the box [lo, hi]."""
    xmin, zmin, ncx, ncz = grid
    c0x = max(int(math.floor((lo[0] - margin[0] - xmin) / cell)), 0)
    c1x = min(int(math.floor((hi[0] + margin[0] - xmin) / cell)), ncx - 1)
    c0z = max(int(math.floor((lo[1] - margin[1] - zmin) / cell)), 0)
    c1z = min(int(math.floor((hi[1] + margin[1] - zmin) / cell)), ncz - 1)
    return [cz * ncx + cx for cz in range(c0z, c1z + 1) for cx in range(c0x, c1x + 1)]


def _csr(lists):
    """CSR ``(start, flat)`` of per-cell collections of face indices, each cell's sorted."""
    counts = np.array([len(x) for x in lists], dtype=np.int64)
    start = np.zeros(len(lists) + 1, dtype=np.int64)
    np.cumsum(counts, out=start[1:])
    return start, np.array([f for x in lists for f in sorted(x)], dtype=np.int64)


class LocalWalls:
    """What the walls of a scene are on one rank: its ghosts, their state, its cell grid and
    the grid's visibility tables.

    Built by :meth:`Boundaries.local`.  Attributes: ``ghosts`` (the ghost dict of
    :func:`psph.geometry.face_ghosts`), ``moving`` (mask of the piston's ghosts), ``m``
    (ghost masses rho0 V), ``uw, ww, awx, awz`` (wall velocity and acceleration at each
    ghost), ``beta`` (the renormalised-gradient weight, set by the simulation), ``owned``
    (ghosts inside the rank's slab), ``grid`` (``(xmin, zmin, ncx, ncz)``), ``cell`` and
    ``walls`` (``(wall_start, cell_faces, face_array, allow)`` for the kernels), ``contact``
    (:class:`WallContact`, or None where the scene turns wall contact off), ``friction``
    (:class:`WallFriction`, or None where the walls are free-slip).
    """

    def __init__(self, ghosts, moving, allow, rho0, slab, grid, cell, cell_tables, face_array,
                 contact=None, friction=None):
        self.ghosts = ghosts
        self.moving = moving
        self.ref = {k: ghosts[k][moving].copy() for k in ("x", "node_x", "anchor_x")}
        ng = len(ghosts["x"])
        self.m = rho0 * ghosts["vol"]
        self.uw = np.zeros(ng)
        self.ww = np.zeros(ng)
        self.awx = np.zeros(ng)
        self.awz = np.zeros(ng)
        self.beta = np.zeros(ng)
        self.owned = (ghosts["x"] >= slab[0]) & (ghosts["x"] < slab[1])
        self.grid = grid
        self.cell = cell
        self.walls = tuple(cell_tables) + (face_array, allow)
        self.contact = contact
        self.friction = friction

    def __len__(self):
        return len(self.ghosts["x"])

    def move(self, X, U, A):
        """Place the piston's ghosts and nodes at displacement X and give them its velocity U
        and acceleration A (the ghost pressure's 2 d_s rho0 (g - a_w) . n term then carries
        the acceleration)."""
        mv = self.moving
        if mv.any():
            for key in ("x", "node_x", "anchor_x"):
                self.ghosts[key][mv] = self.ref[key] + X
            self.uw[mv] = U
            self.awx[mv] = A
        for near in (self.contact, self.friction):
            if near is not None:
                near.move(X, U)


class NearFaces:
    """The faces within reach of each cell of one rank's grid, moved with the piston: what
    the wall contact and the wall friction read (docs/model.md, Solid walls).

    ``start, faces`` (CSR: the faces within reach of each cell), ``segments`` float64[m, 4]
    (the faces now: the piston's displaced), ``normals``, ``moving`` (the piston's faces)
    and ``face_u, face_w`` (the faces' velocity).
    """

    def __init__(self, start, faces, segments, normals, moving):
        self.start, self.faces = start, faces
        self.segments = segments.copy()
        self.rest = segments[moving].copy()
        self.normals, self.moving = normals, moving
        self.face_u = np.zeros(len(segments))
        self.face_w = np.zeros(len(segments))

    def move(self, X, U):
        """The piston's faces displaced by X, moving at U."""
        self.segments[self.moving] = self.rest + np.array([X, 0.0, X, 0.0])
        self.face_u[self.moving] = U


class WallContact(NearFaces):
    """The wall contact force's faces and constants on one rank (docs/model.md, Solid walls,
    wall contact; :func:`psph.kernels.walls.contact_acceleration`): :class:`NearFaces` with
    ``end_weight``, the reach ``r0`` and the spring and dashpot constants ``k_s``, ``k_d``.
    """

    def __init__(self, start, faces, segments, normals, moving, end_weight, r0, k_s, k_d):
        super().__init__(start, faces, segments, normals, moving)
        self.end_weight = end_weight
        self.r0, self.k_s, self.k_d = r0, k_s, k_d

    def snapshot(self):
        """The arguments of the kernel after the particle fields, frozen at this stage."""
        return (self.start, self.faces, self.segments.copy(), self.normals, self.end_weight,
                self.face_u.copy(), self.face_w, self.r0, self.k_s, self.k_d)


class WallFriction(NearFaces):
    """The smooth-wall friction's faces and constants on one rank (docs/model.md, Solid
    walls, wall friction; :func:`psph.kernels.walls.friction_acceleration`):
    :class:`NearFaces` with the water's kinematic viscosity ``nu`` and the ``band`` over
    which the wall's shear stress is spread."""

    def __init__(self, start, faces, segments, normals, moving, nu, band):
        super().__init__(start, faces, segments, normals, moving)
        self.nu, self.band = nu, band

    def snapshot(self):
        """The arguments of the kernel after the particle fields, frozen at this stage."""
        return (self.start, self.faces, self.segments.copy(), self.normals, self.face_u.copy(),
                self.face_w, self.nu, self.band)


class Boundaries:
    """Wall faces, ghosts and visibility tables of a scene's solids.

    Parameters
    ----------
    solids : list of polygons
        All solids of the scene, in scene order.
    wet_box : (xmin, xmax, zmin)
        Where fluid can be (:func:`psph.geometry.wet_segments`).
    dx, h : float
        Particle spacing and smoothing length; ghosts fill a depth of ``support`` h (the
        kernel's support radius R) behind each face.
    piston_index : int or None
        The solid that moves as the piston (its faces come after the fixed ones).
    stroke : float
        Largest piston excursion from rest (to know which ranks need its ghosts).
    support : float
        The kernel's support radius in units of h (3 for the Gaussian, 2 for Wendland).
    """

    def __init__(self, solids, wet_box, dx, h, piston_index=None, stroke=0.0, support=SUPPORT):
        self.dx = dx
        self.h = h
        self.depth = support * h
        self.piston_index = piston_index
        self.stroke = stroke
        self.fixed = [p for i, p in enumerate(solids) if i != piston_index]
        self.wet_box = wet_box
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
    def slanted(self):
        """Segments ``(m, 2, 2)`` of the faces on neither axis (slopes, a V): where a lattice
        fill meets a wall as a staircase and :meth:`psph.simulation.Simulation` packs it."""
        t = self.faces["t"]
        on_axis = np.minimum(np.abs(t[:, 0]), np.abs(t[:, 1])) < 1e-9
        return self.segments[~on_axis]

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
                                                     window=window, solids=self.fixed,
                                                     wet_box=self.wet_box)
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

    def end_weights(self):
        """float64[m, 2]: how much a foot clipped to end a / end b of each face counts in
        the wall contact force: 1/2 at a salient vertex or where the face has no neighbour
        (the two faces there share the vertex's push), 0 at a re-entrant vertex."""
        out = np.zeros((len(self.faces["length"]), 2))
        for col, key, sal in ((0, "prev", "salient_prev"), (1, "next", "salient_next")):
            out[:, col] = np.where((self.faces[key] < 0) | self.faces[sal], 0.5, 0.0)
        return out

    def near_faces(self, grid, cell, reach):
        """The arguments of :class:`NearFaces` for ``grid``: ``(start, faces)``, CSR of the
        faces that come within ``reach`` of each cell (the piston's over the whole of its
        stroke), the faces now, their normals and which of them are the piston's."""
        lists = [[] for _ in range(grid[2] * grid[3])]
        fa, fb = self.faces["a"], self.faces["b"]
        for f in range(len(self.faces["length"])):
            sweep = self.stroke if f >= self.n_fixed_faces else 0.0
            for c in _cells_near(grid, cell, np.minimum(fa[f], fb[f]) - reach,
                                 np.maximum(fa[f], fb[f]) + reach, (sweep, 0.0)):
                lists[c].append(f)
        moving = np.zeros(len(self.faces["length"]), dtype=bool)
        moving[self.n_fixed_faces:] = True
        return (*_csr(lists), self.face_array, np.ascontiguousarray(self.faces["n"]), moving)

    def wall_contact(self, grid, cell, strength, c0, skin):
        """The rank's :class:`WallContact` for ``grid``, or None when ``strength`` is 0.

        Reach r0 = dx/4; spring k_s = strength c0^2 / dx; dashpot k_d = omega_0 =
        sqrt(2 k_s / r0), the spring's frequency at the face (half the critical damping).
        Cells list the faces within r0 + ``skin`` (how far a particle moves from the cell it
        was binned in before the lists are rebuilt)."""
        if strength <= 0 or len(self.faces["length"]) == 0:
            return None
        r0 = 0.25 * self.dx
        k_s = strength * c0 * c0 / self.dx
        return WallContact(*self.near_faces(grid, cell, r0 + skin), self.end_weights(), r0,
                           k_s, math.sqrt(2.0 * k_s / r0))

    def wall_friction(self, grid, cell, nu, skin):
        """The rank's :class:`WallFriction` for ``grid``, or None without faces.

        The shear stress is spread over a band 2 dx deep (the first two layers of a
        lattice); cells list the faces within the band + ``skin``."""
        if len(self.faces["length"]) == 0:
            return None
        band = 2.0 * self.dx
        return WallFriction(*self.near_faces(grid, cell, band + skin), nu, band)

    def local(self, window, slab, box, margin, cell, rho0, contact=None, friction=None):
        """The walls of one rank (:class:`LocalWalls`).

        ``window``: the x-range whose ghosts the rank keeps; ``slab``: its own x-range;
        ``box``: the flume's ``(x0, x1, z0, z1)``; ``margin``: how far beyond the slab the
        grid reaches (halo width + a cell).  The grid's cells lie on one lattice anchored at
        the box's corner, so that every rank lists the same tested faces for a cell and takes
        the same visibility decisions (the 1/2/3-rank equivalence).  ``contact``: ``(strength,
        c0, skin)`` of :meth:`wall_contact`, or None for none; ``friction``: ``(nu, skin)`` of
        :meth:`wall_friction`, or None for a free-slip wall.
        """
        gh, moving, allow = self.ghosts(window)
        xa = max(box[0], slab[0] - margin)
        xa = box[0] + math.floor((xa - box[0]) / cell) * cell
        xb = min(box[1], slab[1] + margin)
        grid = grid_for(np.array([xa, xb]), np.array(box[2:]), cell)
        wc = self.wall_contact(grid, cell, *contact) if contact is not None else None
        wf = self.wall_friction(grid, cell, *friction) if friction is not None else None
        return LocalWalls(gh, moving, allow, rho0, slab, grid, cell, self.cell_faces(grid, cell),
                          self.face_array, wc, wf)

    def cell_faces(self, grid, cell):
        """CSR tables of the tested faces within reach of each cell of ``grid``.

        A thin face is listed for a cell when it comes within 2R + dx of the cell's box:
        the farthest a pair's view points (a fluid particle and a ghost's anchor, up to R +
        the ghost depth apart) can reach.  A face with a salient vertex is listed, with its
        rival across it, for the cells that near the vertex, where the rival rule of
        :mod:`psph.kernels.visibility` decides which face's layers a particle sees.
        Returns ``(wall_start, cell_faces)``.
        """
        margin = 2 * self.depth + self.dx
        lists = [set() for _ in range(grid[2] * grid[3])]

        def cells_near(lo, hi):
            return _cells_near(grid, cell, lo, hi, (margin, margin))

        fa, fb = self.faces["a"], self.faces["b"]
        for f in np.flatnonzero(self.thin):
            for c in cells_near(np.minimum(fa[f], fb[f]), np.maximum(fa[f], fb[f])):
                lists[c].add(int(f))
        for f in range(self.n_fixed_faces):
            for j, sal, v in ((self.faces["next"][f], self.faces["salient_next"][f], fb[f]),
                              (self.faces["prev"][f], self.faces["salient_prev"][f], fa[f])):
                if j >= 0 and sal:
                    for c in cells_near(v, v):
                        lists[c].update((int(f), int(j)))
        # where anything is tested, every fixed face within reach is: a thin face's layers
        # reach under its neighbours (a plate standing on a block), and a pair seen across
        # such a neighbour must be caught there too
        marked = [bool(x) for x in lists]
        if any(marked):
            for f in range(self.n_fixed_faces):
                for c in cells_near(np.minimum(fa[f], fb[f]), np.maximum(fa[f], fb[f])):
                    if marked[c]:
                        lists[c].add(f)
        return _csr(lists)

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

    def return_to_fluid(self, x, z, u, w, x_start, z_start, polys, U, piston_x=0.0):
        """Put a fluid particle that ended a step inside a solid back out of it.

        The ghost pressure only repels a particle through the asymmetry of its support, which
        is weak where p is near 0: at the free surface a moving piston can let a particle
        cross its face (measured in the wave flume: 2-4 particles in 7 s, which then fell
        through the empty inside of the paddle and drove dt down 10-fold).  The particle goes
        back along the way it came: from its end position toward its start-of-step position
        (or, if that was inside too, toward the point dx/4 in front of the nearest wet face,
        the piston's displaced by ``piston_x``: geometry only, so every rank count puts it
        back to the same place),
        to the boundary crossing found by bisection, and on past it by the depth it had gone
        in (at least dx/8).  The part of its velocity relative to the solid that goes into the
        face it crossed (the face nearest the crossing) is removed: no penetration, the
        tangential part kept.  A specular bounce
        (reversing it) pumped energy into a particle that tension held against a wall: pulled
        in, bounced out faster, pulled in again, until its density went to zero
        (docs/validation/impact.md).  Sending it to the nearest face instead can put
        it behind a paddle, where it leaves the flume; stacking it at a fixed offset piles
        particles into one cell.  Modifies ``x, z, u, w`` in place; ``polys`` are the solids now (the piston
        displaced), ``U`` the piston's velocity.  Returns ``(count, (x, z) of the first
        before it was moved)``, or None when no particle is inside a solid.
        """
        which = geometry.inside_which(x, z, polys)
        idx = np.flatnonzero(which >= 0)
        if len(idx) == 0:
            return None
        first = (float(x[idx[0]]), float(z[idx[0]]))
        segs = self.segments.copy()
        segs[self.n_fixed_faces:, :, 0] += piston_x
        for i in idx:
            p = np.array([x[i], z[i]])
            target = None
            came_from_outside = False
            if x_start is not None:
                q = np.array([x_start[i], z_start[i]])
                if geometry.inside_which(q[:1], q[1:], polys)[0] < 0:
                    target, came_from_outside = q, True
            if target is None:
                if len(segs) == 0:
                    continue
                foot, _, seg = geometry.nearest_on_segments(p[:1], p[1:], segs)
                target = foot[0] - 0.25 * self.dx * self.faces["n"][seg[0]]
            lo, hi = 0.0, 1.0  # fraction along p -> target: inside at lo, outside at hi
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                r = p + mid * (target - p)
                if geometry.inside_which(r[:1], r[1:], polys)[0] >= 0:
                    lo = mid
                else:
                    hi = mid
            path = target - p
            length = float(np.hypot(*path))
            n = path / max(length, 1e-300)
            crossing = p + hi * path
            depth = max(hi * length, 0.125 * self.dx)
            if not came_from_outside:  # stop short of the point it heads for
                depth = min(depth, 0.5 * (1.0 - hi) * length)
            back = crossing + depth * n
            x[i], z[i] = back
            # the velocity into the face it crossed goes, not the one along its path: a
            # particle grazing into a wall comes back along a path that is nearly tangential,
            # and removing its velocity along that path stopped it (a friction that held a
            # dam break's run-up sheet at 1.9 H instead of 2.2 H, docs/validation/impact.md)
            _, _, seg = geometry.nearest_on_segments(crossing[:1], crossing[1:], segs)
            into = self.faces["n"][seg[0]]
            Ui = U if which[i] == self.piston_index else 0.0
            vn = (u[i] - Ui) * into[0] + w[i] * into[1]
            if vn > 0:
                u[i] -= vn * into[0]
                w[i] -= vn * into[1]
        return len(idx), first
