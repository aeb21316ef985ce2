"""Gauge points: pressure gauges (points, rows along wall segments) and wave gauges.

Positions, the MLS sums at them (:meth:`Gauges.sample`, seen from the anchors
:meth:`psph.boundaries.Boundaries.gauge_anchors` gives, so a gauge on a thin plate reads its
own side) and the arithmetic on their samples.  Column names and units: docs/scenes.md,
docs/output.md.
"""
from typing import NamedTuple

import numpy as np

from .kernels.mls import N_MATRIX, mls_moments, mls_solve
from .kernels.kernel import support_radius
from .kernels.neighbours import pair_list, query_cells
from .structures import gauge_entries


class GaugeSample(NamedTuple):
    """One sample of every gauge: ``p`` (Pa) at the pressure points, ``eta`` (m above the
    SWL) at the wave gauges, ``velocity`` (2 x points, m/s) at the velocity points."""

    p: np.ndarray
    eta: np.ndarray
    velocity: np.ndarray


class Gauges:
    """Point pressure gauges (MLS over fluid within the support R); wall gauges are rows of points."""

    def __init__(self, scene, dx):
        self.names = []
        #: per pressure point: the [[gauge]] entry (or structure face) it belongs to, its type
        self.entries = []
        self.kinds = []
        self.wave_names = []
        self.wave_x = []
        #: indices (into names) of the points that also record the fluid velocity
        self.velocity_index = []
        qx, qz = [], []
        bed = scene["water"]["bed"]
        d = scene["water"]["depth"]
        for g in gauge_entries(scene):
            if g["type"] == "wave":
                self.wave_names.append(g["name"])
                self.wave_x.append(g["x"])
            elif g["type"] == "point":
                if g["velocity"]:
                    self.velocity_index.append(len(self.names))
                self.names.append(g["name"])
                self.entries.append(g.get("entry", g["name"]))
                self.kinds.append("point")
                qx.append(g["x"])
                qz.append(g["z"])
            else:
                a = np.array(g["start"])
                b = np.array(g["end"])
                step = g["spacing"] or dx
                n = max(int(round(np.linalg.norm(b - a) / step)), 0) + 1
                pts = [a + s * (b - a) for s in np.linspace(0.0, 1.0, n)]
                # label by height above the bed in units of d (z0.79 as in the paper);
                # points of a horizontal segment share a height and are numbered instead
                labels = [f"z{round((pt[1] - bed) / d, 3):g}" for pt in pts]
                if len(set(labels)) < len(labels):
                    labels = [f"s{i:03d}" for i in range(len(pts))]
                for pt, label in zip(pts, labels):
                    self.names.append(f"{g['name']}:{label}")
                    self.entries.append(g["name"])
                    self.kinds.append("wall")
                    qx.append(pt[0])
                    qz.append(pt[1])
        self.velocity_index = np.array(self.velocity_index, dtype=np.int64)
        self.velocity_names = [self.names[i] for i in self.velocity_index]
        self.x = np.array(qx, dtype=np.float64)
        self.z = np.array(qz, dtype=np.float64)
        self.swl = bed + d
        # a wave gauge is a vertical line of points every dx/2 from the bed to 2 d above it
        self.wave_z = bed + np.arange(0.0, 3.0 * d, 0.5 * dx)
        #: fluid fraction below which a pressure point is dry (:meth:`set_open_fraction`)
        self.wet_min = np.zeros(len(self.x))
        #: the pressure points' MLS also sums the ghosts (``output.gauge_sources``)
        self.with_ghosts = scene["output"]["gauge_sources"] == "fluid_and_ghosts"

    def set_open_fraction(self, open_fraction):
        """Make each pressure point read 0 (the air's gauge pressure) while it is out of the
        water: while its fluid fraction sum_j W_j V_j is below half of ``open_fraction``, the
        part of its support outside the solids (:func:`psph.geometry.open_fraction`; 1/2 on
        a straight face).  The same rule puts the free surface of a wave gauge where the
        fraction crosses 1/2 of the open water's 1 (docs/model.md, Gauges)."""
        self.wet_min = 0.5 * np.asarray(open_fraction, dtype=np.float64)

    def empty_sample(self):
        """A :class:`GaugeSample` of zeros (before the first sample)."""
        return GaugeSample(np.zeros(len(self.x)), np.zeros(len(self.wave_x)),
                           np.zeros((2, len(self.velocity_index))))

    def sample(self, s, view, reducer, kernel, h, cell):
        """Every gauge from the sorted sources ``s`` (:meth:`psph.rhs.RightHandSide.sources`).

        Each rank sums the MLS moments of the particles it owns (``kind_own``), and for the
        pressure points' values also of the ghosts it owns (``kind_own_ghosts``, with
        ``output.gauge_sources = "fluid_and_ghosts"``); the sums are added across ranks and
        solved (:func:`psph.kernels.mls.mls_solve`), so a gauge whose support straddles a
        slab face gets exactly the one-rank answer, up to summation order.  The fluid's
        Shepard sums give the wave gauges' elevation and tell a dry pressure point
        (:meth:`set_open_fraction`).
        ``view``: the points' anchors.  Collective.  Returns a :class:`GaugeSample`.
        """
        qx, qz = self.query_points()
        nq = len(self.x)
        vel = self.velocity_index
        if len(qx) == 0:
            return self.empty_sample()
        # pressure, and the velocity where a gauge asks for it (the moments of u and w)
        nfield = 3 if len(vel) else 1
        mom = np.empty((len(qx), N_MATRIX + 3 * nfield))
        # the grid the sources were binned on: a re-cut after the step has replaced the rank's
        xmin, zmin, ncx, ncz = s["grid"]
        qcell = query_cells(qx, qz, xmin, zmin, cell, ncx, ncz)
        nbr_start, nbr = pair_list(qx, qz, qcell, s["x"], s["z"], support_radius(kernel, h), ncx,
                                   s["cell_start"])
        mls_moments(qx, qz, view[0], view[1], qcell, nbr_start, nbr, s["x"], s["z"], s["V"],
                    s["kind_own"], s["vx"], s["vz"], s["group"], s["vals"][:nfield], s["walls"],
                    kernel, h, mom)
        mom = reducer.sum(mom)
        fluid_fraction = mom[:nq, 0]
        if self.with_ghosts:
            # the values from fluid and ghosts; the fluid fraction (wet or dry) stays the fluid's
            both = np.empty((nq, mom.shape[1]))
            mls_moments(qx[:nq], qz[:nq], view[0][:nq], view[1][:nq], qcell[:nq],
                        nbr_start[:nq + 1], nbr, s["x"], s["z"], s["V"], s["kind_own_ghosts"],
                        s["vx"], s["vz"], s["group"], s["vals"][:nfield], s["walls"], kernel,
                        h, both)
            values = reducer.sum(both)
        else:
            values = mom[:nq]
        out = np.empty((nfield, nq))
        status = np.empty(nq, dtype=np.int64)
        mls_solve(np.ascontiguousarray(values), out, status)
        # out of the water: a linear MLS would extrapolate the pressure of the water below
        out[:, fluid_fraction < self.wet_min] = 0.0
        velocity = out[1:3, vel].copy() if len(vel) else np.zeros((2, 0))
        return GaugeSample(out[0], self.elevation(mom[nq:, 0]), velocity)

    def columns(self):
        """CSV column names: ``<gauge>:p`` and ``<gauge>:dp`` for every point, ``<gauge>:u``
        and ``<gauge>:w`` for every velocity point, then ``<wave gauge>:eta``."""
        cols = []
        for n in self.names:
            cols += [f"{n}:p", f"{n}:dp"]
        for n in self.velocity_names:
            cols += [f"{n}:u", f"{n}:w"]
        return cols + [f"{n}:eta" for n in self.wave_names]

    def point_table(self):
        """Where every gauge is, one dict per gauge in column order: the pressure points
        (``name``, ``gauge``: the entry it belongs to, ``type``: point or wall, ``x``, ``z``),
        then the wave gauges (type wave, ``z`` NaN: a vertical line).  What the run writes to
        ``gauge_points.csv`` (docs/output.md), so the analysis reads positions, not names."""
        rows = [{"name": n, "gauge": e, "type": k, "x": float(x), "z": float(z)}
                for n, e, k, x, z in zip(self.names, self.entries, self.kinds, self.x, self.z)]
        return rows + [{"name": n, "gauge": n, "type": "wave", "x": float(x), "z": float("nan")}
                       for n, x in zip(self.wave_names, self.wave_x)]

    def row(self, p, dp, u, w, eta):
        """One CSV row in :meth:`columns` order."""
        return ([v for pair in zip(p, dp) for v in pair] + [v for pair in zip(u, w) for v in pair]
                + list(eta))

    def query_points(self):
        """All points whose MLS moments are summed: pressure points, then wave lines."""
        wx = np.repeat(np.asarray(self.wave_x, dtype=np.float64), len(self.wave_z))
        wz = np.tile(self.wave_z, len(self.wave_x))
        return np.concatenate([self.x, wx]), np.concatenate([self.z, wz])

    def elevation(self, shepard):
        """Free-surface elevation eta (above SWL) of each wave gauge from the Shepard sums
        sum_j W_j V_j along its line: the highest point where the sum (the kernel's fluid
        fraction: 1 inside, 1/2 on a flat surface) crosses 1/2, linearly interpolated."""
        nz = len(self.wave_z)
        eta = np.empty(len(self.wave_x))
        for k in range(len(self.wave_x)):
            s = shepard[k * nz:(k + 1) * nz]
            wet = np.flatnonzero(s >= 0.5)
            if len(wet) == 0:
                eta[k] = np.nan
                continue
            i = wet[-1]
            if i + 1 < nz:
                f = (s[i] - 0.5) / max(s[i] - s[i + 1], 1e-300)
                eta[k] = self.wave_z[i] + f * (self.wave_z[i + 1] - self.wave_z[i]) - self.swl
            else:
                eta[k] = self.wave_z[i] - self.swl
        return eta

    def dynamic(self, p, rho0, g):
        """dp = p - rho0 g (SWL - z) below the still-water level, p above (docs/model.md, Gauges)."""
        return p - rho0 * g * np.maximum(self.swl - self.z, 0.0)
