"""Structures drawn from a few parameters: the perforated (Jarlan-type) caisson.

A ``[[structure]]`` table of a scene expands into ordinary solids and gauges
(docs/scenes.md, "Structures"; docs/validation/perforated.md for the shipped caissons).
The expansion is a pure function of the resolved scene, so every rank, a restart and
``psph check`` see the same pieces; the resolved scene keeps the parameters, and
:func:`solid_entries` / :func:`gauge_entries` are what the simulation reads.

The perforated caisson, seen in the x-z plane with the waves coming from -x::

        x0   x0+t_f        x0+t_f+B   x0+t_f+B+t_b
        |     |                 |      |
        +---------------------------------+  z_c + t_c   top cover
        |     +-----------------+      |  |  z_c = SWL + s  (cover underside)
        |     |                 |      |  |
        +-----+  <- hole        | back |  |
        |front|    chamber      | wall |  |
        +-----+  <- hole        |      |  |
        |     |                 |      |  |
        |     +-----------------+      |  |  z_f = SWL - d'  (chamber floor)
        |           base (solid)          |
        +---------------------------------+  bed

The front wall between the chamber floor and the cover underside (height d' + s) is
perforated by ``holes`` horizontal slots of equal height mu (d' + s) / holes, so that the
porosity mu is the open fraction of that height; by default each slot is centred in one of
``holes`` equal panels.  Every piece is a ``structure`` solid, so HY's MO zone follows every
face, inside the chamber and around the holes (the seed paper's Fig. 1).
"""
import numpy as np

#: How far the caisson's base and back wall reach below the bed, so that they join the flume
#: floor instead of touching it along a line (m).
BED_OVERLAP = 0.05


def _label(value):
    return f"{round(value, 3):g}"


def caisson_layout(c, bed, depth):
    """Geometry of a perforated caisson: the key heights and x positions, the holes.

    Parameters
    ----------
    c : dict
        A resolved ``[[structure]]`` entry of type ``perforated_caisson``.
    bed, depth : float
        The scene's ``water.bed`` and ``water.depth``.

    Returns
    -------
    dict
        ``x_sea, x_front, x_back, x_end`` (the front wall's seaward and chamber faces, the
        back wall's chamber and rear faces), ``z_bed, z_floor, z_cover, z_top``, ``swl`` and
        ``holes``: a list of (z_low, z_high) slots, bottom first.

    Raises
    ------
    ValueError
        With the key and the reason, when the pieces do not fit.
    """
    swl = bed + depth
    tf, tb, tc = c["front_thickness"], c["back_thickness"], c["cover_thickness"]
    x_sea = c["x"]
    x_front = x_sea + tf
    x_back = x_front + c["chamber_width"]
    x_end = x_back + tb
    z_floor = swl - c["chamber_depth"]
    z_cover = swl + c["cover_clearance"]
    if z_floor <= bed:
        raise ValueError(f"chamber_depth = {c['chamber_depth']!r}: the chamber floor must lie "
                         f"above the bed (chamber_depth < water.depth = {depth})")
    span = z_cover - z_floor
    n = c["holes"]
    a = c["porosity"] * span / n
    if c["hole_centres"] is None:
        centres = [z_floor + (i + 0.5) * span / n for i in range(n)]
    else:
        if len(c["hole_centres"]) != n:
            raise ValueError(f"hole_centres = {c['hole_centres']!r}: expected {n} values "
                             f"(one per hole)")
        centres = [swl + zc for zc in c["hole_centres"]]
    holes = [(zc - 0.5 * a, zc + 0.5 * a) for zc in centres]
    if holes[0][0] < z_floor - 1e-12 or holes[-1][1] > z_cover + 1e-12:
        raise ValueError(f"hole_centres: the slots (height {a:.4g} m) must lie between the "
                         f"chamber floor (SWL - {c['chamber_depth']:g}) and the cover "
                         f"(SWL + {c['cover_clearance']:g})")
    for (lo0, hi0), (lo1, _) in zip(holes, holes[1:]):
        if lo1 <= hi0:
            raise ValueError(f"hole_centres: slots of height {a:.4g} m overlap")
    return {"x_sea": x_sea, "x_front": x_front, "x_back": x_back, "x_end": x_end,
            "z_bed": bed, "z_floor": z_floor, "z_cover": z_cover, "z_top": z_cover + tc,
            "swl": swl, "holes": holes, "hole_height": a}


def front_pieces(layout):
    """The solid z-intervals of the perforated part of the front wall, bottom first."""
    edges = [layout["z_floor"]] + [z for hole in layout["holes"] for z in hole] + [layout["z_cover"]]
    return [(lo, hi) for lo, hi in zip(edges[::2], edges[1::2]) if hi - lo > 1e-12]


def _rect(name, x, z):
    return {"type": "rectangle", "name": name, "x": [float(x[0]), float(x[1])],
            "z": [float(z[0]), float(z[1])], "structure": True}


def caisson_solids(c, layout):
    """The caisson as rectangles: base, front-wall pieces, back wall, top cover."""
    L = layout
    name = c["name"]
    low = L["z_bed"] - BED_OVERLAP
    solids = [_rect(f"{name}:base", (L["x_sea"], L["x_end"]), (low, L["z_floor"]))]
    for i, (lo, hi) in enumerate(front_pieces(L)):
        solids.append(_rect(f"{name}:front:{i}", (L["x_sea"], L["x_front"]), (lo, hi)))
    solids.append(_rect(f"{name}:back", (L["x_back"], L["x_end"]), (low, L["z_top"])))
    solids.append(_rect(f"{name}:cover", (L["x_sea"], L["x_end"]), (L["z_cover"], L["z_top"])))
    return solids


def _points(lo, hi, spacing):
    n = max(int(round((hi - lo) / spacing)), 0) + 1
    return np.linspace(lo, hi, n) if n > 1 else np.array([0.5 * (lo + hi)])


def caisson_gauges(c, layout, dx, depth):
    """Point gauges every ``spacing`` (0: dx) on every face of the caisson.

    Faces and names (``<name>`` the structure's name; heights as (z - bed)/d, positions
    along horizontal faces as the fraction b of the chamber width from the front wall):

    * ``<name>:sea:z<..>``: the seaward face, bed to cover top, on the solid parts;
    * ``<name>:front:z<..>``: the front wall's chamber face, on its pieces;
    * ``<name>:back:z<..>``: the back wall's chamber face, floor to cover;
    * ``<name>:cover:b<..>``: the cover's underside over the chamber;
    * ``<name>:floor:b<..>``: the chamber floor;
    * ``<name>:hole<i>:sea``, ``:mid``, ``:chamber``: each slot's centre line at its seaward
      mouth, in its middle (with velocity) and at its chamber mouth.
    """
    L = layout
    name = c["name"]
    step = c["gauge_spacing"] or dx
    bed = L["z_bed"]
    out = []

    def point(face, label, x, z, velocity=False):
        # "entry": the face (or slot) the point belongs to, recorded in gauge_points.csv
        out.append({"type": "point", "name": f"{name}:{face}:{label}", "x": float(x),
                    "z": float(z), "velocity": velocity, "entry": f"{name}:{face}"})

    pieces = front_pieces(L)
    sea_parts = [(bed, L["z_floor"])] + pieces + [(L["z_cover"], L["z_top"])]
    seen = set()
    for lo, hi in sea_parts:
        for z in _points(lo, hi, step):
            label = _label((z - bed) / depth)
            if label not in seen:  # the joints of base, pieces and cover are one point
                seen.add(label)
                point("sea", f"z{label}", L["x_sea"], z)
    for lo, hi in pieces:
        for z in _points(lo, hi, step):
            point("front", f"z{_label((z - bed) / depth)}", L["x_front"], z)
    for z in _points(L["z_floor"], L["z_cover"], step):
        point("back", f"z{_label((z - bed) / depth)}", L["x_back"], z)
    width = L["x_back"] - L["x_front"]
    for x in _points(L["x_front"], L["x_back"], step):
        b = _label((x - L["x_front"]) / width)
        point("cover", f"b{b}", x, L["z_cover"])
        point("floor", f"b{b}", x, L["z_floor"])
    for i, (lo, hi) in enumerate(L["holes"]):
        zc = 0.5 * (lo + hi)
        point(f"hole{i}", "sea", L["x_sea"], zc)
        point(f"hole{i}", "mid", 0.5 * (L["x_sea"] + L["x_front"]), zc, velocity=True)
        point(f"hole{i}", "chamber", L["x_front"], zc)
    return out


def caisson_water(layout):
    """Still water in the chamber and the slots: one rectangle from the seaward face to the
    back wall and from the bed to the SWL, whose solid parts hold no particle.  Its node
    lines are cut at every face of the caisson (:func:`psph.geometry.region_lines`), as the
    sea's region in front of it is, so the rows run on through the slots and the water
    starts half a spacing from every face.  ``surface``: the SWL, from which its hydrostatic
    start hangs (a slot's top is a ceiling, not a surface)."""
    L = layout
    return [{"type": "rectangle", "x": [L["x_sea"], L["x_back"]], "z": [L["z_bed"], L["swl"]],
             "surface": L["swl"]}]


def expand(scene):
    """All generated ``(fluid, solids, gauges)`` of the scene's structures, in structure order."""
    fluid, solids, gauges = [], [], []
    bed, depth = scene["water"]["bed"], scene["water"]["depth"]
    dx = scene["numerics"]["dx"]
    for c in scene.get("structure", []):
        layout = caisson_layout(c, bed, depth)
        solids += caisson_solids(c, layout)
        if c["fill"]:
            fluid += caisson_water(layout)
        if c["gauges"]:
            gauges += caisson_gauges(c, layout, dx, depth)
    return fluid, solids, gauges


def fluid_entries(scene):
    """The structures' water (chambers, slots) followed by the scene's ``[[fluid]]`` regions:
    a region drawn over a caisson leaves its water to the caisson's region (earlier regions
    win overlaps, :func:`psph.geometry.fluid_particles`)."""
    return expand(scene)[0] + list(scene["fluid"])


def solid_entries(scene):
    """The scene's ``[[solid]]`` entries followed by its structures' pieces."""
    return list(scene["solid"]) + expand(scene)[1]


def gauge_entries(scene):
    """The scene's ``[[gauge]]`` entries followed by its structures' face gauges."""
    return list(scene["gauge"]) + expand(scene)[2]


def caisson_faces(c, scene):
    """The gauge faces of a caisson and their geometry, for the analysis.

    Returns a dict face -> {"axis": "z" or "x", "prefix": gauge-name prefix, "sign": the
    sign with which the face's pressure pushes the caisson in +x (seaward face +1, front
    wall's chamber face -1, back wall's chamber face +1; horizontal faces 0)}.
    """
    name = c["name"]
    return {
        "sea": {"axis": "z", "prefix": f"{name}:sea:", "sign": 1.0},
        "front": {"axis": "z", "prefix": f"{name}:front:", "sign": -1.0},
        "back": {"axis": "z", "prefix": f"{name}:back:", "sign": 1.0},
        "cover": {"axis": "x", "prefix": f"{name}:cover:", "sign": 0.0},
        "floor": {"axis": "x", "prefix": f"{name}:floor:", "sign": 0.0},
    }


def porosity_of(layout):
    """The open fraction of the front wall between chamber floor and cover (a check)."""
    span = layout["z_cover"] - layout["z_floor"]
    return sum(hi - lo for lo, hi in layout["holes"]) / span


def describe(c, layout):
    """One line on a caisson for ``psph check``."""
    holes = ", ".join(f"[{lo - layout['swl']:+.4f}, {hi - layout['swl']:+.4f}]"
                      for lo, hi in layout["holes"])
    return (f"{c['name']}: front wall x = {layout['x_sea']:g}..{layout['x_front']:g} m, chamber "
            f"B = {c['chamber_width']:g} m, floor SWL-{c['chamber_depth']:g} m, cover "
            f"SWL+{c['cover_clearance']:g} m, {c['holes']} slot(s) of {layout['hole_height']:.4g} m "
            f"(z - SWL: {holes}), porosity {porosity_of(layout):.3f}")


def hole_count_check(c, dx):
    """Warnings for slots and walls too narrow for the resolution (fewer than 2 dx)."""
    out = []
    a = c["porosity"] * (c["chamber_depth"] + c["cover_clearance"]) / c["holes"]
    if a < 2 * dx - 1e-12:
        out.append(f"structure {c['name']!r}: slot height {a:.4g} m is {a / dx:.2f} dx (< 2 dx): "
                   f"the flow through it is not resolved")
    for key in ("front_thickness", "back_thickness", "cover_thickness"):
        if c[key] < 2 * dx - 1e-12:
            out.append(f"structure {c['name']!r}: {key} = {c[key]:g} m is {c[key] / dx:.2f} dx "
                       f"(< 2 dx): the wall treatment is tested down to 2 dx")
    return out

