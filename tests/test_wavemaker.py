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
def _drive_absorber(ab, target, gauges, ar, phi, t_end=10.0, dt=1e-3):
    """Feed an absorber synthetic gauge records as a run does (sampled at the start of each
    step, the command in force from its end).  ``gauges(t, xc, own)`` gives the records at
    t from the correction's displacement xc and its own wave own(x).  Returns the largest
    error of the correction's actual velocity, mid-step, against -G a_r cos(w t + phi)
    after 6 s (past the band-pass's transient: Q = 2, e-folding 0.5 s), over G a_r (or,
    for a_r = 0, the largest correction velocity over the target's velocity amplitude)."""
    w, G = ab.omega, ab.gain
    errs = []
    for n in range(int(t_end / dt)):
        t = n * dt

        def own(x):
            return ab._vc_at(t - x * ab.k / w) / G

        ab.update(t + dt, t, gauges(t, ab._xc(t), own))
        tm = t + 1.5 * dt
        if tm > 6.0:
            errs.append(ab(tm)[1] - target(tm)[1] + G * ar * np.cos(w * tm + phi))
    scale = G * ar if ar > 0 else w * target.A1
    return np.max(np.abs(errs)) / scale


def test_absorbing_piston_answers_a_reflected_wave_with_the_cancelling_velocity():
    """A gauge 0.3 m in front of the paddle sees the target's first harmonic, the wave the
    correction itself radiates (its velocity x_g/c earlier, over G), the evanescent modes of
    the paddle's first-harmonic motion, and a wave going back to the paddle,
    a_r cos(w t + k x_g + phi).  Sampled every 1 ms as a run does, the paddle's correction
    velocity (after its lag, compensated at the design frequency) is -G a_r cos(w t + phi)
    (the reflected wave at the paddle, times G = w / m1) within 1 %; with the target alone
    it stays under 1e-3 of the target's velocity."""
    from psph.waves import AbsorbingPiston, PistonSignal
    T, h, xg, ar, phi = 0.8, 0.54, 0.3, 0.004, 0.7
    target = PistonSignal(0.02, T, h, order=1)
    for amp, tol in ((ar, 0.01), (0.0, 1e-3)):
        ab = AbsorbingPiston(target, T, h, xg, leak_periods=1e12)
        k, w = ab.k, ab.omega

        def gauges(t, xc, own):
            return [ab.eta_target(t) + own(xg) + ab.evanescent * xc
                    + amp * np.cos(w * t + k * xg + phi)]

        assert _drive_absorber(ab, target, gauges, amp, phi) < tol


def test_absorber_correction_has_consistent_kinematics():
    """Between gauge samples the correction's velocity relaxes to the commanded one (a
    first-order lag, solved exactly), so X, U and A of the paddle belong together (U = dX/dt,
    A = dU/dt to round-off of the difference quotients) and U is continuous across updates:
    the ghosts' pressure, which carries A, sees the correction's acceleration."""
    from psph.waves import AbsorbingPiston, PistonSignal
    T, h = 0.8, 0.54
    target = PistonSignal(0.02, T, h, order=1)
    ab = AbsorbingPiston(target, T, h, 0.3, x_far=0.5)
    dt = 1.5e-3
    rng = np.random.default_rng(2)
    t = 0.0
    for n in range(400):
        ab.update(t + dt, t, rng.normal(0, 0.01, 2))
        t += dt
        for s_ in (0.2 * dt, 0.5 * dt, 0.9 * dt):
            e = 1e-7
            X0, U0, A0 = ab(t + s_)
            Xt, Ut, At = target(t + s_)
            assert (ab(t + s_ + e)[0] - ab(t + s_ - e)[0]) / (2 * e) == pytest.approx(U0, abs=1e-7)
            assert (ab(t + s_ + e)[1] - ab(t + s_ - e)[1]) / (2 * e) == pytest.approx(A0, rel=1e-4, abs=1e-4)
        before = ab(t + dt)[1]
        ab.update(t + dt, t, rng.normal(0, 0.01, 2))
        assert ab(t + dt)[1] == pytest.approx(before, abs=1e-12)
        t += dt


def test_separating_absorber_needs_no_model_of_the_generated_wave():
    """Two gauges 0.3 m and 0.5 m in front of the paddle see an incident wave that is NOT
    linear theory's (8 % larger and 0.3 rad late, as a flume's generation may be), the
    correction's own wave, the evanescent modes of the paddle's first-harmonic motion and a
    reflected wave a_r cos(w t + k x + phi).  With ``x_far`` the absorber separates them:
    the correction velocity is -G a_r cos(w t + phi) within 1 %, and with no reflected wave
    it stays under 1e-3 of the target's velocity.  The one-gauge absorber, on the same
    records without a reflected wave, answers the generation error with a correction of
    over 5 % of the target's velocity."""
    from psph.waves import AbsorbingPiston, PistonSignal, biesel_ratio
    T, h, x1, x2, ar, phi = 0.8, 0.54, 0.3, 0.5, 0.004, 0.7
    target = PistonSignal(0.02, T, h, order=1)

    def drive(amp, x_far):
        ab = AbsorbingPiston(target, T, h, x1, leak_periods=1e12, x_far=x_far)
        k, w = ab.k, ab.omega
        a_gen = 1.08 * biesel_ratio(k * h) * target.A1
        ev = {x1: ab.evanescent, x2: getattr(ab, "evanescent_far", 0.0)}

        def gauges(t, xc, own):
            x1_motion = target.A1 * np.sin(w * t) + xc
            out = [a_gen * np.cos(w * t - k * xp - 0.3) + own(xp) + ev[xp] * x1_motion
                   + amp * np.cos(w * t + k * xp + phi) for xp in (x1, x2)]
            return out if x_far is not None else out[:1]

        return _drive_absorber(ab, target, gauges, amp, phi)

    assert drive(ar, x2) < 0.01
    assert drive(0.0, x2) < 1e-3
    assert drive(0.0, None) > 0.05


@pytest.mark.parametrize("mode", ["linear", "separation"])
def test_absorbing_run_restarts_bitwise(tmp_path, mode):
    """The absorber's state (correction, held velocity, the reflected-wave and gauge
    histories) is in the checkpoint: stopped at step 40 and restarted to 80 gives bitwise
    the particles of an uninterrupted 80-step run, for both absorbers."""
    import h5py
    sets = ["numerics.dx=0.027", "time.t_end=10", "output.particles=false",
            "output.gauge_dt=0", "gauge.5={type=\"wave\", name=\"wg_paddle\", x=0.3}",
            "gauge.4={type=\"wave\", name=\"wg_far\", x=0.5}",
            f"wavemaker.absorption={mode}", "wavemaker.absorption_gauge=wg_paddle",
            "wavemaker.absorption_gauge_far=wg_far"]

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


@pytest.mark.parametrize("far, expect", [
    ("0.2", "not farther from the paddle than absorption_gauge"),
    ("0.8", "allowed: |sin(k span)| >= 0.3"),
    ("", "wavemaker.absorption_gauge_far = '': must name a [[gauge]] of type 'wave'")])
def test_separation_gauges_are_checked(tmp_path, capsys, far, expect):
    """The far gauge must be farther than the near one, and not near a multiple of half a
    wavelength (0.50 m at T = 0.8 s, d = 0.54 m) from it: 0.5 m apart is refused."""
    sets = ["gauge.5={type=\"wave\", name=\"wg_paddle\", x=0.3}",
            "wavemaker.absorption=separation", "wavemaker.absorption_gauge=wg_paddle"]
    if far:
        sets += [f"gauge.4={{type=\"wave\", name=\"wg_far\", x={far}}}",
                 "wavemaker.absorption_gauge_far=wg_far"]
    argv = ["check", "vertical_breakwater_small"]
    for s_ in sets:
        argv += ["--set", s_]
    assert cli.main(argv) != 0
    err = capsys.readouterr().err
    assert expect in err and "Traceback" not in err


def test_paddle_reflection_recovers_a_known_re_reflection():
    """Synthetic gauges: a generated wave a_g; after the far end's reflection comes back,
    the paddle re-reflects R = K_p e^(0.7 i) of it one round trip (gauges to paddle and
    back at c_g) later.  With a steady reflected wave paddle_reflection finds K_p within
    1e-6, both for a good absorber (0.08) and a paddle that reflects everything (1).  When
    the reflected amplitude beats by +-50 % over 12 s (as in a resonating flume) the
    window fits smear the envelope over their 1.6 s and K_p comes back within 3 %
    (measured: 2.5 % at 0.08, 0.6 % at 1; half that at a 24 s beat)."""
    from psph import analysis
    from psph.waves import group_velocity, wavenumber
    T, d = 0.8, 0.54
    k, w = wavenumber(T, d), 2 * np.pi / T
    x = np.array([0.5, 0.62, 0.8])
    lag = 2 * x.mean() / group_velocity(T, d)
    t = np.arange(0.0, 40.0, 0.01)
    for beat_depth, tol in ((0.0, 1e-6), (0.5, 0.03)):
        def reflected(t):
            return ((t > 10.0) * 0.009 * np.exp(0.4j)
                    * (1 + beat_depth * np.sin(2 * np.pi * (t - 10.0) / 12.0)))

        for K in (0.08, 1.0):
            ag = 0.01
            ci = ag + K * np.exp(0.7j) * reflected(t - lag)
            cr = reflected(t)
            eta = np.array([np.real((ci * np.exp(1j * k * xp) + cr * np.exp(-1j * k * xp))
                                    * np.exp(-1j * w * t)) for xp in x])
            res = analysis.paddle_reflection(t, eta, x, T, d, before=(2, 9), after=(14, 40))
            assert res["K_p"] == pytest.approx(K, rel=tol)
            assert res["a_generated"] == pytest.approx(ag, rel=1e-9)


def test_evanescent_elevation_is_the_closed_form_sum_and_vanishes_in_shallow_water():
    """E(x) = sum 2 (1 - cos 2 kap h) / (2 kap h + sin 2 kap h) e^(-kap x) (the cos/sin
    analogue of Biesel's ratio, Dean and Dalrymple 1991 section 6.2); 0.2654 at 0.3 m for
    the small breakwater's wave (T = 0.8 s, d = 0.54 m), 0.13 of the progressive m1 there;
    a long wave (kh = 0.1) has under 1 % of m1 at x = h."""
    from psph.waves import (biesel_ratio, evanescent_wavenumbers, piston_evanescent_elevation,
                            wavenumber)
    T, h = 0.8, 0.54
    w = 2 * np.pi / T
    kap = evanescent_wavenumbers(w, h, 200)
    for x in (0.0, 0.1, 0.3):
        closed = np.sum(2 * (1 - np.cos(2 * kap * h)) / (2 * kap * h + np.sin(2 * kap * h))
                        * np.exp(-kap * x))
        assert piston_evanescent_elevation(w, h, x) == pytest.approx(closed, rel=1e-12)
    m1 = biesel_ratio(wavenumber(T, h) * h)
    assert piston_evanescent_elevation(w, h, 0.3) / m1 == pytest.approx(0.135, abs=0.002)
    T_long = 2 * np.pi / (0.1 / h * np.sqrt(9.81 * h))  # kh = 0.1 roughly
    w_long = 2 * np.pi / T_long
    m1_long = biesel_ratio(wavenumber(T_long, h) * h)
    assert abs(piston_evanescent_elevation(w_long, h, h)) < 0.01 * m1_long


@pytest.mark.parametrize("on_bins, tol", [(True, 1e-6), (False, 0.02)])
def test_incident_reflected_spectrum_recovers_a_known_reflection(on_bins, tol):
    """A JONSWAP sea (Hs = 0.05 m, Tp = 1.2 s, d = 0.4 m) plus its reflection with K_r = 0.3
    and random phases, at three gauges 0.2 m and 0.5 m apart (Mansard and Funke's spacing
    for Lp = 1.94 m): the per-frequency separation gives K_r = 0.3 and the incident Hm0
    = 4 sqrt(m0_I) = Hs.  On components that fall on the transform's bins both come back to
    round-off; on the IrregularPiston's own grid (off the bins, so each leaks into its
    neighbours) within 2 %, over 0.7-2 fp, where the kept bins hold over 95 % of the energy."""
    from psph import analysis
    from psph.waves import IrregularPiston, wavenumber
    Hs, Tp, d = 0.05, 1.2, 0.4
    t = np.arange(0.0, 300.0, 0.05)
    sea = IrregularPiston(Hs, Tp, d, seed=3, components=300, f_range=(0.7, 2.0))
    f = sea.f
    if on_bins:
        f = np.round(sea.f * 300.0) / 300.0  # whole cycles in the record
    k = np.array([wavenumber(1.0 / fn, d) for fn in f])
    psi = np.random.default_rng(5).uniform(0, 2 * np.pi, len(f))
    x = np.array([3.67, 3.87, 4.17])
    w = 2 * np.pi * f
    eta = np.array([np.sum(sea.a * np.cos(np.outer(t, w) - k * xp + sea.phase)
                           + 0.3 * sea.a * np.cos(np.outer(t, w) + k * xp + psi), axis=1)
                    for xp in x])
    fp = 1.0 / Tp
    res = analysis.incident_reflected_spectrum(t, eta, x, d, f_band=(0.7 * fp, 2.0 * fp))
    assert res["kept"] > 0.95
    assert res["K_r"] == pytest.approx(0.3, rel=tol)
    ok = np.isfinite(res["S_i"]) & (res["f"] >= 0.7 * fp) & (res["f"] <= 2.0 * fp)
    df = res["f"][1] - res["f"][0]
    m0 = np.sum(res["S_i"][ok]) * df / res["kept"]
    assert 4 * np.sqrt(m0) == pytest.approx(Hs, rel=max(tol, 0.02) if not on_bins else 1e-3)


def test_pair_stroke_of_a_component_with_itself_is_the_regular_wave_theory():
    """second_order_pair_stroke is the cross-term code: for a pair (a, a) it must give twice
    PistonSecondOrder's stroke (written separately, for one frequency and its own products),
    to round-off with the same modes, in deep, intermediate and shallow water; and it is
    symmetric in the two components."""
    from psph.waves import PistonSecondOrder, piston_modes, second_order_pair_stroke
    for T, h, H in ((0.8, 0.54, 0.02), (1.6, 0.3, 0.04), (3.0, 0.3, 0.02)):
        ref = PistonSecondOrder(H, T, h, modes=60)
        w, X = 2 * np.pi / T, 1j * ref.A1
        k, A = piston_modes(w, X, h, 60)
        st = second_order_pair_stroke(w, k, A, X, [w], k[None], A[None], [X], h)
        assert 0.5 * st[0] == pytest.approx(ref.stroke, rel=1e-10)
        w2, X2 = 1.2 * w, 0.7 * np.exp(0.3j) * ref.A1
        k2, A2 = piston_modes(w2, X2, h, 60)
        ab = second_order_pair_stroke(w, k, A, X, [w2], k2[None], A2[None], [X2], h)
        ba = second_order_pair_stroke(w2, k2, A2, X2, [w], k[None], A[None], [X], h)
        assert ab[0] == pytest.approx(ba[0], rel=1e-10)


def test_second_order_irregular_stroke():
    """irregular_order = 2: a one-component sea's superharmonic stroke is the regular wave's
    (PistonSecondOrder with 400 modes) within 1e-3 (Richardson over 10 and 20 modes); a
    40-component sea's stroke has exact derivatives and puts its second-order content on
    the sum and difference grids."""
    from psph.waves import IrregularPiston, PistonSecondOrder
    one = IrregularPiston(0.05, 1.2, 0.4, components=1, f_range=(0.999, 1.001), order=2)
    ref = PistonSecondOrder(2 * one.a[0], 1.0 / one.f[0], 0.4, modes=400)
    X = one.b[0] * np.exp(-1j * one.phase[0])
    (w_sup, Y_sup), (w_sub, Y_sub) = one.second
    assert w_sup[0] == pytest.approx(2 * one.omega[0]) and len(w_sub) == 0
    assert Y_sup[0] == pytest.approx(ref.stroke * (X / (1j * ref.A1)) ** 2, rel=1e-3)
    sea = IrregularPiston(0.05, 1.2, 0.4, seed=2, components=40, order=2)
    first = IrregularPiston(0.05, 1.2, 0.4, seed=2, components=40, order=1)
    (w_sup, _), (w_sub, _) = sea.second
    m = w_sub / (2 * np.pi * sea.df)
    assert np.allclose(np.diff(w_sup) / (2 * np.pi), sea.df) and np.allclose(m, np.round(m))
    for t in (1.0, 7.3, 30.0):
        e = 1e-5
        X0, U0, A0 = sea(t)
        assert (sea(t + e)[0] - sea(t - e)[0]) / (2 * e) == pytest.approx(U0, rel=1e-6, abs=1e-9)
        assert (sea(t + e)[1] - sea(t - e)[1]) / (2 * e) == pytest.approx(A0, rel=1e-5, abs=1e-8)
        assert X0 != first(t)[0]


def test_absorption_gain_cancels_that_share_of_the_reflected_wave():
    """absorption_gain = K_s: a paddle that held still reflects K_s of an incoming wave is
    cancelled by U_c = -K_s G eta_R; the separating absorber's correction velocity is
    -0.8 G a_r cos(w t + phi) within 1 % for K_s = 0.8, and a gain above 1 is refused."""
    from psph.waves import AbsorbingPiston, PistonSignal, biesel_ratio
    T, h, x1, x2, ar, phi = 0.8, 0.54, 0.3, 0.5, 0.004, 0.7
    target = PistonSignal(0.02, T, h, order=1)
    ab = AbsorbingPiston(target, T, h, x1, leak_periods=1e12, x_far=x2, share=0.8)
    k, w = ab.k, ab.omega
    a_gen = biesel_ratio(k * h) * target.A1

    def gauges(t, xc, own):
        x1_motion = target.A1 * np.sin(w * t) + xc
        return [a_gen * np.cos(w * t - k * xp) + own(xp) + ev * x1_motion
                + ar * np.cos(w * t + k * xp + phi)
                for xp, ev in ((x1, ab.evanescent), (x2, ab.evanescent_far))]

    assert _drive_absorber(ab, target, gauges, 0.8 * ar, phi) < 0.01
    assert cli.main(["check", "vertical_breakwater_small", "--set",
                     "wavemaker.absorption_gain=1.5"]) != 0


def test_wall_reflection_recovers_a_known_coefficient_while_the_incident_wave_grows():
    """Synthetic gauges 0.8-1.1 m in front of a wall: the incident amplitude grows by 30 %
    over 10 s (a flume still filling in) and the wall sends back K = 0.9 e^(1.1 i) of it
    one round trip (2 x 0.96 m at c_g) later.  wall_reflection's lagged ratio finds K
    within 0.5 % (the window fits smear the growth over 1.6 s; measured 0.1 %), where the
    same window's |c_r| / |c_i| is 8 % off."""
    from psph import analysis
    from psph.waves import group_velocity, wavenumber
    T, d, K = 0.8, 0.54, 0.9
    k, w = wavenumber(T, d), 2 * np.pi / T
    x = np.array([2.9, 3.02, 3.2])
    x_wall = 4.0
    lag = 2 * (x_wall - x.mean()) / group_velocity(T, d)
    t = np.arange(0.0, 20.0, 0.01)

    def incident(t):
        return 0.01 * (1 + 0.3 * np.clip((t - 5.0) / 10.0, 0.0, 1.0)) * np.exp(0.3j)

    ci = incident(t)
    cr = K * np.exp(1.1j) * incident(t - lag)
    eta = np.array([np.real((ci * np.exp(1j * k * xp) + cr * np.exp(-1j * k * xp))
                            * np.exp(-1j * w * t)) for xp in x])
    res = analysis.wall_reflection(t, eta, x, x_wall, T, d, after=(8.0, 14.0))
    assert res["K"] == pytest.approx(K, rel=5e-3)
    assert res["round_trip"] == pytest.approx(2 * (x_wall - x.mean()))
    same = analysis.incident_reflected(t[(t >= 8) & (t < 14)], eta[:, (t >= 8) & (t < 14)],
                                       x, T, d)["K_r"]
    assert abs(same / K - 1) > 0.05


def test_linear_sea_prediction_is_the_pistons_wave_in_phase_with_its_velocity():
    """eta_linear at the paddle is each component's Biesel wave m1 b cos(w t + phi + pi/2),
    in phase with the piston velocity -b w sin(w t + phi); at x it is that wave k x later in
    phase (one component: eta(t, x) = eta(t - x / c, 0))."""
    from psph.waves import IrregularPiston, biesel_ratio
    ip = IrregularPiston(0.05, 1.2, 0.4, seed=2, components=30)
    t = np.linspace(10.0, 20.0, 501)
    m1 = np.array([biesel_ratio(k * 0.4) for k in ip.k])
    u = -(ip.b * ip.omega) * np.sin(np.outer(t, ip.omega) + ip.phase)
    assert np.allclose(ip.eta_linear(t), u @ (m1 / ip.omega), rtol=0, atol=1e-12)
    one = IrregularPiston(0.05, 1.2, 0.4, seed=2, components=1)
    c = one.omega[0] / one.k[0]
    assert np.allclose(one.eta_linear(t, 1.3), one.eta_linear(t - 1.3 / c), rtol=0, atol=1e-12)


def test_transfer_gain_finds_each_bands_factor_and_its_coherence():
    """A record that is 0.8 of the reference's 0.5-0.7 Hz part, all of its 0.9-1.1 Hz part
    plus as much uncorrelated energy, and nothing of its 1.3-1.5 Hz part: gains 0.8 (to
    1e-9: whole cycles in the record), about 1 (the uncorrelated part's projection on 40
    components scatters it) and 0; coherences 1 and about 1/sqrt 2."""
    from psph import analysis
    t = np.arange(0.0, 200.0, 0.02)

    def band(lo, hi, n, seed):
        r = np.random.default_rng(seed)
        f = np.arange(lo, hi, 1 / 200.0)[:n]
        return np.sum(np.cos(2 * np.pi * np.outer(t, f) + r.uniform(0, 2 * np.pi, len(f))), axis=1)

    a, b, c = band(0.5, 0.7, 40, 1), band(0.9, 1.1, 40, 2), band(1.3, 1.5, 40, 3)
    noise = band(0.9, 1.1, 40, 5)
    rec = 0.8 * a + b + noise
    G, C = analysis.transfer_gain(t, rec, a + b + c, [(0.5, 0.7), (0.9, 1.1), (1.3, 1.5)])
    assert G[0] == pytest.approx(0.8, abs=1e-9) and C[0] == pytest.approx(1.0, abs=1e-9)
    assert G[1] == pytest.approx(1.0, abs=0.25) and 0.5 < C[1] < 0.9
    assert abs(G[2]) < 1e-9


def test_spatial_decay_recovers_a_known_damping_past_a_weak_reflection():
    """Synthetic gauges every 0.2 m over 0.5-4.5 m: a T = 0.8 s wave in d = 0.4 m that
    decays as e^(-kappa x), kappa = 0.12 1/m, with a reflected wave of 3 % at an arbitrary
    phase (the damping zone's measured K_r at this period is 0.3-3 %, docs/validation/
    wavemaker.md).  The 21-gauge fit must return kappa within 0.001 1/m (under 1 %): the
    reflection's ripple, of period L/2, leaves at most 1.4e-4 1/m over a sweep of its phase
    (measured), so the tolerance is seven times that; gamma = kappa c_g."""
    from psph import analysis
    from psph.waves import group_velocity, wavenumber
    T, d, kappa = 0.8, 0.4, 0.12
    k, w = wavenumber(T, d), 2 * np.pi / T
    t = np.arange(0.0, 15.0, 0.01)
    x = np.round(np.arange(0.5, 4.51, 0.2), 2)
    for phi in (0.0, 1.3, 2.9, 4.4):
        eta = [0.01 * np.exp(-kappa * xp) * (np.cos(w * t - k * xp)
                                              + 0.03 * np.cos(w * t + k * xp + phi))
               for xp in x]
        fit = analysis.spatial_decay(t, eta, x, T, d)
        assert abs(fit["kappa"] - kappa) < 0.001, (phi, fit["kappa"])
        assert fit["gamma"] == pytest.approx(fit["kappa"] * group_velocity(T, d))
        assert fit["a0"] == pytest.approx(0.01, rel=0.02)
    # no decay, no reflection: kappa is zero to round-off
    flat = analysis.spatial_decay(t, [0.01 * np.cos(w * t - k * xp) for xp in x], x, T, d)
    assert abs(flat["kappa"]) < 1e-9


def test_a_packet_stroke_ramps_down_and_then_rests():
    """wavemaker.duration: the stroke is the continuous one up to the duration, its U and A
    are X's derivatives through the ramp down (central differences within 1e-6 of the
    largest value), and from duration + ramp on the paddle rests at X = U = A = 0."""
    from psph.waves import PistonSignal
    T = 0.8
    cont = PistonSignal(0.02, T, 0.54)
    pack = PistonSignal(0.02, T, 0.54, duration=6 * T)
    for t in np.linspace(0.0, 6 * T, 97):
        assert pack(t) == cont(t)
    assert all(pack(t) == (0.0, 0.0, 0.0) for t in (7 * T, 7 * T + 0.3, 30.0))
    eps = 1e-6
    q = np.linspace(5.5 * T, 7.2 * T, 301)
    X = np.array([pack(t) for t in q])
    dX = np.array([(pack(t + eps)[0] - pack(t - eps)[0]) / (2 * eps) for t in q])
    dU = np.array([(pack(t + eps)[1] - pack(t - eps)[1]) / (2 * eps) for t in q])
    assert np.abs(dX - X[:, 1]).max() < 1e-6 * np.abs(X[:, 1]).max()
    assert np.abs(dU - X[:, 2]).max() < 1e-6 * np.abs(X[:, 2]).max()
    assert pack.envelope(6.5 * T) == pytest.approx(0.5)


def test_packet_budget_recovers_the_wall_and_the_paddle():
    """Synthetic single gauges of a packet_flume: a 7-period packet (its stroke's envelope)
    leaves the paddle, decays as e^(-kappa s) along its path s, is reflected by the wall at
    6 m (K_wall = 0.9) and by the paddle (K_paddle = 0.85, then 0.1), each gauge seeing the
    passes one at a time.  packet_budget gives kappa, K_wall and K_paddle within 1 %
    (measured: 0.3 % and below)."""
    from psph import cases
    from psph.waves import envelope, group_velocity, wavenumber
    T, d, L, kappa, Kw = 0.8, 0.54, 6.0, 0.03, 0.9
    k, w, cg = wavenumber(T, d), 2 * np.pi / T, group_velocity(T, d)
    scene = {"wavemaker": {"period": T, "duration": 6 * T, "ramp": 0.0},
             "water": {"depth": d}}
    t = np.arange(0.0, 34.5, 0.01)

    def env(s):
        return np.array([envelope(v, T, 6 * T)[0] for v in s])
    for Kp in (0.85, 0.1):
        cols = {}
        for name, x in cases.PACKET_GAUGES.items():
            passes = [(x, 1.0, 1), (2 * L - x, Kw, -1), (2 * L + x, Kw * Kp, 1)]
            cols[f"{name}:eta"] = sum(0.01 * gain * np.exp(-kappa * s) * env(t - s / cg)
                                      * np.cos(k * (x if sign > 0 else -x) - w * t)
                                      for s, gain, sign in passes)
        res = cases.packet_budget(t, cols, scene, length=L)
        assert res["decay_per_m"] == pytest.approx(kappa, rel=0.01)
        assert res["K_wall"] == pytest.approx(Kw, rel=0.01)
        assert res["K_paddle"] == pytest.approx(Kp, rel=0.01)
        assert res["paddle_over_wall"] == pytest.approx(Kp / Kw, rel=0.01)


def test_packet_duration_is_refused_without_a_piston(capsys):
    assert cli.main(["check", "irregular_flume", "--set", "wavemaker.duration=5"]) != 0
    err = capsys.readouterr().err
    assert "wavemaker.duration = 5" in err and "'piston'" in err and "Traceback" not in err


def test_packet_flume_is_a_valid_scene_whose_passes_do_not_overlap():
    """psph.cases.packet_flume resolves and passes the scene check, rigid and absorbing; at
    its centre gauge the generated, wall and paddle passes (packet plus a period either side)
    come one after the other before t_end."""
    from psph import cases
    from psph.sanity import check_scene
    from psph.waves import group_velocity
    for gain in (None, 0.85):
        sc = S.resolve(cases.packet_flume("t", absorption_gain=gain))
        check_scene(sc)
        wm = sc["wavemaker"]
        assert wm["duration"] == pytest.approx(6 * wm["period"])
        assert (wm["absorption"] == "separation") == (gain is not None)
    T, L, x = wm["period"], 6.0, cases.PACKET_GAUGES["mid"]
    cg = group_velocity(T, sc["water"]["depth"])
    passes = [s / cg for s in (x, 2 * L - x, 2 * L + x, 4 * L - x)]
    length = wm["duration"] + T
    assert all(b - a > length + 2 * T for a, b in zip(passes, passes[1:]))
    assert passes[2] + length + T < sc["time"]["t_end"]


def test_incident_drift_follows_a_weakening_wave_that_the_re_reflection_fit_reads_as_r():
    """Synthetic gauges: an incident wave steady until 9.6 s and then weakening linearly to
    0.85 of itself at 32 s, with a reflected wave of 0.3 of it at another phase.  The
    windowed three-gauge fits follow the envelope (each window within 0.5 % of the
    envelope's mean over it, the steady windows to 1e-9) and the reflected part stays
    apart (K_r 0.3).  The same weakening in a flume whose paddle re-reflects nothing
    (R = 0) makes paddle_reflection, which takes the generated wave as steady, find
    R = -(the weakening) / (the wall's reflection at the gauges): K_p about 0.1 for a paddle
    that absorbs all, its phase opposite the wall's (a negative Re R when the wall's
    reflection comes back nearly in phase): the bias the wavemaker page names."""
    from psph import analysis
    from psph.waves import group_velocity, wavenumber
    T, d = 0.8, 0.54
    k, w = wavenumber(T, d), 2 * np.pi / T
    x = np.array([0.5, 0.62, 0.8])
    t = np.arange(0.0, 32.0, 0.01)

    def envelope(t):
        return 1.0 - 0.15 * np.clip((t - 9.6) / (32.0 - 9.6), 0.0, None)

    ci = 0.01 * envelope(t)
    cr = 0.3 * ci * np.exp(1.1j)
    eta = np.array([np.real((ci * np.exp(1j * k * xp) + cr * np.exp(-1j * k * xp))
                            * np.exp(-1j * w * t)) for xp in x])
    fit = analysis.incident_drift(t, eta, x, T, d, (4.8, 32.0), (4.8, 9.6), window_periods=4)
    assert fit["a_reference"] == pytest.approx(0.01, rel=1e-9)
    for tc, ratio in zip(fit["times"], fit["ratio"]):
        sel = (t >= tc - 1.6) & (t < tc + 1.6)
        assert ratio == pytest.approx(envelope(t[sel]).mean(), abs=5e-3)
    assert fit["ratio"][0] == pytest.approx(1.0, abs=1e-9)
    assert np.allclose(fit["K_r"], 0.3, atol=2e-3)
    # a wall's reflection coming back at 9.6 s, a paddle that returns none of it
    lag = 2 * x.mean() / group_velocity(T, d)
    for phase in (0.4, 2.0):
        cr = 0.8 * ci * np.exp(1j * phase) * (t > 9.6)
        eta = np.array([np.real((ci * np.exp(1j * k * xp) + cr * np.exp(-1j * k * xp))
                                * np.exp(-1j * w * t)) for xp in x])
        res = analysis.paddle_reflection(t, eta, x, T, d, before=(2.5, 5.0),
                                         after=(9.6 + lag, 32.0))
        R = complex(*res["R"])
        # measured: K_p 0.118 at both phases, R = -0.108 + 0.046i at 0.4
        assert 0.08 < res["K_p"] < 0.15
        assert abs(np.angle(R * np.exp(1j * phase) / -1.0)) < 0.3


def test_progressive_flume_is_a_valid_scene_whose_gauges_see_the_wave_before_the_damping():
    """psph.cases.progressive_flume resolves and passes the scene check; its damping zone
    lies between the gauges and the far wall, with more than a support radius between the
    last gauge and the zone's start; the overrides reach [numerics] and [initial]."""
    from psph import cases
    from psph.sanity import check_scene
    sc = S.resolve(cases.progressive_flume("t", 30, overrides={"kernel": "wendland",
                                                                "h_over_dx": 2.0},
                                           initial={"packing": "all", "settle": 1.0}))
    check_scene(sc)
    x0, x1 = sc["damping"]["x"]
    wall = next(s for s in sc["solid"] if s["name"] == "breakwater")
    xs = [g["x"] for g in sc["gauge"] if g["type"] == "wave"]
    assert x1 == pytest.approx(wall["x"][0]) and max(xs) + 4 * sc["numerics"]["dx"] < x0
    assert sc["numerics"]["dx"] == pytest.approx(0.54 / 30)
    assert sc["numerics"]["kernel"] == "wendland" and sc["initial"]["settle"] == 1.0
    assert {g["name"] for g in sc["gauge"]} == {"wg_paddle", "a1", "a2", "a3", "b1", "b2", "b3"}
