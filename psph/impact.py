"""Dam-break impact metrics against Lobovsky et al. (2014) (docs/validation/impact.md).

The experiment's downstream-wall sensors 2-4 (z = 15, 30, 80 mm) are given as the 2.5 %,
50 % and 97.5 % percentiles of p* = p / (rho g H) over about 100 repetitions, against
t* = t sqrt(g/H) (psph/data/lobovsky2014).  A run's gauges of the same names are scored on:

- ``band``, ``rms``: the fraction of the experiment's samples in t* in [2, 7] at which the
  run lies inside the band, and the RMS of p* - median there
  (:func:`psph.analysis.band_fraction`);
- ``peak``, ``t_peak``: the run's largest p* in t* in :data:`PEAK_WINDOW` (the first
  impact) and when, beside ``exp_peak`` (the median's largest there) and ``exp_peak_hi``
  (the 97.5 % curve's largest);
- ``after_max``: the largest |p*| in the :data:`AFTER_IMPACT_S` seconds after the impact
  reached the sensor (the first p* above :data:`ARRIVAL`), against ``exp_after_hi``, the
  97.5 % curve's largest over the same interval after the median's own arrival;
- ``ring``: the RMS over t* in :data:`RING_WINDOW` of p* minus its low-passed self (cut at
  :data:`RING_CUT` in t* units, i.e. content faster than 0.1 of the time scale sqrt(H/g)):
  the acoustic ringing, which the experiment's median does not have (its ``exp_ring`` is
  reported, computed the same way);
- ``plateau``: the mean p* over t* in :data:`PLATEAU_WINDOW` (the quasi-steady pile against
  the wall between the impact and the second peak), beside the median's ``exp_plateau``.

Both sides are compared at the experiment's published sampling (dt* = 1.4e-3); the run's
series is its gauge samples as written (``output.gauge_dt``), unfiltered but for ``ring``.
The front (:func:`front_position`) is the largest x of the fluid in the snapshots, from the
column's face, over H, against the experiment's ``front_position.csv`` until it reaches the
wall.  The run-up (:func:`runup`) is the height the water reaches on that wall: the highest
particle beside it and the sheet's (its tenth highest), over the snapshots.
"""
import importlib.resources
import json
import math
from pathlib import Path

import numpy as np

from . import analysis

#: t* window of the first impact peak
PEAK_WINDOW = (2.0, 3.2)
#: p* above which the impact has reached a sensor
ARRIVAL = 0.1
#: seconds after the arrival over which the largest |p| is compared with the 97.5 % curve
AFTER_IMPACT_S = 0.1
#: t* window of the acoustic ringing after the impact
RING_WINDOW = (2.5, 4.0)
#: low-pass cut of the ringing measure, as a frequency in units of sqrt(g/H)
RING_CUT = 10.0
#: t* window of the quasi-steady pile before the second peak
PLATEAU_WINDOW = (3.5, 5.5)


def _uniform(t, y, dt):
    """``y(t)`` resampled on a uniform grid of step ``dt`` (linear interpolation)."""
    tu = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    return tu, np.interp(tu, t, y)


def _arrival(ts, ps, level=ARRIVAL):
    """First t* with p* above ``level`` (NaN when never)."""
    above = np.nonzero(ps > level)[0]
    return float(ts[above[0]]) if len(above) else float("nan")


def _ring(ts, ps, window=RING_WINDOW, cut=RING_CUT):
    """RMS over ``window`` of p* minus its low-passed self (cut in units of sqrt(g/H))."""
    dt = float(np.min(np.diff(ts))) if len(ts) > 1 else 1.0
    tu, pu = _uniform(ts, ps, max(dt, 1e-6))
    slow = analysis.lowpass(tu, pu, cut)
    sel = (tu >= window[0]) & (tu <= window[1])
    return float(np.sqrt(np.mean((pu[sel] - slow[sel]) ** 2))) if sel.any() else float("nan")


def _window_max(ts, y, t0, t1):
    """Largest ``y`` over t* in [t0, t1]."""
    return float(y[(ts >= t0) & (ts <= t1)].max())


def series_metrics(t, p, rho0, g, H):
    """The run's side of the metrics of the module docstring for one gauge: ``peak``,
    ``t_peak``, ``t_arrival``, ``after_max``, ``ring``, ``plateau`` from its samples ``t`` (s)
    and ``p`` (Pa); for a gauge with no experiment as for one with."""
    t = np.asarray(t, dtype=float)
    ps = np.asarray(p, dtype=float) / (rho0 * g * H)
    scale = math.sqrt(g / H)
    ts = t * scale
    out = {}
    sel = (ts >= PEAK_WINDOW[0]) & (ts <= PEAK_WINDOW[1])
    if sel.any():
        k = np.argmax(ps[sel])
        out["peak"], out["t_peak"] = float(ps[sel][k]), float(ts[sel][k])
    else:
        out["peak"] = out["t_peak"] = float("nan")
    t_arr = _arrival(ts, ps)
    out["t_arrival"] = t_arr
    if math.isfinite(t_arr):
        out["after_max"] = _window_max(ts, np.abs(ps), t_arr, t_arr + AFTER_IMPACT_S * scale)
    else:
        out["after_max"] = float("nan")
    out["ring"] = _ring(ts, ps)
    sel = (ts >= PLATEAU_WINDOW[0]) & (ts <= PLATEAU_WINDOW[1])
    out["plateau"] = float(ps[sel].mean()) if sel.any() else float("nan")
    return out


def sensor_metrics(t, p, rho0, g, H, name):
    """The metrics of the module docstring for one sensor: ``t`` (s) and ``p`` (Pa) are the
    run's gauge samples, ``name`` one of :data:`psph.analysis.LOBOVSKY_SENSORS`; the run's
    side and the experiment median's (``exp_*``) both from :func:`series_metrics`, and the
    97.5 % curve's largest values over the peak window and after the median's arrival."""
    te, lo, med, hi = analysis.lobovsky_band(name)
    scale = math.sqrt(g / H)
    band, rms = analysis.band_fraction(t, p, rho0, g, H, name)
    out = {"band": band, "rms": rms} | series_metrics(t, p, rho0, g, H)
    exp = series_metrics(te / scale, med * (rho0 * g * H), rho0, g, H)
    for k in ("peak", "t_peak", "t_arrival", "ring", "plateau"):
        out["exp_" + k] = exp[k]
    out["exp_peak_hi"] = _window_max(te, hi, *PEAK_WINDOW)
    out["exp_after_hi"] = _window_max(te, hi, exp["t_arrival"],
                                      exp["t_arrival"] + AFTER_IMPACT_S * scale)
    return out


def front_reference():
    """(t*, front / H) of the experiment (psph/data/lobovsky2014/front_position.csv)."""
    path = importlib.resources.files("psph") / "data" / "lobovsky2014" / "front_position.csv"
    data = np.loadtxt(str(path), delimiter=",", skiprows=1)
    return data[:, 0], data[:, 1]


def front_from_positions(x, x_face, H):
    """The front's distance from the column's initial face, over H: (max x - x_face) / H."""
    return float((np.max(x) - x_face) / H) if len(x) else float("nan")


def snapshot_positions(run_dir):
    """``[(t, position float64[n, 2]), ...]`` of the snapshots in ``run_dir``/run.h5, read once
    for the front and the run-up (empty when the run has none)."""
    from .io.hdf5 import read_snapshots

    path = Path(run_dir) / "run.h5"
    if not path.exists():
        return []
    return [(t, d["position"]) for t, _, d in read_snapshots(path, fields=("position",))]


def front_position(snaps, x_face, H, g):
    """(t*, front / H) at the snapshots ``snaps`` (:func:`snapshot_positions`)."""
    ts = np.array([t for t, _ in snaps]) * math.sqrt(g / H)
    fr = np.array([front_from_positions(pos[:, 0], x_face, H) for _, pos in snaps])
    return ts, fr


#: the run-up is read from the particles within this many dx of the downstream wall's face
RUNUP_BAND_DX = 2.0
#: the sheet's run-up is its RUNUP_RANK-th highest particle there: the highest is often one
#: particle thrown off the sheet's tip
RUNUP_RANK = 10


def runup_from_positions(x, z, x_wall, band):
    """``(top, sheet)``: the highest z, and the :data:`RUNUP_RANK`-th highest, of the
    particles with ``x_wall - band <= x < x_wall`` (NaN where there are too few)."""
    zs = np.sort(z[(x >= x_wall - band) & (x < x_wall)])[::-1]
    top = float(zs[0]) if len(zs) else float("nan")
    sheet = float(zs[RUNUP_RANK - 1]) if len(zs) >= RUNUP_RANK else float("nan")
    return top, sheet


def runup(snaps, x_wall, dx):
    """``(top, sheet)``: the largest over the snapshots ``snaps`` (:func:`snapshot_positions`)
    of each of :func:`runup_from_positions` on the wall at ``x_wall`` (NaN without any)."""
    heights = np.array([runup_from_positions(pos[:, 0], pos[:, 1], x_wall, RUNUP_BAND_DX * dx)
                        for _, pos in snaps])
    if not len(heights):
        return float("nan"), float("nan")
    return tuple(float(np.nanmax(c)) if np.isfinite(c).any() else float("nan")
                 for c in heights.T)


def front_error(ts, front, reach, t_min=1.0):
    """Largest relative error |front / front_exp - 1| over the snapshots with t* >= t_min
    (earlier the front has barely moved and ratios mean nothing) and the experiment's front
    short of ``reach`` (the wall's distance from the face, over H); NaN when none."""
    te, fe = front_reference()
    keep = ts >= t_min
    ref = np.interp(ts, te, fe)
    keep &= (ref < reach) & (front < reach) & (ts <= te[-1])
    if not keep.any():
        return float("nan")
    return float(np.max(np.abs(front[keep] / ref[keep] - 1.0)))


#: delays (t*) over which :func:`front_delay` searches, in steps of 0.01
FRONT_DELAYS = np.round(np.arange(0.0, 0.5001, 0.01), 2)


def front_delay(ts, front, reach, delays=FRONT_DELAYS):
    """``(delay, error)``: the delay in t* that, added to the run's times, makes
    :func:`front_error` least, and that error (NaN, NaN when none is defined).

    A dam-break experiment opens its gate in a finite time (Lobovsky et al. 2014: about
    0.1 s, t* = 0.57) while the model releases the column at once; if a delay alone brought
    the front within the tolerance, a model of the gate's opening would be the remedy, and
    if not, the front's speed differs (docs/validation/impact.md)."""
    errors = np.array([front_error(np.asarray(ts) + d, front, reach) for d in delays])
    if not np.isfinite(errors).any():
        return float("nan"), float("nan")
    k = int(np.nanargmin(errors))
    return float(delays[k]), float(errors[k])


def read_run(run_dir):
    """A dam-break run's record: ``(summary, t, cols, rho0, g, H)`` from its summary.json
    (the resolved scene's constants) and gauges.csv."""
    run_dir = Path(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    scene = summary["resolved_scene"]
    t, cols = analysis.read_gauges(run_dir / "gauges.csv")
    return (summary, t, cols, scene["physics"]["rho0"], scene["physics"]["g"],
            scene["water"]["depth"])


def run_metrics(run_dir):
    """Every sensor's metrics of a finished dam-break run (``sensors``), their means over the
    sensors (``mean_<metric>``), the same for the gauges ``<sensor>_inner`` where the scene
    has them (``inner``, ``inner_mean_<metric>``), the run's side of the metrics for any other
    gauge (``gauges``), the front's error (``front_error``; with the best delay
    :func:`front_delay`, ``front_delay`` and ``front_delay_error``) and the run-up on the
    downstream wall over H (``runup_top``, ``runup_sheet``; NaN without snapshots)."""
    summary, t, cols, rho0, g, H = read_run(run_dir)
    scene = summary["resolved_scene"]
    out = {"status": summary.get("status"), "wall_s": summary.get("wall_s"),
           "steps": summary.get("steps"), "wall_returns": summary.get("wall_returns"),
           "escaped": summary.get("escaped"),
           "sensors": {}}
    for name in analysis.LOBOVSKY_SENSORS:
        if name + ":p" in cols and len(t) > 1:
            out["sensors"][name] = sensor_metrics(t, cols[name + ":p"], rho0, g, H, name)
    # gauges with no experiment (dam_break_large's): the run's side only
    out["gauges"] = {name[:-2]: series_metrics(t, v, rho0, g, H) for name, v in cols.items()
                     if name.endswith(":p") and name[:-2].split("_inner")[0]
                     not in analysis.LOBOVSKY_SENSORS}
    # gauges named <sensor>_inner, at the sensors' heights inside the fluid, when the scene
    # has them (the shipped dam_break: 15 mm from the wall)
    out["inner"] = {name: sensor_metrics(t, cols[name + "_inner:p"], rho0, g, H, name)
                    for name in analysis.LOBOVSKY_SENSORS if name + "_inner:p" in cols}
    for group, prefix in (("sensors", "mean_"), ("inner", "inner_mean_")):
        keys = next(iter(out[group].values()), {}).keys()
        for k in keys:
            out[prefix + k] = float(np.mean([m[k] for m in out[group].values()]))
    fluid = scene["fluid"][0]
    x_face = fluid["x"][1]
    wall = min((s["x"][0] for s in scene["solid"] if s["x"][0] > x_face), default=float("inf"))
    snaps = snapshot_positions(run_dir)
    ts, fr = front_position(snaps, x_face, H, g)
    out["front_error"] = front_error(ts, fr, (wall - x_face) / H)
    out["front_delay"], out["front_delay_error"] = front_delay(ts, fr, (wall - x_face) / H)
    top, sheet = runup(snaps, wall, scene["numerics"]["dx"])
    out["runup_top"], out["runup_sheet"] = top / H, sheet / H
    return out

