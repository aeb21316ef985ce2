"""Paddle motion from a file (wavemaker.type = "file"): the spline, a run, bad files."""
import numpy as np
import pytest

from psph import cli
from psph import scene as S
from psph.simulation import Simulation, piston_motion
from psph.waves import PistonFile


def _stroke_file(path, dt=1e-3, t_end=10.0):
    """The shipped small breakwater's stroke (Madsen second order, one-period ramp) sampled
    every dt, written as a CSV with a header: what a laboratory's paddle record looks like."""
    _, sc = S.load("vertical_breakwater_small")
    sig = piston_motion(sc)
    t = np.arange(0.0, t_end + dt, dt)
    with open(path, "w") as fh:
        fh.write("t_s,x_m\n")
        for ti in t:
            fh.write(f"{float(ti)!r},{float(sig(ti)[0])!r}\n")
    return sig


def test_spline_reproduces_the_analytic_stroke(tmp_path):
    """Sampled every 1 ms, the spline gives X, U, A of the analytic stroke within 1e-10,
    1e-7 and 1e-4 of their largest values (measured 1.6e-11, 6.2e-9, 7.5e-6: the cubic
    spline's dt^4, dt^3 and dt^2 errors)."""
    sig = _stroke_file(tmp_path / "stroke.csv")
    from psph.io.output import read_stroke
    f = PistonFile(*read_stroke(tmp_path / "stroke.csv"))
    q = np.random.default_rng(0).uniform(0.0, 9.5, 2000)
    a = np.array([sig(t) for t in q])
    b = np.array([f(t) for t in q])
    err = np.abs(a - b).max(axis=0) / np.abs(a).max(axis=0)
    assert err[0] < 1e-10 and err[1] < 1e-7 and err[2] < 1e-4, err
    assert f(-1.0) == (0.0, 0.0, 0.0) and f(20.0)[1:] == (0.0, 0.0)


def test_a_run_from_the_file_reproduces_the_regular_wave_run(tmp_path):
    """200 steps (0.2 s, the paddle moving) of the small breakwater driven by the file of its
    own stroke: time, particles and gauges agree with the analytic-stroke run to 1e-9 of
    their scales (the spline's error, not round-off: the sampled stroke is not the sine it
    came from)."""
    _stroke_file(tmp_path / "stroke.csv")
    base = ["time.t_end=10", "output.gauge_dt=0"]
    runs = {}
    for kind, sets in (("signal", []), ("file", ["wavemaker.type=file",
                                                  f"wavemaker.file={tmp_path / 'stroke.csv'}"])):
        _, sc = S.load("vertical_breakwater_small", base + sets)
        sim = Simulation(sc)
        ps = []
        for _ in range(200):
            s = sim.step()
            ps.append(sim.sample_gauges(s))
        runs[kind] = (sim, np.array(ps))
    (a, pa), (b, pb) = runs["signal"], runs["file"]
    assert a.t == pytest.approx(b.t, rel=1e-9) and a.t > 0.15
    assert np.abs(a.x - b.x).max() < 1e-9 * a.dx
    assert np.abs(a.u - b.u).max() < 1e-9 * a.c0
    assert np.abs(a.rho - b.rho).max() < 1e-9 * a.rho0
    # gauges at or below the SWL; one above it (profile:z1.1) sits at the water's edge, where
    # the wet/dry decision of the gauge flips on differences of 1e-13 m (0 Pa against 141 Pa
    # at step 195 when this was written): a discontinuity of the gauge, not of the paddle
    wet = [i for i, n in enumerate(a.gauges.names) if float(n.rsplit(":z", 1)[1]) <= 1.0]
    assert np.abs(pa[:, wet] - pb[:, wet]).max() < 1e-9 * np.abs(pa).max()


@pytest.mark.parametrize("text, expect", [
    ("t,x\n0,0\n0.1,0.001\n0.05,0.002\n0.2,0\n", "line 4: t = 0.05 s does not come after"),
    ("0 0\n0.1 nan\n0.2 0\n0.3 0\n", "line 2: '0.1 nan' is not finite"),
    ("# stroke\nt x\n0 0\n0.1 0.001\nabc def\n0.3 0\n", "line 5: 'abc def' is not two numbers"),
    ("0,0,1\n", "line 1: 3 columns"),
    ("0,0\n0.1,0\n", "2 samples, at least 4 needed"),
    ("0,0\n0.1,0\n0.2,0\n0.3,0\n", "ends at t = 0.3 s, before time.t_end = 9.5 s"),
    ("0.5,0\n5,0\n8,0\n10,0\n", "starts at t = 0.5 s"),
    ("0,0.01\n5,0\n8,0\n10,0\n", "X(0) = 0.01 m"),
])
def test_bad_stroke_files_are_refused_naming_the_line(tmp_path, capsys, text, expect):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    code = cli.main(["check", "vertical_breakwater_small", "--set", "wavemaker.type=file",
                     "--set", f"wavemaker.file={path}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and "wavemaker.file" in err[0] and expect in err[0], err


def test_missing_stroke_file_and_missing_key(tmp_path, capsys):
    for sets, expect in ((["wavemaker.type=file"], "wavemaker.file: required"),
                         (["wavemaker.type=file", f"wavemaker.file={tmp_path / 'none.csv'}"],
                          "no such file"),
                         (["wavemaker.type=file", f"wavemaker.file={tmp_path}"], "is a directory")):
        code = cli.main(["check", "vertical_breakwater_small"] + [a for s in sets
                                                                   for a in ("--set", s)])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 1 and len(err) == 1 and expect in err[0], err


# ---------------------------------------------------------------------------- irregular seas
def test_jonswap_sea_statistics_come_back_from_its_own_record():
    """The linear elevation of a JONSWAP sea (Hs = 0.05 m, Tp = 1.2 s, gamma = 3.3, 400
    components, one repeat period 1/df = 192 s sampled at 50 Hz): sea_state gives Hm0
    within 1e-4, T_m01 within 1e-3 of the components' m0/m1, and Tp within one smoothed
    bin (8 df = 0.042 Hz) of 1.2 s."""
    from psph import analysis
    from psph.waves import IrregularPiston
    ip = IrregularPiston(0.05, 1.2, 0.4, gamma=3.3, seed=1, components=400)
    t = np.arange(0.0, 1.0 / ip.df, 0.02)
    st, _ = analysis.sea_state(t, ip.eta_linear(t))
    m0, m1 = np.sum(ip.S * ip.df), np.sum(ip.S * ip.f * ip.df)
    assert st["Hm0"] == pytest.approx(0.05, rel=1e-4)
    assert st["Tm01"] == pytest.approx(m0 / m1, rel=1e-3)
    assert abs(1.0 / st["Tp"] - 1.0 / 1.2) <= 8 * ip.df
    assert 0.85 < st["H13"] / st["Hm0"] < 1.05 and st["waves"] > 150


def test_irregular_stroke_derivatives_and_spectrum_shape():
    from psph.waves import IrregularPiston, jonswap
    ip = IrregularPiston(0.05, 1.2, 0.4, seed=3, components=100)
    for t in (0.7, 3.1, 17.2):  # inside the 2.4 s ramp and after it
        e = 1e-5
        X0, U0, A0 = ip(t)
        assert (ip(t + e)[0] - ip(t - e)[0]) / (2 * e) == pytest.approx(U0, rel=1e-6, abs=1e-9)
        assert (ip(t + e)[1] - ip(t - e)[1]) / (2 * e) == pytest.approx(A0, rel=1e-5, abs=1e-8)
    f = np.linspace(0.05, 3.0, 3000)
    pm = jonswap(f, 0.1, 2.0, gamma=1.0)
    assert np.trapezoid(pm, f) == pytest.approx(0.1 ** 2 / 16, rel=1e-9)
    assert abs(f[np.argmax(pm)] - 0.5) < 2e-3
    assert np.max(jonswap(f, 0.1, 2.0, 3.3)) / np.max(pm) > 2.0  # the peak enhancement


def test_irregular_run_writes_the_generated_spectrum(tmp_path):
    out = tmp_path / "irr"
    code = cli.main(["run", "vertical_breakwater_small", "--out", str(out),
                     "--set", "wavemaker.type=irregular", "--set", "wavemaker.hs=0.04",
                     "--set", "wavemaker.tp=1.2", "--set", "wavemaker.components=50",
                     "--set", "time.max_steps=5", "--set", "output.particles=false"])
    assert code == 0
    data = np.loadtxt(out / "wavemaker_spectrum.csv", delimiter=",", skiprows=1)
    assert data.shape == (50, 5)
    df = data[1, 0] - data[0, 0]
    assert 4 * np.sqrt(np.sum(data[:, 1]) * df) == pytest.approx(0.04, rel=1e-9)
    assert np.allclose(data[:, 2], np.sqrt(2 * data[:, 1] * df))


# ---------------------------------------------------------------------------- absorption
def test_absorbing_piston_answers_a_reflected_wave_with_the_cancelling_velocity():
    """A gauge 0.3 m in front of the paddle sees the target's first harmonic, the wave the
    correction itself radiates (its velocity x_g/c earlier, over G), and a wave going back
    to the paddle, a_r cos(w t + k x_g + phi).  Once the reflected wave's travel time has
    passed and the band-pass on eta_R has settled, the correction velocity is
    -G a_r cos(w t + phi) (the reflected wave at the paddle, times G = w / m1), within the
    1e-3 of linear interpolation between 10 ms samples; with the target alone it stays 0."""
    from psph.waves import AbsorbingPiston, PistonSignal, biesel_ratio, wavenumber
    T, h, xg, ar, phi = 0.8, 0.54, 0.3, 0.004, 0.7
    target = PistonSignal(0.02, T, h, order=1)
    k, w = wavenumber(T, h), 2 * np.pi / T
    G = w / biesel_ratio(k * h)
    quiet = AbsorbingPiston(target, T, h, xg, leak_periods=1e12)
    loud = AbsorbingPiston(target, T, h, xg, leak_periods=1e12)
    errs = []
    for n in range(1, 1000):
        t = 0.01 * n
        eta_t = quiet.eta_target(t)
        quiet.update(t, t, eta_t)
        own = loud._vc_at(t - loud.delay) / G
        loud.update(t, t, eta_t + own + ar * np.cos(w * t + k * xg + phi))
        if t > 5.0:  # past the band-pass filter's transient (Q = 2: e-folding 0.5 s)
            errs.append(loud.Vc + G * ar * np.cos(w * t + phi))
        assert abs(quiet.Vc) < 1e-15
    assert np.max(np.abs(errs)) < 1e-3 * G * ar
    X, U, A = loud(10.0)
    Xt, Ut, At = target(10.0)
    assert U == pytest.approx(Ut + loud.Vc) and A == At


def test_absorbing_run_restarts_bitwise(tmp_path):
    """The absorber's state (correction, held velocity, the reflected-wave history) is in
    the checkpoint: stopped at step 40 and restarted to 80 gives bitwise the particles of an
    uninterrupted 80-step run."""
    import h5py
    sets = ["numerics.dx=0.027", "time.t_end=10", "output.particles=false",
            "output.gauge_dt=0", "gauge.5={type=\"wave\", name=\"wg_paddle\", x=0.3}",
            "wavemaker.absorption=linear", "wavemaker.absorption_gauge=wg_paddle"]

    def run(out, steps, restart=None):
        argv = ["run", "vertical_breakwater_small", "--out", str(out)]
        if restart:
            argv += ["--restart", str(out)]
        for s in sets + [f"time.max_steps={steps}"]:
            argv += ["--set", s]
        assert cli.main(argv) == 0

    run(tmp_path / "full", 80)
    run(tmp_path / "half", 40)
    run(tmp_path / "half", 80, restart=True)
    with h5py.File(tmp_path / "full" / "checkpoint.h5") as a, \
            h5py.File(tmp_path / "half" / "checkpoint.h5") as b:
        assert a.attrs["step"] == b.attrs["step"] == 80
        assert a.attrs["absorber"] == b.attrs["absorber"]
        for k in ("x", "z", "u", "w", "rho"):
            assert np.array_equal(a[k][...], b[k][...]), k


def test_paddle_reflection_recovers_a_known_re_reflection():
    """Synthetic gauges: a generated wave a_g, then after the far end's reflection a_r
    comes back, the paddle re-reflects K_p a_r: paddle_reflection finds K_p = 0.08 within
    1e-6, and 1 for a paddle that reflects everything."""
    from psph import analysis
    from psph.waves import wavenumber
    T, d = 0.8, 0.54
    k, w = wavenumber(T, d), 2 * np.pi / T
    x = np.array([0.5, 0.62, 0.8])
    t = np.arange(0.0, 40.0, 0.01)
    for K in (0.08, 1.0):
        ag, ar, ph = 0.01, 0.009, 0.4
        late = t > 20.0
        ci = ag + late * K * ar * np.exp(1j * 1.1)
        cr = late * ar * np.exp(1j * ph)
        eta = np.array([np.real((ci * np.exp(1j * k * xp) + cr * np.exp(-1j * k * xp))
                                * np.exp(-1j * w * t)) for xp in x])
        res = analysis.paddle_reflection(t, eta, x, T, d, before=(2, 18), after=(22, 40))
        assert res["K_p"] == pytest.approx(K, rel=1e-6)
        assert res["a_generated"] == pytest.approx(ag, rel=1e-9)
