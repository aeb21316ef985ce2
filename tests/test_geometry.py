"""Scene geometry: wet faces, ghost layers and mirror nodes (psph/geometry.py)."""
import numpy as np
import pytest

from psph import geometry


def _tank(wall):
    """A 1 m tank whose side walls and floor are ``wall`` thick."""
    return [geometry.rectangle(-wall, 1.0 + wall, -wall, 0.0),
            geometry.rectangle(-wall, 0.0, -wall, 1.0),
            geometry.rectangle(1.0, 1.0 + wall, -wall, 1.0)]


def test_only_faces_towards_the_fluid_are_wet():
    solids = _tank(0.1)
    segs = geometry.wet_segments(geometry.union_boundary(solids), solids, (-0.1, 1.1, -0.1), 0.025)
    mid = segs.mean(axis=1)
    # inner walls, floor top and the wall tops are wet; outer faces and the underside are not
    assert not np.any(np.isclose(mid[:, 0], -0.1) | np.isclose(mid[:, 0], 1.1))
    assert not np.any(np.isclose(mid[:, 1], -0.1))
    assert np.any(np.isclose(mid[:, 0], 0.0)) and np.any(np.isclose(mid[:, 1], 0.0))


DX = 0.025
DEPTH = 3 * 4 / 3 * DX


def _ghosts(solids, box=None, dx=DX, depth=DEPTH):
    if box is None:
        allp = np.concatenate(solids)
        box = (allp[:, 0].min(), allp[:, 0].max(), allp[:, 1].min())
    faces = geometry.wall_faces(solids, box, dx, depth)
    gh, allow = geometry.face_ghosts(faces, dx, depth, solids=solids, wet_box=box)
    return faces, gh, allow


@pytest.mark.parametrize("offset", [0.0, 0.25, 0.5, 0.75])
def test_ghost_layers_follow_the_wall_at_any_offset(offset):
    """The right wall at 1 + offset dx: its ghosts sit at (l + 1/2) dx behind it, mirrored
    through it, whatever the offset; the fluid starts half a spacing in front of it."""
    right = 1.0 + offset * DX
    solids = [geometry.rectangle(-0.15, right + 0.15, -0.15, 0.0),
              geometry.rectangle(-0.15, 0.0, -0.15, 1.5),
              geometry.rectangle(right, right + 0.15, -0.15, 1.5)]
    faces, gh, _ = _ghosts(solids)
    wall = (gh["x"] > right) & (gh["z"] > 0.0) & (gh["z"] < 1.4)
    depth = gh["x"][wall] - right
    # exact layer depths (tolerance: round-off of the coordinates, 1e-12 m)
    layers = np.unique(np.round(depth / DX - 0.5, 9))
    assert np.allclose(layers, [0, 1, 2, 3], atol=1e-9)
    assert np.allclose(gh["node_x"][wall], 2 * right - gh["x"][wall], atol=1e-12)
    assert np.allclose(gh["ds"][wall], depth, atol=1e-12)
    # the layers tile the 4 dx deep band behind the face once: volumes add up to its area
    assert gh["vol"][wall].sum() == pytest.approx(4 * DX * 1.4, rel=1e-9)
    fill = geometry.fluid_particles([geometry.rectangle(0.0, right, 0.0, 1.0)], solids, DX)
    x, vol, surface = fill["x"], fill["vol"], fill["surface"]
    gap = right - x.max()
    assert gap == pytest.approx(0.5 * right / round(right / DX), rel=1e-9)
    assert x.min() == pytest.approx(0.5 * right / round(right / DX), rel=1e-9)
    assert np.allclose(vol, vol[0]) and vol.sum() == pytest.approx(right * 1.0, rel=1e-12)
    assert np.allclose(surface, 1.0)


def test_ghosts_of_a_wall_one_support_thick_mirror_into_the_fluid():
    """A tank whose walls are exactly 3h thick: every ghost's node lies in the tank, none in
    the air outside (the outer faces are dry and carry no ghosts)."""
    solids = _tank(DEPTH)
    faces, gh, _ = _ghosts(solids)
    assert len(gh["x"]) > 0
    low = gh["z"] < 1.0 - DEPTH  # away from the wall tops, which are wet too
    assert np.all(gh["node_x"][low] > 0.0) and np.all(gh["node_x"][low] < 1.0)
    assert np.all(gh["node_z"] > 0.0)
    # face ghosts within the depth; corner ghosts (point reflections through a vertex) within
    # the corner square's diagonal
    assert np.all(gh["ds"] < np.sqrt(2) * DEPTH)
    # the normal points from the node into the solid
    inside = geometry.inside_any(gh["node_x"] + 1e-3 * gh["nx"], gh["node_z"] + 1e-3 * gh["nz"],
                                 solids)
    assert not np.any(inside)
    left = (gh["x"] < 0) & (gh["z"] > 0.2) & low
    assert np.allclose(gh["node_x"][left], -gh["x"][left])


def test_corner_ghosts_are_point_reflections_and_fill_the_corner_square():
    faces, gh, allow = _ghosts(_tank(0.15))
    corner = (gh["x"] < 0) & (gh["z"] < 0)
    assert corner.sum() >= 12  # the quarter disc of radius 4.5 dx on the dx lattice
    assert np.allclose(gh["node_x"][corner], -gh["x"][corner])
    assert np.allclose(gh["node_z"][corner], -gh["z"][corner])
    # a corner ghost is the lattice continuation of both walls' layers
    assert np.allclose((gh["x"][corner] / DX) % 1.0, 0.5) and np.allclose((gh["z"][corner] / DX) % 1.0, 0.5)
    # its group may cross both faces of the corner
    g = gh["group"][corner][0]
    assert (allow[g, :geometry.STAND_IN] >= 0).sum() == 2 and allow[g, geometry.STAND_IN] == 0


def test_salient_corner_faces_keep_whole_layers_and_name_each_other_rivals():
    """A block's top corners: side and top faces both keep all their layers (they overlap
    behind the corner), mirrored through their own face, and each names the other as its
    rival across the salient vertex (the visibility rule shows a viewer one copy)."""
    block = geometry.rectangle(0.0, 0.3, -0.3, 0.0)
    faces, gh, allow = _ghosts([block], box=(-1.0, 1.0, -1.0))
    top = np.flatnonzero(np.isclose(faces["a"][:, 1], 0.0) & np.isclose(faces["b"][:, 1], 0.0))[0]
    side = np.flatnonzero(np.isclose(faces["a"][:, 0], 0.0) & np.isclose(faces["b"][:, 0], 0.0))[0]
    for f in (top, side):
        mine = gh["group"] == f
        assert mine.sum() == round(faces["length"][f] / DX) * 4
        assert np.allclose(gh["ds"][mine], gh["dn"][mine])  # open water in front: plain mirror
    assert side in allow[top, 3:5] and top in allow[side, 3:5]
    assert allow[top, 2] == top and list(allow[top, :2]) == [top, -1]


def test_layers_behind_a_plate_off_the_lattice_tile_it_and_stand_on_the_far_rows():
    """A plate 2.25 dx thick: behind each face two layers 1.125 dx apart fill the plate
    exactly, then layers every dx from the far face, on the far side's water rows (dx/2,
    3dx/2 from it), which are its stand-ins; the volumes behind a foot sum to the depth
    covered."""
    plate = geometry.rectangle(0.5, 0.5 + 2.25 * DX, 0.0, 0.6)
    floor = geometry.rectangle(-0.2, 1.2, -0.15, 0.0)
    faces, gh, allow = _ghosts([floor, plate], box=(-0.2, 1.2, -0.15))
    vertical = np.abs(faces["t"][:, 0]) < 1e-12
    for x_face, x_far, sign in ((0.5, 0.5 + 2.25 * DX, 1.0), (0.5 + 2.25 * DX, 0.5, -1.0)):
        f = np.flatnonzero(vertical & np.isclose(faces["a"][:, 0], x_face))[0]
        stand_in = np.flatnonzero((allow[:, 2] == f) & (allow[:, geometry.STAND_IN] == 1))[0]
        mine = (gh["z"] > 0.2) & (gh["z"] < 0.4) & np.isin(gh["group"], [f, stand_in])
        depth = np.unique(np.round(sign * (gh["x"][mine] - x_face) / DX, 9))
        assert np.allclose(depth, [0.5625, 1.6875, 2.75, 3.75])
        past = sign * (gh["x"] - x_far) / DX
        assert np.allclose(np.unique(np.round(past[mine & (gh["group"] == stand_in)], 9)),
                           [0.5, 1.5])
        assert not (mine & (gh["group"] == f) & (past > 0)).any()
        k = mine & np.isclose(gh["z"], gh["z"][mine][0])
        sp = faces["length"][f] / round(faces["length"][f] / DX)
        assert np.isclose(gh["vol"][k].sum(), sp * 4.25 * DX)


def test_slot_mirrors_stop_on_the_centre_line():
    """Ghosts behind the floor of a slot 2.2 dx high: a mirror deeper than half the slot
    stops on its centre line (dn = gap/2), so no node falls into the solid above."""
    gap = 2.2 * DX
    low = geometry.rectangle(0.0, 0.2, -0.2, 0.0)
    high = geometry.rectangle(0.0, 0.2, gap, 0.3)
    faces, gh, _ = _ghosts([low, high], box=(-0.5, 0.7, -0.2))
    floor = np.flatnonzero(np.isclose(faces["a"][:, 1], 0.0) & np.isclose(faces["b"][:, 1], 0.0))[0]
    mine = gh["group"] == floor
    assert np.allclose(gh["dn"][mine], np.minimum(gh["ds"][mine], 0.5 * gap))
    assert np.all(gh["node_z"][mine] <= 0.5 * gap + 1e-12)
    assert not geometry.inside_any(gh["node_x"], gh["node_z"], [low, high]).any()


def test_thin_plate_has_a_full_set_of_layers_on_each_side():
    """A plate 2 dx thick standing on a floor: each face has its four layers (two of them
    beyond the far face), both faces are thin, and each face's group may not cross the
    opposite face."""
    plate = geometry.rectangle(0.5, 0.5 + 2 * DX, 0.0, 0.6)
    floor = geometry.rectangle(-0.2, 1.2, -0.15, 0.0)
    faces, gh, allow = _ghosts([floor, plate], box=(-0.2, 1.2, -0.15))
    vertical = np.abs(faces["t"][:, 0]) < 1e-12
    left = np.flatnonzero(vertical & np.isclose(faces["a"][:, 0], 0.5))[0]
    right = np.flatnonzero(vertical & np.isclose(faces["a"][:, 0], 0.5 + 2 * DX))[0]
    assert faces["thin"][left] and faces["thin"][right]
    mid = (gh["z"] > 0.2) & (gh["z"] < 0.4)
    for f, sign in ((left, 1.0), (right, -1.0)):
        stand_in = np.flatnonzero((allow[:, 2] == f) & (allow[:, geometry.STAND_IN] == 1))
        assert len(stand_in) == 1
        mine = mid & np.isin(gh["group"], [f, stand_in[0]])
        depth = sign * (gh["x"] - faces["a"][f, 0]) / DX
        assert np.allclose(np.unique(np.round(depth[mine], 9)), [0.5, 1.5, 2.5, 3.5])
        # the layers past the far face (2 dx in) stand where the other side's water is:
        # exactly those form the face's stand-in group
        assert np.array_equal(gh["group"][mine] == stand_in[0], depth[mine] > 2.0)
        assert not np.isin(right if f == left else left, allow[f, :geometry.STAND_IN])
    assert not faces["thin"][np.flatnonzero(np.isclose(faces["a"][:, 1], 0.0) & ~vertical)].any()


def test_a_tank_wall_with_the_outside_behind_it_is_not_thin():
    """A tank whose floor and walls are 2 dx thick (thinner than the ghost depth + dx): behind
    them lies the outside of the flume, where no fluid or ghost can be, so no face is thin and
    no pair near them pays for visibility tests.  The same 2 dx plate inside the tank, with
    water reachable behind it, is thin."""
    t = 2 * DX
    floor = geometry.rectangle(-t, 1.0 + t, -t, 0.0)
    left = geometry.rectangle(-t, 0.0, -t, 0.6)
    right = geometry.rectangle(1.0, 1.0 + t, -t, 0.6)
    faces, _, _ = _ghosts([floor, left, right])
    assert len(faces["thin"]) >= 3 and not faces["thin"].any()
    plate = geometry.rectangle(0.5, 0.5 + t, 0.0, 0.4)
    faces, _, _ = _ghosts([floor, left, right, plate])
    vertical = np.abs(faces["t"][:, 0]) < 1e-12
    at_plate = vertical & (np.isclose(faces["a"][:, 0], 0.5) | np.isclose(faces["a"][:, 0], 0.5 + t))
    assert at_plate.sum() == 2 and faces["thin"][at_plate].all()
    assert not faces["thin"][vertical & ~at_plate].any()


@pytest.mark.parametrize("run", [2.0, 1.0])
def test_a_completed_fill_holds_the_region_s_water_on_every_rank_count(run):
    """Against a slope the lattice fill keeps fewer nodes than the region holds spacings (the
    staircase); ``complete`` gives back exactly the missing ones, starting half a spacing
    from the face, outside every solid, and the same nodes whatever the rank's window."""
    from psph import cases
    from psph.boundaries import scene_polygons
    from psph.scene import resolve
    regions, solids, _ = scene_polygons(resolve(cases.slope_tank(run)))
    dx = 0.025
    plain = geometry.fluid_particles(regions, solids, dx)
    full = geometry.fluid_particles(regions, solids, dx, complete=True)
    area = sum(geometry.polygon_area(r) for r in regions)
    assert len(plain["x"]) < round(area / dx ** 2) == len(full["x"])
    assert set(plain["id"]) < set(full["id"])
    seg = geometry.union_boundary(solids)
    _, dist, _ = geometry.nearest_on_segments(full["x"], full["z"], seg)
    assert dist.min() >= 0.5 * dx * (1 - 1e-9)
    assert not geometry.inside_any(full["x"], full["z"], solids).any()
    parts = [geometry.fluid_particles(regions, solids, dx, complete=True, window=w)
             for w in ((-1.0, 1.2), (1.2, 1.7), (1.7, 9.0))]
    ids = np.concatenate([p["id"] for p in parts])
    assert np.array_equal(np.sort(ids), full["id"])
    x = np.concatenate([p["x"] for p in parts])[np.argsort(ids)]
    assert np.array_equal(x, full["x"])
    # columns hang from the lattice rows, not from a node given back off them
    assert np.all(full["surface"] == 0.5) and np.all(plain["surface"] == 0.5)


def test_a_completed_fill_spreads_its_given_back_nodes_evenly_and_keeps_mirror_symmetry():
    """On a 1:1 face every dropped node lies on the face (all at distance 0) and half of them
    are given back: they must be spread evenly along the face, and a V tank's two mirror
    faces must get mirror nodes (an uneven pick drove a circulation in still water,
    docs/validation/walls.md, "Slopes and acute corners")."""
    from psph import cases
    from psph.boundaries import scene_polygons
    from psph.scene import resolve
    dx = 0.025
    regions, solids, _ = scene_polygons(resolve(cases.slope_tank(1.0)))
    plain = geometry.fluid_particles(regions, solids, dx)
    full = geometry.fluid_particles(regions, solids, dx, complete=True)
    added = ~np.isin(full["id"], plain["id"])
    assert added.sum() > 1
    gaps = np.diff(np.sort(full["z"][added]))
    assert gaps.max() - gaps.min() < 1e-9  # every other node along the face
    regions, solids, _ = scene_polygons(resolve(cases.v_tank()))
    full = geometry.fluid_particles(regions, solids, dx, complete=True)
    p = np.round(np.c_[full["x"], full["z"]], 9)
    mirror = np.round(np.c_[-full["x"], full["z"]], 9)
    assert set(map(tuple, p)) == set(map(tuple, mirror))


def test_open_fraction_is_one_in_open_water_a_half_on_a_face_a_quarter_in_a_corner():
    """The share of the kernel's weight outside the solids (the gauges' wet rule): exact
    values 1, 1/2 (a straight face, either face of a thin plate) and 1/4 (a right-angled
    corner) within the quadrature's 1e-3, and the thin plate's far side hidden."""
    from psph.kernels.kernel import W_array
    h = 0.01
    polys = [geometry.rectangle(1.0, 1.2, -0.5, 1.0), geometry.rectangle(-1.0, 2.0, -0.5, 0.0),
             geometry.rectangle(0.5, 0.515, 0.0, 1.0)]  # the plate is 1.5 h thick
    pts = np.array([[0.3, 0.5], [1.0, 0.5], [1.0, 0.0], [0.5, 0.5], [0.515, 0.5], [0.3, 0.0]])
    into = np.array([[0, 0], [-1, 0], [-1, 1], [-1, 0], [1, 0], [0, 1]]) * 1e-5
    f = geometry.open_fraction(pts[:, 0], pts[:, 1], pts[:, 0] + into[:, 0],
                               pts[:, 1] + into[:, 1], polys, 3 * h, lambda r: W_array(r, h))
    assert f == pytest.approx([1.0, 0.5, 0.25, 0.5, 0.5, 0.5], abs=1e-3)
    # without the plate the same point is in open water
    g = geometry.open_fraction([0.5], [0.5], [0.5 - 1e-5], [0.5], polys[:2], 3 * h,
                               lambda r: W_array(r, h))
    assert g[0] == pytest.approx(1.0, abs=1e-3)


def _block_scene(width_dx, dx=0.4 / 30):
    """A 1 m tank filled as one region to 0.4 m, with a block ``width_dx`` dx wide standing on
    its floor from x = 0.5 m up to z = 0.3 m: its faces miss the region's uniform lattice."""
    xb = 0.5 + width_dx * dx
    solids = _tank(0.15) + [geometry.rectangle(0.5, xb, -0.15, 0.3)]
    return [geometry.rectangle(0.0, 1.0, 0.0, 0.4)], solids, xb


@pytest.mark.parametrize("width_dx", [2.25, 8.5])
def test_a_region_drawn_across_a_block_starts_half_a_cell_from_each_face(width_dx):
    """A block inside one fluid region: on the uniform lattice its left face x = 0.5 m = 37.5
    dx falls on a node line, the nodes there are dropped, and the water beside it starts a
    whole spacing away (the gap that made the still water rush in at 7 g).  With the node
    lines cut at the block's faces, the first column on either side and the first row over
    the top stand half their own cell from the face, and the cells tile the water exactly."""
    dx = 0.4 / 30
    regions, solids, xb = _block_scene(width_dx, dx)
    f = geometry.fluid_particles(regions, solids, dx)
    low = f["z"] < 0.3
    left = f["x"][low & (f["x"] < 0.5)].max()
    right = f["x"][low & (f["x"] > xb)].min()
    over = f["z"][(f["x"] > 0.5) & (f["x"] < xb)].min()
    xc, wx, zc, wz = geometry.region_lines(regions[0], dx, geometry.union_boundary(solids))
    wide = wx[np.searchsorted(xc, [left, right])]
    assert 0.5 - left == pytest.approx(0.5 * wide[0], rel=1e-9)
    assert right - xb == pytest.approx(0.5 * wide[1], rel=1e-9)
    assert over - 0.3 == pytest.approx(0.5 * wz[np.searchsorted(zc, over)], rel=1e-9)
    # a stretch w wide holds round(w / dx) cells: here all within dx / 4 of dx (over the
    # 2.25 dx block, 2 cells 1.125 dx wide); the water's area held exactly
    assert np.all(np.abs(wx / dx - 1) <= 0.25 + 1e-9) and np.all(np.abs(wz / dx - 1) <= 0.25 + 1e-9)
    assert f["vol"].sum() == pytest.approx(0.4 - width_dx * dx * 0.3, rel=1e-12)
    # a region whose solids all lie on its cell edges keeps the uniform lattice to the bit
    x0, z0, sx, sz, ni, nk = geometry.region_lattice(regions[0], dx)
    xc, wx, zc, wz = geometry.region_lines(regions[0], dx, geometry.union_boundary(_tank(0.15)))
    assert np.array_equal(xc, x0 + (np.arange(ni) + 0.5) * sx) and np.all(wx == sx)


def test_a_wall_that_would_leave_a_sliver_stays_off_the_lines():
    """A face 0.3 dx below the region's top would cut a row of cells 0.3 dx high across the
    whole region: it is left off the lines, the rest are cut."""
    dx = 0.02
    xc, wx, zc, wz = geometry.region_lines(
        geometry.rectangle(0.0, 1.0, 0.0, 0.4), dx,
        geometry.union_boundary([geometry.rectangle(0.5, 0.53, 0.251, 0.394)]))
    edges = np.concatenate([zc - 0.5 * wz, [zc[-1] + 0.5 * wz[-1]]])
    assert np.any(np.isclose(edges, 0.251)) and not np.any(np.isclose(edges, 0.394))
    assert wz.min() > 0.5 * dx and np.any(np.isclose(xc - 0.5 * wx, 0.5))


def test_a_column_under_a_solid_hangs_from_the_region_s_top():
    """Water in a slot through a plate, filled with the region around it: the slot's columns
    end under the plate's upper piece, so a hydrostatic start takes them from the region's
    top (0.4 m), like the water on either side, not from the slot's ceiling."""
    dx = 0.4 / 30
    solids = _tank(0.15) + [geometry.rectangle(0.5, 0.53, -0.15, 0.26),
                            geometry.rectangle(0.5, 0.53, 0.29, 0.6)]
    f = geometry.fluid_particles([geometry.rectangle(0.0, 1.0, 0.0, 0.4)], solids, dx)
    slot = (f["x"] > 0.5) & (f["x"] < 0.53)
    assert slot.sum() == 4 and np.all(f["z"][slot] > 0.26) and np.all(f["z"][slot] < 0.29)
    assert np.allclose(f["surface"], 0.4) and np.allclose(f["bottom"][slot], 0.26)


def test_faces_that_meet_share_their_vertex_to_the_bit():
    """A block standing on the floor: its side edges are cut where they cross the floor's
    top, and the pieces' ends came out 6e-17 m apart at the block's crest, which the
    visibility rule (a corner is two faces with equal end points) then took for a wall.
    Every face's end is now the next face's start, exactly."""
    _, solids, _ = _block_scene(8.5)
    f = geometry.wall_faces(solids, (-0.15, 1.15, -0.15), 0.4 / 30, 0.0711)
    nxt = f["next"]
    assert np.sum(nxt >= 0) >= 4
    for i in np.flatnonzero(nxt >= 0):
        assert np.array_equal(f["b"][i], f["a"][nxt[i]])
