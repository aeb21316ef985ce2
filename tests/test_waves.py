"""Wave theory of psph/waves.py against docs/oracles.md sections 1, 4 and 5."""
import math

import numpy as np
import pytest

from psph import waves


@pytest.mark.parametrize("h, T, kh", [(0.54, 0.8, 3.40303), (0.40, 1.2, 1.29801),
                                      (0.50, 1.5, 1.11149)])
def test_dispersion_oracle_values(h, T, kh):
    assert waves.wavenumber(T, h) * h == pytest.approx(kh, abs=5e-5)


def test_dispersion_satisfies_the_relation_and_the_vertical_breakwater_wavelength():
    for h, T in ((0.4, 1.0), (0.1, 3.0), (2.0, 0.5), (0.54, 0.8)):
        k = waves.wavenumber(T, h)
        assert (2 * math.pi / T) ** 2 == pytest.approx(9.81 * k * math.tanh(k * h), rel=1e-13)
    assert waves.wavelength(0.8, 0.54) == pytest.approx(0.99703, abs=5e-5)


def test_biesel_limits():
    assert waves.biesel_ratio(1e-4) == pytest.approx(1e-4, rel=1e-3)  # shallow: H/S = kh
    assert waves.biesel_ratio(20.0) == pytest.approx(2.0, rel=1e-9)  # deep: H/S = 2


def test_piston_signal_is_ramped_and_its_derivatives_are_consistent():
    sig = waves.PistonSignal(0.1, 0.8, 0.54, order=2)
    assert sig(0.0) == (0.0, 0.0, 0.0)
    for t in (0.3, 0.79, 1.7):
        x, u, a = sig(t)
        e = 1e-6
        assert u == pytest.approx((sig(t + e)[0] - sig(t - e)[0]) / (2 * e), rel=1e-6, abs=1e-9)
        assert a == pytest.approx((sig(t + e)[1] - sig(t - e)[1]) / (2 * e), rel=1e-5, abs=1e-8)
    # after the ramp the first harmonic has half the Biesel stroke
    t = np.linspace(2.0, 2.8, 4001)
    x = np.array([sig(ti)[0] for ti in t])
    w = 2 * math.pi / 0.8
    a1 = 2 * np.mean(x * np.sin(w * t))
    a2 = 2 * np.mean(x * np.sin(2 * w * t))
    assert a1 == pytest.approx(0.5 * 0.1 / waves.biesel_ratio(3.40303 * 1.0), rel=1e-3)
    assert a2 == pytest.approx(waves.madsen_second_harmonic(0.1, 0.8, 0.54), rel=1e-3)
    assert waves.PistonSignal(0.1, 0.8, 0.54, order=1).A2 == 0.0


def test_evanescent_roots_solve_their_dispersion_relation():
    w, h = 2 * math.pi / 0.8, 0.54
    kappa = waves.evanescent_wavenumbers(w, h, 50)
    assert np.allclose(-waves.G * kappa * np.tan(kappa * h), w * w, rtol=1e-9)
    m = np.arange(1, 51)
    assert np.all(((m - 0.5) * math.pi < kappa * h) & (kappa * h < m * math.pi))


@pytest.mark.parametrize("H, T, h", [(0.1, 0.8, 0.54), (0.04, 1.6, 0.3), (0.02, 3.0, 0.54)])
def test_full_second_order_piston_theory_holds_its_limits(H, T, h):
    """PistonSecondOrder against what it must reproduce (docs/validation/breakwater.md).

    Its (0, 0) mode pair is Stokes' bound wave exactly; its 2w transfer is Biesel's ratio at k2;
    its correction cancels the spurious wave by construction; 400 modes are within 1 % of 1600.
    """
    th = waves.PistonSecondOrder(H, T, h)
    k = waves.wavenumber(T, h)
    a = H / 2
    Th = math.tanh(k * h)
    assert th.bound == pytest.approx(k * a * a / 4 * (3 - Th * Th) / Th ** 3, rel=1e-10)
    assert abs(th.transfer) == pytest.approx(waves.biesel_ratio(waves.wavenumber(T / 2, h) * h), rel=1e-9)
    assert abs(th.free_wave(th.stroke)) < 1e-12
    fine = waves.PistonSecondOrder(H, T, h, modes=1600)
    assert abs(fine.stroke - th.stroke) < 0.01 * abs(fine.stroke)


def test_full_second_order_piston_theory_is_madsen_in_shallow_water():
    """As kh -> 0 the evanescent modes fade and the correction is Madsen's (docs/oracles.md 5):
    within 0.5 % at kh = 0.25 with no cos 2wt part; at kh = 0.75 they differ by a third."""
    th = waves.PistonSecondOrder(0.01, 6.0, 0.54)
    madsen = waves.madsen_second_harmonic(0.01, 6.0, 0.54)
    assert th.stroke.imag == pytest.approx(madsen, rel=5e-3)
    assert abs(th.stroke.real) < 1e-3 * madsen
    # the spurious free wave of a sinusoidal stroke is of the bound wave's size in shallow water
    assert abs(th.spurious) == pytest.approx(th.bound, rel=0.1)
    mid = waves.PistonSecondOrder(0.04, 1.6, 0.3)
    assert mid.stroke.imag / waves.madsen_second_harmonic(0.04, 1.6, 0.3) == pytest.approx(1.36, abs=0.02)


def test_piston_signal_carries_the_full_second_order_stroke():
    sig = waves.PistonSignal(0.04, 1.6, 0.3, order=2, second_order="full")
    stroke = waves.PistonSecondOrder(0.04, 1.6, 0.3).stroke
    t = np.linspace(4.0, 5.6, 8001)[:-1]
    x = np.array([sig(ti)[0] for ti in t])
    w = 2 * math.pi / 1.6
    assert 2 * np.mean(x * np.sin(2 * w * t)) == pytest.approx(stroke.imag, rel=1e-6)
    assert 2 * np.mean(x * np.cos(2 * w * t)) == pytest.approx(stroke.real, rel=1e-3, abs=1e-9)
    for ti in (0.5, 2.0, 3.3):
        e = 1e-6
        assert sig(ti)[1] == pytest.approx((sig(ti + e)[0] - sig(ti - e)[0]) / (2 * e), rel=1e-6)
        assert sig(ti)[2] == pytest.approx((sig(ti + e)[1] - sig(ti - e)[1]) / (2 * e), rel=1e-5)


def test_stokes_waves_reduce_to_linear_for_small_height():
    x = np.linspace(0, 2, 50)
    lin = 0.5e-4 * np.cos(waves.wavenumber(1.2, 0.4) * x)
    assert np.allclose(waves.stokes2_eta(x, 0.0, 1e-4, 1.2, 0.4), lin, atol=5e-8)  # 2nd-order part ~ (ka) a ~ 1e-4 a
    assert np.allclose(waves.stokes3_eta(x, 0.0, 1e-4, 1.2, 0.4), lin, atol=5e-8)  # 2nd-order part ~ (ka) a ~ 1e-4 a
    # third order: crest higher than trough is deep, height close to H
    eta = waves.stokes3_eta(np.linspace(0, 1, 2001), 0.0, 0.1, 0.8, 0.54)
    assert eta.max() > -eta.min()
    assert eta.max() - eta.min() == pytest.approx(0.1, rel=0.03)


def test_standing_wave_second_order_regression_value():
    """docs/oracles.md 4: h = 0.54, T = 0.8, a = 0.02, bottom, t = T/4 -> about +12.4 Pa."""
    p, parts = waves.standing_wall_pressure(-0.54, 0.2, 0.02, 0.8, 0.54)
    assert p == pytest.approx(12.4, abs=0.1)
    # deep water: at the bottom the second harmonic is nearly the depth-uniform part
    # -(rho a^2 w^2 / 8)(4 + 2/S^2) + (rho a^2 w^2 / 8)(3/S^4 + 1/S^2)
    w = 2 * math.pi / 0.8
    S = math.sinh(3.40303)
    q = 1000 * 0.02 ** 2 * w * w / 8
    assert parts["p2"] == pytest.approx(q * (3 / S ** 4 - 1 / S ** 2 - 4), rel=1e-4)
    assert parts["p2"] == pytest.approx(-0.5 * 1000 * 0.02 ** 2 * w * w, rel=0.01)


def test_validity_warnings_for_the_papers_wave():
    warn = waves.validity_warnings(0.1, 0.8, 0.54, order=3)
    assert any("breaking limit" in w for w in warn)
    assert waves.validity_warnings(0.02, 0.8, 0.54, order=2) == []


def test_wavemaker_gain_scales_the_stroke_and_keeps_the_target():
    """wavemaker.gain multiplies the stroke (the first harmonic linearly, Madsen's second
    harmonic quadratically, as for a target of height gain x H); warnings and theory still
    use the target H.  A gain outside (0, 2] is refused with the key named."""
    from psph import scene as S
    from psph.simulation import Simulation
    _, sc = S.load("vertical_breakwater_small", ["wavemaker.gain=1.2", "numerics.dx=0.02702702702702703"])
    sim = Simulation(sc)
    ref = waves.PistonSignal(0.02, 0.8, 0.54)
    assert sim.piston.A1 == pytest.approx(1.2 * ref.A1, rel=1e-12)
    assert sim.piston.A2 == pytest.approx(1.44 * ref.A2, rel=1e-12)
    assert sc["wavemaker"]["height"] == 0.02
    with pytest.raises(S.SceneError, match="wavemaker.gain"):
        S.load("vertical_breakwater_small", ["wavemaker.gain=0"])


def test_second_harmonic_split_recovers_bound_and_free_parts():
    """Synthetic gauges: a damped first harmonic with its bound wave plus a free wave of known
    amplitude and phase, and noise; the fit of time series by ``harmonics`` then the split
    give the free wave back within the noise (conventions of PistonSecondOrder)."""
    from psph.analysis import harmonics, split_second_harmonic
    rng = np.random.default_rng(3)
    T, h = 1.6, 0.3
    w = 2 * math.pi / T
    k = 0.97 * waves.wavenumber(T, h)       # a nonlinear phase speed the split need not know
    k2 = waves.wavenumber(T / 2, h)
    t = np.arange(0.0, 3 * T, 0.01)
    F = 0.0012 * np.exp(2.4j)
    xs = np.arange(0.5, 4.51, 0.1)
    c1s, c2s = [], []
    for x in xs:
        a = 0.02 * math.exp(-0.02 * x)
        th = k * x - w * t
        eta = (a * np.cos(th) + 3.1 * a * a * np.cos(2 * th)
               + abs(F) * np.cos(k2 * x - 2 * w * t + np.angle(F))
               + 2e-4 * rng.standard_normal(t.size))
        _, amp, ph = harmonics(t, eta, T, n=3)
        c1s.append(amp[0] * np.exp(1j * ph[0]))
        c2s.append(amp[1] * np.exp(1j * ph[1]))
    s = split_second_harmonic(xs, c1s, c2s, k2)
    assert abs(s["F"] - F) < 0.05 * abs(F)
    assert abs(s["b"]) == pytest.approx(3.1, rel=0.03)
    assert s["residual"] < 1e-4


def test_second_order_choice_reaches_the_piston_and_the_checkpoint_hash():
    """wavemaker.second_order = "full" puts PistonSecondOrder's stroke on the paddle; the
    default "madsen" and numerics.escape leave the checkpoint hash of older runs unchanged."""
    from psph import scene as S
    from psph.simulation import Simulation, scene_hash
    base = ["numerics.dx=0.02702702702702703"]
    _, full = S.load("vertical_breakwater_small", base + ["wavemaker.second_order=full"])
    sim = Simulation(full)
    stroke = waves.PistonSecondOrder(0.02, 0.8, 0.54).stroke
    assert (sim.piston.B2, sim.piston.A2) == pytest.approx((stroke.real, stroke.imag), rel=1e-12)
    _, madsen = S.load("vertical_breakwater_small", base)
    legacy = {k: dict(v) if isinstance(v, dict) else v for k, v in madsen.items()}
    del legacy["wavemaker"]["second_order"], legacy["numerics"]["escape"]
    assert scene_hash(madsen) == scene_hash(legacy)
    _, removing = S.load("vertical_breakwater_small", base + ["numerics.escape=remove"])
    assert scene_hash(removing) == scene_hash(madsen) != scene_hash(full)
    with pytest.raises(S.SceneError, match="wavemaker.second_order"):
        S.load("vertical_breakwater_small", ["wavemaker.second_order=schaffer"])


def test_wave_gauge_harmonics_read_the_gauges_positions_not_their_names(tmp_path):
    """A progressive wave eta = a1 cos(kx - wt) + a2 cos(2(kx - wt)) at three wave gauges whose
    names carry no position: the rows come sorted by the recorded x, each with H = 2 a1 (the
    crest-to-trough height of this sum, a2 < a1/4), a1, a2, and the first harmonic's phase
    (eta_1 = a1 cos(w t - phase)) growing by k times the gauges' distance."""
    from psph.analysis import wave_gauge_harmonics
    from psph.io.output import write_gauge_points
    T, k, a1, a2 = 0.8, 4.0, 0.05, 0.004
    xs = {"wgC": 2.5, "wgA": 0.5, "wgB": 1.25}
    t = np.arange(0.0, 8.0, 0.002)
    w = 2 * math.pi / T
    names = list(xs)
    cols = {n: a1 * np.cos(k * xs[n] - w * t) + a2 * np.cos(2 * (k * xs[n] - w * t)) for n in names}
    rows = ["t," + ",".join(n + ":eta" for n in names)]
    rows += [",".join([repr(float(ti))] + [repr(float(cols[n][i])) for n in names])
             for i, ti in enumerate(t)]
    (tmp_path / "gauges.csv").write_text("\n".join(rows) + "\n")
    write_gauge_points(tmp_path / "gauge_points.csv",
                       [{"name": n, "gauge": n, "type": "wave", "x": xs[n], "z": float("nan")}
                        for n in names])
    out = wave_gauge_harmonics(tmp_path, T, periods=3)
    assert [r["x"] for r in out] == [0.5, 1.25, 2.5]
    for r in out:
        assert r["a1"] == pytest.approx(a1, rel=1e-6) and r["a2"] == pytest.approx(a2, rel=1e-5)
        assert abs(r["mean"]) < 1e-8
        # crest a1 + a2, trough -a1 + a2 (at phase pi): the height is 2 a1
        assert r["H"] == pytest.approx(2 * a1, rel=1e-3)
    ph = [math.atan2(r["c1"][1], r["c1"][0]) for r in out]
    step = (ph[1] - ph[0]) % (2 * math.pi)
    assert step == pytest.approx((k * 0.75) % (2 * math.pi), abs=1e-6)


def test_packet_trains_are_the_packet_repeated_with_rest_between():
    """Each train is PistonSignal's packet delayed to its start (to the bit, since only one
    is non-zero at a time here), and the paddle rests at 0 before, between and after."""
    from psph.waves import PistonSignal, packet_trains
    t, x = packet_trains(0.02, 0.8, 0.4, (0.0, 10.0), 4.0, 16.0)
    one = PistonSignal(0.02, 0.8, 0.4, order=1, duration=4.0)
    for t0 in (0.0, 10.0):
        sel = (t >= t0) & (t < t0 + 6.0)
        assert np.array_equal(x[sel], [one(v - t0)[0] for v in t[sel]])
    rest = ((t > 4.8 + 1e-9) & (t < 10.0)) | (t > 14.8 + 1e-9)
    assert rest.sum() > 100 and np.all(x[rest] == 0.0)
    assert np.abs(x).max() > 0.5 * one.A1
