"""Scene geometry on plain NumPy arrays: polygons, fluid filling, wall faces and ghosts.

Everything here runs once at start-up (and at a re-cut).  The boundary treatment it builds is
described in docs/model.md (section "Solid walls") and docs/architecture.md:

* Solids are closed polygons, oriented counter-clockwise, so that along every boundary
  segment the solid lies on the left and ``n = (-t_z, t_x)`` points into it.
* The *wall faces* are the wet pieces of the boundary of the union of the solids
  (:func:`wall_faces`), collinear neighbours merged, with their neighbours across each vertex
  and whether that vertex is salient (the solid's interior angle below 180 degrees) or
  re-entrant.  A face is *thin* where the solid behind it is thinner than twice the ghost
  depth: fluid on the far side, or the far face's ghosts, could then be within reach, so
  pairs near it are tested for visibility (:mod:`psph.kernels.visibility`).
* Ghosts are generated per face, not taken from the fluid lattice (:func:`face_ghosts`):
  layers parallel to the face at depths (l + 1/2) dx behind it, spaced L/round(L/dx) along
  it, each mirrored through its foot point on the face.  At a re-entrant vertex the wedge
  the two layers leave open is filled (a lattice for a right angle, rings otherwise) with
  ghosts mirrored through the vertex; at a salient vertex the two layers overlap, each point
  is kept by the nearer face and mirrored through the vertex as well.  A ghost serves
  exactly one face (or one wedge): a plate thinner than the ghost depth has a full set of
  layers behind each of its faces, and the visibility rule keeps each side's ghosts away
  from the other side's fluid.
* Fluid regions are filled on a lattice of their own, anchored at the region's lower-left
  corner with spacings W/round(W/dx) and H/round(H/dx), so a region drawn against a wall
  starts half a spacing from it whatever the wall's coordinate.
"""
import math

import numpy as np

from .kernels.visibility import ALLOW_COLUMNS, STAND_IN
from .kernels.walls import segment_distance


def rectangle(x0, x1, z0, z1):
    """Counter-clockwise vertices of an axis-aligned rectangle."""
    return np.array([[x0, z0], [x1, z0], [x1, z1], [x0, z1]], dtype=np.float64)


def points_in_polygon(px, pz, poly):
    """Even-odd rule: True where (px, pz) lies inside the closed polygon ``poly`` (n x 2).

    Points exactly on an edge may fall either way; the lattice never puts them there for walls
    drawn on multiples of dx.
    """
    px = np.asarray(px, dtype=np.float64)
    pz = np.asarray(pz, dtype=np.float64)
    inside = np.zeros(px.shape, dtype=bool)
    n = len(poly)
    for a in range(n):
        xa, za = poly[a]
        xb, zb = poly[(a + 1) % n]
        crosses = (za > pz) != (zb > pz)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = xa + (pz - za) * (xb - xa) / (zb - za)
        inside ^= crosses & (px < xint)
    return inside


def _segment_intersections(a, b, c, d):
    """Parameters t in (0, 1) along a->b where it crosses segment c->d."""
    r = b - a
    s = d - c
    den = r[0] * s[1] - r[1] * s[0]
    if abs(den) < 1e-300:
        return []
    qp = c - a
    t = (qp[0] * s[1] - qp[1] * s[0]) / den
    u = (qp[0] * r[1] - qp[1] * r[0]) / den
    if 1e-12 < t < 1 - 1e-12 and -1e-12 <= u <= 1 + 1e-12:
        return [t]
    return []


def union_boundary(polygons):
    """Segments (m x 2 x 2) of the boundary of the union of ``polygons``.

    Each edge is split where it crosses another polygon's edge; a piece whose midpoint lies
    inside another polygon is interior to the union and dropped.
    """
    segments = []
    for p, poly in enumerate(polygons):
        n = len(poly)
        for e in range(n):
            a = poly[e]
            b = poly[(e + 1) % n]
            ts = [0.0, 1.0]
            for q, other in enumerate(polygons):
                if q == p:
                    continue
                m = len(other)
                for f in range(m):
                    ts += _segment_intersections(a, b, other[f], other[(f + 1) % m])
            ts = np.unique(ts)
            for t0, t1 in zip(ts[:-1], ts[1:]):
                pa = a + t0 * (b - a)
                pb = a + t1 * (b - a)
                mid = 0.5 * (pa + pb)
                buried = any(points_in_polygon(mid[0:1], mid[1:2], other)[0]
                             for q, other in enumerate(polygons) if q != p)
                if not buried and np.linalg.norm(pb - pa) > 1e-12:
                    segments.append((pa, pb))
    return np.array(segments, dtype=np.float64).reshape(-1, 2, 2)


def nearest_on_segments(px, pz, segments, chunk=4096):
    """Nearest point on any segment, its distance, and the segment index, for each point."""
    n = len(px)
    foot = np.empty((n, 2))
    dist = np.full(n, np.inf)
    seg_of = np.full(n, -1, dtype=np.int64)
    a = segments[:, 0, :]
    ab = segments[:, 1, :] - a
    ab2 = np.maximum((ab ** 2).sum(axis=1), 1e-300)
    for s0 in range(0, n, chunk):
        P = np.stack([px[s0:s0 + chunk], pz[s0:s0 + chunk]], axis=1)
        t = ((P[:, None, :] - a[None]) * ab[None]).sum(axis=2) / ab2[None]
        t = np.clip(t, 0.0, 1.0)
        F = a[None] + t[..., None] * ab[None]
        d = np.sqrt(((P[:, None, :] - F) ** 2).sum(axis=2))
        j = np.argmin(d, axis=1)
        rows = np.arange(len(P))
        foot[s0:s0 + chunk] = F[rows, j]
        dist[s0:s0 + chunk] = d[rows, j]
        seg_of[s0:s0 + chunk] = j
    return foot, dist, seg_of


def inside_any(px, pz, polygons):
    """True where a point lies inside any polygon."""
    inside = np.zeros(np.shape(px), dtype=bool)
    for poly in polygons:
        inside |= points_in_polygon(px, pz, poly)
    return inside


def _crosses_any(ax, az, qx, qz, segments):
    """True where the segment from (ax, az) to each (qx[k], qz[k]) crosses a segment of
    ``segments`` (m x 2 x 2) in its interior (touching an end point does not count)."""
    hit = np.zeros(len(qx), dtype=bool)
    rx, rz = qx - ax, qz - az
    for (cx, cz), (dx_, dz_) in segments:
        sx, sz = dx_ - cx, dz_ - cz
        den = rx * sz - rz * sx
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((cx - ax) * sz - (cz - az) * sx) / den
            u = ((cx - ax) * rz - (cz - az) * rx) / den
        hit |= (np.abs(den) > 1e-300) & (t > 1e-9) & (t < 1.0) & (u >= 0.0) & (u <= 1.0)
    return hit


def open_fraction(px, pz, ax, az, polygons, radius, weight, rings=24, rays=96):
    """Share of a radial weight over the disc of ``radius`` around each point that lies in
    the open: outside every polygon and seen from the point's anchor (ax, az) without
    crossing the boundary of their union.

    f = int_open w(|y - x|) dA / int_disc w(|y - x|) dA, by the midpoint rule on ``rings``
    x ``rays`` polar cells (rays offset by half a step, so none runs along an axis-aligned
    face).  ``weight`` maps distances to w (the kernel).  1 in open water, 1/2 on a straight
    face, 1/4 in a right-angled corner; a thin plate's far side is hidden from the near
    face's anchor, so a point on either face of it gets 1/2 too.
    """
    px = np.atleast_1d(np.asarray(px, dtype=np.float64))
    pz = np.atleast_1d(np.asarray(pz, dtype=np.float64))
    ax = np.atleast_1d(np.asarray(ax, dtype=np.float64))
    az = np.atleast_1d(np.asarray(az, dtype=np.float64))
    out = np.ones(len(px))
    if len(px) == 0:
        return out
    r = (np.arange(rings) + 0.5) * radius / rings
    th = (np.arange(rays) + 0.5) * 2.0 * math.pi / rays
    dr, dth = radius / rings, 2.0 * math.pi / rays
    w = (np.asarray(weight(r), dtype=np.float64) * r * dr * dth)[:, None] * np.ones(rays)
    ox = (r[:, None] * np.cos(th)[None, :]).ravel()
    oz = (r[:, None] * np.sin(th)[None, :]).ravel()
    w = w.ravel()
    segments = union_boundary(polygons) if len(polygons) else np.zeros((0, 2, 2))
    mid = segments.mean(axis=1)
    half = 0.5 * np.linalg.norm(segments[:, 1] - segments[:, 0], axis=1)
    for k in range(len(px)):
        qx, qz = px[k] + ox, pz[k] + oz
        blocked = inside_any(qx, qz, polygons)
        if len(segments):
            # only the boundary pieces within reach of this disc can hide part of it
            near = np.hypot(mid[:, 0] - px[k], mid[:, 1] - pz[k]) <= radius + half + 1e-12
            free = ~blocked
            blocked[free] = _crosses_any(ax[k], az[k], qx[free], qz[free], segments[near])
        out[k] = w[~blocked].sum() / w.sum()
    return out


def inside_which(px, pz, polygons):
    """Index of the first polygon holding each point, -1 where none does.

    A bounding-box test comes first, so points far from every polygon cost four comparisons.
    """
    px = np.asarray(px, dtype=np.float64)
    pz = np.asarray(pz, dtype=np.float64)
    which = np.full(px.shape, -1, dtype=np.int64)
    for k, poly in enumerate(polygons):
        lo = poly.min(axis=0)
        hi = poly.max(axis=0)
        cand = np.flatnonzero((which < 0) & (px > lo[0]) & (px < hi[0]) & (pz > lo[1]) & (pz < hi[1]))
        if len(cand):
            hit = points_in_polygon(px[cand], pz[cand], poly)
            which[cand[hit]] = k
    return which


def _in_window(x, window):
    """Nodes a rank builds: ``window[0] <= x < window[1]`` (everything when None)."""
    if window is None:
        return np.ones(len(x), dtype=bool)
    return (x >= window[0]) & (x < window[1])


def _clip(lo, hi, window):
    if window is None:
        return lo, hi
    return max(lo, window[0]), min(hi, window[1])


def reachable(x, z, solids, box):
    """Points fluid can reach: outside every solid, strictly inside the x-range of ``box`` and
    above its floor (``box = (xmin, xmax, zmin)``, the extent of the scene's solids and fluid
    regions, open upwards; a particle beyond it has left the flume)."""
    return (~inside_any(x, z, solids)) & (x > box[0]) & (x < box[1]) & (z > box[2])


def wet_segments(segments, solids, box, dx):
    """The boundary segments that face the part of the flume fluid can reach.

    A segment is wet when a point just outside it (dx/4 along its outward normal, sampled
    every dx/2 along it) lies outside every solid, strictly inside the x-range of ``box`` and
    above its floor ``box[2]`` (``box = (xmin, xmax, zmin)``: the extent of the scene's solids
    and fluid regions, open upwards).  The outer faces of the tank walls and the underside of
    the floor are dry.  Mirroring a ghost through a dry face would put its node in the air, so
    a wall only 3h thick would hand the fluid next to it ghosts with p = 0.
    """
    keep = np.zeros(len(segments), dtype=bool)
    eps = 0.25 * dx
    for k, (a, b) in enumerate(segments):
        length = float(np.linalg.norm(b - a))
        if length <= 0:
            continue
        t = (b - a) / length
        normal = np.array([t[1], -t[0]])
        ns = max(int(math.ceil(length / (0.5 * dx))), 1)
        s = (np.arange(ns) + 0.5) / ns
        pts = a[None] + s[:, None] * (b - a)[None]
        for sign in (1.0, -1.0):
            q = pts + sign * eps * normal[None]
            if reachable(q[:, 0], q[:, 1], solids, box).any():
                keep[k] = True
                break
    return segments[keep]


def distance_to_segments(px, pz, segments):
    """Distance from each point to the nearest of ``segments`` (inf if there are none)."""
    if len(segments) == 0:
        return np.full(len(px), np.inf)
    return segment_distance(np.ascontiguousarray(px, dtype=np.float64),
                            np.ascontiguousarray(pz, dtype=np.float64),
                            np.ascontiguousarray(segments, dtype=np.float64))



# ---------------------------------------------------------------------------- fluid filling

#: Bits of a fluid id: region << REGION_SHIFT | k << ROW_SHIFT | i (i, k the region's lattice).
REGION_SHIFT = 56
ROW_SHIFT = 28


def region_lattice(poly, dx):
    """The lattice of one fluid region: origin (its lower-left corner) and spacings.

    The spacings are W/round(W/dx) and H/round(H/dx) of the region's bounding box, so the
    nodes sit half a spacing inside each side of a rectangle: a region drawn against a wall
    starts at the distance the wall's first ghost layer mirrors, at any wall coordinate.
    Returns ``(x0, z0, sx, sz, ni, nk)``.
    """
    lo = poly.min(axis=0)
    hi = poly.max(axis=0)
    ni = max(int(round((hi[0] - lo[0]) / dx)), 1)
    nk = max(int(round((hi[1] - lo[1]) / dx)), 1)
    return lo[0], lo[1], (hi[0] - lo[0]) / ni, (hi[1] - lo[1]) / nk, ni, nk


def _fitted_lines(lo, hi, dx, walls):
    """Cell edges from ``lo`` to ``hi`` at about ``dx``: uniform (``n = round((hi - lo) / dx)``
    cells) unless a wall coordinate in ``walls`` falls off those edges; then each stretch
    between consecutive edges of {lo, every wall coordinate inside, hi} gets its own
    round(width / dx) cells, a wall that would leave a stretch under dx/2 staying off them.
    Returns the cells' centres and widths."""
    n = max(int(round((hi - lo) / dx)), 1)
    s = (hi - lo) / n
    tol = 1e-9 * max(1.0, abs(lo), abs(hi))
    cuts = []
    for c in np.unique(np.asarray(walls, dtype=np.float64)):
        if lo + tol < c < hi - tol and (not cuts or c - cuts[-1] > tol):
            cuts.append(float(c))
    # the stretches move every edge, so once one wall is off the uniform edges all are cut
    if all(abs((c - lo) / s - round((c - lo) / s)) * s <= tol for c in cuts):
        return lo + (np.arange(n) + 0.5) * s, np.full(n, s)
    ends = [lo] + cuts + [hi]
    # a stretch under half a spacing would hold a row of slivers: its wall stays off the lines
    while len(ends) > 2:
        w = np.diff(ends)
        k = int(np.argmin(w))
        if w[k] >= 0.5 * dx:
            break
        del ends[k + 1 if k + 1 < len(ends) - 1 else k]
    centres, widths = [], []
    for a, b in zip(ends[:-1], ends[1:]):
        m = max(int(round((b - a) / dx)), 1)
        centres.append(a + (np.arange(m) + 0.5) * ((b - a) / m))
        widths.append(np.full(m, (b - a) / m))
    return np.concatenate(centres), np.concatenate(widths)


def region_lines(poly, dx, segments=None):
    """The node lines of one fluid region: column centres and widths, row centres and
    heights (:func:`region_lattice`'s spacing), with the solids' faces on either axis
    inside the region's bounding box fitted too.

    A face parallel to an axis that stands inside the region off the lattice's cell edges
    (a submerged block, a plate the region was drawn across) would leave its first nodes
    anywhere from half a spacing to one and a half spacings away from it.  Such a face's
    coordinate becomes a cell edge: the stretch between it and the next edge gets
    round(width / dx) cells of its own width, so the first node in front of every such
    face stands half a cell from it, as against a region's own side.  The faces that end on
    the region's edge count too: two regions that meet at an opening (the sea and a slot)
    are then cut at the opening's edges alike, and their rows continue through it.
    ``segments`` (m, 2, 2): the solids' boundary (None: none).  Returns ``(xc, wx, zc,
    wz)``.
    """
    lo = poly.min(axis=0)
    hi = poly.max(axis=0)
    xw, zw = [], []
    if segments is not None and len(segments):
        a, b = segments[:, 0], segments[:, 1]
        tol = 1e-9 * max(1.0, float(np.abs(segments).max()))
        vertical = np.abs(a[:, 0] - b[:, 0]) < tol
        horizontal = np.abs(a[:, 1] - b[:, 1]) < tol
        zlo, zhi = np.minimum(a[:, 1], b[:, 1]), np.maximum(a[:, 1], b[:, 1])
        xlo, xhi = np.minimum(a[:, 0], b[:, 0]), np.maximum(a[:, 0], b[:, 0])
        # faces that end on the region's edge count: they are the edges of its openings,
        # and the region beyond the opening is cut at them too, so the rows line up there
        xw = a[vertical & (zhi >= lo[1] - tol) & (zlo <= hi[1] + tol), 0]
        zw = a[horizontal & (xhi >= lo[0] - tol) & (xlo <= hi[0] + tol), 1]
    return _fitted_lines(lo[0], hi[0], dx, xw) + _fitted_lines(lo[1], hi[1], dx, zw)


def polygon_area(poly):
    """Area of a simple polygon (shoelace formula)."""
    x, z = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.sum(x * np.roll(z, -1) - np.roll(x, -1) * z)))


def _wet_area(poly, excluded, dx, sub=16):
    """Area of ``poly`` outside the ``excluded`` polygons: the shoelace area less the overlap,
    which is sampled sub x sub times in each cell of the region's lattice that an excluded
    polygon can reach (its centre inside one, or nearer to one's boundary than half the
    cell's diagonal); exact when none overlaps."""
    area = polygon_area(poly)
    if not excluded:
        return area
    x0, z0, sx, sz, ni, nk = region_lattice(poly, dx)
    ii, kk = np.meshgrid(np.arange(ni), np.arange(nk))
    cx = x0 + (ii.ravel() + 0.5) * sx
    cz = z0 + (kk.ravel() + 0.5) * sz
    edges = np.concatenate([np.stack([p, np.roll(p, -1, axis=0)], axis=1) for p in excluded])
    reach = inside_any(cx, cz, excluded) | (distance_to_segments(cx, cz, edges)
                                            < 0.5 * math.hypot(sx, sz))
    if not reach.any():
        return area
    fx, fz = np.meshgrid((np.arange(sub) + 0.5) / sub - 0.5, (np.arange(sub) + 0.5) / sub - 0.5)
    px = (cx[reach][:, None] + fx.ravel()[None] * sx).ravel()
    pz = (cz[reach][:, None] + fz.ravel()[None] * sz).ravel()
    covered = points_in_polygon(px, pz, poly) & inside_any(px, pz, excluded)
    return area - covered.sum() * sx * sz / sub ** 2


def fluid_particles(regions, solids, dx, window=None, surfaces=None, complete=False):
    """Fluid particles filling the regions, outside every solid.

    Each region is filled on its own lattice (:func:`region_lattice`), its node lines cut at
    the axis-aligned faces inside it (:func:`region_lines`); a node is dropped if it
    lies inside a solid, inside an earlier region (overlaps are filled once), or nearer to a
    solid boundary than half its spacing (less a small tolerance).  With ``window = (xlo,
    xhi)`` only the nodes with xlo <= x < xhi are built (a rank's slab): ids and positions are
    those of the whole fill, restricted.

    ``complete``: along a face on no lattice line (a slope) the kept nodes meet the face as a
    staircase and hold less water than the region: each region then gets back as many of the
    nodes dropped for their distance to a wall (the farthest from it first) as its wet area
    (outside solids and earlier regions) holds more spacings than it has nodes.  The
    particles they add are placed by :meth:`psph.simulation.Simulation` packing the fill
    (docs/model.md, Initial state); the choice is made on the whole region, so every rank
    count adds the same nodes.

    Returns a dict of arrays sorted by id: ``id, x, z``, ``vol`` (the node's cell area
    sx sz), ``surface`` and ``bottom`` (the top and foot of its column of the region: highest
    node + sz/2 and lowest node - sz/2; a hydrostatic start measures depth from the one and
    compresses the column towards the other; a column whose top cell ends under a solid
    hangs from the region's top instead).  ``surfaces``: per region, the free-surface
    height its columns hang from instead of their top (None: the top), for water enclosed
    below the still-water level (a caisson's slot).
    """
    keys = ("id", "x", "z", "vol", "surface", "bottom")
    out = {k: [] for k in keys}
    segments = union_boundary(solids) if solids else np.zeros((0, 2, 2))
    for r, poly in enumerate(regions):
        xc, wx, zc, wz = region_lines(poly, dx, segments)
        ni, nk = len(xc), len(zc)
        i = np.arange(ni)
        added = None
        if complete and len(segments):
            added = _completion(poly, regions[:r], solids, segments, xc, wx, zc, wz)
        i = i[_in_window(xc, window)]
        if len(i) == 0:
            continue
        ii, kk = np.meshgrid(i, np.arange(nk))
        ii = ii.ravel()
        kk = kk.ravel()
        x = xc[ii]
        z = zc[kk]
        keep = points_in_polygon(x, z, poly)
        if solids:
            keep &= ~inside_any(x, z, solids)
        for earlier in regions[:r]:
            keep &= ~points_in_polygon(x, z, earlier)
        if added is not None:  # given back: some lie on the region's edge or a wall
            keep |= added[0][kk * ni + ii]
        ii, kk, x, z = ii[keep], kk[keep], x[keep], z[keep]
        if len(segments) and len(x):
            _, dist, _ = nearest_on_segments(x, z, segments)
            ok = dist >= 0.5 * np.minimum(wx[ii], wz[kk]) * (1 - 1e-6)
            if added is not None:
                node = kk * ni + ii
                extra = added[0][node]
                ok |= extra
                x = np.where(extra, added[1][node], x)
                z = np.where(extra, added[2][node], z)
            ii, kk, x, z = ii[ok], kk[ok], x[ok], z[ok]
        out["id"].append((np.int64(r) << REGION_SHIFT) | (kk.astype(np.int64) << ROW_SHIFT)
                         | ii.astype(np.int64))
        out["x"].append(x)
        out["z"].append(z)
        out["vol"].append(wx[ii] * wz[kk])
        # the column's top and foot from its lattice rows: a node given back may stand off them
        top = np.full(ni, -np.inf)
        np.maximum.at(top, ii, zc[kk] + 0.5 * wz[kk])
        foot = np.full(ni, np.inf)
        np.minimum.at(foot, ii, zc[kk] - 0.5 * wz[kk])
        level = surfaces[r] if surfaces is not None else None
        if level is None:
            # a column that ends under a solid (a slot, water under a plate) is not its own
            # free surface: it hangs from the region's top, as the water beside it does
            cols = np.unique(ii)
            above = top[cols] + 0.25 * float(wz.min())
            capped = np.zeros(ni, dtype=bool)
            capped[cols] = inside_any(xc[cols], above, solids) if solids else False
            column_top = np.where(capped, float(poly[:, 1].max()), top)
            out["surface"].append(column_top[ii])
        else:
            out["surface"].append(np.full(len(x), level))
        out["bottom"].append(foot[ii])
    if not out["id"]:
        return {"id": np.zeros(0, dtype=np.int64)} | {k: np.zeros(0) for k in keys[1:]}
    ids = np.concatenate(out["id"])
    order = np.argsort(ids, kind="stable")
    return {k: np.concatenate(out[k])[order] for k in keys}


# ---------------------------------------------------------------------------- wall faces

def _completion(poly, earlier, solids, segments, xc, wx, zc, wz):
    """The nodes of a region's lattice that :func:`fluid_particles` gives back with
    ``complete``: a mask over the whole lattice (index k ni + i) and, per lattice node,
    where an added one starts: moved along the wall's normal to half a spacing from it.

    Candidates are the nodes inside the region (or on its edge) and outside the solids (or
    on their boundary) that lie nearer to a wall than half a spacing.  ``xc, wx, zc, wz``:
    the region's node lines (:func:`region_lines`).
    """
    ni, nk = len(xc), len(zc)
    sx, sz = float(wx.min()), float(wz.min())
    tiny = 1e-6 * min(sx, sz)
    ii, kk = np.meshgrid(np.arange(ni), np.arange(nk))
    ii = ii.ravel()
    kk = kk.ravel()
    x = xc[ii]
    z = zc[kk]
    edges = np.stack([poly, np.roll(poly, -1, axis=0)], axis=1)
    on_edge = distance_to_segments(x, z, edges) < tiny
    foot, dist, seg = nearest_on_segments(x, z, segments)
    ok = (points_in_polygon(x, z, poly) | on_edge) & (~inside_any(x, z, solids) | (dist < tiny))
    for other in earlier:
        ok &= ~points_in_polygon(x, z, other)
    half = 0.5 * min(sx, sz)
    near = ok & (dist < half * (1 - 1e-6))
    missing = int(round(_wet_area(poly, list(solids) + list(earlier), min(sx, sz)) / (sx * sz)))
    missing -= int((ok & ~near).sum())
    added = np.zeros(ni * nk, dtype=bool)
    px, pz = x.copy(), z.copy()
    if missing <= 0:
        return added, px, pz
    cand = _farthest_spread(np.flatnonzero(near), dist, seg, foot, segments, missing, tiny)
    t = segments[seg[cand], 1] - segments[seg[cand], 0]
    t /= np.linalg.norm(t, axis=1)[:, None]
    nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)
    probe = foot[cand] + tiny * nrm
    flip = inside_any(probe[:, 0], probe[:, 1], solids) | ~points_in_polygon(probe[:, 0],
                                                                            probe[:, 1], poly)
    nrm[flip] *= -1.0
    start = foot[cand] + half * nrm
    added[cand] = True
    px[cand] = start[:, 0]
    pz[cand] = start[:, 1]
    return added, px, pz


def _farthest_spread(cand, dist, seg, foot, segments, count, tiny):
    """``count`` of the nodes ``cand``, the farthest from the walls first.

    Nodes at the same distance (within ``tiny``) form a group, taken whole while it fits.  A
    group only part of which is needed (on a 1:1 face every node on the face is at distance
    0) is shared among its faces in proportion to their nodes (largest remainder, ties to the
    lower face index), and on each face the nodes taken are spread evenly along it, ordered
    upwards and centred:
    picking by lattice index or by round-off in the distance would cluster the added water
    at one end of a face or on one of two mirror faces, and the packing does not undo such a
    cluster (docs/validation/walls.md, "Slopes and acute corners").  The choice depends on
    the whole region only, so every rank count takes the same nodes.
    """
    cand = cand[np.lexsort((cand, -dist[cand]))]
    taken = []
    start = 0
    while count > 0 and start < len(cand):
        stop = start + int(np.sum(dist[cand[start]] - dist[cand[start:]] < tiny))
        group = cand[start:stop]
        if len(group) <= count:
            taken.append(group)
            count -= len(group)
        else:
            taken.append(_spread_over_faces(group, seg, foot, segments, count))
            count = 0
        start = stop
    return np.concatenate(taken) if taken else cand[:0]


def _spread_over_faces(group, seg, foot, segments, count):
    """``count`` nodes of ``group`` spread evenly over its faces (:func:`_farthest_spread`)."""
    faces, members = np.unique(seg[group], return_counts=True)
    share = count * members / len(group)
    quota = np.floor(share).astype(np.int64)
    order = np.lexsort((faces, -(share - quota)))
    quota[order[:count - int(quota.sum())]] += 1
    out = []
    for face, n, q in zip(faces, members, quota):
        if q == 0:
            continue
        on = group[seg[group] == face]
        t = segments[face, 1] - segments[face, 0]
        if t[1] < 0 or (t[1] == 0 and t[0] < 0):  # upwards: mirror faces order alike
            t = -t
        along = foot[on] @ t
        on = on[np.argsort(along, kind="stable")]
        out.append(on[np.floor((np.arange(q) + 0.5) * n / q).astype(np.int64)])
    return np.concatenate(out)


def counter_clockwise(poly):
    """The polygon's vertices in counter-clockwise order (the solid left of every edge)."""
    poly = np.asarray(poly, dtype=np.float64)
    area = 0.5 * np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    return poly if area > 0 else poly[::-1].copy()


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def merge_collinear(segments, tol):
    """Join segments that continue each other (end of one = start of the next, parallel)."""
    segs = [np.array(s, dtype=np.float64) for s in segments]
    merged = True
    while merged:
        merged = False
        for i in range(len(segs)):
            ti = segs[i][1] - segs[i][0]
            for j in range(len(segs)):
                if i == j:
                    continue
                tj = segs[j][1] - segs[j][0]
                if (np.linalg.norm(segs[i][1] - segs[j][0]) < tol
                        and abs(_cross(ti, tj)) < 1e-9 * np.linalg.norm(ti) * np.linalg.norm(tj)
                        and ti @ tj > 0):
                    segs[i] = np.array([segs[i][0], segs[j][1]])
                    del segs[j]
                    merged = True
                    break
            if merged:
                break
    return np.array(segs, dtype=np.float64).reshape(-1, 2, 2)


def wall_faces(solids, wet_box, dx, depth, neighbours=()):
    """The wet faces of the union of ``solids``, with their vertices and thickness.

    Parameters
    ----------
    solids : list of polygons
        Solids of one rigid body group (any orientation; turned counter-clockwise).
    wet_box : (xmin, xmax, zmin)
        The region fluid can reach (:func:`wet_segments`).
    depth : float
        Ghost depth behind a face (the kernel's support radius R).
    neighbours : list of polygons
        Other solids (not part of this group) whose contact makes a face dry.

    Returns
    -------
    dict of arrays, one row a face
        ``a, b`` (m x 2 end points, the solid on the left of a -> b), ``t`` (unit tangent),
        ``n`` (unit normal into the solid), ``length``, ``next`` / ``prev`` (index of the
        face continuing at b / a, -1 if none), ``salient_next`` / ``salient_prev`` (the
        vertex at b / a is salient: the solid's interior angle is below 180 degrees),
        ``thin`` (somewhere the solid behind the face is thinner than 2 ``depth``: a
        point that far in along ``n`` is one fluid can reach, :func:`reachable`; the far
        face's ghost layers fill ``depth`` behind it and the water in front of this face
        reaches ``depth``, so below 2 ``depth`` one side's sources come within reach of the
        other side).  A tank wall thinner than that with the outside of the flume behind
        it is not thin: no fluid or ghost is ever there, and testing its pairs would only
        cost time.
    """
    solids = [counter_clockwise(p) for p in solids]
    allp = list(solids) + [counter_clockwise(p) for p in neighbours]
    if solids:
        segs = wet_segments(union_boundary(solids), allp, wet_box, dx)
    else:
        segs = np.zeros((0, 2, 2))
    tol = 1e-9 * max(1.0, float(np.abs(segs).max()) if len(segs) else 1.0)
    segs = merge_collinear(segs, tol)
    m = len(segs)
    a = segs[:, 0, :].copy()
    b = segs[:, 1, :].copy()
    nxt = np.full(m, -1, dtype=np.int64)
    prv = np.full(m, -1, dtype=np.int64)
    for i in range(m):
        for j in range(m):
            if i != j and np.linalg.norm(b[i] - a[j]) < tol and nxt[i] < 0 and prv[j] < 0:
                nxt[i] = j
                prv[j] = i
    # a vertex is one point: edges split where polygons cross end within round-off of each
    # other, and the visibility rule recognises a corner by its faces' equal end points
    for i in range(m):
        if nxt[i] >= 0:
            b[i] = a[nxt[i]]
    length = np.linalg.norm(b - a, axis=1)
    t = (b - a) / np.maximum(length, 1e-300)[:, None]
    n = np.stack([-t[:, 1], t[:, 0]], axis=1)
    sal_next = np.zeros(m, dtype=bool)
    for i in range(m):
        if nxt[i] >= 0:
            sal_next[i] = _cross(t[i], t[nxt[i]]) > 1e-9
    sal_prev = np.zeros(m, dtype=bool)
    sal_prev[nxt[nxt >= 0]] = sal_next[nxt >= 0]
    thin = np.zeros(m, dtype=bool)
    # the far face's layers fill ``depth`` behind it and the water in front reaches
    # ``depth``: a solid thinner than 2 depth lets one side's sources reach the other's
    steps = np.arange(0.25 * dx, 2.0 * depth + 1e-12, 0.25 * dx)
    for i in range(m):
        ns = max(int(math.ceil(length[i] / (0.5 * dx))), 1)
        s = (np.arange(ns) + 0.5) / ns
        pts = a[i][None] + s[:, None] * (b[i] - a[i])[None]
        probe = (pts[:, None, :] + steps[None, :, None] * n[i][None, None, :]).reshape(-1, 2)
        thin[i] = bool(reachable(probe[:, 0], probe[:, 1], allp, wet_box).any())
    return {"a": a, "b": b, "t": t, "n": n, "length": length, "next": nxt, "prev": prv,
            "salient_next": sal_next, "salient_prev": sal_prev, "thin": thin}


def concat_faces(*face_sets):
    """Several face tables as one, the neighbour indices shifted to the joined numbering."""
    out = {}
    offset = 0
    parts = []
    for f in face_sets:
        g = dict(f)
        for key in ("next", "prev"):
            g[key] = np.where(f[key] >= 0, f[key] + offset, -1)
        parts.append(g)
        offset += len(f["length"])
    for key in face_sets[0]:
        out[key] = np.concatenate([p[key] for p in parts])
    return out


#: Ghost ids: GHOST_ID_BASE + group << 24 + k << 8 + l (k along the face, l the layer).
GHOST_ID_BASE = np.int64(1) << np.int64(62)
#: Offset of a ghost's visibility anchor from its face, in units of dx, into the fluid.
ANCHOR_EPS = 1e-3
_GHOST_KEYS = ("x", "z", "node_x", "node_z", "nx", "nz", "ds", "dn", "vol", "anchor_x",
               "anchor_z")


def free_distance(origin, direction, faces, skip=-1):
    """Distance from each origin along its unit ``direction`` to the first face of the table
    it meets (inf if none), ignoring face ``skip`` (the face the origins stand on)."""
    o = np.asarray(origin, dtype=np.float64)
    d = np.broadcast_to(np.asarray(direction, dtype=np.float64), o.shape)
    best = np.full(len(o), np.inf)
    for j in range(len(faces["length"])):
        if j == skip:
            continue
        a = faces["a"][j]
        e = faces["b"][j] - a
        den = d[:, 0] * e[1] - d[:, 1] * e[0]
        ok = np.abs(den) > 1e-14
        rx = a[0] - o[:, 0]
        rz = a[1] - o[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (rx * e[1] - rz * e[0]) / den
            u = (rx * d[:, 1] - rz * d[:, 0]) / den
        hit = ok & (s > 1e-12) & (u >= -1e-12) & (u <= 1 + 1e-12)
        best = np.where(hit & (s < best), s, best)
    return best


def layer_depths(width, dx, depth):
    """Depths behind a face of one foot's ghost layers, and each layer's thickness.

    Behind a solid at least ``depth`` thick (or of unknown ``width``): layers every dx at
    (l + 1/2) dx, down to ``depth``.  Behind a solid thinner than ``depth`` (``width``, the
    distance from the foot along the normal to the far face), the layers tile the solid
    evenly, round(width/dx) of them at the spacing width/round(width/dx), and continue past
    the far face every dx from it: there they stand on the rows of the far side's water
    (whose first row is dx/2 from that face, docs/model.md, Solid walls), which a viewer
    that sees those spots takes instead (the stand-ins).  A width within 1e-6 dx of a
    multiple of dx gives the plain layers to the bit."""
    nl = max(int(math.ceil(depth / dx - 1e-9)), 1)
    cells = width / dx
    if not (cells < depth / dx - 1e-9) or abs(cells - round(cells)) < 1e-6:
        return (np.arange(nl) + 0.5) * dx, np.full(nl, dx)
    n_in = max(int(round(cells)), 1)
    w_in = width / n_in
    n_out = max(int(math.ceil((depth - width) / dx - 1e-9)), 0)
    d = np.concatenate([(np.arange(n_in) + 0.5) * w_in, width + (np.arange(n_out) + 0.5) * dx])
    return d, np.concatenate([np.full(n_in, w_in), np.full(n_out, dx)])


def _ghost_rows(pos, node, nrm, ds, vol, anchor, group, k, layer, dn=None):
    return {"x": pos[:, 0], "z": pos[:, 1], "node_x": node[:, 0], "node_z": node[:, 1],
            "nx": nrm[:, 0], "nz": nrm[:, 1], "ds": ds, "dn": ds if dn is None else dn,
            "vol": vol,
            "anchor_x": anchor[:, 0], "anchor_z": anchor[:, 1],
            "group": np.full(len(ds), group, dtype=np.int64),
            "id": GHOST_ID_BASE + (np.int64(group) << np.int64(24))
            + (k.astype(np.int64) << np.int64(8)) + layer.astype(np.int64)}


def face_ghosts(faces, dx, depth, window=None, face_ids=None, solids=None, wet_box=None):
    """Ghost particles for every face and every re-entrant vertex of a face table.

    Face ghosts: at feet ``a + (k + 1/2) s t`` (s = L/round(L/dx)) and the depths of
    :func:`layer_depths`, ``(l + 1/2) dx`` for l below ceil(depth/dx) behind a thick solid,
    fitted to the thickness of a thin one; node = foot - depth n (the mirror image), volume
    s times the layer's thickness.  Where
    the fluid in front of the face is narrower than twice the ghost's depth (a slot between
    two faces, gap g), the node stops at g/2, on the slot's centre line, instead of falling
    into the opposite solid (``dn``: the node's distance from the face).

    Every face keeps its whole layers.  At a salient vertex the two faces' layers overlap;
    the visibility rule (:mod:`psph.kernels.visibility`) shows a fluid particle only the
    layers of the nearer of the two faces (the faces are each other's *rivals*), so each
    point of the solid near the corner is seen once, from either side and from the wedge
    outside the vertex.  The same holds at the end of a plate thinner than two supports,
    where the layers of both faces and of the end face overlap, and beyond a thin plate,
    where a face's layers reach past the far face into the other side's water: the far side
    never sees them (its view of their anchors crosses the far face).

    Re-entrant vertex between faces i (ending there) and j: the wedge between n_i and n_j is
    filled, for a right angle with the lattice v + (p + 1/2) dx n_i + (q + 1/2) dx n_j,
    otherwise with rings of radius (l + 1/2) dx holding round(theta r/dx) points each; each
    wedge ghost is the point reflection of its node through v (ds = |ghost - v|), up to a
    radius depth + dx/2.

    Stand-ins: a thin face's layers reach past the solid's far face into water.  A ghost
    there stands where real water is; a fluid particle that sees that spot directly (as it
    would see a fluid particle there) takes the water, not the ghost, so the spot is not
    counted twice (round the end of a thin plate, over its top).  Such ghosts, found with
    ``solids`` and ``wet_box`` (:func:`reachable`; without them none is marked), form face
    i's *stand-in group* m + w_total + i, whose row repeats face i's with column
    :data:`STAND_IN` set.  The numbering does not depend on ``window``, so every rank gives
    a ghost the same group and id.

    Groups: face i is group i, wedge w is group m + w (m faces), stand-ins as above.
    ``face_ids`` (optional) renumbers faces in the returned ``allow`` table (for joined
    tables).

    Returns
    -------
    ghosts : dict of arrays
        ``id, x, z, node_x, node_z, nx, nz, ds, dn, vol, anchor_x, anchor_z, group``; the
        anchor is the foot (or the vertex) moved ANCHOR_EPS dx into the fluid: where the
        visibility rule looks from.
    allow : int64[groups, ALLOW_COLUMNS]
        Per group: the faces a pair with one of its ghosts may cross (columns 0-1: a face
        group its face, a wedge its two faces), the group's face (column 2; -1 for a wedge)
        and that face's rivals across salient vertices (columns 3-4); -1 pads; column 5
        (:data:`STAND_IN`) is 1 for a stand-in group, else 0.
    """
    m = len(faces["length"])
    fid = np.arange(m) if face_ids is None else np.asarray(face_ids)
    nl = max(int(math.ceil(depth / dx - 1e-9)), 1)
    eps = ANCHOR_EPS * dx
    rows = []
    allow = []
    stand_in = []
    end_layers = []  # per face: the layer depths and thicknesses at its first and last foot
    a, b, t, n = faces["a"], faces["b"], faces["t"], faces["n"]
    for i in range(m):
        ns = max(int(round(faces["length"][i] / dx)), 1)
        sp = faces["length"][i] / ns
        feet = a[i][None] + ((np.arange(ns) + 0.5) * sp)[:, None] * t[i][None]
        width = np.full(ns, np.inf)
        if faces["thin"][i]:
            width = free_distance(feet, n[i], faces, skip=i)
        kk, ds, dd = [], [], []
        for k in range(ns):
            d_k, w_k = layer_depths(width[k], dx, depth)
            kk.append(np.full(len(d_k), k))
            ds.append(d_k)
            dd.append(w_k)
        end_layers.append((ds[0], dd[0], ds[-1], dd[-1]))
        kk = np.concatenate(kk)
        ll = np.concatenate([np.arange(len(d_k)) for d_k in ds])
        ds = np.concatenate(ds)
        dd = np.concatenate(dd)
        order = np.lexsort((kk, ll))  # layer by layer, as the sources were always ordered
        kk, ll, ds, dd = kk[order], ll[order], ds[order], dd[order]
        foot = feet[kk]
        pos = foot + ds[:, None] * n[i][None]
        keep = _in_window(pos[:, 0], window)
        foot, pos, kk, ll, ds, dd = foot[keep], pos[keep], kk[keep], ll[keep], ds[keep], dd[keep]
        # a mirror that would cross the fluid in front into another solid stops half-way
        dn = np.minimum(ds, 0.5 * free_distance(foot, -n[i], faces, skip=i)) if len(ds) else ds
        node = foot - dn[:, None] * n[i][None]
        nrm = np.repeat(n[i][None], len(ds), axis=0)
        rows.append(_ghost_rows(pos, node, nrm, ds, sp * dd, foot - eps * n[i][None], i, kk, ll,
                                dn))
        rivals = [fid[j] for j, sal in ((faces["prev"][i], faces["salient_prev"][i]),
                                        (faces["next"][i], faces["salient_next"][i]))
                  if j >= 0 and sal]
        allow.append([fid[i], -1, fid[i]] + (rivals + [-1, -1])[:2] + [0])
        if solids is not None and wet_box is not None and faces["thin"][i] and len(ds):
            stand_in.append((len(rows) - 1, i,
                             reachable(pos[:, 0], pos[:, 1], solids, wet_box)))
    group = m
    rmax = depth + 0.5 * dx
    for i in range(m):
        j = faces["next"][i]
        if j < 0 or faces["salient_next"][i] or abs(_cross(t[i], t[j])) <= 1e-9:
            continue
        v = b[i]
        n1, n2 = n[i], n[j]
        theta = math.acos(float(np.clip(n1 @ n2, -1.0, 1.0)))
        d1, w1 = end_layers[i][2:]
        d2, w2 = end_layers[j][:2]
        plain = np.all(w1 == dx) and np.all(w2 == dx)
        if abs(theta - 0.5 * math.pi) < 1e-6 and plain:
            pp, qq = np.meshgrid(np.arange(nl + 1), np.arange(nl + 1))
            pp = pp.ravel()
            qq = qq.ravel()
            pos = v[None] + ((pp + 0.5) * dx)[:, None] * n1[None] + ((qq + 0.5) * dx)[:, None] * n2[None]
            vol = np.full(len(pp), dx * dx)
            kk, ll = pp, qq
        elif abs(theta - 0.5 * math.pi) < 1e-6:
            # continue both faces' layers, fitted to a thin solid's width (layer_depths),
            # one more dx layer each way so that the square covers the disc of radius rmax
            d1 = np.append(d1, d1[-1] + 0.5 * w1[-1] + 0.5 * dx)
            w1 = np.append(w1, dx)
            d2 = np.append(d2, d2[-1] + 0.5 * w2[-1] + 0.5 * dx)
            w2 = np.append(w2, dx)
            pp, qq = np.meshgrid(np.arange(len(d1)), np.arange(len(d2)))
            pp = pp.ravel()
            qq = qq.ravel()
            pos = v[None] + d1[pp][:, None] * n1[None] + d2[qq][:, None] * n2[None]
            vol = w1[pp] * w2[qq]
            kk, ll = pp, qq
        else:
            turn = 1.0 if _cross(n1, n2) > 0 else -1.0
            perp = turn * np.array([-n1[1], n1[0]])
            pos, vol, kk, ll = [], [], [], []
            lev = 0
            while (lev + 0.5) * dx < rmax:
                r = (lev + 0.5) * dx
                na = max(int(round(theta * r / dx)), 1)
                phi = (np.arange(na) + 0.5) * theta / na
                pos.append(v[None] + r * (np.cos(phi)[:, None] * n1[None] + np.sin(phi)[:, None] * perp[None]))
                vol.append(np.full(na, theta * r * dx / na))
                kk.append(np.arange(na))
                ll.append(np.full(na, lev))
                lev += 1
            pos = np.concatenate(pos)
            vol = np.concatenate(vol)
            kk = np.concatenate(kk)
            ll = np.concatenate(ll)
        rel = pos - v[None]
        r = np.linalg.norm(rel, axis=1)
        keep = (r < rmax) & _in_window(pos[:, 0], window)
        pos, vol, kk, ll, rel, r = pos[keep], vol[keep], kk[keep], ll[keep], rel[keep], r[keep]
        bis = -(n1 + n2)
        bis /= max(np.linalg.norm(bis), 1e-300)
        rows.append(_ghost_rows(pos, 2.0 * v[None] - pos, rel / r[:, None], r, vol,
                                np.repeat((v + eps * bis)[None], len(r), axis=0), group, kk, ll))
        allow.append([fid[i], fid[j], -1, -1, -1, 0])
        group += 1
    for i in range(m):
        allow.append(allow[i][:STAND_IN] + [1])
    for r_, i, mask in stand_in:
        twin = np.int64(group + i)
        rows[r_]["group"] = np.where(mask, twin, rows[r_]["group"])
        # the id keeps the face's k and layer; only the group bits change
        rows[r_]["id"] = np.where(mask, rows[r_]["id"] + ((twin - i) << np.int64(24)),
                                  rows[r_]["id"])
    if not rows:
        empty = {k: np.zeros(0) for k in _GHOST_KEYS}
        empty["group"] = np.zeros(0, dtype=np.int64)
        empty["id"] = np.zeros(0, dtype=np.int64)
        return empty, np.zeros((0, ALLOW_COLUMNS), dtype=np.int64)
    ghosts = {k: np.concatenate([r_[k] for r_ in rows]) for k in rows[0]}
    return ghosts, np.array(allow, dtype=np.int64).reshape(-1, ALLOW_COLUMNS)
