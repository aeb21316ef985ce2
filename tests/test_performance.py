"""The speed machinery keeps the answer: per-step neighbour lists with a skin, the dry-ghost
skip, the gathered pair loops; and the benchmark and time-to-solution tools run end to end
(docs/performance.md).  No timing is asserted: these machines are shared and noisy."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import psph.rhs as rhs
import psph.simulation as simulation
from psph import sweep
from psph.kernels.neighbours import SKIN
from psph.kernels.rates import fluid_rates
from psph.scene import load

ROOT = Path(__file__).resolve().parents[1]


def _tank(diffusion="AN"):
    """The shipped hydrostatic tank, coarse, with some motion in it."""
    _, scene = load("hydrostatic", [f"numerics.diffusion={diffusion}", "numerics.dx=0.04"])
    sim = simulation.Simulation(scene)
    for _ in range(3):
        sim.step()
    rng = np.random.default_rng(7)
    sim.u = sim.u + 0.05 * rng.standard_normal(len(sim.x))
    sim.w = sim.w + 0.05 * rng.standard_normal(len(sim.x))
    return sim


def _rates(sim, state, base=None):
    s = sim.sources(*state, base=base)
    return np.concatenate(sim.rates(*state, s))


def _moved(sim, shift):
    """The owned state with every particle moved by ``shift`` h along x (a stage's state)."""
    return (sim.x + shift * sim.h, sim.z, sim.u, sim.w, sim.rho)


@pytest.mark.parametrize("shift", [0.0, 0.3 * SKIN])
def test_a_stage_reusing_the_step_lists_gets_the_fresh_rates(shift):
    """Within the skin, the lists built at the step's start give a stage's rates as a fresh
    binning does: the same pairs, summed in the order of the start's cells (round-off)."""
    sim = _tank()
    base = sim.sources(sim.x, sim.z, sim.u, sim.w, sim.rho)
    state = _moved(sim, shift)
    reused = _rates(sim, state, base=base)
    assert sim.list_rebuilds == 0
    fresh = _rates(sim, state)
    scale = np.abs(fresh).max()
    # tolerance 1e-12 of the largest rate: only the summation order can differ
    assert np.max(np.abs(reused - fresh)) <= 1e-12 * scale


def test_a_source_beyond_the_skin_rebuilds_the_lists():
    """A stage whose sources moved more than SKIN h / 2 is binned afresh, and counted."""
    sim = _tank()
    base = sim.sources(sim.x, sim.z, sim.u, sim.w, sim.rho)
    state = _moved(sim, 0.6 * SKIN)
    reused = _rates(sim, state, base=base)
    assert sim.list_rebuilds == 1
    fresh = _rates(sim, state)
    assert np.array_equal(reused, fresh)  # the same binning: bitwise


@pytest.mark.parametrize("diffusion", ["MO", "AN"])
def test_dry_ghosts_left_out_change_nothing(monkeypatch, diffusion):
    """Skipping the MLS of ghosts with no fluid within one cell (two when ghosts carry a
    gradient) leaves the fluid's rates and diffusion term bitwise as with every ghost
    interpolated."""
    sim = _tank(diffusion)
    state = (sim.x, sim.z, sim.u, sim.w, sim.rho)

    def run():
        s = sim.sources(*state)
        return np.concatenate(sim.rates(*state, s)), sim.diffusion_term(sim.x, sim.z, sim.rho, s,
                                                                       1e-4), s

    rates, D, s = run()
    wet = len(s["binning"]["wet_ghosts"])
    assert 0 < wet < len(sim.ghosts["x"])  # the tank's upper walls are dry
    monkeypatch.setattr(rhs, "cells_near_fluid",
                        lambda cells, ncx, ncz, reach: np.ones(ncx * ncz, dtype=np.int8))
    rates_all, D_all, s_all = run()
    assert len(s_all["binning"]["wet_ghosts"]) == len(sim.ghosts["x"])
    assert np.array_equal(rates, rates_all)
    assert np.array_equal(D, D_all)


@pytest.mark.parametrize("kernel", ["gaussian", "wendland"])
def test_the_variant_without_xsph_matches_xsph_zero(kernel):
    """A scene with numerics.xsph = 0 runs the rate kernel compiled without the XSPH sums
    (eps_xsph None); its rates are those of the general kernel given eps_X = 0.0 within
    round-off: the compiler drops the unneeded sums and then schedules the rest differently
    (fastmath reassociation).  With numba 0.68.1 / llvmlite 0.50 that is 3e-14 of each
    rate's largest value with the Gaussian and 5e-14 with Wendland (older versions gave the
    Gaussian to the bit, which this test once asserted).  They differ from a nonzero eps_X
    (so the variant is the one that ran)."""
    _, scene = load("hydrostatic", ["numerics.dx=0.04", "numerics.xsph=0",
                                    f"numerics.kernel={kernel}"])
    sim = simulation.Simulation(scene)
    sim.step()
    rng = np.random.default_rng(3)
    sim.u = sim.u + 0.05 * rng.standard_normal(len(sim.x))
    state = (sim.x, sim.z, sim.u, sim.w, sim.rho)
    s = sim.sources(*state)
    skipped = np.concatenate(sim.rates(*state, s))

    def general(eps):
        nf = len(sim.x)
        drho, ax, az, vx, vz = (np.empty(nf) for _ in range(5))
        b = s["binning"]
        fluid_rates(sim.x, sim.z, sim.u, sim.w, sim.rho, s["fluid_p"], s["cell_of"][:nf],
                    b["nbr_start"], b["nbr"], s["rate_src"], s["vx"], s["vz"], s["group"],
                    s["walls"], sim.kernel, sim.h, sim.c0, sim.rho0, sim.alpha, eps, sim.gx,
                    sim.gz, drho, ax, az, vx, vz, np.empty(0))
        return np.concatenate([vx, vz, ax, az, drho])  # the order of psph.rhs.Rates

    zero = general(0.0)
    worst = [float(np.max(np.abs(a - b)) / np.max(np.abs(b)))
             for a, b in zip(np.split(skipped, 5), np.split(zero, 5))]
    # 1e-12 of each rate's largest value: reassociation of about 50 terms
    assert max(worst) <= 1e-12
    assert not np.array_equal(skipped, general(0.25))


def test_bench_figures_are_consistent(tmp_path):
    """psph bench on a small tank: its phases add up to its step, its neighbour count is the
    Gaussian's at h/dx = 4/3, and nothing outran the skin."""
    out = tmp_path / "bench.json"
    code = subprocess.run([sys.executable, "-m", "psph.cli", "bench", "--sizes", "2500",
                           "--diffusion", "MO", "--steps", "3", "--repeats", "3", "--json",
                           str(out)], cwd=tmp_path, timeout=600).returncode
    assert code == 0
    r = json.loads(out.read_text())["results"][0]
    total = sum(r["phase_ms_per_step"].values())
    # the phases cover the step but for the few Python statements between laps
    assert 0.8 * 1e3 * r["step_s"] <= total <= 1.05 * 1e3 * r["step_s"]
    # pi (3h)^2 / dx^2 = 16 pi = 50 for an unbounded lattice; the tank's walls are ghosts
    assert 40.0 < r["neighbours_per_particle"] < 52.0
    assert r["interactions_per_s"] > 0 and r["list_rebuilds"] == 0


def test_bench_compares_wall_contact_on_and_off(tmp_path):
    """--wall-contact 0,0.3 times the tank with and without the contact force, one row each;
    a value that is not a number is refused in one line."""
    out = tmp_path / "bench.json"
    args = [sys.executable, "-m", "psph.cli", "bench", "--sizes", "2500", "--diffusion", "MO",
            "--steps", "2", "--repeats", "1"]
    code = subprocess.run(args + ["--wall-contact", "0,0.3", "--json", str(out)], cwd=tmp_path,
                          timeout=600).returncode
    assert code == 0
    rows = json.loads(out.read_text())["results"]
    assert [r["wall_contact"] for r in rows] == [0.0, 0.3]
    bad = subprocess.run(args + ["--wall-contact", "x"], cwd=tmp_path, timeout=600,
                         capture_output=True, text=True)
    assert bad.returncode != 0 and "--wall-contact" in bad.stderr.strip().splitlines()[-1]


def test_time_to_solution_short_form(tmp_path):
    """launch/performance.py --short: a bench and one cell per case, tabulated."""
    res = subprocess.run([sys.executable, str(ROOT / "launch" / "performance.py"), "--short",
                          str(tmp_path)], cwd=tmp_path, timeout=900, capture_output=True,
                         text=True)
    assert res.returncode == 0, res.stderr[-2000:]
    text = (tmp_path / "performance.md").read_text()
    assert "## psph bench (short)" in text
    for case in ("dam_break", "standing_wave"):
        assert f"## Time to solution: {case}" in text
        rows = sweep.read_csv(tmp_path / case / "sweep.csv")
        assert rows and all(r["status"] == "completed" for r in rows)
