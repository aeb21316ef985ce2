"""``psph sweep``: a grid of runs over scene keys, their metrics, and the run time each took.

A sweep is the cross product of ``--vary KEY=V1,V2,...`` lists over a base scene (with its
``--set`` overrides).  Each cell is a normal run directory ``cell_NNN/`` under the sweep's
folder, holding ``cell.json`` (its values) beside the run's files; ``sweep.json`` records the
sweep's definition and ``sweep.csv`` one row a cell (values, status, cost, metrics).  A
sweep resumes: a cell whose summary says completed, or failed in the model (not in its
output), is a result and is not rerun, a cell with a checkpoint continues from it, any other
cell starts again (:func:`run_state`).  Metric formulas:
docs/sweeps.md.
"""
import csv
import io
import itertools
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from . import analysis
from . import scene as scenes
from .io.output import write_json_atomic, write_text_atomic
from .scene import SceneError

#: columns of sweep.csv after the varied keys
BASE_COLUMNS = ("cell", "status", "wall_s", "steps", "particles", "particle_steps_per_s",
                "t_end", "mass_drift", "wall_returns", "wall_contacts", "escaped", "lone_resets",
                "failure_cause",
                "failure_t", "failure_x", "failure_z")
METRICS = ("erms", "harmonic", "m0hf", "standing", "band")


#: the particles' displacement (dx) of a realisation (:func:`realisation_settings`)
REALISATION_PERTURBATION = 1e-3


def realisation_settings(k):
    """The ``--set`` overrides of the k-th realisation of a run (k = 0: the run itself).

    Violent flows are chaotic: a small difference in the particles grows to the size of the
    pressure spikes of an impact or a slot's jet (docs/reliability.md, Repeating a run), so
    one run's spike is one draw.  Realisation k moves every fluid particle at the start by up
    to 1e-3 dx, as its id and the seed k dictate (``initial.perturbation``): a change far
    below anything the model resolves, which gives another draw.  As a sweep:
    ``psph sweep SCENE --vary initial.seed=1,2,3 --set initial.perturbation=0.001``.
    """
    if k == 0:
        return []
    return [f"initial.perturbation={REALISATION_PERTURBATION!r}", f"initial.seed={int(k)}"]


def ensemble(metrics, keys):
    """Mean, standard deviation (population), least and largest of each of ``keys`` over
    the runs' metric dicts ``metrics`` (realisations of one run, :func:`realisation_settings`,
    or any runs scored alike); NaN values count as missing.
    Returns ``{key: {"mean", "std", "min", "max", "n"}}``."""
    out = {}
    for key in keys:
        v = np.array([m.get(key, float("nan")) for m in metrics], dtype=float)
        v = v[np.isfinite(v)]
        stats = (float(v.mean()), float(v.std()), float(v.min()), float(v.max())) if len(v) \
            else (float("nan"),) * 4
        out[key] = dict(zip(("mean", "std", "min", "max"), stats)) | {"n": len(v)}
    return out


def _split_values(text):
    """Split ``V1,V2,...`` at the commas outside brackets and quotes."""
    out, depth, quote, cur = [], 0, None, ""
    for ch in text:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append(cur)
            cur = ""
            continue
        cur += ch
    out.append(cur)
    return [v.strip() for v in out]


def parse_vary(specs):
    """``["numerics.delta=0.05,0.1", ...]`` -> ``[("numerics.delta", ["0.05", "0.1"]), ...]``
    (values stay text: they become ``--set`` overrides)."""
    out = []
    for spec in specs:
        if "=" not in spec:
            raise SceneError(f"--vary {spec!r}: expected KEY=V1,V2,...")
        key, text = spec.split("=", 1)
        key = key.strip()
        values = _split_values(text)
        if not key or "." not in key or not all(values):
            raise SceneError(f"--vary {spec!r}: expected section.key=V1,V2,... with no empty value")
        if key in (k for k, _ in out):
            raise SceneError(f"--vary {key}: given twice")
        if len(set(values)) != len(values):
            raise SceneError(f"--vary {key}: repeated value in {values}")
        out.append((key, values))
    if not out:
        raise SceneError("psph sweep: at least one --vary KEY=V1,V2,... is needed")
    return out


def grid(varies):
    """The cells: one dict key -> value text per element of the cross product, the last
    --vary changing fastest."""
    keys = [k for k, _ in varies]
    return [dict(zip(keys, combo)) for combo in itertools.product(*(v for _, v in varies))]


def cell_overrides(base_sets, cell):
    return list(base_sets) + [f"{k}={v}" for k, v in cell.items()]


# ---------------------------------------------------------------------------- metrics
def _window(t, window):
    t0, t1 = window if window else (t[0], t[-1])
    return (t >= t0 - 1e-12) & (t <= t1 + 1e-12)


def _dp_columns(cols, gauges):
    names = [n[:-3] for n in cols if n.endswith(":dp")]
    if gauges:
        missing = [g for g in gauges if g not in names]
        if missing:
            raise SceneError(f"--gauges: no dp column for {missing} (gauges: {', '.join(names)})")
        names = list(gauges)
    return names


def erms_reference(run_dir, ref_dir, gauges=(), window=None, lowpass=0):
    """e_RMS of dp against another run: sqrt of the mean over the gauges and the samples in
    the window of (dp - dp_ref)^2, dp_ref interpolated linearly to the run's sample times
    (Pa).  Only the gauges both runs have and the times both cover count.  ``lowpass = N``
    compares both records low-passed to the wave's first N harmonics
    (:func:`psph.analysis.lowpass_harmonics`, each over its whole record) instead of raw."""
    t, cols = analysis.read_gauges(Path(run_dir) / "gauges.csv")
    tr, ref = analysis.read_gauges(Path(ref_dir) / "gauges.csv")
    names = [n for n in _dp_columns(cols, gauges) if n + ":dp" in ref]
    sel = _window(t, window) & (t >= tr[0]) & (t <= tr[-1])
    if not names or not sel.any():
        return float("nan")
    run = np.array([cols[n + ":dp"] for n in names])
    other = np.array([ref[n + ":dp"] for n in names])
    if lowpass:
        period = _wave_period(run_dir)
        run = analysis.lowpass_harmonics(t, run, period, lowpass)
        other = analysis.lowpass_harmonics(tr, other, period, lowpass)
    err = [a[sel] - np.interp(t[sel], tr, b) for a, b in zip(run, other)]
    return float(np.sqrt(np.mean(np.square(err))))


def dp_rms(run_dir, gauges=(), window=None, lowpass=0):
    """The RMS of a run's own dp over the gauges and the samples in the window (Pa), raw or
    low-passed as in :func:`erms_reference`: the scale an e_RMS against that run is read
    against."""
    t, cols = analysis.read_gauges(Path(run_dir) / "gauges.csv")
    names = _dp_columns(cols, gauges)
    sel = _window(t, window)
    if not names or not sel.any():
        return float("nan")
    dp = np.array([cols[n + ":dp"] for n in names])
    if lowpass:
        dp = analysis.lowpass_harmonics(t, dp, _wave_period(run_dir), lowpass)
    return float(np.sqrt(np.mean(np.square(dp[:, sel]))))


def _wave_period(run_dir):
    scene = json.loads((Path(run_dir) / "summary.json").read_text())["resolved_scene"]
    return scene["wavemaker"]["period"]


def erms_standing_theory(run_dir, gauges=(), window=None):
    """e_RMS of dp at the wall gauges below the SWL against second-order standing-wave theory
    at a reflecting wall (waves.standing_wall_pressure, wall amplitude a = H of the piston's
    target wave), the theory's phase fitted to the run's first harmonic (Pa).  The gauges:
    point gauges and vertical wall rows (analysis.wall_points), at their recorded heights."""
    from .waves import standing_wall_pressure
    run_dir = Path(run_dir)
    scene = json.loads((run_dir / "summary.json").read_text())["resolved_scene"]
    wm = scene["wavemaker"]
    T, H, d = wm["period"], wm["height"], scene["water"]["depth"]
    t, cols = analysis.read_gauges(run_dir / "gauges.csv")
    sel = _window(t, window)
    names = _dp_columns(cols, gauges)
    wanted = {n + ":dp" for n in names}
    pts = [(col[:-3], z_d * d - d)
           for z_d, col in analysis.wall_points(cols, analysis.read_gauge_points(run_dir), scene)
           if col in wanted and z_d * d <= d + 1e-9]
    if not pts or sel.sum() < 4:
        return float("nan")
    w = 2 * math.pi / T
    # phase of the deepest gauge's first harmonic (least squares): dp ~ A cos(w (t - tau))
    n0, _ = min(pts, key=lambda p: p[1])
    _, _, phase = analysis.harmonics(t[sel], cols[n0 + ":dp"][sel], T, n=3)
    tau = phase[0] / w
    err = []
    for n, zr in pts:
        th, _ = standing_wall_pressure(zr, t[sel] - tau, H, T, d, rho=scene["physics"]["rho0"],
                                       g=scene["physics"]["g"])
        err.append(cols[n + ":dp"][sel] - th)
    return float(np.sqrt(np.mean(np.square(err))))


def first_harmonic_error(run_dir, gauges=(), window=None):
    """The first harmonic of dp at the submerged point gauges against second-order
    standing-wave theory at a reflecting wall (waves.standing_wall_pressure, wall amplitude
    a = H of the piston's target wave): p1 of a least-squares harmonic fit over the window
    (analysis.harmonics) over the theory's p1 at the gauge's height, minus 1.  Returns the
    worst gauge's relative error, signed (NaN when no point gauge at or below the SWL has a
    dp column).  The gauges' heights come from the scene, not their names."""
    from .waves import standing_wall_pressure
    run_dir = Path(run_dir)
    scene = json.loads((run_dir / "summary.json").read_text())["resolved_scene"]
    wm = scene["wavemaker"]
    T, H, d = wm["period"], wm["height"], scene["water"]["depth"]
    bed = scene["water"]["bed"]
    t, cols = analysis.read_gauges(run_dir / "gauges.csv")
    sel = _window(t, window)
    worst = float("nan")
    for g in scene["gauge"]:
        name = g["name"]
        if (g["type"] != "point" or (gauges and name not in gauges)
                or name + ":dp" not in cols or g["z"] - bed > d + 1e-9 or sel.sum() < 8):
            continue
        _, amp, _ = analysis.harmonics(t[sel], cols[name + ":dp"][sel], T, n=3)
        _, parts = standing_wall_pressure(g["z"] - bed - d, 0.0, H, T, d,
                                          rho=scene["physics"]["rho0"], g=scene["physics"]["g"])
        err = float(amp[0] / parts["p1"] - 1.0)
        if not abs(worst) >= abs(err):
            worst = err
    return worst


def m0hf_ratio(run_dir, gauges=(), window=None):
    """Eq. 19's m0hf/m0 of dp, the largest over the gauges, with the wavemaker's period
    (or the standing wave's linear one) as the peak period."""
    run_dir = Path(run_dir)
    scene = json.loads((run_dir / "summary.json").read_text())["resolved_scene"]
    t, cols = analysis.read_gauges(run_dir / "gauges.csv")
    sel = _window(t, window)
    if scene["wavemaker"]["type"] != "none" and scene["wavemaker"]["period"] > 0:
        fp = 1.0 / scene["wavemaker"]["period"]
    elif scene["initial"]["type"] == "standing_wave":
        fp = analysis.standing_wave_theory(scene)[2] / (2 * math.pi)
    else:
        return float("nan")
    worst = float("nan")
    for n in _dp_columns(cols, gauges):
        f, S = analysis.power_spectrum(t[sel], cols[n + ":dp"][sel])
        r = analysis.high_frequency_ratio(f, S, fp)
        if np.isfinite(r) and not worst >= r:  # a dry gauge above the SWL has no spectrum
            worst = r
    return worst


def standing_errors(run_dir, window=None):
    """Closed-tank standing wave: the relative errors of the period and of the wall force's
    first-harmonic amplitude against linear theory, and the fitted decay rate gamma over the
    viscous one 2 nu k^2 (nu = alpha h c0 / 8), from a damped-cosine fit to the force on the
    wall gauges more than the wave's amplitude below the SWL, and the amplitude of the force
    up to the SWL projected on it (docs/oracles.md section 3)."""
    run_dir = Path(run_dir)
    summ = json.loads((run_dir / "summary.json").read_text())
    scene = summ["resolved_scene"]
    if scene["initial"]["type"] != "standing_wave":
        return {}
    t, cols = analysis.read_gauges(run_dir / "gauges.csv")
    d, k, omega0 = analysis.standing_wave_theory(scene)
    pts = analysis.wall_points(cols, analysis.read_gauge_points(run_dir), scene)
    if len(pts) < 2:
        return {}
    z = np.array([z_d * d for z_d, _ in pts]) + scene["water"]["bed"]
    dp = np.array([cols[n] for _, n in pts]).T
    sel = _window(t, window) & (t >= 0.5 * 2 * math.pi / omega0)
    # omega and gamma from the points the troughs never uncover: one that reads 0 while dry
    # (docs/model.md, Gauges) bends the force away from a damped cosine; the amplitude below
    # is the force over every point up to the SWL, as before
    z_rel = z - (scene["water"]["bed"] + d)
    wet = analysis.submerged_points(z_rel, scene["initial"]["amplitude"])
    F = analysis.wall_force(z_rel[wet], dp[:, wet])
    if sel.sum() < 8:
        return {}
    fit = analysis.fit_damped_cosine(t[sel], F[sel], omega0)
    amp_F, _, _ = analysis.standing_wave_wall_amplitudes(scene, z, t, dp, fit["omega"],
                                                         fit["gamma"])
    nu = analysis.artificial_viscosity(scene, summ["c0"])
    return {"period_error": float(omega0 / fit["omega"] - 1.0),
            "amplitude_error": float(amp_F - 1.0),
            "decay_ratio": float(fit["gamma"] / (2 * nu * k * k)) if nu > 0 else float("nan")}


def default_window(scene):
    """A wave run's analysis window: its last six periods, the clean standing-wave window
    the wave scenes' t_end is chosen for (as :func:`psph.analysis.wall_analysis`); None
    (the whole record) otherwise."""
    wm = scene["wavemaker"]
    if wm["type"] == "piston":
        t1 = scene["time"]["t_end"]
        return (max(t1 - 6 * wm["period"], 0.0), t1)
    return None


def band_metrics(run_dir, window=None):
    """Dam break against Lobovsky et al. (2014): for each sensor gauge with an experimental
    band (``sensor2..4``), the fraction of the experiment's samples in t* = t sqrt(g/H) in
    [2, 7] (or ``window`` in t*) inside the 2.5-97.5 % band, and the RMS of p* against the
    median; ``band`` is the mean fraction over the sensors, ``band_rms`` the mean RMS."""
    run_dir = Path(run_dir)
    scene = json.loads((run_dir / "summary.json").read_text())["resolved_scene"]
    t, cols = analysis.read_gauges(run_dir / "gauges.csv")
    phys = scene["physics"]
    H = scene["water"]["depth"]
    out = {}
    for name in analysis.LOBOVSKY_SENSORS:
        if name + ":p" in cols:
            out[name] = analysis.band_fraction(t, cols[name + ":p"], phys["rho0"], phys["g"], H,
                                               name, window or (2.0, 7.0))
    if not out:
        return {"band": float("nan"), "band_rms": float("nan")}
    return {"band": float(np.mean([v[0] for v in out.values()])),
            "band_rms": float(np.mean([v[1] for v in out.values()]))}


def cell_metrics(run_dir, metrics, reference=None, gauges=(), window=None, lowpass=0):
    """The requested metrics of one finished cell (NaN where a metric does not apply);
    ``lowpass``: erms against a reference on records low-passed to that many harmonics."""
    out = {}
    run_dir = Path(run_dir)
    ok = (run_dir / "gauges.csv").exists() and (run_dir / "summary.json").exists()
    if ok:
        # a run that stopped on an unexpected error has a summary without the scene: the
        # cell is a failed result, with no metric
        scene = json.loads((run_dir / "summary.json").read_text()).get("resolved_scene")
        ok = scene is not None
        if ok and window is None:
            window = default_window(scene)
    for m in metrics:
        if m == "erms":
            if not ok:
                out["erms"] = float("nan")
            elif reference:
                out["erms"] = erms_reference(run_dir, reference, gauges, window, lowpass)
            else:
                out["erms"] = erms_standing_theory(run_dir, gauges, window)
        elif m == "harmonic":
            out["p1_error"] = (first_harmonic_error(run_dir, gauges, window) if ok
                               else float("nan"))
        elif m == "m0hf":
            out["m0hf"] = m0hf_ratio(run_dir, gauges, window) if ok else float("nan")
        elif m == "band":
            out |= (band_metrics(run_dir) if ok and (run_dir / "gauges.csv").stat().st_size
                    else {"band": float("nan"), "band_rms": float("nan")})
        elif m == "standing":
            res = standing_errors(run_dir, window) if ok else {}
            for key in ("period_error", "amplitude_error", "decay_ratio"):
                out[key] = res.get(key, float("nan"))
    return out


def default_metrics(scene, reference):
    """erms when there is something to compare with; m0hf for wave scenes; standing for the
    closed-tank standing wave."""
    out = []
    if reference or scene["wavemaker"]["type"] == "piston":
        out.append("erms")
    if scene["wavemaker"]["type"] == "piston" or scene["initial"]["type"] == "standing_wave":
        out.append("m0hf")
    if scene["initial"]["type"] == "standing_wave":
        out.append("standing")
    if any(g["name"] in analysis.LOBOVSKY_SENSORS for g in scene["gauge"]):
        out.append("band")
    return out


# ---------------------------------------------------------------------------- running
def run_state(run_dir):
    """What a run directory holds: 'done' (a run that completed, or that the model stopped:
    a failure of the physics is a result and the same on a rerun), 'resume' (a checkpoint
    to continue from: a run interrupted, or one whose output failed) or 'fresh'.  The
    sweeps' and the validation scripts' rule for what to rerun."""
    run_dir = Path(run_dir)
    summ_path = run_dir / "summary.json"
    summ = {}
    if summ_path.exists():
        try:
            summ = json.loads(summ_path.read_text())
        except (OSError, ValueError):
            summ = {}
    status = summ.get("status", "")
    output_failed = (summ.get("failure") or {}).get("cause") == "output"
    if status == "completed" or (status.startswith("failed") and not output_failed):
        return "done"
    if (run_dir / "checkpoint.h5").exists():
        return "resume"
    return "fresh"


def _run_cell(scene_name, sets, cell_dir, state, comm):
    """Run one cell in this process on the sweep's ranks; returns the exit status."""
    from .runner import run_scene
    restart = str(cell_dir) if state == "resume" else None
    try:
        return run_scene(scene_name, out=str(cell_dir), overrides=sets, restart=restart, comm=comm)
    except RuntimeError as exc:  # a refused restart or an output error: the cell failed
        if comm.Get_rank() == 0:
            print(f"psph sweep: {cell_dir.name}: {exc}", file=sys.stderr, flush=True)
        return 1


def _spawn_cell(scene_name, sets, cell_dir, state, threads):
    cmd = [sys.executable, "-m", "psph.cli", "run", scene_name, "--out", str(cell_dir)]
    if state == "resume":
        cmd += ["--restart", str(cell_dir)]
    for s in sets:
        cmd += ["--set", s]
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    log = open(cell_dir / "run.log", "a")
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env), log


def summary_row(cell_dir, index, cell):
    row = {"cell": index} | dict(cell)
    summ = {}
    path = cell_dir / "summary.json"
    if path.exists():
        try:
            summ = json.loads(path.read_text())
        except (OSError, ValueError):
            summ = {}
    row["status"] = summ.get("status", "not run")
    for key in ("wall_s", "steps", "particles", "particle_steps_per_s", "t_end", "mass_drift",
                "wall_returns", "wall_contacts", "escaped", "lone_resets"):
        row[key] = summ.get(key, float("nan"))
    fail = summ.get("failure") or {}
    row["failure_cause"] = fail.get("cause", "")
    for key in ("t", "x", "z"):
        row[f"failure_{key}"] = fail.get(key, float("nan"))
    return row


def run_sweep(scene_name, varies, out, sets=(), metrics=None, reference=None, gauges=(),
              window=None, jobs=1, comm=None, lowpass=0):
    """Run (or resume) a sweep; returns the rows of sweep.csv.  Collective over ``comm``
    when ``jobs == 1`` (every cell runs on all its ranks); ``jobs > 1`` runs that many cells
    at once as one-rank subprocesses (a one-rank sweep only)."""
    from .parallel.reducer import world
    comm = comm if comm is not None else world()
    rank = comm.Get_rank()
    out = Path(out)
    cells = grid(varies)
    # every cell's scene must be valid before anything runs: a bad value is the sweep's error
    scenes_of = []
    for cell in cells:
        _, sc = scenes.load(scene_name, cell_overrides(sets, cell))
        scenes_of.append(sc)
    if metrics is None:
        metrics = default_metrics(scenes_of[0], reference)
    bad = [m for m in metrics if m not in METRICS]
    if bad:
        raise SceneError(f"--metric {bad[0]!r}: allowed metrics are {', '.join(METRICS)}")
    if reference is not None and not (Path(reference) / "gauges.csv").exists():
        raise SceneError(f"--reference {reference}: no gauges.csv there")
    if lowpass and not (reference and "erms" in metrics):
        raise SceneError(f"--lowpass {lowpass}: it filters erms against a --reference; "
                         f"give both")
    if lowpass and (not isinstance(lowpass, int) or lowpass < 1 or
                    scenes_of[0]["wavemaker"]["type"] != "piston"):
        raise SceneError(f"--lowpass {lowpass!r}: expected a whole number of harmonics >= 1 "
                         f"of a piston scene's wave period")
    if jobs > 1 and comm.Get_size() > 1:
        raise SceneError("--jobs > 1 runs one-rank cells side by side; start the sweep on one rank")
    definition = {"scene": scene_name, "vary": [[k, v] for k, v in varies], "set": list(sets),
                  "metrics": list(metrics), "reference": str(reference) if reference else None,
                  "gauges": list(gauges), "window": list(window) if window else None,
                  "lowpass": lowpass}
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        old = out / "sweep.json"
        if old.exists():
            before = json.loads(old.read_text())
            if before["scene"] != scene_name or before["vary"] != definition["vary"] or \
                    before["set"] != definition["set"]:
                raise SceneError(f"{out}: holds another sweep ({before['scene']}, --vary "
                                 f"{before['vary']}, --set {before['set']}); use another --out")
        write_json_atomic(old, definition)
    comm.Barrier()
    todo = []
    for i, cell in enumerate(cells):
        cell_dir = out / f"cell_{i:03d}"
        state = run_state(cell_dir)
        if rank == 0:
            cell_dir.mkdir(exist_ok=True)
            write_json_atomic(cell_dir / "cell.json", {"index": i, "values": cell,
                                                        "set": cell_overrides(sets, cell)})
        if state == "done":
            if rank == 0:
                print(f"psph sweep: {cell_dir.name} {cell}: done, kept", flush=True)
            continue
        todo.append((i, cell, cell_dir, state))
    comm.Barrier()
    if jobs <= 1:
        for i, cell, cell_dir, state in todo:
            if rank == 0:
                print(f"psph sweep: {cell_dir.name} {cell}: {state}", flush=True)
            _run_cell(scene_name, cell_overrides(sets, cell), cell_dir, state, comm)
    else:
        threads = max(1, (os.cpu_count() or 1) // jobs)
        running = []
        queue = list(todo)
        while queue or running:
            while queue and len(running) < jobs:
                i, cell, cell_dir, state = queue.pop(0)
                print(f"psph sweep: {cell_dir.name} {cell}: {state} (subprocess)", flush=True)
                running.append(_spawn_cell(scene_name, cell_overrides(sets, cell), cell_dir,
                                           state, threads))
            proc, log = running.pop(0)
            proc.wait()
            log.close()
    rows = None
    if rank == 0:
        rows = []
        for i, cell in enumerate(cells):
            cell_dir = out / f"cell_{i:03d}"
            row = summary_row(cell_dir, i, cell)
            row |= cell_metrics(cell_dir, metrics, reference, gauges, window, lowpass)
            rows.append(row)
        write_csv(out / "sweep.csv", rows)
        try:
            from .plots import sweep_figure
            sweep_figure(rows, [k for k, _ in varies], metrics, out / "sweep.png")
        except ImportError:
            pass
    return comm.bcast(rows, root=0)


def write_csv(path, rows):
    """sweep.csv, atomically (:func:`psph.io.output.write_text_atomic`)."""
    keys = list(rows[0])
    for r in rows[1:]:
        keys += [k for k in r if k not in keys]
    text = io.StringIO(newline="")
    w = csv.DictWriter(text, fieldnames=keys)
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k, "") for k in keys})
    write_text_atomic(path, text.getvalue())


def read_csv(path):
    """sweep.csv as a list of dicts, numbers as floats where they parse."""
    out = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            row = {}
            for k, v in r.items():
                try:
                    row[k] = float(v)
                except (TypeError, ValueError):
                    row[k] = v
            out.append(row)
    return out


def pareto_front(cost, error):
    """Indices of the points no other point beats on both cost and error (lower is better),
    sorted by cost; NaN points are left out."""
    pts = [(c, e, i) for i, (c, e) in enumerate(zip(cost, error))
           if np.isfinite(c) and np.isfinite(e)]
    pts.sort()
    front, best = [], float("inf")
    for c, e, i in pts:
        if e < best:
            front.append(i)
            best = e
    return front
