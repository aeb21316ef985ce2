"""1, 2 and 3 ranks give the same particles and gauges (issue 3's flagship check).

Every parallel run is a subprocess under ``mpiexec`` with a hard timeout, so a rank that
fails cannot hang the suite; each rank runs one numba thread (2 cores, up to 3 ranks).
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
MPIEXEC = BIN / "mpiexec"
ADVANCE = ROOT / "tests" / "mpi" / "advance.py"
ROTATING = ROOT / "tests" / "scenes" / "rotating_patch.toml"
SLOTTED = ROOT / "tests" / "scenes" / "slotted_plate.toml"
STEPS = 200

pytestmark = pytest.mark.skipif(not MPIEXEC.exists(), reason="no mpiexec next to the interpreter")


def _env():
    env = dict(os.environ)
    env["NUMBA_NUM_THREADS"] = "1"
    env.pop("PSPH_INJECT_FAULT", None)
    return env


def _advance(tmp, scene, ranks, steps=STEPS, extra=()):
    out = tmp / f"{Path(scene).stem}_{ranks}.npz"
    cmd = [str(MPIEXEC), "-n", str(ranks), sys.executable, str(ADVANCE), str(scene), str(out),
           str(steps), *[a for kv in extra for a in ("--set", kv)]]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=_env())
    assert res.returncode == 0, res.stderr[-2000:]
    return dict(np.load(out))


def _same(a, b, tol=1e-9):
    """Particles equal by global id: each field within tol relative to its scale."""
    assert np.array_equal(a["id"], b["id"])
    for k in ("x", "z", "u", "w", "rho", "p"):
        scale = np.abs(a[k]).max() or 1.0
        err = np.abs(a[k] - b[k]).max() / scale
        assert err < tol, f"{k}: relative difference {err:.2e} exceeds {tol}"
    ga, gb = a["gauges"], b["gauges"]
    assert ga.shape == gb.shape
    assert np.abs(ga - gb).max() <= tol * max(np.abs(ga).max(), 1.0)


@pytest.fixture(scope="module")
def tmp(tmp_path_factory):
    return tmp_path_factory.mktemp("mpi")


@pytest.fixture(scope="module")
def standing(tmp):
    return {n: _advance(tmp, "standing_wave", n) for n in (1, 2, 3)}


@pytest.fixture(scope="module")
def rotating(tmp):
    extra = ("parallel.rebalance_every=50", "parallel.imbalance=1.01")
    return {n: _advance(tmp, ROTATING, n, extra=extra) for n in (1, 2, 3)}


@pytest.mark.parametrize("ranks", [2, 3])
def test_standing_wave_same_on_n_ranks(standing, ranks):
    """200 RK4 steps of the shipped standing wave (walls, ghosts, MO, wall gauges)."""
    _same(standing[1], standing[ranks])
    assert len(standing[ranks]["counts0"]) == ranks
    assert min(standing[ranks]["counts0"]) > 0


@pytest.mark.parametrize("ranks", [2, 3])
def test_particles_crossing_faces_same_on_n_ranks(rotating, ranks):
    """A rotating patch (AN, so renormalised gradients cross faces too): particles migrate
    across every face in both directions, the 3-rank run re-cuts its faces, and the state
    still equals the 1-rank run's."""
    r = rotating[ranks]
    _same(rotating[1], r)
    assert r["to_right"] > 0 and r["to_left"] > 0
    if ranks == 3:
        assert r["rebalances"] >= 1


@pytest.mark.parametrize("ranks, cuts", [(2, "[0.515]"), (3, "[0.16, 0.515]")])
def test_slotted_plate_across_slab_faces_same_on_n_ranks(tmp, ranks, cuts):
    """A slotted plate 2 dx thick with a slab face through it (and, on 3 ranks, one more
    within a halo of it): thin-face visibility, overhang ghosts and the gauges on both faces
    give the 1-rank particles and gauges within round-off after 60 steps of the flow into
    the slot (measured 1e-16 relative in x, 1e-14 in p).  Before the rival rule's ties beyond
    a salient vertex were made exact (docs/validation/walls.md), the runs jumped apart by
    1e-6 in u between steps 20 and 30."""
    one = _advance(tmp, SLOTTED, 1, steps=60)
    many = _advance(tmp, SLOTTED, ranks, steps=60,
                    extra=(f"parallel.cuts={cuts}", "parallel.rebalance_every=0"))
    _same(one, many)


def test_gauges_with_ghosts_across_a_slab_face_same_on_two_ranks(tmp):
    """``output.gauge_sources = "fluid_and_ghosts"``: each rank sums the ghosts it owns, so
    the slotted plate's face gauges, with a slab face through the plate, equal the 1-rank
    ones within round-off (a ghost counted twice or not at all would show at once)."""
    extra = ("output.gauge_sources=fluid_and_ghosts",)
    one = _advance(tmp, SLOTTED, 1, steps=20, extra=extra)
    two = _advance(tmp, SLOTTED, 2, steps=20,
                   extra=extra + ("parallel.cuts=[0.515]", "parallel.rebalance_every=0"))
    _same(one, two)
    assert np.abs(one["gauges"]).max() > 0


def test_rank_that_raises_stops_the_whole_run(tmp_path):
    """Rank 1 raises at step 3: the job ends (no hang) with rank 1's message, non-zero
    status, and summary.json records the failure."""
    env = _env()
    env["PSPH_INJECT_FAULT"] = "1:3"
    out = tmp_path / "run"
    cmd = [str(MPIEXEC), "-n", "2", str(BIN / "psph"), "run", "standing_wave", "--out", str(out),
           "--set", "time.t_end=0.05"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)
    assert res.returncode != 0
    assert "rank 1" in res.stderr and "injected fault" in res.stderr
    status = json.loads((out / "summary.json").read_text())["status"]
    assert status.startswith("failed: rank 1")


def test_psph_run_two_ranks_matches_one(tmp_path):
    """The CLI end to end: gauges.csv from 2 ranks equals 1 rank's within round-off."""
    cols = {}
    for n in (1, 2):
        out = tmp_path / f"r{n}"
        cmd = [str(MPIEXEC), "-n", str(n), str(BIN / "psph"), "run", "standing_wave", "--out",
               str(out), "--set", "time.t_end=0.1"]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=_env())
        assert res.returncode == 0, res.stderr[-2000:]
        summ = json.loads((out / "summary.json").read_text())
        assert summ["status"] == "completed" and summ["ranks"] == n
        assert summ["particles"] == 3200
        cols[n] = np.loadtxt(out / "gauges.csv", delimiter=",", skiprows=1)
    assert cols[1].shape == cols[2].shape
    assert np.abs(cols[1] - cols[2]).max() < 1e-6 * np.abs(cols[1]).max()


@pytest.mark.parametrize("ranks", [1, 2, 3])
def test_halo_exchange_and_migration(ranks):
    """Synthetic unit slabs, five particles each, halo width 0.3 (tests/mpi/halo_check.py).

    Halo, before and after, rank 1 of 3 (``o`` owned, ``h`` halo copies)::

        0 |  o   o   o   o   o  | 2      ->     h  h | o o o o o | h  h
           1.05 1.25 1.5 1.75 1.95              .75 .95 (rank 0)   2.05 2.25 (rank 2)

    Migration after every particle moves by +0.3 (rank 1)::

        0 |  o  o  o  o [o]| 2 ...     ->     [o o] from rank 0 | o o o | [o o] to rank 2

    The halo holds exactly the neighbours' particles within its width, ids travel, a second
    exchange reuses the plan, migration loses and duplicates nothing.  The script's
    assertions are collective; the timeout guards against a hang."""
    cmd = [str(MPIEXEC), "-n", str(ranks), sys.executable, str(ROOT / "tests" / "mpi" /
                                                              "halo_check.py")]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=60, env=_env())
    assert res.returncode == 0, res.stdout + res.stderr[-2000:]
    assert "OK" in res.stdout


def test_moving_piston_across_a_slab_face(tmp):
    """The piston's ghosts reach into rank 1's window (face at x = 0.1 m, within 7h of the
    paddle) while it moves: 2 ranks give the 1-rank particles and gauges.

    MO, not the scene's HY: with a renormalised gradient (AN, HY) the splash at the moving
    paddle amplifies round-off by orders of magnitude, and a *serial* run whose particles
    are merely stored in another order already differs by 1e-6 after 200 steps (measured),
    so no decomposition could meet 1e-9 there; MO stays at 1e-15."""
    extra = ("numerics.dx=0.027", "parallel.rebalance_every=0", "numerics.diffusion=MO")
    one = _advance(tmp, "vertical_breakwater", 1, steps=150, extra=extra)
    two = _advance(tmp, "vertical_breakwater", 2, steps=150,
                   extra=extra + ("parallel.cuts=[0.1]",))
    _same(one, two)
    assert two["counts0"][0] < two["counts0"][1]


@pytest.mark.parametrize("form", ["GR", "FE", "HY"])
def test_every_diffusion_term_same_on_two_ranks(tmp, form):
    """The other formulations pass the same 1-vs-2-rank check (200 steps, standing wave;
    for HY the right wall is a structure, so beta varies across the tank)."""
    extra = (f"numerics.diffusion={form}", "solid.2.structure=true")
    one = _advance(tmp, "standing_wave", 1, extra=extra)
    two = _advance(tmp, "standing_wave", 2, extra=extra)
    _same(one, two)
    if form == "HY":
        assert one["beta"].max() == 1.0 and one["beta"].min() == 0.0


def test_wendland_kernel_same_on_two_ranks(tmp):
    """The compact kernel (support 2h, so its own ghost depth, cells, halo, ghost reach and HY
    zones) passes the 1-vs-2-rank check: standing wave, h = 1.7 dx, HY with the right wall a
    structure, 200 steps."""
    extra = ("numerics.kernel=wendland", "numerics.h_over_dx=1.7", "numerics.diffusion=HY",
             "solid.2.structure=true")
    one = _advance(tmp, "standing_wave", 1, extra=extra)
    two = _advance(tmp, "standing_wave", 2, extra=extra)
    _same(one, two)
    assert one["beta"].max() == 1.0 and one["beta"].min() == 0.0


def test_wall_friction_across_a_slab_face_same_on_two_ranks(tmp):
    """The smooth wall's stress (numerics.wall_friction) on the slotted plate cut by a slab
    face: each rank lists the faces near its cells on the shared lattice, so the flow along
    the plate and through the slot gives the 1-rank particles and gauges after 60 steps."""
    extra = ("numerics.wall_friction=smooth",)
    one = _advance(tmp, SLOTTED, 1, steps=60, extra=extra)
    two = _advance(tmp, SLOTTED, 2, steps=60,
                   extra=extra + ("parallel.cuts=[0.515]", "parallel.rebalance_every=0"))
    _same(one, two)
    plain = _advance(tmp, SLOTTED, 1, steps=60)
    assert np.abs(one["u"] - plain["u"]).max() > 1e-6  # the friction acted


def test_dam_break_through_its_impact_same_on_two_ranks(tmp):
    """The dam break at H/20 with numerics.lone_support, its front crossing a slab face
    (x = 1.1 m) as a tip of a few particles, hitting the far wall (about step 420) and running
    up it: 2 ranks give the 1-rank particles and gauges after 700 steps, within round-off
    (measured 4e-14 m and 3e-11 kg/m^3 apart), and set the same particles to rho0, each rank
    counting a particle's fluid support through its halo.  A ghost whose node sees one
    particle takes Shepard's mean or is empty by its weight alone; when the linear branch
    could take it, decided by a condition estimate made of round-off, the runs parted at the
    step the tip reached the face (1e-13 to 4e-3 kg/m^3 in one step; docs/model.md, Solid
    walls, "When the MLS is linear")."""
    extra = ("numerics.dx=0.015", "numerics.lone_support=0.25")
    one = _advance(tmp, "dam_break", 1, steps=700, extra=extra)
    two = _advance(tmp, "dam_break", 2, steps=700,
                   extra=extra + ("parallel.cuts=[1.1]", "parallel.rebalance_every=0"))
    assert one["lone_resets"] > 0 and int(one["lone_resets"]) == int(two["lone_resets"])
    assert one["x"].max() > 1.55  # the front has reached the far wall (x = 1.61 m)
    _same(one, two)


def test_wendland_slotted_plate_across_a_slab_face_same_on_two_ranks(tmp):
    """The thin-solid visibility with the compact kernel (tables reach 2R + dx with R = 2h):
    the slotted plate cut by a slab face gives the 1-rank particles and gauges after 40
    steps (before the rival rule's exact ties they parted at step 16)."""
    extra = ("numerics.kernel=wendland", "numerics.h_over_dx=1.7")
    one = _advance(tmp, SLOTTED, 1, steps=40, extra=extra)
    two = _advance(tmp, SLOTTED, 2, steps=40,
                   extra=extra + ("parallel.cuts=[0.515]", "parallel.rebalance_every=0"))
    _same(one, two)


@pytest.mark.parametrize("ranks, cuts", [(2, "[1.3]"), (3, "[0.8, 1.5]")])
def test_packed_slope_same_on_n_ranks(tmp, ranks, cuts):
    """Still water over a 1:2 slope, its fill completed and packed (docs/model.md, Initial
    state) with slab faces through the slope: the packing's shifts cross faces through the
    halo like any rate, so 1, 2 and 3 ranks start from the same particles (measured 7e-16 m
    apart) and give the same state and gauges after 40 steps, within round-off.

    With Wendland's kernel: the truncated Gaussian jumps by C e^-9 at R = 4 dx, and water at
    rest keeps pairs of its lattice at R to round-off, so which side of R such a pair falls
    is decided by the last bit; from step 25 on, a perturbation of 1e-15 in x (one rank, no
    MPI involved) grows to 1e-6 m by step 30.  Wendland's W and W' vanish at R: the same
    perturbation stays at 5e-15 (docs/validation/walls.md)."""
    from psph import cases
    from psph.scene import to_toml
    scene = tmp / "slope_1_2.toml"
    scene.write_text(to_toml(cases.slope_tank(2.0)))
    kernel = ("numerics.kernel=wendland", "numerics.h_over_dx=2")
    one = _advance(tmp, scene, 1, steps=40, extra=kernel)
    many = _advance(tmp, scene, ranks, steps=40,
                    extra=kernel + (f"parallel.cuts={cuts}", "parallel.rebalance_every=0"))
    assert len(one["x"]) == 1200  # the region's 0.75 m^2 at dx = 0.025 m
    _same(one, many)


def test_fill_packed_everywhere_and_settled_same_on_two_ranks(tmp):
    """``initial.packing = "all"`` and ``initial.settle`` (docs/model.md, Solid walls, item
    7): each particle's jitter is set by its global id, and the packing's shifts and the
    settling's steps cross the slab face through the halo, so 1 and 2 ranks start from the
    same particles and give the same state and gauges after 40 steps, within round-off
    (Wendland's kernel, as for the packed slope above)."""
    from psph.scene import as_raw, load, to_toml
    scene = tmp / "hydrostatic_packed.toml"
    scene.write_text(to_toml(as_raw(load("hydrostatic", ["initial.packing=all",
                                                         "initial.settle=0.05"])[1])))
    kernel = ("numerics.kernel=wendland", "numerics.h_over_dx=2")
    one = _advance(tmp, scene, 1, steps=40, extra=kernel)
    two = _advance(tmp, scene, 2, steps=40,
                   extra=kernel + ("parallel.cuts=[0.45]", "parallel.rebalance_every=0"))
    _same(one, two)
