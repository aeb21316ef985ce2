"""``psph sweep``: the grid, the metrics' formulas on synthetic records, resume after kill -9."""
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from psph import analysis, sweep, waves
from psph import scene as S
from psph.io.output import write_gauge_points
from psph.scene import SceneError

PSPH = [sys.executable, "-m", "psph.cli"]


def test_vary_lists_split_outside_brackets_and_make_the_cross_product():
    v = sweep.parse_vary(["numerics.diffusion=MO,AN", "fluid.0.x=[0, 1],[0, 2]"])
    assert v == [("numerics.diffusion", ["MO", "AN"]), ("fluid.0.x", ["[0, 1]", "[0, 2]"])]
    cells = sweep.grid(v)
    assert len(cells) == 4 and cells[1] == {"numerics.diffusion": "MO", "fluid.0.x": "[0, 2]"}
    for bad in (["numerics.delta"], ["numerics.delta=0.1,,0.2"], ["delta=1,2"],
                ["numerics.delta=0.1,0.1"], ["numerics.delta=1", "numerics.delta=2"], []):
        with pytest.raises(SceneError):
            sweep.parse_vary(bad)


def test_pareto_front_keeps_the_undominated_points():
    cost = [1.0, 2.0, 3.0, 4.0, np.nan, 2.5]
    err = [5.0, 3.0, 4.0, 1.0, 0.1, 2.0]
    assert sweep.pareto_front(cost, err) == [0, 1, 5, 3]


def _write_run(folder, scene, t, columns, points=None):
    """A run directory with ``columns`` as gauges.csv; ``points`` {name: (gauge, x, z)} as
    gauge_points.csv (without it the analysis rebuilds the scene's own gauges)."""
    folder.mkdir(parents=True, exist_ok=True)
    if points is not None:
        write_gauge_points(folder / "gauge_points.csv",
                           [{"name": n, "gauge": g, "type": "wall", "x": x, "z": z}
                            for n, (g, x, z) in points.items()])
    (folder / "summary.json").write_text(json.dumps({
        "resolved_scene": scene, "status": "completed", "c0": 10 * math.sqrt(9.81 * 0.5),
        "wall_s": 1.0}))
    names = list(columns)
    rows = [",".join(["t"] + names)]
    for i, ti in enumerate(t):
        rows.append(",".join([repr(float(ti))] + [repr(float(columns[n][i])) for n in names]))
    (folder / "gauges.csv").write_text("\n".join(rows) + "\n")


def test_standing_wave_metrics_are_zero_on_linear_theory(tmp_path):
    """A record made of linear theory itself (every wall gauge rho g a cosh k(z+d)/cosh kd
    cos wt) gives period and amplitude errors of zero to the fit's precision.  The points'
    names carry no height: the analysis reads the heights from gauge_points.csv, and the
    same record listed at half the heights is measured against the theory there."""
    _, sc = S.load("standing_wave")
    d, k, w = analysis.standing_wave_theory(sc)
    a, rho, g = sc["initial"]["amplitude"], sc["physics"]["rho0"], sc["physics"]["g"]
    t = np.arange(0.0, 3.6, 0.005)
    cols, points = {}, {}
    for i, zd in enumerate(np.linspace(0.0, 1.0, 11)):
        z = zd * d
        cols[f"wall:left:n{i}:dp"] = (rho * g * a * np.cosh(k * z) / math.cosh(k * d)
                                      * np.cos(w * t))
        points[f"wall:left:n{i}"] = ("wall:left", 0.0, sc["water"]["bed"] + z)
    _write_run(tmp_path / "run", sc, t, cols, points)
    res = sweep.standing_errors(tmp_path / "run")
    assert abs(res["period_error"]) < 1e-6
    assert abs(res["amplitude_error"]) < 2e-3  # the trapezoid force over 11 points
    bed = sc["water"]["bed"]
    squeezed = {n: (gauge, x, bed + 0.5 * (z - bed)) for n, (gauge, x, z) in points.items()}
    _write_run(tmp_path / "squeezed", sc, t, cols, squeezed)
    # each point then reads theory from twice its listed height: 33 % high
    assert sweep.standing_errors(tmp_path / "squeezed")["amplitude_error"] > 0.2


def test_erms_against_a_reference_and_against_theory(tmp_path):
    """e_RMS = sqrt(mean (dp - dp_ref)^2): a constant offset of 3 Pa at one of two gauges
    gives 3/sqrt(2); a wave record equal to second-order theory, shifted in time, gives 0."""
    _, sc = S.load("vertical_breakwater_small")
    t = np.arange(0.0, 4.0, 0.01)
    base = {"a:dp": np.sin(t), "b:dp": np.cos(t)}
    _write_run(tmp_path / "ref", sc, t, base)
    _write_run(tmp_path / "run", sc, t, {"a:dp": np.sin(t) + 3.0, "b:dp": np.cos(t)})
    assert sweep.erms_reference(tmp_path / "run", tmp_path / "ref") == pytest.approx(
        3 / math.sqrt(2), rel=1e-12)
    wm, d = sc["wavemaker"], sc["water"]["depth"]
    cols, points = {}, {}
    for i, zd in enumerate((0.5, 0.79, 0.93)):
        th, _ = waves.standing_wall_pressure(zd * d - d, t - 0.123, wm["height"], wm["period"], d)
        cols[f"wall:n{i}:dp"] = th
        points[f"wall:n{i}"] = ("wall", 2.0, sc["water"]["bed"] + zd * d)
    _write_run(tmp_path / "theory", sc, t, cols, points)
    peak = max(np.abs(c).max() for c in cols.values())
    assert sweep.erms_standing_theory(tmp_path / "theory", window=(1.0, 4.0)) < 1e-3 * peak


def test_erms_lowpass_compares_the_wave_harmonics_only(tmp_path):
    """With --lowpass 4 a record that is the reference plus noise at 12 f_p (past the
    filter's stop at 6 f_p) scores the noise-free difference, 0 here, away from the record's
    ends; raw, it scores the noise's RMS.  A wave harmonic inside the pass band counts."""
    _, sc = S.load("vertical_breakwater_small")
    T = sc["wavemaker"]["period"]
    t = np.arange(0.0, 8 * T, 0.01)
    wave = 300.0 * np.sin(2 * np.pi * t / T) + 40.0 * np.sin(4 * np.pi * t / T)
    noise = 200.0 * np.sin(2 * np.pi * 12 * t / T + 0.3)
    _write_run(tmp_path / "ref", sc, t, {"a:dp": wave})
    _write_run(tmp_path / "noisy", sc, t, {"a:dp": wave + noise})
    _write_run(tmp_path / "third", sc, t, {"a:dp": wave + 50.0 * np.sin(6 * np.pi * t / T)})
    window = (2 * T, 6 * T)
    raw = sweep.erms_reference(tmp_path / "noisy", tmp_path / "ref", window=window)
    assert raw == pytest.approx(200.0 / math.sqrt(2), rel=0.02)
    assert sweep.erms_reference(tmp_path / "noisy", tmp_path / "ref", window=window,
                                lowpass=4) < 1e-3 * raw
    assert sweep.erms_reference(tmp_path / "third", tmp_path / "ref", window=window,
                                lowpass=4) == pytest.approx(50.0 / math.sqrt(2), rel=2e-3)
    assert sweep.dp_rms(tmp_path / "noisy", window=window, lowpass=4) == pytest.approx(
        math.sqrt((300.0 ** 2 + 40.0 ** 2) / 2), rel=3e-3)  # the window is 4 periods + 1 sample
    # refused where it cannot apply: no reference to compare with
    with pytest.raises(SceneError, match="--lowpass"):
        sweep.run_sweep("vertical_breakwater_small", sweep.parse_vary(["numerics.delta=0.1"]),
                        tmp_path / "sw", metrics=["erms"], lowpass=4)


def test_first_harmonic_error_reads_the_gauges_heights_from_the_scene(tmp_path):
    """A record of second-order theory at each point gauge's height gives p1 errors of zero;
    scaled by 0.9 at one gauge and 1.04 at the other it gives the worse, -0.1, signed; a
    gauge above the SWL and one left out by --gauges do not count."""
    _, sc = S.load("vertical_breakwater_small")
    wm, d = sc["wavemaker"], sc["water"]["depth"]
    t = np.arange(0.0, 4.0, 0.01)
    points = {g["name"]: g["z"] for g in sc["gauge"] if g["type"] == "point"}
    assert len([z for z in points.values() if z <= d]) == 2

    def record(scale):
        cols = {}
        for name, z in points.items():
            th, _ = waves.standing_wall_pressure(z - d, t - 0.05, wm["height"], wm["period"], d)
            cols[name + ":dp"] = scale.get(name, 1.0) * th
        return cols

    _write_run(tmp_path / "exact", sc, t, record({}))
    assert abs(sweep.first_harmonic_error(tmp_path / "exact", window=(0.8, 4.0))) < 1e-9
    # the gauge above the SWL is off by half: it must not count
    _write_run(tmp_path / "scaled", sc, t, record({"wall:front:z0.79": 0.9,
                                                   "wall:front:z0.93": 1.04,
                                                   "wall:front:z1.07": 0.5}))
    assert sweep.first_harmonic_error(tmp_path / "scaled", window=(0.8, 4.0)) == pytest.approx(
        -0.1, abs=1e-9)
    assert sweep.first_harmonic_error(tmp_path / "scaled", gauges=["wall:front:z0.93"],
                                      window=(0.8, 4.0)) == pytest.approx(0.04, abs=1e-9)
    row = sweep.cell_metrics(tmp_path / "scaled", ["harmonic"], window=(0.8, 4.0))
    assert row["p1_error"] == pytest.approx(-0.1, abs=1e-9)


def test_a_failed_cell_is_neither_plotted_nor_on_the_pareto_front(tmp_path, monkeypatch):
    """A failed cell's metrics come from its record up to the failure: the figure leaves
    them out, so a cheap blown-up cell cannot head the front."""
    from psph import plots
    rows = [{"cell": 0, "status": "completed", "wall_s": 10.0, "erms": 5.0},
            {"cell": 1, "status": "failed: non-positive density", "wall_s": 2.0, "erms": 900.0},
            {"cell": 2, "status": "completed", "wall_s": 20.0, "erms": 3.0}]
    vals = plots._completed_values(rows, "erms")
    assert vals[0] == 5.0 and math.isnan(vals[1]) and vals[2] == 3.0
    fronts = []
    real = sweep.pareto_front

    def spy(cost, err):
        fronts.append(real(cost, err))
        return fronts[-1]

    monkeypatch.setattr(sweep, "pareto_front", spy)
    for r, v in zip(rows, ("0.1", "0.2", "0.3")):
        r["numerics.delta"] = v
    assert plots.sweep_figure(rows, ["numerics.delta"], ["erms"], tmp_path / "s.png")
    assert fronts == [[0, 2]]  # with the failed cell it would be [1, ...]


def test_sweep_runs_cells_records_failures_and_resumes_after_kill_9(tmp_path):
    """Three cells of the small standing wave; the sweep is killed (-9) while the second
    runs, after its first checkpoint.  Run again, it keeps the first cell as it was,
    continues the second from its checkpoint, runs the third, and sweep.csv has all three
    with their metrics."""
    out = tmp_path / "sw"
    args = ["sweep", "standing_wave", "--vary", "numerics.cfl=0.6,0.8,1.0", "--out", str(out),
            "--set", "numerics.dx=0.025", "--set", "time.t_end=1.2",
            "--set", "output.checkpoint_wall_s=0.2", "--set", "output.progress_s=0"]
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    proc = subprocess.Popen(PSPH + args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=env, start_new_session=True)
    deadline = time.time() + 300
    second = out / "cell_001"
    while not (second / "checkpoint.h5").exists() and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    assert proc.poll() is None, "the sweep finished before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    first = (out / "cell_000" / "summary.json").read_bytes()
    assert json.loads(first)["status"] == "completed"
    assert json.loads((second / "summary.json").read_text())["status"] == "running"
    r = subprocess.run(PSPH + args, capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr
    assert "cell_000 {'numerics.cfl': '0.6'}: done, kept" in r.stdout
    assert "cell_001 {'numerics.cfl': '0.8'}: resume" in r.stdout
    assert "(restart at t =" in r.stdout
    assert (out / "cell_000" / "summary.json").read_bytes() == first
    rows = sweep.read_csv(out / "sweep.csv")
    assert [r["numerics.cfl"] for r in rows] == [0.6, 0.8, 1.0]
    assert all(r["status"] == "completed" for r in rows)
    assert all(np.isfinite(r["period_error"]) and abs(r["period_error"]) < 0.05 for r in rows)
    assert (out / "sweep.png").exists()
    # the same folder with another grid is refused, not mixed
    r = subprocess.run(PSPH + args[:3] + ["numerics.cfl=0.5"] + args[4:], capture_output=True,
                       text=True, timeout=120, env=env)
    assert r.returncode == 1 and "holds another sweep" in r.stderr


def test_a_cell_that_blows_up_is_a_result(tmp_path, capsys):
    """A cell that fails is a row with its failure's cause, time and place; the sweep
    itself succeeds.  The cell is tests/scenes/spill.toml, which fails for certain (its
    water runs out of the flume's box at t = 0.5-0.6 s)."""
    from psph import cli
    out = tmp_path / "blow"
    spill = Path(__file__).parent / "scenes" / "spill.toml"
    code = cli.main(["sweep", str(spill), "--vary", "physics.c0=1.0", "--out", str(out),
                     "--set", "output.particles=false"])
    assert code == 0
    row = sweep.read_csv(out / "sweep.csv")[0]
    assert row["status"].startswith("failed") and row["failure_cause"] == "particle escaped the flume"
    assert np.isfinite(row["failure_t"]) and np.isfinite(row["failure_x"])


def test_lowpass_outside_a_wave_scene_is_refused_in_one_line(tmp_path, capsys):
    """psph sweep --lowpass on a scene without a wave period: one line naming the option and
    what it needs; nothing is run or written."""
    from psph import cli
    ref = tmp_path / "ref"
    _, sc = S.load("vertical_breakwater_small")
    _write_run(ref, sc, np.arange(0.0, 1.0, 0.01), {"a:dp": np.zeros(100)})
    code = cli.main(["sweep", "hydrostatic", "--vary", "numerics.delta=0.1", "--lowpass", "4",
                     "--reference", str(ref), "--out", str(tmp_path / "sw")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1 and "--lowpass 4" in err[0] and "piston" in err[0]
    assert not (tmp_path / "sw").exists()


def test_band_fraction_on_the_experiments_own_median_and_off_it():
    """The median curve of a sensor lies inside its own band everywhere (fraction 1, RMS 0);
    the median plus one full scale lies inside nowhere it is narrower than that."""
    ts, lo, med, hi = analysis.lobovsky_band("sensor2")
    H, g = 0.3, 9.81
    t = ts / math.sqrt(g / H)
    p = med * 1000.0 * g * H
    frac, rms = analysis.band_fraction(t, p, 1000.0, g, H, "sensor2")
    assert frac == 1.0 and rms < 1e-12
    frac, rms = analysis.band_fraction(t, p + 1000.0 * g * H, 1000.0, g, H, "sensor2")
    sel = (ts >= 2) & (ts <= 7)
    assert frac == pytest.approx(np.mean((hi - med)[sel] >= 1.0), abs=1e-12)
    assert rms == pytest.approx(1.0, rel=1e-9)


def test_long_run_measures_on_known_inputs():
    """lattice_disorder is 0 on a square lattice and grows with jitter; period_drift finds
    the period of a damped cosine in every window (up-crossings of the low-passed record);
    mechanical_energy
    sums m|u|^2/2, m g z."""
    xs, zs = np.meshgrid(np.arange(10) * 0.1, np.arange(8) * 0.1)
    x, z = xs.ravel(), zs.ravel()
    assert analysis.lattice_disorder(x, z, 0.1) < 1e-12
    rng = np.random.default_rng(1)
    assert analysis.lattice_disorder(x + rng.normal(0, 0.01, x.size), z, 0.1) > 0.02
    t = np.arange(0.0, 60.0, 0.01)
    y = np.exp(-0.01 * t) * np.cos(2.0 * t + 0.3)
    centres, periods = analysis.period_drift(t, y, 2.1, periods_per_window=5)
    # 1e-4 inside the record; 2e-3 in the last window, where the FFT low-pass meets the end
    assert len(periods) >= 3 and np.allclose(periods[:-1], math.pi, rtol=1e-3)
    assert abs(periods[-1] / math.pi - 1) < 2e-3
    ek, ep = analysis.mechanical_energy(np.zeros(2), np.array([1.0, 2.0]), np.array([1.0, 0.0]),
                                        np.array([0.0, 2.0]), np.array([2.0, 1.0]), 9.81)
    assert ek == pytest.approx(0.5 * 2 * 1 + 0.5 * 1 * 4) and ep == pytest.approx(9.81 * 4)


def test_jobs_run_cells_side_by_side_as_subprocesses(tmp_path):
    """--jobs 2: two one-rank `psph run` subprocesses at a time, each logging to its cell."""
    out = tmp_path / "jobs"
    r = subprocess.run(PSPH + ["sweep", "hydrostatic", "--vary", "numerics.diffusion=MO,AN,GR",
                               "--jobs", "2", "--out", str(out), "--set", "numerics.dx=0.05",
                               "--set", "time.t_end=0.02"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rows = sweep.read_csv(out / "sweep.csv")
    assert [row["numerics.diffusion"] for row in rows] == ["MO", "AN", "GR"]
    assert all(row["status"] == "completed" for row in rows)
    assert all((out / f"cell_{i:03d}" / "run.log").exists() for i in range(3))


def test_a_realisation_moves_the_particles_by_a_seed_of_its_own():
    from psph.scene import load
    from psph.sweep import realisation_settings
    assert realisation_settings(0) == []
    one, two = realisation_settings(1), realisation_settings(2)
    assert one != two and one[0] == two[0] == "initial.perturbation=0.001"
    ini = load("dam_break", two)[1]["initial"]
    assert ini["seed"] == 2 and ini["perturbation"] == 1e-3


def test_an_ensemble_summarises_each_metric_over_its_runs():
    runs = [{"mean_band": 0.2, "wall_returns": 3}, {"mean_band": 0.4, "wall_returns": 0},
            {"mean_band": float("nan"), "wall_returns": 1}]
    e = sweep.ensemble(runs, ["mean_band", "wall_returns", "absent"])
    assert e["mean_band"] == pytest.approx({"mean": 0.3, "std": 0.1, "min": 0.2, "max": 0.4,
                                            "n": 2})
    assert e["wall_returns"]["max"] == 3 and e["wall_returns"]["n"] == 3
    assert e["absent"]["n"] == 0 and math.isnan(e["absent"]["mean"])



def test_run_state_keeps_what_the_model_decided_and_reruns_what_the_disk_did(tmp_path):
    """A run that completed or that the model stopped is a result ('done'); one whose output
    failed, or that was interrupted, continues from its checkpoint when it has one, else
    starts again; an unreadable summary counts as none."""
    def make(name, summary=None, checkpoint=False, text=None):
        d = tmp_path / name
        d.mkdir()
        if summary is not None:
            (d / "summary.json").write_text(json.dumps(summary))
        if text is not None:
            (d / "summary.json").write_text(text)
        if checkpoint:
            (d / "checkpoint.h5").write_bytes(b"")
        return d

    physics = {"status": "failed: non-positive density", "failure": {"cause": "density"}}
    disk = {"status": "failed: disk full", "failure": {"cause": "output"}}
    assert sweep.run_state(make("a", {"status": "completed"})) == "done"
    assert sweep.run_state(make("b", physics, checkpoint=True)) == "done"
    assert sweep.run_state(make("c", disk, checkpoint=True)) == "resume"
    assert sweep.run_state(make("d", disk)) == "fresh"
    assert sweep.run_state(make("e", {"status": "interrupted: SIGTERM"}, checkpoint=True)) == "resume"
    assert sweep.run_state(make("f", {"status": "running"})) == "fresh"
    assert sweep.run_state(make("g", text="{not json")) == "fresh"
    assert sweep.run_state(tmp_path / "missing") == "fresh"
