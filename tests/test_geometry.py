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


def test_ghosts_of_a_wall_one_support_thick_mirror_into_the_fluid():
    """A wall exactly 3h thick: every ghost's node lies in the tank, none in the air outside.

    Before the wet-face rule, a ghost nearer the outer face mirrored through it and took
    p = 0 from an empty node, right inside the support of the fluid next to the wall.
    """
    dx = 0.025
    depth = 3 * 4 / 3 * dx
    solids = _tank(depth)
    gh = geometry.wall_ghosts(solids, [0, 1, 2], dx, depth)
    assert len(gh["x"]) > 0
    low = gh["z"] < 1.0 - depth  # away from the wall tops, which are wet too
    assert np.all(gh["node_x"][low] > 0.0) and np.all(gh["node_x"][low] < 1.0)
    assert np.all(gh["node_z"] > 0.0)
    assert np.all(gh["ds"] < depth)
    # the outward normal of the wet face points from the node into the solid
    inside = geometry.inside_any(gh["node_x"] + 1e-3 * gh["nx"], gh["node_z"] + 1e-3 * gh["nz"],
                                 solids)
    assert not np.any(inside)
    # every node of the deepest ghost column of the left wall is 2 ds in front of it
    left = (gh["x"] < 0) & (gh["z"] > 0.2) & low
    assert np.allclose(gh["node_x"][left], -gh["x"][left])


def test_corner_ghosts_are_point_reflections():
    dx = 0.025
    solids = _tank(0.15)
    gh = geometry.wall_ghosts(solids, [0, 1, 2], dx, 0.1)
    corner = (gh["x"] < 0) & (gh["z"] < 0)
    assert corner.any()
    assert np.allclose(gh["node_x"][corner], -gh["x"][corner])
    assert np.allclose(gh["node_z"][corner], -gh["z"][corner])


def test_faces_off_the_lattice_are_reported():
    """The breakwater face at x = 2 m is on the lattice for dx = 2/111, off it for 0.0135."""
    dx_on, dx_off = 2.0 / 111, 0.0135
    solids = [geometry.rectangle(-0.6, 2.25, -0.15, 0.0), geometry.rectangle(2.0, 2.25, -0.15, 0.9)]
    box = (-0.6, 2.25, -0.15)
    near = (-0.05, 2.05, -0.05, 0.6)
    assert geometry.off_lattice_faces(solids, dx_on, box, near=near) == []
    off = geometry.off_lattice_faces(solids, dx_off, box, near=near)
    assert [(a, round(c, 6)) for a, c, _ in off] == [("x", 2.0)]
    assert abs(off[0][2]) == pytest.approx(0.148, abs=1e-3)
