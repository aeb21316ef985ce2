"""The dam-break impact metrics (psph.impact) on series whose answers are known: the
experiment's own median, the median plus a known ringing or spike, a front off by a known
factor; and end to end on a coarse run (docs/validation/impact.md)."""
import math
import subprocess
import sys

import numpy as np
import pytest

from psph import impact
from psph.analysis import lobovsky_band

RHO, G, H = 1000.0, 9.81, 0.3
SCALE = math.sqrt(G / H)


def _median_series(name):
    te, lo, med, hi = lobovsky_band(name)
    return te / SCALE, med * RHO * G * H


@pytest.mark.parametrize("name", ["sensor2", "sensor3", "sensor4"])
def test_the_experiments_median_scores_as_the_experiment(name):
    """Fed the median itself, a run is inside the band, at zero RMS, with the median's
    peak, plateau and arrival, and no ringing beyond the median's own."""
    t, p = _median_series(name)
    m = impact.sensor_metrics(t, p, RHO, G, H, name)
    assert m["band"] >= 0.99  # the digitised median lies inside its band
    assert m["rms"] == pytest.approx(0.0, abs=1e-12)
    assert m["peak"] == pytest.approx(m["exp_peak"], rel=1e-12)
    assert m["plateau"] == pytest.approx(m["exp_plateau"], rel=1e-12)
    assert m["t_arrival"] == pytest.approx(m["exp_t_arrival"], rel=1e-12)
    assert m["ring"] == pytest.approx(m["exp_ring"], rel=1e-6)
    assert m["after_max"] <= m["exp_after_hi"] + 1e-12


def test_ringing_is_measured_as_its_rms():
    """A sine of amplitude A at 50 sqrt(g/H) (well above the cut of 10) added to the median
    reads as ring = A / sqrt(2) within 5 % (the median's own part is 0.006), and pulls the
    band fraction down."""
    t, p = _median_series("sensor3")
    A = 0.4
    ts = t * SCALE
    noisy = p + A * RHO * G * H * np.sin(2 * np.pi * 50.0 * ts)
    m = impact.sensor_metrics(t, noisy, RHO, G, H, "sensor3")
    assert m["ring"] == pytest.approx(A / math.sqrt(2.0), rel=0.05)
    assert m["band"] < 0.7


def test_a_spike_after_the_arrival_is_the_largest_pressure_after_impact():
    t, p = _median_series("sensor2")
    m0 = impact.sensor_metrics(t, p, RHO, G, H, "sensor2")
    ts = t * SCALE
    k = np.argmin(np.abs(ts - (m0["t_arrival"] + 0.3)))  # 0.3 t* is 0.052 s, within 0.1 s
    spiked = p.copy()
    spiked[k] = 12.0 * RHO * G * H
    m = impact.sensor_metrics(t, spiked, RHO, G, H, "sensor2")
    assert m["after_max"] == pytest.approx(12.0)
    assert m["peak"] == pytest.approx(12.0) or ts[k] > impact.PEAK_WINDOW[1]


def test_front_error_is_the_relative_offset():
    te, fe = impact.front_reference()
    ts = np.linspace(0.5, 2.0, 16)
    front = 1.03 * np.interp(ts, te, fe)
    assert impact.front_error(ts, front, reach=(1.61 - 0.6) / H) == pytest.approx(0.03, rel=1e-9)
    # beyond the wall's reach nothing is compared
    assert math.isnan(impact.front_error(ts, front, reach=0.1))
    assert impact.front_from_positions(np.array([0.1, 0.9, 0.75]), 0.6, H) == pytest.approx(1.0)


def test_front_delay_finds_the_lag_of_a_front_that_runs_early():
    # the experiment's front advanced by 0.12 in t*: the best delay is 0.12, error ~0
    te, fe = impact.front_reference()
    ts = np.linspace(1.0, 2.3, 40)
    front = np.interp(ts + 0.12, te, fe)
    delay, error = impact.front_delay(ts, front, reach=(1.61 - 0.6) / H)
    assert delay == pytest.approx(0.12) and error < 5e-3
    # a front 5 % too far at every instant is not a delay: no shift brings it near 0
    delay, error = impact.front_delay(ts, 1.05 * np.interp(ts, te, fe), reach=10.0)
    assert error > 0.02


def test_a_coarse_dam_break_scores_end_to_end(tmp_path):
    """dam_break at H/10 past the impact: every metric computed from the run directory, the
    impact arrives at the sensors after t* = 2 and the front leads the experiment's within
    25 % at this resolution (the docs' H/40 figures are the accuracy claim)."""
    out = tmp_path / "db"
    code = subprocess.run([sys.executable, "-m", "psph.cli", "run", "dam_break", "--out",
                           str(out), "--set", "numerics.dx=0.03", "--set", "time.t_end=0.6",
                           "--set", "output.snapshot_dt=0.05", "--set", "output.progress_s=600"],
                          cwd=tmp_path, timeout=900).returncode
    assert code == 0
    m = impact.run_metrics(out)
    assert m["status"] == "completed"
    assert set(m["sensors"]) == {"sensor2", "sensor3", "sensor4"}
    assert 2.0 < m["mean_t_arrival"] < 3.0
    assert np.isfinite(m["mean_peak"]) and m["mean_peak"] > 0.0
    assert m["front_error"] < 0.25


def test_the_run_up_is_read_beside_the_wall_and_the_sheet_apart_from_its_tip():
    x = np.r_[np.full(12, 1.605), 1.608, 1.5]
    z = np.r_[np.linspace(0.0, 0.44, 12), 0.9, 2.0]
    top, sheet = impact.runup_from_positions(x, z, 1.61, 0.015)
    assert top == 0.9  # the lone particle off the tip; the one 0.11 m from the wall is not seen
    assert sheet == pytest.approx(np.linspace(0.0, 0.44, 12)[-(impact.RUNUP_RANK - 1)])
    assert all(math.isnan(v) for v in impact.runup_from_positions(x[:3], z[:3], 1.61, 1e-9))
