"""Post-processing of gauge series (NumPy only): damped-oscillation fits and gauges.csv I/O."""
import csv
import math

import numpy as np


def read_gauges(path):
    """Read gauges.csv into ``(t, {column: values})``."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    data = np.array([[float(v) for v in r] for r in rows[1:]]) if len(rows) > 1 else np.zeros(
        (0, len(head)))
    return data[:, 0], {name: data[:, i] for i, name in enumerate(head) if i > 0}


def _linear_part(t, y, omega, gamma):
    e = np.exp(-gamma * t)
    G = np.stack([e * np.cos(omega * t), e * np.sin(omega * t), np.ones_like(t)], axis=1)
    coef, *_ = np.linalg.lstsq(G, y, rcond=None)
    return coef, G @ coef


def fit_damped_cosine(t, y, omega_guess, iterations=60):
    """Least-squares fit y = exp(-gamma t) (A cos wt + B sin wt) + c.

    The linear parameters (A, B, c) are solved exactly for each (w, gamma) (variable
    projection); (w, gamma) are found by Gauss-Newton with a finite-difference Jacobian,
    started from ``omega_guess`` and gamma = 0.

    Returns
    -------
    dict
        ``omega``, ``gamma``, ``amplitude`` (sqrt(A^2 + B^2) at t = 0), ``offset``, ``rms``
        (residual rms).
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    # coarse scan of omega within +-20 % to avoid a wrong local minimum
    scan = np.linspace(0.8, 1.2, 81) * omega_guess
    res = [np.sum((y - _linear_part(t, y, w, 0.0)[1]) ** 2) for w in scan]
    q = np.array([scan[int(np.argmin(res))], 0.0])
    for _ in range(iterations):
        r0 = y - _linear_part(t, y, *q)[1]
        J = np.empty((len(t), 2))
        steps = (1e-7 * max(abs(q[0]), 1.0), 1e-7 * max(abs(q[0]), 1.0))
        for k in range(2):
            dq = np.zeros(2)
            dq[k] = steps[k]
            J[:, k] = -((y - _linear_part(t, y, *(q + dq))[1]) - r0) / steps[k]
        dq, *_ = np.linalg.lstsq(J, r0, rcond=None)
        q = q + dq
        if np.all(np.abs(dq) < 1e-12 * max(abs(q[0]), 1.0)):
            break
    coef, model = _linear_part(t, y, *q)
    return {"omega": float(q[0]), "gamma": float(q[1]),
            "amplitude": float(np.hypot(coef[0], coef[1])), "offset": float(coef[2]),
            "rms": float(np.sqrt(np.mean((y - model) ** 2)))}


def project_damped_cosine(t, y, omega, gamma=0.0):
    """Amplitude (at t = 0) and offset of y ~ exp(-gamma t)(A cos wt + B sin wt) + c, with w
    and gamma given (e.g. from a cleaner global signal); linear least squares."""
    coef, model = _linear_part(np.asarray(t, float), np.asarray(y, float), omega, gamma)
    return {"amplitude": float(np.hypot(coef[0], coef[1])), "offset": float(coef[2]),
            "rms": float(np.sqrt(np.mean((np.asarray(y) - model) ** 2)))}


def hydrostatic_pressure(z, bed, depth, rho0, g, c0):
    """Exact weakly compressible hydrostatic pressure at height z of a resting column.

    With rho = rho0 + p/c0^2 and dp/dz = -rho g the column of reference depth d (the state
    :class:`psph.simulation.Simulation` starts from) has
    p(z) = rho0 c0^2 [(1 + g d/c0^2) exp(-g (z - bed)/c0^2) - 1].
    """
    e = g / c0 ** 2
    return rho0 * c0 ** 2 * ((1.0 + e * depth) * np.exp(-e * (np.asarray(z) - bed)) - 1.0)


class HydrostaticMonitor:
    """Drift of a resting tank from its initial state (issue 4's hydrostatic measures).

    Records, at each call, t, the potential-energy drift |E_p - E_p0| / (M g H), the rms
    pressure error of the particles against :func:`hydrostatic_pressure` in units of
    rho0 g H, and the mean vertical drift of the particles that started in the top row
    (per ``zones``: a dict name -> boolean mask over the initial particles, by id).
    """

    def __init__(self, sim, zones=None):
        sc = sim.scene
        self.sim = sim
        self.H = sc["water"]["depth"]
        self.bed = sc["water"]["bed"]
        self.ep0 = sim.diagnostics()["Ep"]
        self.M = sim.mass0
        order = np.argsort(sim.id)
        top = sim.z[order] > sim.z.max() - 0.5 * sim.dx
        self.ids = sim.id[order]
        self.z0 = sim.z[order]
        self.zones = {"surface": top}
        for name, mask in (zones or {}).items():
            self.zones[name] = top & mask(sim.x[order], sim.z[order])
        self.rows = []

    def record(self):
        sim = self.sim
        ep = sim.diagnostics()["Ep"]
        p_ref = hydrostatic_pressure(sim.z, self.bed, self.H, sim.rho0, sim.g, sim.c0)
        scale = sim.rho0 * sim.g * self.H
        rms = float(np.sqrt(np.mean((sim.p - p_ref) ** 2))) / scale
        where = np.searchsorted(self.ids, sim.id)
        z_now = np.empty_like(self.z0)
        z_now[where] = sim.z
        row = {"t": sim.t, "ep_drift": abs(ep - self.ep0) / (self.M * sim.g * self.H),
               "p_rms": rms, "umax": sim.diagnostics()["umax"] / np.sqrt(sim.g * self.H)}
        for name, mask in self.zones.items():
            row[f"dz_{name}"] = float(np.mean(z_now[mask] - self.z0[mask])) / self.H
        self.rows.append(row)
        return row


def harmonics(t, y, period, n=3):
    """Least-squares Fourier fit y ~ c + sum_k (A_k cos k w t + B_k sin k w t), k = 1..n.

    Returns ``(mean, amplitudes, phases)``: amplitudes[k-1] = sqrt(A_k^2 + B_k^2) and the
    phase of each harmonic (y_k = amp cos(k w t - phase)).
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    w = 2 * np.pi / period
    cols = [np.ones_like(t)]
    for k in range(1, n + 1):
        cols += [np.cos(k * w * t), np.sin(k * w * t)]
    coef, *_ = np.linalg.lstsq(np.stack(cols, axis=1), y, rcond=None)
    A = coef[1::2]
    B = coef[2::2]
    return float(coef[0]), np.hypot(A, B), np.arctan2(B, A)


def split_second_harmonic(x, c1, c2, k_free):
    """Split the second harmonic of a wave train along a flume into bound and free parts.

    c1, c2 are the complex first- and second-harmonic amplitudes of eta at gauges x
    (``harmonics``: y_k = Re{c_k e^(-i k w t)}). The bound part follows the first harmonic as
    b c1(x)^2 (Stokes: b = (k/4)(3 - Th^2)/Th^3), the free part travels as F e^(i k_free x);
    b and F come from a linear least-squares fit c2 ~ b c1^2 + F e^(i k_free x). Taking c1^2
    from the gauges carries the first harmonic's own damping and nonlinear phase speed.

    Returns
    -------
    dict
        ``b`` (complex), ``F`` (complex, m), ``bound`` = |b| mean|c1|^2 (m), ``ratio`` =
        |F| / bound, ``residual`` (rms misfit, m).
    """
    x = np.asarray(x, dtype=np.float64)
    c1 = np.asarray(c1, dtype=np.complex128)
    c2 = np.asarray(c2, dtype=np.complex128)
    basis = np.stack([c1 * c1, np.exp(1j * k_free * x)], axis=1)
    (b, F), *_ = np.linalg.lstsq(basis, c2, rcond=None)
    bound = abs(b) * float(np.mean(np.abs(c1) ** 2))
    residual = float(np.sqrt(np.mean(np.abs(basis @ np.array([b, F]) - c2) ** 2)))
    return {"b": complex(b), "F": complex(F), "bound": bound, "ratio": abs(F) / bound,
            "residual": residual}


def power_spectrum(t, y):
    """One-sided power spectral density of a uniformly sampled series (Hann window).

    Returns ``(f, S)`` with f in Hz; S integrates (sum S df) to the variance of the
    windowed, mean-removed series.
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64) - np.mean(y)
    n = len(y)
    dt = (t[-1] - t[0]) / max(n - 1, 1)
    win = np.hanning(n)
    Y = np.fft.rfft(y * win)
    S = 2.0 * np.abs(Y) ** 2 * dt / np.sum(win ** 2)
    S[0] *= 0.5
    if n % 2 == 0:
        S[-1] *= 0.5
    return np.fft.rfftfreq(n, dt), S


def high_frequency_ratio(f, S, fp, m=3, fmin=None, fmax=None):
    """m0hf / m0 of eq. 19: the spectral energy above the m-th harmonic of the peak frequency
    fp over the total, int_{m fp}^{fmax} S df / int_{fmin}^{fmax} S df.

    fmin defaults to fp/2 (drops the mean and slow drift), fmax to the Nyquist frequency.
    """
    fmin = 0.5 * fp if fmin is None else fmin
    fmax = f[-1] if fmax is None else fmax
    band = (f >= fmin) & (f <= fmax)
    hf = band & (f >= (m + 0.5) * fp)
    total = np.trapezoid(S[band], f[band])
    return float(np.trapezoid(S[hf], f[hf]) / total) if total > 0 else float("nan")


def read_gauge_points(run_dir):
    """Where a run's gauges are: ``{name: {"gauge", "type", "x", "z"}}`` from its
    ``gauge_points.csv`` (docs/output.md); a run directory without that file gets the same
    table rebuilt from the resolved scene in its summary.json (:class:`psph.gauges.Gauges`,
    which writes the file)."""
    from pathlib import Path
    run_dir = Path(run_dir)
    path = run_dir / "gauge_points.csv"
    if path.exists():
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
        for r in rows:
            r["x"], r["z"] = float(r["x"]), float(r["z"])
    else:
        import json
        from .gauges import Gauges
        scene = json.loads((run_dir / "summary.json").read_text())["resolved_scene"]
        rows = Gauges(scene, scene["numerics"]["dx"]).point_table()
    return {r["name"]: {k: r[k] for k in ("gauge", "type", "x", "z")} for r in rows}


def wall_points(cols, points, scene, prefix=None):
    """(z/d above the bed, dp column) of the pressure points of the gauge entries that stand on
    one vertical line (a wall gauge up a wall, a caisson's vertical face, a point gauge; only
    the entry ``prefix`` when given), sorted by height.
    ``points``: :func:`read_gauge_points`; heights are the points' positions, not their
    names."""
    bed, d = scene["water"]["bed"], scene["water"]["depth"]
    rows = {}
    for name, pt in points.items():
        if pt["type"] in ("point", "wall") and name + ":dp" in cols:
            rows.setdefault(pt["gauge"], []).append((name, pt))
    pts = []
    for gauge, members in rows.items():
        if prefix is not None and gauge != prefix:
            continue
        xs = [pt["x"] for _, pt in members]
        if max(xs) - min(xs) > 1e-9 * max(1.0, abs(xs[0])):
            continue  # a row along a floor, a cover or a slope: not a profile up a wall
        pts += [((pt["z"] - bed) / d, name + ":dp") for name, pt in members]
    return sorted(pts)


def wave_gauge_harmonics(run_dir, period, periods=3, prefix="wg"):
    """The wave along a flume over the last ``periods`` periods of a run, one dict per wave
    gauge whose name starts with ``prefix``, sorted by the gauge's recorded x
    (:func:`read_gauge_points`): ``x``, ``H`` (crest-to-trough height, mean over the whole
    periods), ``a1, a2, a3`` and ``mean`` (:func:`harmonics` of eta over the window), ``c1,
    c2`` (the first two harmonics as [re, im] of amp e^(i phase)).
    """
    from pathlib import Path
    run_dir = Path(run_dir)
    t, cols = read_gauges(run_dir / "gauges.csv")
    points = read_gauge_points(run_dir)
    gauges = sorted((pt["x"], name) for name, pt in points.items()
                    if pt["type"] == "wave" and name.startswith(prefix) and name + ":eta" in cols)
    t1 = t[-1]
    t0 = t1 - periods * period
    sel = t >= t0
    ts = t[sel]
    rows = []
    for x, name in gauges:
        eta = cols[name + ":eta"][sel]
        per = [eta[(ts >= t0 + i * period) & (ts < t0 + (i + 1) * period)] for i in range(periods)]
        h_ct = float(np.mean([q.max() - q.min() for q in per if len(q)]))
        mean, amp, ph = harmonics(ts, eta, period, n=3)
        c1, c2 = amp[0] * np.exp(1j * ph[0]), amp[1] * np.exp(1j * ph[1])
        rows.append({"x": float(x), "H": h_ct, "a1": float(amp[0]), "a2": float(amp[1]),
                     "a3": float(amp[2]), "mean": float(mean),
                     "c1": [float(c1.real), float(c1.imag)], "c2": [float(c2.real), float(c2.imag)]})
    return rows


def submerged_points(z_rel, amplitude):
    """Mask of the wall points more than ``amplitude`` below the SWL (``z_rel``: heights above
    it): those a wave of that amplitude never leaves dry."""
    return np.asarray(z_rel) < -amplitude


def wall_force(z_rel, dp):
    """F = integral of dp dz over the points at or below the SWL (trapezoid rule); ``z_rel``:
    the points' heights above the SWL, ``dp``: (n_samples, n_points) or (n_points,)."""
    z_rel = np.asarray(z_rel)
    below = z_rel <= 1e-12
    return np.trapezoid(np.asarray(dp)[..., below], z_rel[below], axis=-1)


def wall_analysis(run_dir, periods=6, harmonics_m=3):
    """Dynamic wall pressures of a wave run, in time, frequency and space (docs/model.md, Gauges).

    The analysis window is the last ``periods`` wave periods of the record (the scenes set
    t_end so that this is the clean standing-wave window).  Returns a dict:

    * ``t``, ``window``: times and the (t0, t1) window;
    * ``points``: {name: {"z_d", "dp", "amp" (harmonic amplitudes 1..3), "mean", "m0hf"}}
      for every dp column (point gauges and profile points);
    * ``profile``: z/d and dp along the ``profile`` gauge at the instant of the largest dp at
      the SWL point within the window, and that instant;
    * ``scene``: the resolved scene from summary.json.
    """
    import json
    from pathlib import Path
    run_dir = Path(run_dir)
    scene = json.loads((run_dir / "summary.json").read_text())["resolved_scene"]
    T = scene["wavemaker"]["period"]
    t, cols = read_gauges(run_dir / "gauges.csv")
    t0 = max(t[-1] - periods * T, t[0])
    sel = t >= t0
    out = {"t": t, "window": (t0, t[-1]), "scene": scene, "points": {}}
    points = read_gauge_points(run_dir)
    bed, d = scene["water"]["bed"], scene["water"]["depth"]
    for name, v in cols.items():
        if not name.endswith(":dp"):
            continue
        base = name[:-3]
        z_d = (points[base]["z"] - bed) / d if base in points else float("nan")
        mean, amp, _ = harmonics(t[sel], v[sel], T, n=3)
        f, S = power_spectrum(t[sel], v[sel])
        out["points"][base] = {"z_d": z_d, "dp": v, "amp": amp, "mean": mean, "f": f, "S": S,
                               "m0hf": high_frequency_ratio(f, S, 1.0 / T, m=harmonics_m),
                               "wet": bool(np.any(cols.get(base + ":p", v)[sel] > 0))}
    prof = wall_points(cols, points, scene, "profile")
    if prof:
        z_d = np.array([zd for zd, _ in prof])
        swl = int(np.argmin(np.abs(z_d - 1.0)))
        series = np.array([cols[name][sel] for _, name in prof])
        k = int(np.argmax(series[swl]))
        out["profile"] = {"z_d": z_d, "dp": series[:, k], "t": float(t[sel][k])}
    return out


def standing_wave_theory(scene):
    """Depth d, wavenumber k = n pi / L and linear frequency omega = sqrt(g k tanh kd) of the
    scene's closed-tank standing wave (docs/oracles.md section 3)."""
    d = scene["water"]["depth"]
    x0, x1 = scene["initial"]["tank"]
    k = scene["initial"]["mode"] * math.pi / (x1 - x0)
    return d, k, math.sqrt(scene["physics"]["g"] * k * math.tanh(k * d))


def standing_wave_wall_amplitudes(scene, z, t, dp, omega, gamma):
    """First-harmonic amplitudes (at t = 0) of the wall gauges at heights ``z`` below the SWL
    and of the wall force F = int dp dz, over linear theory rho0 g a cosh k(z + d)/cosh kd,
    projected on the damped cosine (omega, gamma) after the first half period (start-up).

    ``dp``: (n_samples, n_points).  Returns ``(force_ratio, gauge_ratios, z_rel)`` for the
    points at or below the SWL, z_rel their height above it.
    """
    d, k, omega0 = standing_wave_theory(scene)
    zr = np.asarray(z) - (scene["water"]["bed"] + d)
    below = zr <= 1e-12
    a = scene["initial"]["amplitude"]
    theory = (scene["physics"]["rho0"] * scene["physics"]["g"] * a * np.cosh(k * (zr + d))
              / math.cosh(k * d))
    keep = t >= 0.5 * 2 * math.pi / omega0
    F = wall_force(zr, dp)
    F_th = wall_force(zr, theory)
    amp_F = project_damped_cosine(t[keep], F[keep], omega, gamma)["amplitude"] / F_th
    amp_g = np.array([project_damped_cosine(t[keep], dp[keep, j], omega, gamma)["amplitude"]
                      for j in np.flatnonzero(below)]) / theory[below]
    return amp_F, amp_g, zr[below]


def record_standing_wave(overrides=(), scene=None):
    """Run the shipped standing-wave scene (or the resolved ``scene`` given, a variant of
    it); record wall dp and the fluid's centre of mass.

    The horizontal centre of mass x_c(t) = sum m x / sum m of mode 1 oscillates as
    (2 a / (pi^2 d)) cos(wt) about the middle: an integral of the whole field, free of the
    acoustic noise a point gauge sees, so w and the decay rate are fitted on it.
    Returns ``(scene, sim, t, dp, x_c, wall_s)``; dp is (n_samples, n_gauge_points).
    """
    import time

    from . import scene as scenes
    from .simulation import Simulation, run_loop
    sc = scene if scene is not None else scenes.load("standing_wave", list(overrides))[1]
    sim = Simulation(sc)
    rho0, g = sc["physics"]["rho0"], sc["physics"]["g"]
    ts, ps, xc = [], [], []

    def on_gauges(t, p):
        ts.append(t)
        ps.append(sim.gauges.dynamic(p, rho0, g))
        xc.append(float(np.sum(sim.m * sim.x) / np.sum(sim.m)))

    t0 = time.perf_counter()
    run_loop(sim, sc["time"]["t_end"], on_gauges=on_gauges, gauge_dt=sc["output"]["gauge_dt"])
    return sc, sim, np.array(ts), np.array(ps), np.array(xc), time.perf_counter() - t0


def incident_reflected(t, eta, x, period, depth, g=9.81):
    """Incident and reflected amplitudes of the first harmonic from wave gauges at ``x``.

    Each gauge's first harmonic c_p (eta_p ~ Re{c_p e^(-i w t)}, from :func:`harmonics`) is
    fitted by least squares as c_p = A_I e^(i k x_p) + A_R e^(-i k x_p), with k from linear
    dispersion: Goda and Suzuki (1976) for two gauges, Mansard and Funke (1980) for three
    (docs/oracles.md section 8; here at the one frequency of a regular wave).

    Returns a dict ``a_i``, ``a_r`` (m), ``K_r`` = a_r / a_i, ``residual`` (rms misfit of
    the fit, m; 0 for two gauges) and the complex amplitudes ``c_i``, ``c_r`` (the phases at
    x = 0).
    """
    from .waves import wavenumber
    k = wavenumber(period, depth, g)
    x = np.asarray(x, dtype=np.float64)
    c = np.empty(len(x), dtype=np.complex128)
    for p in range(len(x)):
        _, amp, ph = harmonics(t, eta[p], period, n=3)
        c[p] = amp[0] * np.exp(1j * ph[0])
    basis = np.stack([np.exp(1j * k * x), np.exp(-1j * k * x)], axis=1)
    (ai, ar), *_ = np.linalg.lstsq(basis, c, rcond=None)
    residual = float(np.sqrt(np.mean(np.abs(basis @ np.array([ai, ar]) - c) ** 2)))
    return {"a_i": float(abs(ai)), "a_r": float(abs(ar)), "K_r": float(abs(ar) / abs(ai)),
            "residual": residual, "c_i": complex(ai), "c_r": complex(ar)}


def lowpass(t, y, f_cut, f_stop=None):
    """y without its content above ``f_cut`` (Hz): an FFT filter of a uniformly sampled
    series that passes f <= f_cut, stops f >= f_stop (default 1.5 f_cut) with a cosine
    roll-off between, applied to the series extended by its mirror image (so that the
    periodic extension has no jump at the record's ends).  The kink the mirror leaves at
    the ends is smoothed too: the first and last few samples (about 1/f_cut) carry an error
    of up to about a tenth of the signal; away from them it is below 1e-3 (tests).  y may
    be (n,) or (m, n), filtered along the last axis."""
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n = len(t)
    if n < 4:
        return y.copy()
    f_stop = 1.5 * f_cut if f_stop is None else f_stop
    dt = (t[-1] - t[0]) / (n - 1)
    ext = np.concatenate([y, y[..., ::-1]], axis=-1)
    spec = np.fft.rfft(ext, axis=-1)
    f = np.fft.rfftfreq(2 * n, dt)
    u = np.clip((f - f_cut) / max(f_stop - f_cut, 1e-300), 0.0, 1.0)
    spec *= 0.5 + 0.5 * np.cos(np.pi * u)
    return np.fft.irfft(spec, n=2 * n, axis=-1)[..., :n]


def lowpass_harmonics(t, y, period, harmonics):
    """y low-passed to the first ``harmonics`` harmonics of a wave of ``period`` (s):
    :func:`lowpass` passing f <= (N + 1/2)/T and stopping f >= (N + 2)/T, N = ``harmonics``.
    The filter of the caisson analysis (docs/validation/perforated.md) and of the sweeps'
    ``--lowpass`` (docs/sweeps.md, erms)."""
    return lowpass(t, y, (harmonics + 0.5) / period, (harmonics + 2.0) / period)


#: the Lobovsky et al. (2014) sensors with experimental bands: gauge name -> data file
LOBOVSKY_SENSORS = {"sensor2": "sensor2_z15mm.csv", "sensor3": "sensor3_z30mm.csv",
                    "sensor4": "sensor4_z80mm.csv"}


def lobovsky_band(name):
    """(t*, p*_2.5, p*_median, p*_97.5) of a Lobovsky et al. (2014) sensor (psph/data)."""
    import importlib.resources
    path = importlib.resources.files("psph") / "data" / "lobovsky2014" / LOBOVSKY_SENSORS[name]
    data = np.loadtxt(str(path), delimiter=",", skiprows=1)
    return data[:, 0], data[:, 1], data[:, 2], data[:, 3]


def band_fraction(t, p, rho0, g, H, name, window=(2.0, 7.0)):
    """Fraction of the experiment's samples with t* = t sqrt(g/H) in ``window`` at which the
    run's p / (rho0 g H), interpolated linearly to the experiment's times, lies inside the
    2.5-97.5 % band of the sensor ``name``; and the RMS of p* - median over those samples.

    Both sides at the experiment's sampling (dt* = 1.4e-3, every fifth published sample);
    the run's series is its gauge samples, not filtered (docs/sweeps.md, band).
    """
    ts, lo, med, hi = lobovsky_band(name)
    sel = (ts >= window[0]) & (ts <= window[1])
    tr = np.asarray(t) * math.sqrt(g / H)
    sel &= (ts >= tr[0]) & (ts <= tr[-1])
    if not sel.any():
        return float("nan"), float("nan")
    ps = np.interp(ts[sel], tr, np.asarray(p) / (rho0 * g * H))
    inside = (ps >= lo[sel]) & (ps <= hi[sel])
    return float(inside.mean()), float(np.sqrt(np.mean((ps - med[sel]) ** 2)))


def artificial_viscosity(scene, c0):
    """Kinematic viscosity nu = alpha h c0 / 8 of the artificial viscosity of a resolved
    scene run at sound speed ``c0`` (m^2/s), h = h_over_dx dx (docs/model.md, the time
    step's viscous limit)."""
    num = scene["numerics"]
    return num["alpha"] * num["h_over_dx"] * num["dx"] * c0 / 8.0


def spatial_decay(t, eta, x, period, depth, g=9.81):
    """Spatial and temporal decay rates of a progressive regular wave along a row of gauges.

    Each gauge's first-harmonic amplitude a_p (:func:`harmonics`) is fitted by least squares
    as ln a_p = ln a_0 - kappa x_p. kappa (1/m) is the spatial rate. The temporal rate is
    gamma = kappa c_g, with c_g from linear dispersion. A viscous wave decays at
    gamma = 2 nu k^2 (Lamb 1932, Hydrodynamics, ch. XI). With many gauges spread over more
    than a wavelength, a weak reflected wave (amplitude K_r a) biases kappa by far less than
    K_r / L, because its partial-standing ripple, of period L / 2, averages out.

    Returns a dict with ``kappa`` (1/m), ``gamma`` (1/s), ``a0`` (m, the fit at x = 0),
    ``amplitudes`` (m, per gauge) and ``residual`` (rms of ln a about the line).
    """
    from .waves import group_velocity
    x = np.asarray(x, dtype=np.float64)
    a = np.array([harmonics(t, e, period, n=1)[1][0] for e in eta])
    basis = np.stack([np.ones_like(x), x], axis=1)
    (ln_a0, slope), *_ = np.linalg.lstsq(basis, np.log(a), rcond=None)
    residual = float(np.sqrt(np.mean((basis @ np.array([ln_a0, slope]) - np.log(a)) ** 2)))
    kappa = -float(slope)
    return {"kappa": kappa, "gamma": kappa * group_velocity(period, depth, g),
            "a0": float(np.exp(ln_a0)), "amplitudes": a, "residual": residual}


def mechanical_energy(x, z, u, w, m, g):
    """Kinetic and potential energy per unit width, sum m |u|^2 / 2 and sum m g z (J/m)."""
    return float(0.5 * np.sum(m * (u * u + w * w))), float(np.sum(m * g * z))


def lattice_disorder(x, z, dx):
    """Spread of the nearest-neighbour distance, std(d_nn) / dx: 0 on the initial lattice,
    growing as the particles lose their order (O(N^2) pairs: for the coarse long runs)."""
    p = np.stack([x, z], axis=1)
    nn = np.empty(len(p))
    for a in range(0, len(p), 512):
        d2 = np.sum((p[a:a + 512, None, :] - p[None, :, :]) ** 2, axis=2)
        idx = np.arange(a, min(a + 512, len(p)))
        d2[idx - a, idx] = np.inf
        nn[a:a + 512] = np.sqrt(d2.min(axis=1))
    return float(np.std(nn) / dx)


def period_drift(t, y, omega_guess, periods_per_window=10):
    """Periods of an oscillation window by window: the mean spacing of the up-crossings of
    the window's mean level (times interpolated linearly) by the record low-passed to
    1.5-2.5 times the expected frequency (:func:`lowpass`), within each window of
    ``periods_per_window`` periods.  Returns ``(window centres, periods)``; a window with
    fewer than two crossings is left out (no fit, so a decayed or broken record cannot
    mislead it)."""
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    ok = np.isfinite(y)
    t, y = t[ok], y[ok]
    # the acoustic noise of a pressure record crosses its mean many times a period
    f0 = omega_guess / (2 * math.pi)
    y = lowpass(t, y, 1.5 * f0, 2.5 * f0)
    span = periods_per_window * 2 * math.pi / omega_guess
    centres, periods = [], []
    t0 = t[0]
    while t0 + span <= t[-1] + 1e-9:
        sel = (t >= t0) & (t < t0 + span)
        tw, yw = t[sel], y[sel] - np.mean(y[sel])  # the window's own mean level
        up = np.flatnonzero((yw[:-1] < 0) & (yw[1:] >= 0))
        c = tw[up] - yw[up] * (tw[up + 1] - tw[up]) / (yw[up + 1] - yw[up])
        if len(c) >= 3:
            centres.append(t0 + 0.5 * span)
            periods.append((c[-1] - c[0]) / (len(c) - 1))
        t0 += span
    return np.array(centres), np.array(periods)


def sea_state(t, eta, f_min=None, smooth=8):
    """Statistics of a surface-elevation record (uniform samples): the spectral height
    Hm0 = 4 sqrt(m0), the peak period Tp (of the periodogram averaged over ``smooth``
    neighbouring bins), the mean period T_m01 = m0 / m1 (moments m_k = sum f^k S df over
    f >= f_min, default the record's lowest resolved frequency), and H_1/3, the mean of the
    highest third of the zero-down-crossing wave heights.  The spectrum is the plain
    (boxcar) one-sided periodogram, S = 2 |FFT|^2 dt / n, whose sum S df is the record's
    variance (Parseval): m0 needs no window correction.  Returns a dict, and (f, S).
    """
    t = np.asarray(t, dtype=np.float64)
    eta = np.asarray(eta, dtype=np.float64) - np.mean(eta)
    n_s = len(eta)
    dt = (t[-1] - t[0]) / max(n_s - 1, 1)
    S = 2.0 * np.abs(np.fft.rfft(eta)) ** 2 * dt / n_s
    S[0] *= 0.5
    if n_s % 2 == 0:
        S[-1] *= 0.5
    f = np.fft.rfftfreq(n_s, dt)
    f_min = f[1] if f_min is None else f_min
    band = f >= f_min
    df = f[1] - f[0]
    m0 = float(np.sum(S[band]) * df)
    m1 = float(np.sum(S[band] * f[band]) * df)
    n = max(int(smooth), 1)
    k = (len(S) // n) * n
    Sb = S[:k].reshape(-1, n).mean(axis=1)
    fb = f[:k].reshape(-1, n).mean(axis=1)
    keep = fb >= f_min
    tp = 1.0 / fb[keep][int(np.argmax(Sb[keep]))] if keep.any() else float("nan")
    down = np.flatnonzero((eta[:-1] > 0) & (eta[1:] <= 0))
    heights = np.array([eta[a:b].max() - eta[a:b].min() for a, b in zip(down[:-1], down[1:])])
    h13 = float(np.mean(np.sort(heights)[::-1][:max(len(heights) // 3, 1)])) if len(heights) else float("nan")
    return {"Hm0": float(4.0 * math.sqrt(m0)), "Tp": float(tp), "Tm01": float(m0 / m1),
            "H13": h13, "waves": int(len(heights))}, (f, S)


def harmonic_drift(t, y, period, window_periods=2):
    """First-harmonic amplitude of y in consecutive windows of ``window_periods`` periods:
    ``(window centres, amplitudes)`` (least-squares fits, :func:`harmonics`)."""
    span = window_periods * period
    centres, amps = [], []
    t0 = t[0]
    while t0 + span <= t[-1] + 1e-9:
        sel = (t >= t0) & (t < t0 + span)
        if sel.sum() > 8:
            _, amp, _ = harmonics(t[sel], y[sel], period, n=3)
            centres.append(t0 + 0.5 * span)
            amps.append(amp[0])
        t0 += span
    return np.array(centres), np.array(amps)


def _window_fits(t, eta, x, period, depth, span, window_periods, g):
    """:func:`incident_reflected` in windows of ``window_periods`` periods stepped by one
    period from ``span[0]`` while they end by ``span[1]``: ``(centres, c_i, c_r)``, the
    complex amplitudes NaN for a window of fewer than 8 samples."""
    tc, ci, cr = [], [], []
    t0 = span[0]
    while t0 + window_periods * period <= span[1] + 1e-9:
        sel = (t >= t0) & (t < t0 + window_periods * period)
        if sel.sum() >= 8:
            fit = incident_reflected(t[sel], eta[:, sel], x, period, depth, g)
            ci.append(fit["c_i"])
            cr.append(fit["c_r"])
        else:
            ci.append(complex("nan"))
            cr.append(complex("nan"))
        tc.append(t0 + 0.5 * window_periods * period)
        t0 += period
    return np.array(tc), np.array(ci, dtype=np.complex128), np.array(cr, dtype=np.complex128)


def incident_drift(t, eta, x, period, depth, span, reference, window_periods=4, g=9.81):
    """How the incident first harmonic at a group of wave gauges changes over a run.

    The incident amplitude |c_i| (:func:`incident_reflected`) in windows of
    ``window_periods`` periods stepped by one period over ``span`` (t0, t1), over its value
    in the ``reference`` window (t0, t1): in a flume whose far end absorbs, a wave that the
    paddle makes the same all along and that travels through a medium that does not change
    reads 1 in every window, up to the fits' scatter.  Returns a dict ``times`` (window
    centres), ``ratio`` (|c_i| / reference), ``a_reference`` (m) and ``K_r`` (|c_r| / |c_i|
    per window: what comes back from the far end, at the gauges).
    """
    t = np.asarray(t)
    eta = np.asarray(eta)
    sel = (t >= reference[0]) & (t <= reference[1])
    a_ref = incident_reflected(t[sel], eta[:, sel], x, period, depth, g)["a_i"]
    tc, ci, cr = _window_fits(t, eta, x, period, depth, span, window_periods, g)
    return {"times": tc, "ratio": np.abs(ci) / a_ref, "a_reference": float(a_ref),
            "K_r": np.abs(cr) / np.abs(ci)}


def paddle_reflection(t, eta, x, period, depth, before, after, window_periods=2, g=9.81):
    """Reflection coefficient of a wavemaker at its design frequency, from wave gauges at
    ``x`` (m from the paddle's mean face) in front of it.

    In ``before`` (t0, t1) only the generated wave has passed the gauges: its incident
    complex amplitude at x = 0 is c_g (:func:`incident_reflected`).  In ``after`` the far
    end's reflection has come back; in windows of ``window_periods`` periods, stepped by
    one period, each window gives c_i(n) and c_r(n), both referred to x = 0.  At the paddle
    the incident wave is what it generates plus what it re-reflects,
    c_i(t_n) = c_g + R c_r(t_n - l), where the lag l is the reflected wave's round trip
    between the gauges' centre and the paddle at the group velocity (c_r linearly
    interpolated between window centres); R is the least-squares fit over the windows and
    K_p = |R|.  The fit uses how the amplitudes of a
    flume that beats and resonates vary from window to window; one long window's ratio
    cannot tell the re-reflection from the resonance's growth.

    Returns a dict: ``K_p``, ``R`` (complex, as ``[re, im]``), ``fit_residual`` (rms misfit
    over |c_g|), ``a_generated``, ``a_incident_after`` and ``a_reflected_after`` (means over
    the windows, m), ``K_wall_after`` (their ratio) and ``windows``.
    """
    from .waves import group_velocity
    t = np.asarray(t)
    eta = np.asarray(eta)
    x = np.asarray(x, dtype=np.float64)
    nan = {"K_p": float("nan"), "R": [float("nan")] * 2, "fit_residual": float("nan"),
           "a_generated": float("nan"), "a_incident_after": float("nan"),
           "a_reflected_after": float("nan"), "K_wall_after": float("nan"), "windows": 0}
    sel = (t >= before[0]) & (t <= before[1])
    if sel.sum() < 8:
        return nan
    c_g = incident_reflected(t[sel], eta[:, sel], x, period, depth, g)["c_i"]
    lag = 2.0 * float(np.mean(x)) / group_velocity(period, depth, g)
    tc, ci, cr = _window_fits(t, eta, x, period, depth, after, window_periods, g)
    if np.isnan(ci).any():
        return nan
    use = tc - lag >= tc[0] if len(tc) else tc > 0
    if use.sum() < 2:
        return nan
    # the reflected amplitude one round trip earlier, between window centres
    q = (np.interp(tc[use] - lag, tc, cr.real) + 1j * np.interp(tc[use] - lag, tc, cr.imag))
    y = ci[use] - c_g
    R = complex(np.sum(y * np.conj(q)) / np.sum(np.abs(q) ** 2))
    resid = float(np.sqrt(np.mean(np.abs(y - R * q) ** 2)) / abs(c_g))
    a_i, a_r = float(np.mean(np.abs(ci))), float(np.mean(np.abs(cr)))
    return {"K_p": abs(R), "R": [R.real, R.imag], "fit_residual": resid,
            "a_generated": float(abs(c_g)), "a_incident_after": a_i,
            "a_reflected_after": a_r, "K_wall_after": a_r / a_i, "windows": int(len(y))}


def packet_energy(t, eta, period, span):
    """A wave packet's first-harmonic energy at one gauge: sum |a_n|^2 over one-period
    windows stepped by a quarter period whose centres lie in ``span`` (t0, t1), a_n each
    window's first-harmonic amplitude (:func:`harmonics`, m).  Where one packet at a time
    passes the gauge, the ratio of two passes' energies is the square of their amplitude
    ratio, however the packet disperses on the way (linear waves keep their energy).
    Returns ``(energy, peak)``: the sum (m^2) and the largest a_n (m)."""
    t = np.asarray(t)
    eta = np.asarray(eta)
    amps = []
    t0 = span[0] - 0.5 * period
    while t0 + 0.5 * period <= span[1] + 1e-9:
        sel = (t >= t0) & (t < t0 + period)
        # only whole windows: a part of a period does not hold three harmonics apart
        if t0 >= t[0] and t0 + period <= t[-1] and sel.sum() >= 8:
            amps.append(harmonics(t[sel], eta[sel], period, n=3)[1][0])
        t0 += 0.25 * period
    amps = np.array(amps)
    if len(amps) == 0:
        return float("nan"), float("nan")
    return float(np.sum(amps ** 2)), float(amps.max())


def incident_reflected_spectrum(t, eta, x, depth, f_band=None, g=9.81):
    """Incident and reflected spectra of an irregular sea from three (or more) wave gauges
    at ``x``, frequency by frequency (Mansard and Funke 1980; docs/oracles.md section 8).

    Each gauge's record (uniform samples, the same times) is Fourier transformed; at every
    frequency f of the transform, with k from linear dispersion at f, the gauges' complex
    amplitudes c_p (eta_p ~ Re{c_p e^(-i w t)}) are fitted by least squares as
    c_p = A_I e^(i k x_p) + A_R e^(-i k x_p).  Where the gauges cannot separate the two
    (the smallest singular value of that 3 x 2 system under 0.1 of the largest, i.e. some
    k (x_q - x_p) near a multiple of pi) the bin is left out.  The spectra are one-sided
    periodograms as in :func:`sea_state` (sum S df = variance).

    Returns a dict: ``f``, ``S_i``, ``S_r`` (arrays, NaN where left out), ``K_r`` =
    sqrt(m0_R / m0_I) over ``f_band`` (default: every resolved bin), ``K_r_f`` (per bin),
    and ``kept`` (the fraction of the band's incident energy in the bins kept).
    """
    from .waves import wavenumber
    t = np.asarray(t, dtype=np.float64)
    eta = np.asarray(eta, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    n_s = eta.shape[1]
    dt = (t[-1] - t[0]) / max(n_s - 1, 1)
    # conj: numpy's transform multiplies by e^(-i w t), the amplitudes here by e^(+i w t)
    C = np.conj(np.fft.rfft(eta - eta.mean(axis=1, keepdims=True), axis=1)) * (2.0 / n_s)
    f = np.fft.rfftfreq(n_s, dt)
    df = f[1] - f[0]
    S_i = np.full(len(f), np.nan)
    S_r = np.full(len(f), np.nan)
    for q in range(1, len(f)):
        k = wavenumber(1.0 / f[q], depth, g)
        B = np.stack([np.exp(1j * k * x), np.exp(-1j * k * x)], axis=1)
        sv = np.linalg.svd(B, compute_uv=False)
        if sv[-1] < 0.1 * sv[0]:
            continue
        (ai, ar), *_ = np.linalg.lstsq(B, C[:, q], rcond=None)
        # a component of amplitude a holds a^2 / 2 of variance in its bin of width df
        S_i[q] = 0.5 * abs(ai) ** 2 / df
        S_r[q] = 0.5 * abs(ar) ** 2 / df
    lo, hi = (f[1], f[-1]) if f_band is None else f_band
    band = (f >= lo) & (f <= hi)
    ok = band & np.isfinite(S_i)
    m0_i, m0_r = float(np.sum(S_i[ok]) * df), float(np.sum(S_r[ok]) * df)
    with np.errstate(invalid="ignore", divide="ignore"):
        K_f = np.sqrt(S_r / S_i)
    # the share of the incident energy the kept bins hold, from the gauges' mean spectrum
    S_mean = np.mean(np.abs(C) ** 2, axis=0)
    kept = float(np.sum(S_mean[ok]) / np.sum(S_mean[band])) if np.sum(S_mean[band]) > 0 else 0.0
    return {"f": f, "S_i": S_i, "S_r": S_r, "K_r": math.sqrt(m0_r / m0_i) if m0_i > 0 else float("nan"),
            "K_r_f": K_f, "kept": kept}


def wall_reflection(t, eta, x, x_wall, period, depth, after, window_periods=2, g=9.81):
    """Reflection coefficient of a wall at its gauges' distance, from wave gauges at ``x``
    in front of it (a regular wave).

    In windows of ``window_periods`` periods stepped by one period over ``after`` (t0, t1),
    each window's incident and reflected complex amplitudes c_i(t_n), c_r(t_n) come from
    :func:`incident_reflected`.  A reflected wave seen at the gauges at t_n was incident
    there one round trip to the wall earlier, lag = 2 (x_wall - mean x) / c_g, so each
    window's ratio K_n = |c_r(t_n)| / |c_i(t_n - lag)| (c_i linearly interpolated between
    window centres) holds in a flume whose incident wave still grows or beats, where the
    same window's |c_r| / |c_i| does not.  K_n includes the loss over the round trip's
    2 (x_wall - mean x) of propagation.

    Returns a dict: ``K`` (mean of K_n), ``K_se`` (its standard error), ``K_windows`` (the
    K_n), ``times`` (their t_n), ``round_trip`` (m) and ``a_incident`` (mean |c_i| over
    the windows used, m).
    """
    from .waves import group_velocity
    t = np.asarray(t)
    eta = np.asarray(eta)
    x = np.asarray(x, dtype=np.float64)
    trip = 2.0 * (x_wall - float(np.mean(x)))
    lag = trip / group_velocity(period, depth, g)
    tc, ci, cr = _window_fits(t, eta, x, period, depth, (after[0] - lag, after[1]),
                              window_periods, g)
    kept = np.isfinite(ci)
    tc, ci, cr = tc[kept], np.abs(ci[kept]), np.abs(cr[kept])
    use = (tc >= after[0] + 0.5 * window_periods * period) & (tc - lag >= tc[0]) \
        if len(tc) else tc > 0
    if use.sum() < 2:
        nan = float("nan")
        return {"K": nan, "K_se": nan, "K_windows": np.array([]), "times": np.array([]),
                "round_trip": trip, "a_incident": nan}
    earlier = np.interp(tc[use] - lag, tc, ci)
    K = cr[use] / earlier
    return {"K": float(np.mean(K)), "K_se": float(np.std(K, ddof=1) / math.sqrt(len(K))),
            "K_windows": K, "times": tc[use], "round_trip": trip,
            "a_incident": float(np.mean(earlier))}


def transfer_gain(t, eta, eta_ref, bands):
    """Gain of a record against a reference record of the same times, band by band.

    With E(f), L(f) the transforms of the record and of the reference (uniform samples),
    the gain over a band is the least-squares factor of E on L there,
    sum Re(E conj L) / sum |L|^2, and the coherence |sum E conj L| / sqrt(sum |E|^2
    sum |L|^2) says how much of the record the reference explains (1: all of it, up to
    that factor).  Against the linear prediction of an irregular sea at a gauge
    (:meth:`psph.waves.IrregularPiston.eta_linear`) the gain is the share of each band's
    amplitude that was generated and kept, phase by phase, free of the sampling scatter
    of a short record's spectrum.  Returns ``(gains, coherences)``, one per band (NaN for
    a band without reference energy).
    """
    E = np.fft.rfft(np.asarray(eta, dtype=np.float64) - np.mean(eta))
    L = np.fft.rfft(np.asarray(eta_ref, dtype=np.float64) - np.mean(eta_ref))
    n = len(eta)
    f = np.fft.rfftfreq(n, (t[-1] - t[0]) / max(n - 1, 1))
    gains, coh = [], []
    for lo, hi in bands:
        b = (f >= lo) & (f < hi)
        ll = float(np.sum(np.abs(L[b]) ** 2))
        if ll <= 0.0:
            gains.append(float("nan"))
            coh.append(float("nan"))
            continue
        cross = np.sum(E[b] * np.conj(L[b]))
        gains.append(float(cross.real / ll))
        coh.append(float(abs(cross) / math.sqrt(ll * float(np.sum(np.abs(E[b]) ** 2)))))
    return np.array(gains), np.array(coh)
