"""Unit tests of the numba kernels of psph and of the scene validation.

Fast by design: small particle sets, no file I/O, no MPI beyond the serial communicator.  The
kernels are compiled (or loaded from numba's cache) on first use; after that the whole module
runs in a few seconds.  Run with ``NUMBA_NUM_THREADS=1``.

Every tolerance is stated next to its assertion together with the reason for its size.
"""
import copy
import math

import numpy as np
import pytest
from numba import njit

from psph.kernels import diffusion as kdiff
from psph.kernels.kernel import (GAUSSIAN, H_OVER_DX, SUPPORT, SUPPORTS, WENDLAND, W, W_array,
                                 dW, exp_neg, kernel_coefficients, kernel_constant, kernel_f,
                                 kernel_w, kernel_wf, fourier_transform,
                                 lattice_transform_minimum)
from psph.kernels.mls import MLS_EMPTY, MLS_LINEAR, MLS_SHEPARD, mls_interpolate
from psph.kernels.neighbours import (SKIN, bin_particles, cell_size, grid_for, neighbour_lists,
                                    pair_list)
from psph.kernels.visibility import no_walls
from psph.scene import SceneError, resolve
from psph.simulation import Simulation

# ---------------------------------------------------------------------------------- helpers


def _lattice(ni, nk, dx, x0=0.0, z0=0.0):
    """Nodes ((i + 1/2) dx + x0, (k + 1/2) dx + z0), i < ni, k < nk, x fastest."""
    ii, kk = np.meshgrid(np.arange(ni), np.arange(nk))
    x = x0 + (ii.ravel() + 0.5) * dx
    z = z0 + (kk.ravel() + 0.5) * dx
    return np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(z, dtype=np.float64)


class _Binned:
    """Sources binned on a grid of cell 3h (as the simulation does), plus sorted copies."""

    def __init__(self, x, z, h, extra_x=(), extra_z=(), kernel=GAUSSIAN):
        self.x = np.ascontiguousarray(x, dtype=np.float64)
        self.z = np.ascontiguousarray(z, dtype=np.float64)
        self.h = h
        self.kernel = kernel
        self.R = SUPPORTS[kernel] * h
        self.cell = cell_size(h, kernel)
        # the grid also covers query points (extra_*), so none of them is clipped
        gx = np.concatenate([self.x, np.asarray(extra_x, dtype=np.float64)])
        gz = np.concatenate([self.z, np.asarray(extra_z, dtype=np.float64)])
        self.xmin, self.zmin, self.ncx, self.ncz = grid_for(gx, gz, self.cell)
        self.order, self.cell_start, self.cell_of = bin_particles(
            self.x, self.z, self.xmin, self.zmin, self.cell, self.ncx, self.ncz)
        self.sx = self.x[self.order]
        self.sz = self.z[self.order]
        self.inv = np.empty_like(self.order)
        self.inv[self.order] = np.arange(len(self.order))
        # no thin solids: every source is seen from itself, fluid group -1
        self.walls = no_walls(self.ncx * self.ncz)
        self.group = np.full(len(self.sx), -1, dtype=np.int64)
        self.nbr_start, self.nbr = pair_list(self.x, self.z, self.cell_of, self.sx, self.sz,
                                             self.R + SKIN * h, self.ncx, self.cell_start)

    def sort(self, a):
        return np.ascontiguousarray(np.asarray(a)[..., self.order])


def _mls(b, V, kind, fields, qx, qz):
    """Run mls_interpolate on binned sources ``b``; ``fields`` in input (unsorted) order."""
    qx = np.ascontiguousarray(qx, dtype=np.float64)
    qz = np.ascontiguousarray(qz, dtype=np.float64)
    fields = np.atleast_2d(np.asarray(fields, dtype=np.float64))
    out = np.empty((fields.shape[0], len(qx)))
    status = np.empty(len(qx), dtype=np.int64)
    mls_interpolate(qx, qz, qx, qz, b.sx, b.sz, b.sort(np.asarray(V, dtype=np.float64)),
                    b.sort(np.asarray(kind, dtype=np.int8)), b.sx, b.sz, b.group, b.sort(fields),
                    b.xmin, b.zmin, b.cell, b.ncx, b.cell_start, b.walls, b.kernel, b.h, out,
                    status)
    return out, status


# ---------------------------------------------------------------------------------- 1. kernel

@pytest.mark.parametrize("h", [0.01, 0.37, 1.0])
def test_kernel_integrates_to_one_polar_simpson(h):
    """int_0^{3h} W(r) 2 pi r dr = 1 (the truncated kernel is normalised on its disc)."""
    n = 4000  # even number of Simpson intervals
    r = np.linspace(0.0, SUPPORT * h, n + 1)
    f = np.array([W(ri, h) for ri in r]) * 2.0 * math.pi * r
    # W jumps to 0 at r = 3h; Simpson needs the left limit there, not the value 0
    f[-1] = W(np.nextafter(SUPPORT * h, 0.0), h) * 2.0 * math.pi * r[-1]
    dr = r[1] - r[0]
    integral = dr / 3.0 * (f[0] + f[-1] + 4.0 * f[1:-1:2].sum() + 2.0 * f[2:-1:2].sum())
    # tolerance 1e-6 (brief); Simpson's error here is O((dr/h)^4) ~ 1e-13, so 1e-6 is loose
    assert abs(integral - 1.0) < 1e-6
    # the vectorised kernel agrees with the njit one (same formula; fastmath exp ~ 1 ulp)
    np.testing.assert_allclose(W_array(r[:-1], h), [W(ri, h) for ri in r[:-1]],
                               rtol=1e-14, atol=0.0)


@pytest.mark.parametrize("offset", [0.0, 0.5])
def test_kernel_lattice_sum_is_one(offset):
    """sum_j W(|r_j|) dx^2 over a fine lattice (dx = h/8) approximates the integral, 1."""
    h = 0.2
    dx = h / 8.0
    idx = np.arange(-30, 31) + offset  # 30 dx > 3h = 24 dx: the whole support is covered
    X, Z = np.meshgrid(idx * dx, idx * dx)
    R = np.hypot(X, Z).ravel()
    s = sum(W(r, h) for r in R) * dx * dx  # the njit kernel (uses kernel_constant)
    assert W_array(R, h).sum() * dx * dx == pytest.approx(s, rel=1e-13)  # summation order only
    # tolerance 1e-4 (brief): the smooth part converges spectrally; the error is the lattice
    # count of the disc's rim times the jump C e^-9 dx^2 ~ 1e-8 per node, i.e. ~1e-6
    assert abs(s - 1.0) < 1e-4


def test_kernel_constant_value():
    h = 0.3
    assert kernel_constant(h) == pytest.approx(1.0 / (math.pi * h * h * (1.0 - math.exp(-9.0))),
                                               rel=1e-14)  # same formula: round-off only


def test_exp_neg_matches_libm_over_the_support():
    """The pair loops' exp(-x), x = r^2/h^2 in [0, 9], against libm on a dense grid."""
    x = np.concatenate([np.linspace(0.0, 9.0, 200001), [np.nextafter(9.0, 0.0), 9.0]])
    approx = _exp_neg_array(x)
    # tolerance 1e-12 relative (docs/performance.md): the degree-10 Taylor remainder is
    # below 1e-14 on |y| <= 9/32, the four squarings multiply it by 16, and the Horner
    # evaluation adds a few ulp; measured 5e-13
    assert np.max(np.abs(approx / np.exp(-x) - 1.0)) < 1e-12
    # the kernel built on it is the kernel of the docs to the same accuracy
    h = 0.07
    r2 = x * h * h
    C, a = kernel_coefficients(GAUSSIAN, h)
    assert np.allclose(_kernel_array(GAUSSIAN, r2, C, a)[0],
                       W_array(np.sqrt(r2), h) + (x >= 9.0) * kernel_constant(h) * np.exp(-x),
                       rtol=1e-12, atol=0.0)


@njit
def _exp_neg_array(x):
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        out[i] = exp_neg(x[i])
    return out


@njit
def _kernel_array(kernel, r2, C, a):
    """W, F and (W, F) of the pair loops' kernel helpers at the squared distances r2."""
    out = np.empty((4, r2.shape[0]))
    for i in range(r2.shape[0]):
        out[0, i] = kernel_w(kernel, r2[i], C, a)
        out[1, i] = kernel_f(kernel, r2[i], C, a)
        out[2, i], out[3, i] = kernel_wf(kernel, r2[i], C, a)
    return out


@pytest.mark.parametrize("h", [0.01, 0.37, 1.0])
def test_wendland_integrates_to_one_and_is_compact(h):
    """Wendland C2: int_0^{2h} W 2 pi r dr = 1, and W, W' and W'' vanish at R = 2h."""
    R = 2.0 * h
    n = 4000
    r = np.linspace(0.0, R, n + 1)
    f = np.array([W(ri, h, WENDLAND) for ri in r]) * 2.0 * math.pi * r
    dr = r[1] - r[0]
    integral = dr / 3.0 * (f[0] + f[-1] + 4.0 * f[1:-1:2].sum() + 2.0 * f[2:-1:2].sum())
    # tolerance 1e-10: the integrand is a polynomial of degree 6 in r, Simpson's error
    # O((dr/R)^4) ~ 4e-15 times its fourth derivative's scale
    assert abs(integral - 1.0) < 1e-10
    np.testing.assert_allclose(W_array(r[:-1], h, WENDLAND), [W(ri, h, WENDLAND) for ri in r[:-1]],
                               rtol=1e-13, atol=0.0)  # same formula, pow vs products
    for rr in (R, np.nextafter(R, np.inf), 10.0 * h):
        assert W(rr, h, WENDLAND) == 0.0 and dW(rr, h, WENDLAND) == 0.0
    # tapered, not truncated: just inside R the kernel is O((1 - s)^4) and W' is O((1 - s)^3)
    r_in = R * (1.0 - 1e-3)
    assert 0.0 < W(r_in, h, WENDLAND) < 1e-11 * W(0.0, h, WENDLAND)
    assert 0.0 > dW(r_in, h, WENDLAND) > -1e-7 * abs(dW(0.5 * R, h, WENDLAND))  # 1.6e-8


@pytest.mark.parametrize("kernel", [GAUSSIAN, WENDLAND])
@pytest.mark.parametrize("q", [0.05, 0.3, 0.7, 1.0, 1.5, 1.9, 2.2, 2.9])
def test_pair_loop_kernel_helpers_match_reference(kernel, q):
    """kernel_w, kernel_f, kernel_wf (the pair loops' forms) against W and dW/r."""
    h = 0.11
    r = q * h
    if r >= SUPPORTS[kernel] * h:
        return
    C, a = kernel_coefficients(kernel, h)
    got = _kernel_array(kernel, np.array([r * r]), C, a)[:, 0]
    # tolerance 1e-12 relative: exp_neg's 5e-13 (Gaussian), sqrt and pow vs products (Wendland)
    assert got[0] == pytest.approx(W(r, h, kernel), rel=1e-12)
    assert got[1] == pytest.approx(dW(r, h, kernel) / r, rel=1e-12)
    assert got[2] == got[0] and got[3] == pytest.approx(got[1], rel=1e-14)


@pytest.mark.parametrize("q", [0.05, 0.3, 0.7, 1.0, 1.5, 1.9, 1.99])
def test_wendland_dW_matches_central_difference(q):
    h = 0.13
    r = q * h
    eps = 1e-5 * h
    fd = (W(r + eps, h, WENDLAND) - W(r - eps, h, WENDLAND)) / (2.0 * eps)
    # tolerance 1e-6 relative as for the Gaussian: O(eps^2) truncation, ulp(W)/eps round-off
    assert dW(r, h, WENDLAND) < 0.0
    assert abs(dW(r, h, WENDLAND) - fd) <= 1e-6 * abs(fd)


def test_wendland_lattice_sum_error():
    """sum_j W_j dx^2 on a lattice: 1.003 for Wendland at h/dx = 1.7 (R = 3.4 dx), 1.0012 at
    h/dx = 2, against 1.00007 for the Gaussian at 4/3.  The compact kernel's zeroth moment is
    less exact on a lattice (its Fourier transform decays algebraically, the Gaussian's like
    a Gaussian), a fact of the kernel that docs/model.md (Kernels) states; the continuity
    equation and the gradients psph uses do not rest on this sum."""
    dx = 0.1
    idx = np.arange(-8, 9) * dx
    X, Z = np.meshgrid(idx, idx)
    R = np.hypot(X, Z).ravel()
    err = {q: W_array(R, q * dx, WENDLAND).sum() * dx * dx - 1.0 for q in (1.7, 2.0)}
    gauss = W_array(R, H_OVER_DX * dx).sum() * dx * dx - 1.0
    # bounds 5e-3 and 2e-3 around the measured 3.05e-3 and 1.21e-3; the error falls with h/dx
    assert 0.0 < err[1.7] < 5e-3 and 0.0 < err[2.0] < 2e-3 and err[2.0] < err[1.7]
    assert abs(gauss) < 2e-4 < err[2.0]


def test_gaussian_fourier_transform_is_the_untruncated_one_at_long_wavelengths():
    """Well inside the band where exp(-(k h)^2 / 4) dominates the truncation's ripple (of
    order e^-9 = 1.2e-4), the transform psph.kernels.kernel.fourier_transform computes is
    the untruncated Gaussian's to 1e-3: the shift by W(R) takes 9 e^-9 = 1.1e-3 of the
    kernel's weight (measured: at most 7.5e-4 off)."""
    h = 0.7
    k = np.array([0.0, 0.5, 1.0, 2.0, 3.0]) / h
    assert np.allclose(fourier_transform(k, h), np.exp(-(k * h) ** 2 / 4), atol=1e-3)


def test_lattice_transform_sign_bounds_the_gaussian_h_over_dx():
    """The truncated Gaussian's transform stays positive on the lattice's wavenumbers
    (|k| <= sqrt(2) pi / dx) up to h/dx = 1.5 and is negative from 1.55 (measured +1.6e-6 at
    1.5, -5.5e-6 at 1.55 and -8.0e-6 at 2; +1.7e-4 at 4/3); Wendland's is positive at every
    h/dx (Dehnen and Aly 2012; 1.2e-3 at 2).  psph.sanity warns above GAUSSIAN_MAX_H_OVER_DX, which must
    sit on the sign change; tests/test_physics.py shows what the sign does to a still tank."""
    from psph.sanity import GAUSSIAN_MAX_H_OVER_DX
    assert lattice_transform_minimum(H_OVER_DX) > 1e-4
    assert lattice_transform_minimum(GAUSSIAN_MAX_H_OVER_DX) > 0.0
    assert lattice_transform_minimum(GAUSSIAN_MAX_H_OVER_DX + 0.05) < 0.0
    assert lattice_transform_minimum(2.0) < 0.0
    assert all(lattice_transform_minimum(q, WENDLAND) > 0.0 for q in (1.5, 2.0, 2.5))


@pytest.mark.parametrize("q", [0.05, 0.3, 0.7, 1.0, 1.5, 2.2, 2.9, 2.99])
def test_dW_matches_central_difference(q):
    h = 0.13
    r = q * h
    eps = 1e-5 * h
    fd = (W(r + eps, h) - W(r - eps, h)) / (2.0 * eps)
    # tolerance 1e-6 relative (brief): truncation eps^2 W'''/6 ~ 1e-10 relative, round-off
    # ulp(W)/eps ~ 1e-11 relative; stencil stays inside (0, 3h)
    assert dW(r, h) < 0.0
    assert abs(dW(r, h) - fd) <= 1e-6 * abs(fd)
    # F = W'/r = -2 W / h^2, the form the pair loops use
    assert dW(r, h) / r == pytest.approx(-2.0 * W(r, h) / h ** 2, rel=1e-13)


@pytest.mark.parametrize("h", [0.01, 0.1, 1.0 / 3.0, 2.0])
def test_kernel_zero_at_and_beyond_support(h):
    rs = [SUPPORT * h, np.nextafter(SUPPORT * h, np.inf), 3.5 * h, 10.0 * h, 1e6 * h]
    for r in rs:
        assert W(r, h) == 0.0
        assert dW(r, h) == 0.0
    assert np.all(W_array(np.array(rs), h) == 0.0)
    # just inside the support the kernel is still C e^-9 > 0 (it is truncated, not tapered)
    r_in = np.nextafter(SUPPORT * h, 0.0)
    assert W(r_in, h) == pytest.approx(kernel_constant(h) * math.exp(-9.0), rel=1e-12)
    assert dW(r_in, h) < 0.0


# ---------------------------------------------------------------------------------- 2. neighbours

def _brute_pairs(qx, qz, sx, sz, radius):
    d2 = (qx[:, None] - sx[None, :]) ** 2 + (qz[:, None] - sz[None, :]) ** 2
    q, j = np.nonzero(d2 < radius * radius)
    return set(zip(q.tolist(), j.tolist()))


def _cell_pairs(qx, qz, x, z, h):
    cell = cell_size(h)
    xmin, zmin, ncx, ncz = grid_for(np.concatenate([x, qx]), np.concatenate([z, qz]), cell)
    order, cell_start, cell_of = bin_particles(x, z, xmin, zmin, cell, ncx, ncz)
    # binning invariants
    assert np.array_equal(np.sort(order), np.arange(len(x)))
    assert cell_start[0] == 0 and cell_start[-1] == len(x)
    assert np.all(np.diff(cell_start) >= 0)
    cx = np.clip(((x - xmin) / cell).astype(np.int64), 0, ncx - 1)
    cz = np.clip(((z - zmin) / cell).astype(np.int64), 0, ncz - 1)
    assert np.array_equal(cell_of, cz * ncx + cx)
    assert np.all(np.diff(cell_of[order]) >= 0)  # sorted by cell
    for c in np.unique(cell_of):  # stable within a cell
        members = order[cell_start[c]:cell_start[c + 1]]
        assert np.all(cell_of[members] == c) and np.all(np.diff(members) > 0)
    offsets, idx = neighbour_lists(qx, qz, x[order], z[order], SUPPORT * h, xmin, zmin, cell, ncx, ncz,
                                   cell_start)
    pairs = set()
    for q in range(len(qx)):
        for j in idx[offsets[q]:offsets[q + 1]]:
            pairs.add((q, int(order[j])))
    assert len(pairs) == len(idx)  # no source listed twice for one query
    return pairs


def _point_sets(seed, h):
    """Random points, a wall-like cluster on a line, and points on cell boundaries."""
    rng = np.random.default_rng(seed)
    cell = cell_size(h)
    L = 8.0 * cell
    xr = rng.uniform(0.0, L, 200)
    zr = rng.uniform(0.0, L, 200)
    # cluster within 1e-3 cell of the line z = 0.4 L, some exactly on it
    xw = rng.uniform(0.0, L, 120)
    zw = 0.4 * L + 1e-3 * cell * rng.standard_normal(120)
    zw[::3] = 0.4 * L
    x = np.concatenate([xr, xw, [0.0, L]])
    z = np.concatenate([zr, zw, [0.0, L]])  # pin the bounding box so the grid is known
    xmin, zmin, ncx, ncz = grid_for(x, z, cell)
    # points exactly on cell boundaries (lines x = xmin + k cell, z = zmin + l cell), including
    # their crossings, which are a whole cell apart from each other
    kb = np.arange(1, ncx - 1)
    lb = np.arange(1, ncz - 1)
    KB, LB = np.meshgrid(kb, lb)
    xb = xmin + KB.ravel() * cell
    zb = zmin + LB.ravel() * cell
    xe = xmin + rng.choice(kb, 60) * cell  # on vertical boundaries, random z
    ze = rng.uniform(0.0, L, 60)
    xf = rng.uniform(0.0, L, 60)
    zf = zmin + rng.choice(lb, 60) * cell
    x = np.concatenate([x, xb, xe, xf])
    z = np.concatenate([z, zb, ze, zf])
    keep = (x >= 0.0) & (x <= L) & (z >= 0.0) & (z <= L)
    x, z = x[keep], z[keep]
    assert grid_for(x, z, cell) == (xmin, zmin, ncx, ncz)
    return np.ascontiguousarray(x), np.ascontiguousarray(z)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_neighbour_lists_equal_brute_force(seed):
    h = 0.05
    x, z = _point_sets(seed, h)
    assert len(x) > 300
    got = _cell_pairs(x, z, x, z, h)
    want = _brute_pairs(x, z, x, z, SUPPORT * h)
    assert got == want, (f"missing {sorted(want - got)[:5]}, extra {sorted(got - want)[:5]}")


@pytest.mark.parametrize("seed", [10, 11])
def test_neighbour_lists_separate_queries(seed):
    """Query points that are not sources (gauges, ghost nodes), some outside the sources' box."""
    h = 0.05
    rng = np.random.default_rng(seed)
    x, z = _point_sets(seed, h)
    L = 8.0 * SUPPORT * h
    qx = rng.uniform(-0.2 * L, 1.2 * L, 300)
    qz = rng.uniform(-0.2 * L, 1.2 * L, 300)
    got = _cell_pairs(qx, qz, x, z, h)
    assert got == _brute_pairs(qx, qz, x, z, SUPPORT * h)


def test_neighbour_pair_just_inside_support_two_cells_apart():
    """A pair 3h - 3e-16 apart straddling a cell boundary: with the cell exactly 3h it landed
    two cells apart and was dropped; cell_size() keeps it (found by randomising h and the
    origin of boundary points)."""
    h = 0.16532851261424478
    cell = cell_size(h)
    xmin, zmin, ncx, ncz = -5.22039440541205, 4.228423329726582, 11, 11
    x = np.array([-1.252510102670176, -0.7565245648274419])  # (x - xmin)/cell: 7.999.., 9.0
    z = np.array([4.724408867569316, 4.724408867569316])
    assert (x[1] - x[0]) ** 2 < (SUPPORT * h) ** 2  # inside the support by 3.3e-16
    order, cell_start, cell_of = bin_particles(x, z, xmin, zmin, cell, ncx, ncz)
    offsets, idx = neighbour_lists(x, z, x[order], z[order], SUPPORT * h, xmin, zmin, cell,
                                   ncx, ncz, cell_start)
    found = [set(order[idx[offsets[q]:offsets[q + 1]]].tolist()) for q in range(2)]
    assert found == [{0, 1}, {0, 1}]


# ---------------------------------------------------------------------------------- 3. MLS

DX = 0.01
H = H_OVER_DX * DX


def _linear(x, z, a=1.3, b=0.7, c=-2.1):
    return a + b * x + c * z


def _check_reproduction(sx, sz, qx, qz):
    V = np.full(len(sx), DX * DX)
    kind = np.zeros(len(sx), dtype=np.int8)
    a, b, c = 1.3, 70.0, -210.0  # gradients ~ 1/dx so the linear part matters
    fields = np.stack([np.full(len(sx), 2.5), _linear(sx, sz, a, b, c)])
    bb = _Binned(sx, sz, H, qx, qz)
    out, status = _mls(bb, V, kind, fields, qx, qz)
    assert np.all(status == MLS_LINEAR)
    # tolerance 1e-10 relative (brief): the weights sum exactly to e_1 and the first moments
    # to zero in exact arithmetic; round-off is ~ cond(M) eps ~ 1e-14
    assert np.all(np.abs(out[0] - 2.5) <= 1e-10 * 2.5)
    scale = abs(a) + (abs(b) + abs(c)) * max(np.ptp(sx), np.ptp(sz))
    assert np.all(np.abs(out[1] - _linear(qx, qz, a, b, c)) <= 1e-10 * scale)


def test_mls_reproduces_linear_interior():
    sx, sz = _lattice(16, 16, DX)
    rng = np.random.default_rng(5)
    # interior points: on nodes, between nodes, random (at least 3h from the patch edges)
    qx = np.concatenate([[0.075, 0.08, 0.0812], rng.uniform(0.045, 0.115, 20)])
    qz = np.concatenate([[0.085, 0.08, 0.0437], rng.uniform(0.045, 0.115, 20)])
    _check_reproduction(sx, sz, qx, qz)


def test_mls_reproduces_linear_at_wall():
    """Fluid only above the line z = 0 (a wall): queries on the wall and at the mirror nodes
    of the first ghost row (z = -dx/2), where the support is one-sided."""
    sx, sz = _lattice(20, 10, DX)  # z = (k + 1/2) dx > 0
    xs = (np.arange(4, 16) + 0.5) * DX
    qx = np.concatenate([xs, xs, xs + 0.3 * DX, [0.0, 0.0]])
    qz = np.concatenate([np.zeros_like(xs), np.full_like(xs, -0.5 * DX),
                         np.full_like(xs, -0.5 * DX), [0.0, -0.5 * DX]])  # and a corner
    _check_reproduction(sx, sz, qx, qz)


def test_mls_fallbacks_shepard_and_empty():
    """Too few neighbours: Shepard mean with 1 or 2 (or collinear) neighbours; nothing: 0."""
    V = DX * DX
    far = 20.0 * H  # the groups are far more than 3h apart, so they do not see each other
    groups = [
        # (source offsets from the query in units of h)
        [(0.5, 0.0)],  # one neighbour
        [(0.5, 0.0), (-0.3, 0.2)],  # two neighbours (M has rank 2)
        [(0.4, 0.4), (-0.6, -0.6)],  # two neighbours collinear with the query
        [(-0.8, 0.1), (0.0, 0.1), (0.8, 0.1)],  # three on one line (a single particle row)
    ]
    sx, sz, sf, qx, qz, expect = [], [], [], [], [], []
    rng = np.random.default_rng(7)
    for gi, offs in enumerate(groups):
        x0, z0 = gi * far, 0.0
        qx.append(x0)
        qz.append(z0)
        f = rng.uniform(-3.0, 3.0, len(offs))
        w = np.array([math.exp(-(ox * ox + oz * oz)) for ox, oz in offs])
        expect.append(float((w * f).sum() / w.sum()))
        for (ox, oz), fj in zip(offs, f):
            sx.append(x0 + ox * H)
            sz.append(z0 + oz * H)
            sf.append(fj)
    # an empty query with no source in its support, and one whose only neighbour sits at
    # 2.9h (weight sum 0.18 e^-8.41 ~ 4e-5 < SHEPARD_MIN)
    qx += [len(groups) * far, (len(groups) + 1) * far]
    qz += [0.0, 0.0]
    sx.append((len(groups) + 1) * far + 2.9 * H)
    sz.append(0.0)
    sf.append(5.0)
    sx, sz, sf = np.array(sx), np.array(sz), np.array(sf)
    bb = _Binned(sx, sz, H, qx, qz)
    out, status = _mls(bb, np.full(len(sx), V), np.zeros(len(sx), np.int8), sf, qx, qz)
    ng = len(groups)
    assert list(status[:ng]) == [MLS_SHEPARD] * ng
    # Shepard mean: round-off only (a few ulp of the weights)
    np.testing.assert_allclose(out[0, :ng], expect, rtol=1e-12, atol=1e-14)
    assert out[0, 0] == pytest.approx(sf[0], rel=1e-13)  # one neighbour: its own value
    assert list(status[ng:]) == [MLS_EMPTY, MLS_EMPTY]
    assert np.all(out[0, ng:] == 0.0)


def test_mls_degenerate_neighbourhoods_at_any_angle_fall_back_to_shepard():
    """One neighbour, two, or a row of them at random offsets and angles: M is singular in
    exact arithmetic and its determinant and cofactors are round-off, so the condition
    estimate alone comes out anywhere (reciprocal condition 1e-4 to 0.5 for one neighbour,
    which then took the linear branch in about 70 % of the cases, decided by the last bits,
    and without the weight floor SHEPARD_MIN); the spread test sends every one to Shepard's
    mean.  A full lattice patch around the same points stays linear."""
    V = DX * DX
    far = 20.0 * H
    rng = np.random.default_rng(11)
    sx, sz, sf, qx, qz, expect = [], [], [], [], [], []
    for gi in range(240):
        x0 = gi * far
        kind = gi % 3
        if kind == 0:  # one neighbour
            offs = rng.uniform(-0.8, 0.8, (1, 2))
        elif kind == 1:  # two neighbours
            offs = rng.uniform(-0.8, 0.8, (2, 2))
        else:  # a row of three to six on a tilted line (a one-particle sheet or jet)
            k = int(rng.integers(3, 7))
            ang = rng.uniform(0.0, math.pi)
            c = rng.uniform(-0.5, 0.5, 2)
            t = (np.arange(k) - 0.5 * (k - 1)) * 0.75
            offs = c[None] + t[:, None] * np.array([math.cos(ang), math.sin(ang)])[None]
        f = rng.uniform(-3.0, 3.0, len(offs))
        w = np.exp(-(offs ** 2).sum(axis=1))
        qx.append(x0)
        qz.append(0.0)
        expect.append(float((w * f).sum() / w.sum()))
        for (ox, oz), fj in zip(offs, f):
            sx.append(x0 + ox * H)
            sz.append(oz * H)
            sf.append(fj)
    sx, sz, sf = np.array(sx), np.array(sz), np.array(sf)
    bb = _Binned(sx, sz, H, qx, qz)
    out, status = _mls(bb, np.full(len(sx), V), np.zeros(len(sx), np.int8), sf, qx, qz)
    # every query's weight sum is above SHEPARD_MIN (the sources lie within 1.2 h, or a row
    # runs through the query's neighbourhood)
    assert list(status) == [MLS_SHEPARD] * len(qx), np.flatnonzero(status != MLS_SHEPARD)
    np.testing.assert_allclose(out[0], expect, rtol=1e-12, atol=1e-13)
    # the spread test leaves a full support alone: a lattice patch is still linear
    lx, lz = _lattice(16, 16, DX)
    q = np.array([0.081, 0.0777]), np.array([0.0763, 0.0829])
    bb = _Binned(lx, lz, H, *q)
    _, status = _mls(bb, np.full(len(lx), V), np.zeros(len(lx), np.int8), lx, *q)
    assert list(status) == [MLS_LINEAR] * 2


def test_mls_ignores_non_fluid_sources():
    """Sources with skind != 0 (ghosts) never enter the interpolation."""
    fx, fz = _lattice(12, 12, DX)
    rng = np.random.default_rng(3)
    qx = rng.uniform(0.02, 0.10, 15)
    qz = rng.uniform(0.02, 0.10, 15)
    qx = np.concatenate([qx, [0.2]])  # and a query that would see only ghosts
    qz = np.concatenate([qz, [0.2]])
    ff = _linear(fx, fz, 1.0, 40.0, -25.0)
    # ghosts right next to the queries, with absurd values
    gx = np.concatenate([qx + 0.1 * DX, [0.2 - 0.3 * DX, 0.2 + 0.2 * DX]])
    gz = np.concatenate([qz - 0.2 * DX, [0.2, 0.2 + 0.1 * DX]])
    gf = np.full(len(gx), 1e6)
    allx = np.concatenate([fx, gx])
    allz = np.concatenate([fz, gz])
    V = np.full(len(allx), DX * DX)
    kind = np.concatenate([np.zeros(len(fx), np.int8), np.ones(len(gx), np.int8)])
    out_all, st_all = _mls(_Binned(allx, allz, H, qx, qz), V, kind,
                           np.concatenate([ff, gf]), qx, qz)
    out_f, st_f = _mls(_Binned(fx, fz, H, qx, qz), V[:len(fx)], kind[:len(fx)], ff, qx, qz)
    assert np.array_equal(st_all, st_f)
    assert st_all[-1] == MLS_EMPTY and out_all[0, -1] == 0.0
    # same fluid terms in the same order (stable binning): equal up to round-off
    np.testing.assert_allclose(out_all[0], out_f[0], rtol=1e-12, atol=1e-12)
    # kind = 2 (any non-zero code) is ignored just as well
    kind2 = np.where(kind != 0, 2, 0).astype(np.int8)
    out_2, _ = _mls(_Binned(allx, allz, H, qx, qz), V, kind2, np.concatenate([ff, gf]), qx, qz)
    np.testing.assert_allclose(out_2[0], out_f[0], rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------------------------- 4. diffusion

RHO0 = 1000.0
C0 = 10.0


def _gradient(b, srho, sV, sbeta):
    ns = len(b.sx)
    gx = np.zeros(ns)
    gz = np.zeros(ns)
    ill = np.zeros(ns, dtype=np.int64)
    qk = np.flatnonzero(sbeta > 0)
    scell = b.cell_of[b.order]
    nbr_start, nbr = pair_list(b.sx[qk], b.sz[qk], scell[qk], b.sx, b.sz, b.R, b.ncx,
                               b.cell_start)
    kdiff.renormalised_gradient(qk, nbr_start, nbr, b.sx, b.sz, srho, sV, b.sx, b.sz, b.group,
                                scell, b.walls, b.kernel, b.h, gx, gz, ill)
    return gx, gz, ill


def _patch_with_pair(ni=14, nk=14):
    """A lattice patch and, 10h away from it, an isolated pair of particles dx apart."""
    x, z = _lattice(ni, nk, DX)
    xp = np.array([ni * DX + 10 * H, ni * DX + 10 * H + DX])
    zp = np.array([0.5 * nk * DX, 0.5 * nk * DX])
    return np.concatenate([x, xp]), np.concatenate([z, zp]), ni * nk


def test_renormalised_gradient_exact_on_linear_field():
    x, z, npatch = _patch_with_pair()
    gr = np.array([0.8, -0.5]) * RHO0  # kg/m^4
    rho = RHO0 + gr[0] * x + gr[1] * z
    V = DX * DX * RHO0 / rho  # m / rho with m = rho0 dx^2
    beta = np.ones(len(x))
    beta[npatch + 1] = 0.0  # one of the pair has beta = 0: G = 0 without any work, ill = 0
    b = _Binned(x, z, H)
    gx, gz, ill = _gradient(b, b.sort(rho), b.sort(V), b.sort(beta))
    gx, gz, ill = gx[b.inv], gz[b.inv], ill[b.inv]  # back to input order
    # every patch particle, corners and edges (truncated, free-surface-like support) included,
    # has a well-conditioned renormalisation matrix
    assert np.all(ill[:npatch] == 0)
    # exact for linear fields: L^-1 is the very moment matrix the raw gradient carries.
    # tolerance 1e-10 relative: rho_j - rho_i loses ~ulp(rho0)/(|grad rho| dx) ~ 1e-13
    assert np.all(np.abs(gx[:npatch] - gr[0]) <= 1e-10 * np.linalg.norm(gr))
    assert np.all(np.abs(gz[:npatch] - gr[1]) <= 1e-10 * np.linalg.norm(gr))
    # the nearly isolated particle (one neighbour: B has rank 1) is flagged and gets G = 0
    assert ill[npatch] == 1 and gx[npatch] == 0.0 and gz[npatch] == 0.0
    assert ill[npatch + 1] == 0 and gx[npatch + 1] == 0.0 and gz[npatch + 1] == 0.0


def _diffusion(b, rho, p, beta, gxs, gzs, coef, mode, particle_blend=False):
    """diffusion_rate on a pure-fluid set: sources are the fluid itself, sorted."""
    nf = len(b.x)
    D = np.empty(nf)
    src = np.empty((len(b.sx), 6))
    kdiff.diffusion_sources(b.sx, b.sz, b.sort(rho), b.sort(p), b.sort(DX * DX * RHO0 / rho),
                            np.ones(nf) if particle_blend else b.sort(beta), gxs, gzs, mode,
                            src)
    kdiff.diffusion_rate(b.x, b.z, rho, p, beta, b.cell_of, b.nbr_start, b.nbr, src,
                         np.ascontiguousarray(gxs[b.inv]), np.ascontiguousarray(gzs[b.inv]),
                         b.sx, b.sz, b.group, b.walls, b.kernel, b.h, C0, coef, mode,
                         particle_blend, D)
    return D


def test_hy_ramp_on_a_linear_field_pair_form_against_particle_form():
    """HY's ramp of beta on a linear density field (docs/model.md, Density diffusion).
    The pair form beta_i G_i + beta_j G_j leaves D_i = -delta h c0 G . grad beta, since
    sum_j beta_j grad_i W_ij V_j is the SPH gradient of beta (within 5 % inside the ramp,
    V_j and the kernel's zeroth moment being within a few per cent of 1).  The particle form
    beta_i (G_i + G_j) is (1 - beta_i) D_MO + beta_i D_AN to round-off, so inside the ramp
    only MO's own small residual on this field is left (below 5 % of the pair form's)."""
    x, z = _lattice(36, 16, DX)
    gr = np.array([0.08, -0.05]) * RHO0  # V = m / rho within 3 % across the patch
    rho = RHO0 + gr[0] * x + gr[1] * z
    p = C0 ** 2 * (rho - RHO0)
    b = _Binned(x, z, H)
    coef = 0.1 * H * C0
    w = 16 * DX
    x0 = 0.5 * (x.max() - w)
    beta = np.clip((x - x0) / w, 0.0, 1.0)
    gx, gz, ill = _gradient(b, b.sort(rho), b.sort(DX * DX * RHO0 / rho), b.sort(np.ones(len(x))))
    assert not ill.any()
    scale = coef * np.linalg.norm(gr) / H
    inside = ((x > x0 + 3 * H) & (x < x0 + w - 3 * H) & (z > 3 * H) & (z < z.max() - 3 * H))
    assert inside.sum() > 5
    D_pair = _diffusion(b, rho, p, beta, gx, gz, coef, kdiff.MORRIS)
    assert np.allclose(D_pair[inside], -coef * gr[0] / w, rtol=0.05)
    D_part = _diffusion(b, rho, p, beta, gx, gz, coef, kdiff.MORRIS, particle_blend=True)
    # the particle form is the blend of the MO and AN rates, particle by particle
    zeros, ones = np.zeros(len(x)), np.ones(len(x))
    D_mo = _diffusion(b, rho, p, zeros, zeros, zeros, coef, kdiff.MORRIS)
    D_an = _diffusion(b, rho, p, ones, gx, gz, coef, kdiff.MORRIS)
    assert np.allclose(D_part, (1 - beta) * D_mo + beta * D_an, rtol=0, atol=1e-9 * scale)
    assert np.all(np.abs(D_part[inside]) < 0.05 * np.abs(D_pair[inside]))


def test_morris_renormalised_vanishes_on_linear_field():
    x, z = _lattice(16, 16, DX)
    gr = np.array([0.8, -0.5]) * RHO0
    rho = RHO0 + gr[0] * x + gr[1] * z
    p = C0 ** 2 * (rho - RHO0)
    b = _Binned(x, z, H)
    delta = 0.1
    coef = delta * H * C0
    ones = np.ones(len(x))
    gx, gz, ill = _gradient(b, b.sort(rho), b.sort(DX * DX * RHO0 / rho), b.sort(ones))
    assert not ill.any()
    D = _diffusion(b, rho, p, ones, gx, gz, coef, kdiff.MORRIS)
    # scale of one pair sum: delta h c0 |grad rho| / h; round-off of rho_j - rho_i relative to
    # it is ~1e-13 per term, summed over ~50 neighbours -> tolerance 1e-9
    scale = delta * H * C0 * np.linalg.norm(gr) / H
    interior = (x > 3 * H) & (x < x.max() - 3 * H) & (z > 3 * H) & (z < z.max() - 3 * H)
    assert interior.sum() > 20
    assert np.all(np.abs(D[interior]) <= 1e-9 * scale)
    # each pair term vanishes once G_i = G_j = grad rho, so the truncated edges vanish too
    assert np.all(np.abs(D) <= 1e-9 * scale)
    # sanity (the assertions above can fail): without the correction (beta = 0) the plain
    # Laplacian of this linear field does not vanish, at the truncated edges and, because
    # V_j = m / rho_j varies by ~10 % across the patch, in the interior too
    zeros = np.zeros(len(x))
    D_mo = _diffusion(b, rho, p, zeros, zeros, zeros, coef, kdiff.MORRIS)
    assert np.max(np.abs(D_mo)) > 0.1 * scale
    assert np.min(np.abs(D_mo[interior])) > 1e-3 * scale


def _bump():
    ni = 21
    x, z = _lattice(ni, ni, DX)
    xc, zc = (10 + 0.5) * DX, (10 + 0.5) * DX  # a lattice node in the middle
    sigma = 2.0 * DX
    rho = RHO0 * (1.0 + 1e-3 * np.exp(-((x - xc) ** 2 + (z - zc) ** 2) / sigma ** 2))
    peak = int(np.argmin((x - xc) ** 2 + (z - zc) ** 2))
    outside = int(np.argmin((x - xc - 3 * DX) ** 2 + (z - zc) ** 2))  # a neighbour, r = 1.5 sigma
    return x, z, rho, peak, outside


@pytest.mark.parametrize("mode", [kdiff.MORRIS, kdiff.GR, kdiff.FE])
def test_diffusion_smooths_a_bump(mode):
    """The density diffusion lowers a density peak and raises its surroundings."""
    x, z, rho, peak, outside = _bump()
    p = C0 ** 2 * (rho - RHO0)
    b = _Binned(x, z, H)
    zeros = np.zeros(len(x))
    coef = {kdiff.MORRIS: 0.1 * H * C0, kdiff.GR: 2.0 * 0.1 * 1e-3, kdiff.FE: C0}[mode]
    D = _diffusion(b, rho, p, zeros, zeros, zeros, coef, mode)
    assert D[peak] < 0.0
    assert D[outside] > 0.0
    assert np.hypot(x[outside] - x[peak], z[outside] - z[peak]) < SUPPORT * H
    # the peak is the most strongly lowered particle (the bump is isolated in the patch)
    assert np.argmin(D) == peak


def test_antuono_form_smooths_a_bump_too():
    """AN (beta = 1, renormalised gradients subtracted) still lowers the peak: the bump is
    not linear, so the correction removes only its linear part."""
    x, z, rho, peak, outside = _bump()
    p = C0 ** 2 * (rho - RHO0)
    b = _Binned(x, z, H)
    ones = np.ones(len(x))
    gx, gz, ill = _gradient(b, b.sort(rho), b.sort(DX * DX * RHO0 / rho), b.sort(ones))
    assert not ill.any()
    D = _diffusion(b, rho, p, ones, gx, gz, 0.1 * H * C0, kdiff.MORRIS)
    assert D[peak] < 0.0 and D[outside] > 0.0
    assert np.argmin(D) == peak


def test_gr_with_eq11_delta_equals_mo_for_the_linear_state_equation():
    """delta_GR = delta (c0 + lambda)/(CFL c0) (eq. 11) and dt = CFL h/(c0 + lambda) make
    2 delta_GR dt (p_j - p_i) = 2 delta h c0 (rho_j - rho_i): GR is MO, term by term, whenever
    the acoustic limit sets dt (and differs by dt/dt_CFL when another limit does)."""
    x, z, rho, _, _ = _bump()
    p = C0 ** 2 * (rho - RHO0)
    b = _Binned(x, z, H)
    zeros = np.zeros(len(x))
    delta, cfl, lam = 0.1, 1.0, 0.7
    dt = cfl * H / (C0 + lam)
    d_gr = delta * (C0 + lam) / (cfl * C0)
    D_gr = _diffusion(b, rho, p, zeros, zeros, zeros, 2.0 * d_gr * dt, kdiff.GR)
    D_mo = _diffusion(b, rho, p, zeros, zeros, zeros, delta * H * C0, kdiff.MORRIS)
    assert np.allclose(D_gr, D_mo, rtol=1e-9, atol=1e-12 * np.abs(D_mo).max())


def test_diffusion_none_is_zero():
    x, z, rho, peak, _ = _bump()
    b = _Binned(x, z, H)
    zeros = np.zeros(len(x))
    D = _diffusion(b, rho, C0 ** 2 * (rho - RHO0), zeros, zeros, zeros, 1.0, kdiff.NONE)
    assert np.all(D == 0.0)


# ---------------------------------------------------------------------------------- 5. conservation

NSIDE = 20


def _free_patch(xsph, seed=42, cfl=1.0):
    """20 x 20 fluid particles, no walls, no gravity, random velocities and densities."""
    L = NSIDE * DX
    raw = {
        "scene": {"name": "free_patch"},
        "time": {"t_end": 1.0},
        "physics": {"g": 0.0, "c0": C0},
        "numerics": {"dx": DX, "xsph": xsph, "cfl": cfl},
        "water": {"depth": L},
        "fluid": [{"type": "rectangle", "x": [0.0, L], "z": [0.0, L]}],
    }
    sim = Simulation(resolve(raw))
    n = len(sim.x)
    assert n == NSIDE * NSIDE and len(sim.ghosts["x"]) == 0
    assert np.all(sim.rho == sim.rho0)  # g = 0: the hydrostatic start is uniform
    rng = np.random.default_rng(seed)
    sim.u = 0.05 * rng.standard_normal(n)
    sim.w = 0.05 * rng.standard_normal(n)
    sim.rho = sim.rho * (1.0 + 1e-3 * rng.standard_normal(n))
    return sim


@pytest.mark.parametrize("xsph", [0.0, 0.25])
def test_rates_conserve_momentum_and_angular_momentum(xsph):
    """Pair forces are antisymmetric and central: sum m a = 0 and sum m r x a = 0."""
    sim = _free_patch(xsph)
    s = sim.sources(sim.x, sim.z, sim.u, sim.w, sim.rho)
    vx, vz, ax, az, drho = sim.rates(sim.x, sim.z, sim.u, sim.w, sim.rho, s)
    m = sim.m
    fx, fz = m * ax, m * az
    ref = np.abs(fx).sum() + np.abs(fz).sum()
    assert ref > 0.0
    # round-off of a sum of 400 O(ref/400) terms, each computed as the mirror of its partner
    # to a few ulp: ~1e-15 relative; 1e-12 leaves margin for fastmath reassociation
    assert abs(fx.sum()) <= 1e-12 * ref
    assert abs(fz.sum()) <= 1e-12 * ref
    torque = m * (sim.x * az - sim.z * ax)
    tref = (m * np.hypot(sim.x, sim.z) * np.hypot(ax, az)).sum()
    assert abs(torque.sum()) <= 1e-12 * tref
    # XSPH changes only the transport velocity
    if xsph == 0.0:
        assert np.array_equal(vx, sim.u) and np.array_equal(vz, sim.w)
    else:
        assert np.max(np.abs(vx - sim.u)) > 0.0


def _run(sim, nsteps=20, t_stop=None):
    """Advance ``nsteps`` steps (or up to ``t_stop``); diagnostics before and after."""
    d0 = sim.diagnostics()
    m0 = np.sort(sim.m)
    ids0 = np.sort(sim.id)
    if t_stop is None:
        for _ in range(nsteps):
            sim.step()
    else:
        while sim.t < t_stop * (1 - 1e-12):
            sim.step(t_stop=t_stop)
    d1 = sim.diagnostics()
    assert np.array_equal(np.sort(sim.m), m0) and np.array_equal(np.sort(sim.id), ids0)
    return d0, d1


@pytest.mark.parametrize("xsph", [0.0, 0.25])
def test_rk4_conserves_momentum_and_mass(xsph):
    sim = _free_patch(xsph)
    pref = float((sim.m * np.hypot(sim.u, sim.w)).sum())
    mass0 = float(sim.m.sum())
    d0, d1 = _run(sim)
    assert sim.step_count == 20 and sim.t > 0.0
    # the state really evolved (otherwise the test below is vacuous)
    assert abs(d1["Ek"] - d0["Ek"]) > 1e-6 * d0["Ek"]
    # each RK4 stage's force sum is zero to ~1e-15 of sum |m a| dt ~ 1e-3 pref (measured drift
    # ~1e-17 pref); 1e-12 is loose yet catches any non-antisymmetric pair term
    assert abs(d1["px"] - d0["px"]) <= 1e-12 * pref
    assert abs(d1["pz"] - d0["pz"]) <= 1e-12 * pref
    # masses are constants carried with the particles (only reordered): bitwise equal sum
    assert float(sim.m.sum()) == mass0 == d1["mass"]


def _lz_drift(xsph, cfl, nsteps=20, t_stop=None):
    sim = _free_patch(xsph, cfl=cfl)
    lref = float((sim.m * np.hypot(sim.x, sim.z) * np.hypot(sim.u, sim.w)).sum())
    d0, d1 = _run(sim, nsteps, t_stop)
    return abs(d1["Lz"] - d0["Lz"]) / lref, sim.t


def test_rk4_angular_momentum_without_xsph():
    """Angular momentum Lz = sum m (x w - z u) about the origin, relative to sum m |r| |u|.

    With eps_X = 0 the particles move with u and the pair forces are central, so the
    semi-discrete equations conserve Lz exactly.  RK4 does not conserve quadratic invariants:
    its drift is a time-integration error of order dt^4 (measured: 1.9e-8 at cfl = 1, 4.7e-10
    at 0.5, 1.3e-11 at 0.25, 5.8e-13 at 0.125 for 20 steps; the acoustic time h/c0 is about
    one step at cfl = 1, so cfl = 1 is not in the asymptotic range).  The test runs at
    cfl = 0.25 with tolerance 1e-9 (75x the measured value) and checks the dt^4 convergence.

    XSPH (eps_X > 0) moves the particles with v = u + eps_X sum_j (u_j - u_i) W_ij V_j != u,
    so dLz/dt = sum m (v x u) != 0: Lz is NOT conserved with XSPH, by design of the scheme.
    That case is only shown to drift far beyond the tolerance (measured 1.5e-8).
    """
    drift0, t = _lz_drift(0.0, 0.25)
    assert drift0 <= 1e-9
    # same physical time at twice the step: the drift grows like dt^4 (measured x20); > 8x
    # rules out a spatial (force-asymmetry) source, which would not depend on dt
    drift_big, _ = _lz_drift(0.0, 0.5, t_stop=t)
    assert drift_big > 8.0 * drift0
    drift_x, _ = _lz_drift(0.25, 0.25)
    assert drift_x > 1e-9 and drift_x > 100.0 * drift0


# ---------------------------------------------------------------------------------- 6. scenes

def _raw():
    return {
        "time": {"t_end": 1.0},
        "numerics": {"dx": 0.01},
        "water": {"depth": 0.2},
        "fluid": [{"type": "rectangle", "x": [0.0, 0.2], "z": [0.0, 0.2]}],
    }


def test_resolve_minimal_scene_fills_defaults():
    sc = resolve(_raw())
    assert sc["numerics"]["cfl"] == 1.0 and sc["numerics"]["diffusion"] == "MO"
    assert sc["physics"]["g"] == 9.81 and sc["solid"] == [] and sc["gauge"] == []


def _set(path, value):
    raw = _raw()
    node = raw
    parts = path.split(".")
    for part in parts[:-1]:
        node = node[int(part)] if isinstance(node, list) else node.setdefault(part, {})
    if value is _DELETE:
        del node[parts[-1]]
    else:
        node[parts[-1]] = value
    return raw


_DELETE = object()


@pytest.mark.parametrize("path, value, key", [
    ("numerics.foo", 1.0, "numerics.foo"),  # unknown key
    ("physics.gravity", 9.81, "physics.gravity"),  # unknown key
    ("numerics.cfl", "fast", "numerics.cfl"),  # bad type
    ("numerics.cfl", True, "numerics.cfl"),  # bool is not a number
    ("numerics.dx", [0.01], "numerics.dx"),  # bad type
    ("numerics.cfl", 3.0, "numerics.cfl"),  # out of range (<= 2)
    ("numerics.cfl", 0.0, "numerics.cfl"),  # out of range (> 0, open)
    ("numerics.delta", -0.1, "numerics.delta"),  # out of range (>= 0)
    ("numerics.dx", float("nan"), "numerics.dx"),  # not finite
    ("numerics.threads", 1.5, "numerics.threads"),  # not an integer
    ("numerics.diffusion", "XX", "numerics.diffusion"),  # unknown diffusion name
    ("numerics.diffusion", "mo", "numerics.diffusion"),  # names are case-sensitive
    ("numerics.wall_slip", "partial", "numerics.wall_slip"),
    ("time.t_end", _DELETE, "time.t_end"),  # missing required key
    ("numerics.dx", _DELETE, "numerics.dx"),  # missing required key
    ("water.depth", _DELETE, "water.depth"),  # missing required key
    ("fluid.0.z", [0.2, 0.0], "fluid[0].z"),  # interval high <= low
    ("fluid.0.x", _DELETE, "fluid[0].x"),  # missing key in a table
    ("fluid.0.colour", "blue", "fluid[0].colour"),  # unknown key in a table
])
def test_scene_errors_name_the_key(path, value, key):
    with pytest.raises(SceneError) as exc:
        resolve(_set(path, value))
    assert key in str(exc.value)


def test_scene_unknown_section_and_no_fluid():
    raw = _raw()
    raw["numeric"] = {"dx": 0.01}
    with pytest.raises(SceneError, match="numeric"):
        resolve(raw)
    raw = _raw()
    raw["fluid"] = []
    with pytest.raises(SceneError, match="fluid"):
        resolve(raw)


def test_resolve_does_not_mutate_input():
    raw = _raw()
    before = copy.deepcopy(raw)
    resolve(raw)
    assert raw == before
