"""Water-wave theory for the numerical flume (docs/oracles.md sections 1, 4 and 5). NumPy only.

Conventions: depth h (m), z up with z = 0 at the still-water level, bottom at z = -h;
k = 2 pi / L, omega = 2 pi / T; a = first-order amplitude; H = wave height.
"""
import math

import numpy as np

G = 9.81


def wavenumber(T, h, g=G):
    """k from linear dispersion omega^2 = g k tanh(k h).

    Newton on f(x) = x tanh x - y with x = k h, y = omega^2 h / g, from Fenton and McKee's
    (1990) start x0 = y / tanh(y^0.75)^(2/3), which is within 0.05 % everywhere; three to four
    iterations reach round-off.
    """
    omega = 2.0 * math.pi / T
    y = omega * omega * h / g
    x = y / math.tanh(y ** 0.75) ** (2.0 / 3.0)
    for _ in range(50):
        t = math.tanh(x)
        f = x * t - y
        dx = f / (t + x * (1.0 - t * t))
        x -= dx
        if abs(dx) < 1e-15 * x:
            break
    return x / h


def wavelength(T, h, g=G):
    return 2.0 * math.pi / wavenumber(T, h, g)


def group_velocity(T, h, g=G):
    """c_g = (c/2)(1 + 2kh / sinh 2kh)."""
    k = wavenumber(T, h, g)
    c = 2.0 * math.pi / T / k
    return 0.5 * c * (1.0 + 2.0 * k * h / math.sinh(2.0 * k * h))


def biesel_ratio(kh):
    """Piston transfer function H/S = 2 sinh^2 kh / (sinh kh cosh kh + kh) (Biesel 1951)."""
    return 2.0 * math.sinh(kh) ** 2 / (math.sinh(kh) * math.cosh(kh) + kh)


def madsen_second_harmonic(H, T, h, g=G):
    """Amplitude of Madsen's (1971) sin 2 wt correction of a piston stroke, for height H:

    (H^2 / (32 h)) (3 cosh kh / sinh^3 kh - 2 / m1),  m1 = the Biesel ratio.
    It cancels the free second harmonic a plain sinusoidal stroke radiates.
    """
    kh = wavenumber(T, h, g) * h
    m1 = biesel_ratio(kh)
    return H * H / (32.0 * h) * (3.0 * math.cosh(kh) / math.sinh(kh) ** 3 - 2.0 / m1)


def evanescent_wavenumbers(omega, h, n, g=G):
    """The first n roots kappa of omega^2 = -g kappa tan(kappa h), one in each
    ((m - 1/2) pi, m pi) / h, m = 1..n (bisection to round-off): the decay rates of the
    evanescent modes cos kappa (z + h) e^(-kappa x) of a wavemaker (Dean and Dalrymple 1991).
    """
    y = omega * omega * h / g
    out = np.empty(n)
    for m in range(1, n + 1):
        lo, hi = (m - 0.5) * math.pi, m * math.pi
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if mid * math.tan(mid) + y < 0.0:
                lo = mid
            else:
                hi = mid
            if hi - lo < 4e-16 * mid:
                break
        out[m - 1] = 0.5 * (lo + hi) / h
    return out


def piston_evanescent_elevation(omega, h, x, modes=200, g=G):
    """Elevation of a piston's evanescent modes at distance x, per unit paddle displacement.

    Linear wavemaker theory (Havelock; Dean and Dalrymple 1991): a uniform paddle velocity
    U(t) at one frequency projects onto the eigenmodes cos kappa_j (z + h) e^(-kappa_j x),
    whose amplitudes are U (sin kappa_j h / kappa_j) / (kappa_j N_j),
    N_j = (2 kappa_j h + sin 2 kappa_j h) / (4 kappa_j); their elevation is in phase with the
    displacement X, eta_e(x, t) = E(x) X(t) with
    E(x) = -(omega^2 / g) sum_j 2 sin(2 kappa_j h) e^(-kappa_j x) / (kappa_j (2 kappa_j h + sin 2 kappa_j h)).
    The progressive part is (m1 / omega) U(t - x / c) (Biesel).  E(0) is about 0.5 m1 in
    deep water, so a gauge within a few tenths of a depth of the paddle sees it.
    """
    kap = evanescent_wavenumbers(omega, h, modes, g)
    s2 = np.sin(2.0 * kap * h)
    terms = 2.0 * s2 * np.exp(-kap * x) / (kap * (2.0 * kap * h + s2))
    return float(-(omega * omega / g) * np.sum(terms))


def _cosh_overlap(a, b, h):
    """int_{-h}^0 cosh a(z+h) cosh b(z+h) dz for a != b (complex a, b)."""
    return (a * np.sinh(a * h) * np.cosh(b * h) - b * np.cosh(a * h) * np.sinh(b * h)) / (a * a - b * b)


class PistonSecondOrder:
    """Second-order (superharmonic) theory of a piston making a regular wave.

    The paddle moves X1 = A1 sin wt, A1 = H / (2 m1). Complex amplitudes multiply e^(-i w t)
    as in the fits of ``psph.analysis.harmonics``: the free second harmonic
    eta = Re{F e^(i (k2 x - 2 w t))} is F, the stroke X2 = s sin 2wt + c cos 2wt is c + i s.

    The first-order potential is the propagating mode plus ``modes`` evanescent modes
    cosh k_j (z + h) e^(i k_j x), k_j = i kappa_j (Havelock's expansion for a piston). At second
    order every ordered pair (i, j) of first-order modes forces the free surface through
    g phi2_z + phi2_tt = -d/dt |grad phi1|^2 + (1/g) phi1_t d/dz (phi1_tt + g phi1_z), with the
    particular solution P_ij cosh K(z + h) e^(i K x), K = k_i + k_j,
    P_ij = Q_ij / (g K sinh Kh - 4 w^2 cosh Kh). The paddle condition at the mean position is
    phi2_x(0, z) = U2 - X1 phi1_xx(0, z). The free 2w wave is the projection of what the
    paddle condition leaves to the homogeneous solution onto cosh k2 (z + h), the eigenmodes
    being orthogonal on [-h, 0]; its elevation is (2 i w / g) B0 cosh k2 h. This is the
    one-frequency content of Schaeffer's (1996, Ocean Eng. 23:47) full second-order
    wavemaker theory, including the first-order evanescent modes; keeping only the
    propagating mode and long waves gives Madsen's (1971) correction, which it matches as
    kh -> 0 (tests/test_waves.py).

    Attributes
    ----------
    spurious : complex
        free second harmonic (m) that the plain sinusoidal stroke radiates.
    transfer : complex
        free second harmonic per unit complex 2w stroke (modulus: Biesel's ratio at k2).
    stroke : complex
        the 2w stroke c + i s that cancels ``spurious``.
    bound : float
        bound second harmonic of the (0, 0) pair: equals Stokes' (k a^2/4)(3 - Th^2)/Th^3.
    """

    def __init__(self, H, T, h, modes=400, g=G):
        w = 2.0 * math.pi / T
        k = wavenumber(T, h, g)
        k2 = wavenumber(T / 2.0, h, g)
        self.k, self.k2 = k, k2
        self.A1 = 0.5 * H / biesel_ratio(k * h)
        X1 = 1j * self.A1                       # A1 sin wt = Re{i A1 e^(-i w t)}
        kj, A = piston_modes(w, X1, h, modes, g)
        ch, sh = np.cosh(kj * h), np.sinh(kj * h)
        phi, phi_x, phi_z, phi_zz = A * ch, 1j * kj * A * ch, kj * A * sh, kj * kj * A * ch
        # the 2w part of a product of two first-order fields is half their complex product;
        # -d/dt then brings -(-2 i w)
        Q = (1j * w * (np.outer(phi_x, phi_x) + np.outer(phi_z, phi_z))
             - 0.5j * w / g * np.outer(phi, g * phi_zz - w * w * phi_z))
        K = kj[:, None] + kj[None, :]
        P = Q / (g * K * np.sinh(K * h) - 4 * w * w * np.cosh(K * h))
        self.bound = float((-(1 / g) * (-2j * w * P[0, 0] * math.cosh(2 * k * h)
                                        + 0.25 * (phi_x[0] ** 2 + phi_z[0] ** 2)
                                        + 0.5 * w * w / g * phi[0] * phi_z[0])).real)
        s2 = math.sinh(k2 * h) / k2
        norm2 = (2 * k2 * h + math.sinh(2 * k2 * h)) / (4 * k2)
        # what the paddle condition leaves to the free 2w mode, projected on cosh k2 (z + h):
        # -X1 phi1_xx (phi1_xx = -k_j^2 phi_j) minus the particular solutions' phi2_x
        left = (0.5 * X1 * np.sum(kj * kj * A * _cosh_overlap(kj, k2, h))
                - np.sum(1j * K * P * _cosh_overlap(K, k2, h)))
        to_eta = 2j * w / g * math.cosh(k2 * h) / (1j * k2 * norm2)
        self.spurious = complex(to_eta * left)
        self.transfer = complex(to_eta * (-2j * w) * s2)
        self.stroke = -self.spurious / self.transfer

    def free_wave(self, stroke):
        """Free second harmonic (complex, m) for a 2w stroke c + i s added to the sinusoid."""
        return self.spurious + self.transfer * stroke


def piston_modes(omega, X, h, modes, g=G):
    """First-order potential of a piston moving X(t) = Re{X e^(-i w t)}: the wavenumbers
    k_j (the propagating k, then i kappa_j of the evanescent modes) and the amplitudes A_j of
    phi = sum A_j cosh k_j (z + h) e^(i k_j x) (the uniform paddle velocity projected on
    each eigenmode, whose norm is int cosh^2 k_j (z + h) dz), as in
    :class:`PistonSecondOrder`."""
    kj = np.concatenate([[complex(wavenumber(2 * math.pi / omega, h, g))],
                         1j * evanescent_wavenumbers(omega, h, modes, g)])
    norm = (2 * kj * h + np.sinh(2 * kj * h)) / (4 * kj)
    A = (-1j * omega * X) * (np.sinh(kj * h) / kj) / (1j * kj * norm)
    return kj, A


def second_order_pair_stroke(wa, ka, Aa, Xa, wb, kb, Ab, Xb, h, g=G, ks=None):
    """The second-order stroke at w = wa + wb that cancels the free wave two first-order
    piston components radiate together (Schaeffer 1996's theory, the cross terms).

    Component a is one frequency wa with modes ``ka, Aa`` (:func:`piston_modes`) and
    displacement ``Xa``; b may be many: ``wb`` (n,), ``kb, Ab`` (n, M), ``Xb`` (n,).  For the
    difference frequency pass b conjugated: -wb, -conj(kb), conj(Ab), conj(Xb) (the field
    Re{B e^(-i wb t)} is also Re{B* e^(+i wb t)}).  The cross products of the two fields
    force the free surface as in :class:`PistonSecondOrder`, each distinct pair with twice
    the weight of a component with itself:
    Q = i w (phi_a,x phi_b,x + phi_a,z phi_b,z)
        + (1/2g) [(-i wa) phi_a D_b(phi_b) + (-i wb) phi_b D_a(phi_a)],
    D(phi) = g phi_zz - w_c^2 phi_z, with particular solutions P cosh K (z + h) e^(i K x),
    K = k_a,i + k_b,j, P = Q / (g K sinh Kh - w^2 cosh Kh); the paddle condition's
    -(X_a phi_b,xx + X_b phi_a,xx)/2 less the particular solutions' phi_x, projected on the
    free mode cosh k_w (z + h), gives the spurious free wave, and the stroke is what cancels
    it.  With a = b the result is twice :class:`PistonSecondOrder`'s stroke
    (tests/test_wavemaker.py).  ``ks``: the free wavenumbers at wa + wb if known.  Returns
    the complex stroke amplitudes (n,), multiplying e^(-i w t).
    """
    wb = np.atleast_1d(np.asarray(wb, dtype=np.complex128))
    kb = np.atleast_2d(kb)
    Ab = np.atleast_2d(Ab)
    Xb = np.atleast_1d(np.asarray(Xb, dtype=np.complex128))
    w = (wa + wb).real
    if ks is None:
        ks = np.array([wavenumber(2 * math.pi / wi, h, g) for wi in w])

    cha, sha = np.cosh(ka * h), np.sinh(ka * h)
    chb, shb = np.cosh(kb * h), np.sinh(kb * h)
    pa, pxa, pza, pzza = Aa * cha, 1j * ka * Aa * cha, ka * Aa * sha, ka * ka * Aa * cha
    pb, pxb, pzb, pzzb = Ab * chb, 1j * kb * Ab * chb, kb * Ab * shb, kb * kb * Ab * chb
    Da = g * pzza - wa * wa * pza
    Db = g * pzzb - (wb * wb)[:, None] * pzb
    Q = (1j * w[:, None, None] * (pxa[None, :, None] * pxb[:, None, :]
                                  + pza[None, :, None] * pzb[:, None, :])
         + (0.5 / g) * ((-1j * wa) * pa[None, :, None] * Db[:, None, :]
                        + (-1j * wb)[:, None, None] * Da[None, :, None] * pb[:, None, :]))
    K = ka[None, :, None] + kb[:, None, :]
    # cosh and sinh of (k_a + k_b) h by the addition formulas: products, not transcendentals
    chK = cha[None, :, None] * chb[:, None, :] + sha[None, :, None] * shb[:, None, :]
    shK = sha[None, :, None] * chb[:, None, :] + cha[None, :, None] * shb[:, None, :]
    w2 = (w * w)[:, None, None]
    P = Q / (g * K * shK - w2 * chK)
    chs, shs = np.cosh(ks * h), np.sinh(ks * h)

    def overlap(k, ch, sh, kk, chk, shk):
        # int_{-h}^0 cosh k (z + h) cosh kk (z + h) dz, as _cosh_overlap
        return (k * sh * chk - kk * ch * shk) / (k * k - kk * kk)

    c3, s3, k3 = chs[:, None, None], shs[:, None, None], ks[:, None, None]
    c2, s2, k2 = chs[:, None], shs[:, None], ks[:, None]
    left = (0.5 * (Xa * np.sum(kb * kb * Ab * overlap(kb, chb, shb, k2, c2, s2), axis=1)
                   + Xb * np.sum(ka * ka * Aa * overlap(ka[None, :], cha[None, :], sha[None, :],
                                                        k2, c2, s2), axis=1))
            - np.sum(1j * K * P * overlap(K, chK, shK, k3, c3, s3), axis=(1, 2)))
    norm = (2 * ks * h + 2 * shs * chs) / (4 * ks)
    to_eta = 1j * w / g * chs / (1j * ks * norm)
    spurious = to_eta * left
    transfer = to_eta * (-1j * w) * shs / ks
    return -spurious / transfer


def ursell(H, T, h, g=G):
    """Ursell number H L^2 / h^3."""
    return H * wavelength(T, h, g) ** 2 / h ** 3


def validity_warnings(H, T, h, order, g=G):
    """What makes a target wave questionable for the paddle signal and Stokes theory."""
    out = []
    k = wavenumber(T, h, g)
    L = 2.0 * math.pi / k
    limit = 0.142 * math.tanh(k * h)  # Miche's breaking steepness
    if H / L > limit:
        out.append(f"H/L = {H / L:.3f} exceeds Miche's breaking limit {limit:.3f}")
    elif H / L > 0.7 * limit:
        out.append(f"H/L = {H / L:.3f} is {100 * H / L / limit:.0f} % of Miche's breaking limit "
                   f"{limit:.3f}: a steep wave, Stokes theory is only indicative")
    u = ursell(H, T, h, g)
    if order >= 2 and u > 8 * math.pi ** 2 / 3:
        out.append(f"Ursell number {u:.1f} > 8 pi^2/3 = {8 * math.pi ** 2 / 3:.1f}: Madsen's "
                   f"second-order paddle correction (and Stokes theory) are outside their range")
    return out


def start_ramp(t, t_ramp):
    """The start-up ramp r(t) = (1 - cos(pi t / t_ramp)) / 2 for 0 < t < t_ramp (0 before,
    1 after; 1 throughout when t_ramp <= 0) and its first two derivatives."""
    if t_ramp <= 0 or t >= t_ramp:
        return 1.0, 0.0, 0.0
    if t <= 0:
        return 0.0, 0.0, 0.0
    c = math.pi / t_ramp
    return 0.5 * (1 - math.cos(c * t)), 0.5 * c * math.sin(c * t), 0.5 * c * c * math.cos(c * t)


def stop_ramp(t, t_stop, t_ramp):
    """The ramp down after ``t_stop``: 1 up to t_stop, (1 + cos(pi (t - t_stop) / t_ramp)) / 2
    over the next t_ramp, 0 after (1 throughout when t_stop <= 0), and its first two
    derivatives."""
    if t_stop <= 0 or t <= t_stop:
        return 1.0, 0.0, 0.0
    if t_ramp <= 0 or t >= t_stop + t_ramp:
        return 0.0, 0.0, 0.0
    c = math.pi / t_ramp
    s = t - t_stop
    return 0.5 * (1 + math.cos(c * s)), -0.5 * c * math.sin(c * s), -0.5 * c * c * math.cos(c * s)


def envelope(t, t_ramp, t_stop=0.0):
    """The stroke's envelope e(t) = r(t) q(t): the start-up ramp r (:func:`start_ramp`) times
    the ramp down q after ``t_stop`` (:func:`stop_ramp`, over the same t_ramp), and its first
    two derivatives."""
    r, dr, d2r = start_ramp(t, t_ramp)
    q, dq, d2q = stop_ramp(t, t_stop, t_ramp)
    return r * q, dr * q + r * dq, d2r * q + 2 * dr * dq + r * d2q


def ramped(t, t_ramp, f, df, d2f, t_stop=0.0):
    """(e f, (e f)', (e f)'') for a stroke f with derivatives df, d2f and the envelope e of
    :func:`envelope`."""
    if (t_ramp <= 0 or t >= t_ramp) and (t_stop <= 0 or t <= t_stop):
        return f, df, d2f
    e, de, d2e = envelope(t, t_ramp, t_stop)
    return e * f, de * f + e * df, d2e * f + 2 * de * df + e * d2f


class PistonSignal:
    """Prescribed piston stroke X(t) for a target regular wave, with a ramp.

    X(t) = r(t) [(S0/2) sin wt + A2 sin 2wt + B2 cos 2wt], S0 = H / m1 (Biesel). With
    ``order >= 2`` the second harmonic is Madsen's (A2 from ``madsen_second_harmonic``, B2 = 0)
    or, with ``second_order="full"``, the stroke of ``PistonSecondOrder`` that cancels the free
    second harmonic including the evanescent modes; with order 1 both are 0.
    r(t) = (1 - cos(pi t / t_ramp)) / 2 for t < t_ramp, then 1 (docs/model.md, Time integration: the ramp
    covers the first period by default).  With ``duration`` > 0 the wave is a packet: after
    t = duration r(t) is multiplied by the same ramp run down, (1 + cos(pi (t - duration) /
    t_ramp)) / 2, and the paddle rests at X = 0 from duration + t_ramp on
    (:func:`envelope`).  Position, velocity and acceleration are exact derivatives,
    evaluated at every RK stage time.
    """

    def __init__(self, H, T, h, order=2, ramp=None, g=G, second_order="madsen", duration=0.0):
        self.H, self.T, self.h = H, T, h
        self.omega = 2.0 * math.pi / T
        kh = wavenumber(T, h, g) * h
        self.m1 = biesel_ratio(kh)
        self.S0 = H / self.m1
        self.A1 = 0.5 * self.S0
        self.A2 = self.B2 = 0.0
        if order >= 2 and second_order == "full":
            stroke = PistonSecondOrder(H, T, h, g=g).stroke
            self.A2, self.B2 = stroke.imag, stroke.real
        elif order >= 2:
            self.A2 = madsen_second_harmonic(H, T, h, g)
        self.t_ramp = T if ramp is None else ramp
        self.duration = duration
        self.stroke = abs(self.A1) + math.hypot(self.A2, self.B2)  # largest excursion bound

    def envelope(self, t):
        """The stroke's envelope at t (:func:`envelope`): the ramps up and, for a packet, down."""
        return envelope(t, self.t_ramp, self.duration)[0]

    def __call__(self, t):
        """(X, U, A): displacement, velocity, acceleration of the piston at time t."""
        w = self.omega
        s1, c1 = math.sin(w * t), math.cos(w * t)
        s2, c2 = math.sin(2 * w * t), math.cos(2 * w * t)
        f = self.A1 * s1 + self.A2 * s2 + self.B2 * c2
        df = w * (self.A1 * c1 + 2 * (self.A2 * c2 - self.B2 * s2))
        d2f = -w * w * (self.A1 * s1 + 4 * (self.A2 * s2 + self.B2 * c2))
        return ramped(t, self.t_ramp, f, df, d2f, self.duration)


def packet_trains(H, T, h, starts, duration, t_end, dt=0.01, order=1, g=G):
    """Samples (t, X) every ``dt`` over [0, t_end] of a stroke made of one packet of the
    target wave (:class:`PistonSignal` with ``duration``) starting at each time of
    ``starts``: the paddle rests between them.  For a ``wavemaker.type = "file"`` paddle,
    whose spline then reproduces each packet to (5/384) dt^4 max|d4X/dt4|."""
    signal = PistonSignal(H, T, h, order=order, g=g, duration=duration)
    t = np.arange(0.0, t_end + 0.5 * dt, dt)
    x = np.array([sum(signal(ti - t0)[0] for t0 in starts if ti >= t0) for ti in t])
    return t, x


class PistonFile:
    """A prescribed paddle displacement from samples (t_i, X_i): a natural cubic spline.

    X, U = dX/dt and A = d2X/dt2 are the spline and its exact derivatives (continuous up to
    A), so the piston's ghosts move as smoothly as the samples allow; before the first
    sample the paddle rests at X_0, after the last it rests at X_n.  An optional ramp
    r(t) = (1 - cos(pi t / t_ramp)) / 2 multiplies X as for :class:`PistonSignal`.
    A cubic spline's interpolation error is (5/384) dt^4 max|d4X/dt4| for X and O(dt^3)
    for U away from the ends (the natural end condition A = 0 suits a paddle at rest).
    """

    def __init__(self, t, x, ramp=0.0):
        t = np.asarray(t, dtype=np.float64)
        x = np.asarray(x, dtype=np.float64)
        self.t, self.x = t, x
        self.t_ramp = ramp
        n = len(t)
        h = np.diff(t)
        # second derivatives M_i: natural spline (M_0 = M_n-1 = 0), tridiagonal system
        a = np.zeros(n)
        b = np.ones(n)
        c = np.zeros(n)
        r = np.zeros(n)
        a[1:-1] = h[:-1] / 6.0
        b[1:-1] = (h[:-1] + h[1:]) / 3.0
        c[1:-1] = h[1:] / 6.0
        r[1:-1] = (x[2:] - x[1:-1]) / h[1:] - (x[1:-1] - x[:-2]) / h[:-1]
        for i in range(1, n):  # Thomas algorithm
            m = a[i] / b[i - 1]
            b[i] -= m * c[i - 1]
            r[i] -= m * r[i - 1]
        M = np.zeros(n)
        M[-1] = r[-1] / b[-1]
        for i in range(n - 2, -1, -1):
            M[i] = (r[i] - c[i] * M[i + 1]) / b[i]
        self.M = M
        self.stroke = float(np.max(np.abs(x)))

    def _spline(self, t):
        ts, xs, M = self.t, self.x, self.M
        if t <= ts[0]:
            return xs[0], 0.0, 0.0
        if t >= ts[-1]:
            return xs[-1], 0.0, 0.0
        i = int(np.searchsorted(ts, t, side="right")) - 1
        h = ts[i + 1] - ts[i]
        A = (ts[i + 1] - t) / h
        B = 1.0 - A
        X = A * xs[i] + B * xs[i + 1] + ((A ** 3 - A) * M[i] + (B ** 3 - B) * M[i + 1]) * h * h / 6
        U = (xs[i + 1] - xs[i]) / h + ((1 - 3 * A * A) * M[i] + (3 * B * B - 1) * M[i + 1]) * h / 6
        return X, U, A * M[i] + B * M[i + 1]

    def __call__(self, t):
        """(X, U, A): displacement, velocity, acceleration of the piston at time t."""
        return ramped(t, self.t_ramp, *self._spline(t))


def jonswap(f, Hs, Tp, gamma=3.3):
    """JONSWAP spectral density S(f) (m^2/Hz), scaled so that m0 = Hs^2 / 16 on ``f``.

    S(f) ~ f^-5 exp(-5/4 (fp/f)^4) gamma^r, r = exp(-(f - fp)^2 / (2 sigma^2 fp^2)),
    sigma = 0.07 for f <= fp and 0.09 above, fp = 1/Tp (Hasselmann et al. 1973); gamma = 1
    is the Pierson-Moskowitz shape.  The scale is fixed numerically on the given grid, so
    the discrete sea has exactly the requested Hm0.
    """
    f = np.asarray(f, dtype=np.float64)
    fp = 1.0 / Tp
    sigma = np.where(f <= fp, 0.07, 0.09)
    r = np.exp(-((f - fp) ** 2) / (2 * sigma ** 2 * fp ** 2))
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        shape = np.where(f > 0, f ** -5.0 * np.exp(-1.25 * (fp / f) ** 4) * gamma ** r, 0.0)
    m0 = np.trapezoid(shape, f) if len(f) > 1 else shape.sum()
    return shape * (Hs * Hs / 16.0) / m0


class IrregularPiston:
    """Piston stroke of an irregular sea: first-order transfer component by component.

    N components at f_n = f_lo + (n + 1/2) df between ``f_range`` x fp (df = their spacing),
    amplitudes a_n = sqrt(2 S(f_n) df) of :func:`jonswap` (Hs, Tp, gamma), phases uniform in
    [0, 2 pi) from ``numpy.random.default_rng(seed)``; each is generated by a stroke
    b_n = a_n / m1(k_n h) (Biesel's ratio m1 = H/S):
    X(t) = r(t) sum_n b_n cos(w_n t + phi_n), with the (1 - cos)/2 ramp r of
    :class:`PistonSignal` over ``ramp`` s (default 2 Tp).  The record repeats after 1/df.

    ``order = 2`` adds the second-order stroke that cancels the spurious free sub- and
    superharmonic waves of every pair of components (:func:`second_order_pair_stroke`,
    Schaeffer 1996, with ``modes`` evanescent modes), for the components whose amplitude is
    at least ``cut`` of the largest.  The pair frequencies f_a + f_b and f_a - f_b fall on
    the uniform grids 2 f_lo + (m + 1) df and m df, so the pairs are summed into one complex
    amplitude per grid frequency (``sup``, ``sub``) and the stroke costs about three times
    the first-order one to evaluate.
    """

    def __init__(self, Hs, Tp, h, gamma=3.3, seed=0, components=200, f_range=(0.5, 3.0),
                 ramp=None, g=G, order=1, modes=20, cut=0.01):
        fp = 1.0 / Tp
        lo, hi = f_range[0] * fp, f_range[1] * fp
        df = (hi - lo) / components
        self.f = lo + (np.arange(components) + 0.5) * df
        self.df = df
        self.S = jonswap(self.f, Hs, Tp, gamma)
        # m0 = sum S df exactly on the component grid: Hm0 of the generated sea = Hs
        self.S *= (Hs * Hs / 16.0) / np.sum(self.S * df)
        self.a = np.sqrt(2.0 * self.S * df)
        self.omega = 2 * math.pi * self.f
        self.k = np.array([wavenumber(1.0 / fn, h, g) for fn in self.f])
        self.b = self.a / np.array([biesel_ratio(kn * h) for kn in self.k])
        self.phase = np.random.default_rng(seed).uniform(0.0, 2 * math.pi, components)
        self.t_ramp = 2.0 * Tp if ramp is None else ramp
        self.second = []  # (angular frequencies, complex stroke amplitudes) of the 2nd order
        if order >= 2:
            self.second = self._second_order(h, lo, df, modes, cut, g)
        self.stroke = float(np.sum(np.abs(self.b))
                            + sum(float(np.sum(np.abs(Y))) for _, Y in self.second))

    def _second_order(self, h, lo, df, modes, cut, g):
        """The summed second-order strokes on the sum and difference frequency grids.

        The evanescent-mode sums converge like 1/M (the paddle's corner), so each pair is
        computed with M/2 and M modes and extrapolated, 2 S(M) - S(M/2) (Richardson): at
        M = 20 within 2 % of 400 modes for one component (tests/test_wavemaker.py).
        """
        use = np.flatnonzero(self.a >= cut * self.a.max())
        X = self.b * np.exp(-1j * self.phase)  # b cos(w t + phi) = Re{X e^(-i w t)}
        n_c = len(self.f)
        total_sup = np.zeros(2 * n_c - 1, dtype=np.complex128)
        total_sub = np.zeros(n_c, dtype=np.complex128)
        w_sup = 2 * math.pi * (2 * lo + (np.arange(2 * n_c - 1) + 1) * df)
        w_sub = 2 * math.pi * np.arange(n_c) * df
        k_sup = np.array([wavenumber(2 * math.pi / w, h, g) for w in w_sup])
        k_sub = np.array([wavenumber(2 * math.pi / w, h, g) if w > 0 else 0.0 for w in w_sub])
        for m, weight in ((max(modes // 2, 1), -1.0), (modes, 2.0)):
            modes_ = [piston_modes(self.omega[n], X[n], h, m, g) for n in use]
            kall = np.array([q[0] for q in modes_])
            Aall = np.array([q[1] for q in modes_])
            for i, n in enumerate(use):
                rest = slice(i, len(use))
                plus = second_order_pair_stroke(self.omega[n], kall[i], Aall[i], X[n],
                                                self.omega[use[rest]], kall[rest], Aall[rest],
                                                X[use[rest]], h, g, ks=k_sup[n + use[rest]])
                plus[0] *= 0.5  # a component with itself: half the weight of a distinct pair
                np.add.at(total_sup, n + use[rest], weight * plus)
                if i + 1 < len(use):
                    # the higher components b against a conjugated: f_b - f_a > 0
                    hi = slice(i + 1, len(use))
                    minus = second_order_pair_stroke(
                        -self.omega[n], -np.conj(kall[i]), np.conj(Aall[i]), np.conj(X[n]),
                        self.omega[use[hi]], kall[hi], Aall[hi], X[use[hi]], h, g,
                        ks=k_sub[use[hi] - n])
                    np.add.at(total_sub, use[hi] - n, weight * minus)
        keep_sup, keep_sub = np.abs(total_sup) > 0, np.abs(total_sub) > 0
        return [(w_sup[keep_sup], total_sup[keep_sup]), (w_sub[keep_sub], total_sub[keep_sub])]

    def eta_linear(self, t, x=0.0):
        """The target sea's first-order progressive elevation at ``x`` (m from the paddle):
        sum a_n cos(w_n t + phi_n + pi/2 - k_n x), no ramp, evanescent modes left out.

        A piston's far-field wave is in phase with its velocity, U = -b w sin(w t + phi),
        hence the pi/2 against the stroke b cos(w t + phi).
        """
        t = np.asarray(t, dtype=np.float64)[..., None]
        return np.sum(self.a * np.cos(self.omega * t + self.phase + 0.5 * math.pi
                                      - self.k * x), axis=-1)

    def __call__(self, t):
        """(X, U, A): displacement, velocity, acceleration of the piston at time t."""
        th = self.omega * t + self.phase
        c, s_ = np.cos(th), np.sin(th)
        f = float(np.dot(self.b, c))
        df = float(-np.dot(self.b * self.omega, s_))
        d2f = float(-np.dot(self.b * self.omega ** 2, c))
        for w, Y in self.second:
            # Re{Y e^(-i w t)} = Yr cos w t + Yi sin w t
            c2, s2 = np.cos(w * t), np.sin(w * t)
            f += float(np.dot(Y.real, c2) + np.dot(Y.imag, s2))
            df += float(np.dot(w * Y.imag, c2) - np.dot(w * Y.real, s2))
            d2f -= float(np.dot(w * w * Y.real, c2) + np.dot(w * w * Y.imag, s2))
        return ramped(t, self.t_ramp, f, df, d2f)


class AbsorbingPiston:
    """Active absorption: the target stroke plus a correction that cancels reflected waves.

    The reflected wave eta_R is measured at a wave gauge a distance ``x_gauge`` in front of
    the paddle; it reaches the paddle x_gauge / c later (c = w/k), where the paddle adds the
    velocity that radiates a wave cancelling it, U_c = -G eta_R(0, t), G = w / m1(kh): at
    the design frequency the transfer function of the piston itself (Biesel), so the paddle
    absorbs that frequency fully, and for kh -> 0 the shallow-water gain sqrt(g/h) of
    Schaffer and Klopman's (2000) depth-averaged scheme.  eta_R comes from one of two
    estimates (docs/model.md, Wavemaker):

    * one gauge (``x_far`` None; ``absorption = "linear"``): eta_R = eta - eta_G, eta_G the
      wave the paddle radiates by linear theory, seen at the gauge x_gauge / c after the
      paddle made it: the target's first harmonic a r(t - x_gauge/c) cos(w t - k x_gauge)
      (a = m1 A1, in phase with the paddle velocity at the paddle), the correction's own
      wave U_c(t - x_gauge/c) / G, and the evanescent modes of both motions,
      E(x_gauge) (r(t) A1 sin w t + X_c(t)) (:func:`piston_evanescent_elevation`).  Any
      difference between the flume's generated wave and linear theory is read as
      reflection.
    * two gauges (``x_far`` the second, farther one; ``absorption = "separation"``): the
      incident and reflected waves are separated in the time domain at the design
      frequency, eta_R(x1, t) = [eta_2(t - T/4) - eta_1(t - T/4 - tau)] / (2 sin k dx)
      (dx = x_far - x_gauge, tau = dx / c; the two-gauge identity
      R = (c_2 - c_1 e^(i k dx)) i / (2 sin k dx) with each factor e^(i theta) a delay
      theta / w), after the evanescent part E(x_p) X_1(t) of the paddle's first-harmonic
      motion is taken off each gauge.  This needs no model of the generated wave, only the
      propagation between the gauges.

    ``share`` scales the cancelling velocity: a paddle that, held still, reflects only
    K_s of an incoming wave (the flume's own losses at the wall) is cancelled by
    U_c = -K_s G eta_R (``wavemaker.absorption_gain``).

    A second-order band-pass at the design frequency (unit gain and no phase shift there)
    filters eta_R, and a leak -X_c/tau (tau = 5 T) keeps the correction's displacement X_c
    from drifting.  :meth:`update` is called with every gauge sample and sets the commanded
    velocity ``Vc``; the paddle's correction velocity V follows it through a first-order
    lag, dV/dt = (Vc - V) / t_s with t_s = T/100, solved exactly between samples, so the
    correction has a velocity, a displacement and an acceleration that belong together (the
    ghosts' pressure carries the wall's acceleration; docs/model.md, Solid walls) and the
    acceleration stays bounded whatever the step.  The lag's phase and gain at the design
    frequency are compensated: the commanded velocity reads eta_R atan(w t_s)/w later than
    the plain delay and is scaled by sqrt(1 + (w t_s)^2).  Only the first harmonic is
    targeted (the second-order bound waves pass the band-pass's skirts).
    """

    def __init__(self, target, T, h, x_gauge, g=G, leak_periods=5.0, x_far=None, share=1.0):
        self.target = target
        self.k = wavenumber(T, h, g)
        self.omega = 2 * math.pi / T
        m1 = biesel_ratio(self.k * h)
        self.gain = self.omega / m1
        self.share = share
        self.a = m1 * target.A1
        self.x_gauge = x_gauge
        self.delay = x_gauge * self.k / self.omega
        self.evanescent = piston_evanescent_elevation(self.omega, h, x_gauge, g=g)
        self.x_far = x_far
        if x_far is not None:
            span = x_far - x_gauge
            self.sin_kd = math.sin(self.k * span)
            self.lag_far = span * self.k / self.omega
            self.evanescent_far = piston_evanescent_elevation(self.omega, h, x_far, g=g)
        self.T = T
        self.tau = leak_periods * T
        self.stroke = 2.0 * target.stroke  # a fully reflected wave needs as much again
        self.Xc = self.Vc = self.t_ref = 0.0
        self.V0 = 0.0  # the correction's velocity at t_ref
        self.t_s = T / 100.0  # its lag behind the commanded Vc
        ws = self.omega * self.t_s
        self.lead, self.lag_gain = math.atan(ws) / self.omega, math.hypot(1.0, ws)
        self.hist_t, self.hist_r = [], []
        self.hist_e1, self.hist_e2 = [], []  # separation: the gauges less their evanescent part
        self.vc_t, self.vc = [], []  # the correction's velocity at the sample times
        self.q = 2.0  # quality factor of the band-pass on eta_R
        self.bp = [0.0, 0.0, 0.0, 0.0]  # its memory: x[n-1], x[n-2], y[n-1], y[n-2]

    def _vc_at(self, t):
        """The correction's velocity at time t (between samples linearly; 0 before the first)."""
        if not self.vc_t or t < self.vc_t[0]:
            return 0.0
        return float(np.interp(t, self.vc_t, self.vc))

    def eta_target(self, t):
        """The target's first harmonic at the gauge, progressive and evanescent (linear)."""
        r = self.target.envelope(t - self.delay)
        return (self.a * r * math.cos(self.omega * t - self.k * self.x_gauge)
                + self.evanescent * self._x1_target(t))

    def _x1_target(self, t):
        return self.target.envelope(t) * self.target.A1 * math.sin(self.omega * t)

    def update(self, t_now, t_sample, eta):
        """Take a gauge sample ``eta`` of time ``t_sample`` (one value, or the near and far
        gauges' pair with ``x_far``); the new correction velocity holds from ``t_now`` (the
        state the next step starts from)."""
        xc_sample = self._xc(t_sample)
        self.Xc, self.V0, _ = self._correction(t_now)
        self.t_ref = t_now
        step = t_sample - self.hist_t[-1] if self.hist_t else 0.0
        self.hist_t.append(t_sample)
        if self.x_far is None:
            generated = (self.eta_target(t_sample) + self._vc_at(t_sample - self.delay) / self.gain
                         + self.evanescent * xc_sample)
            eta_r = float(np.atleast_1d(eta)[0]) - generated
            back = self.delay + self.T
        else:
            e1, e2 = (float(v) for v in eta)
            x1 = self._x1_target(t_sample) + xc_sample
            self.hist_e1.append(e1 - self.evanescent * x1)
            self.hist_e2.append(e2 - self.evanescent_far * x1)
            ta = t_sample - 0.25 * self.T
            tb = ta - self.lag_far
            eta_r = 0.0
            if tb >= self.hist_t[0]:
                eta_r = (float(np.interp(ta, self.hist_t, self.hist_e2))
                         - float(np.interp(tb, self.hist_t, self.hist_e1))) / (2.0 * self.sin_kd)
            back = self.delay + 1.25 * self.T + self.lag_far
        self.hist_r.append(self._band_pass(eta_r, step))
        horizon = t_sample - back
        while len(self.hist_t) > 2 and self.hist_t[1] < horizon:
            del self.hist_t[0], self.hist_r[0]
            if self.x_far is not None:
                del self.hist_e1[0], self.hist_e2[0]
        while len(self.vc_t) > 2 and self.vc_t[1] < t_sample - self.delay - self.T:
            del self.vc_t[0], self.vc[0]
        # the lag's compensation, and half a sample for holding Vc over the next step
        # Vc holds from t_now for about one more step: aim at that step's middle
        at = min(t_now - self.delay + self.lead + 0.5 * max(step, 0.0), t_sample)
        r_paddle = float(np.interp(at, self.hist_t, self.hist_r)) if at >= self.hist_t[0] else 0.0
        self.Vc = -self.share * self.lag_gain * self.gain * r_paddle - self.Xc / self.tau
        self.vc_t.append(t_now)
        self.vc.append(self.V0)

    def _correction(self, t):
        """(X_c, V, dV/dt) at time t: V relaxes to the held Vc with time constant t_s."""
        s_ = t - self.t_ref
        e = math.exp(-s_ / self.t_s)
        gap = self.V0 - self.Vc
        return (self.Xc + self.Vc * s_ + gap * self.t_s * (1.0 - e), self.Vc + gap * e,
                -gap * e / self.t_s)

    def _xc(self, t):
        return self._correction(t)[0]

    def _band_pass(self, x, step):
        """Second-order band-pass centred on the design frequency (unit gain and no phase
        shift there, Q = 2; the RBJ biquad with the sample interval ``step``): the feedback
        acts on the design frequency only, not on the gauge's high-frequency noise or a
        slow set-down, where the one-frequency gain and delay are wrong."""
        if step <= 0:
            return 0.0
        w0 = self.omega * step
        al = math.sin(w0) / (2 * self.q)
        a0 = 1 + al
        x1, x2, y1, y2 = self.bp
        y = (al * x - al * x2 + 2 * math.cos(w0) * y1 - (1 - al) * y2) / a0
        self.bp = [x, x1, y, y1]
        return y

    def __call__(self, t):
        """(X, U, A) of the paddle: the target's plus the correction's."""
        X, U, A = self.target(t)
        Xc, Vc, Ac = self._correction(t)
        return X + Xc, U + Vc, A + Ac

    def state(self):
        return {"Xc": self.Xc, "Vc": self.Vc, "V0": self.V0,
                "t_ref": self.t_ref, "hist_t": list(self.hist_t),
                "hist_r": list(self.hist_r), "hist_e1": list(self.hist_e1),
                "hist_e2": list(self.hist_e2), "vc_t": list(self.vc_t), "vc": list(self.vc),
                "bp": list(self.bp)}

    def set_state(self, st):
        self.Xc, self.Vc, self.t_ref = st["Xc"], st["Vc"], st["t_ref"]
        self.V0 = st.get("V0", st["Vc"])
        self.hist_t, self.hist_r = list(st["hist_t"]), list(st["hist_r"])
        self.hist_e1, self.hist_e2 = list(st.get("hist_e1", [])), list(st.get("hist_e2", []))
        self.vc_t, self.vc = list(st["vc_t"]), list(st["vc"])
        self.bp = list(st["bp"])


# --------------------------------------------------------------------- Stokes waves
def stokes2_eta(x, t, H, T, h, g=G):
    """eta = a cos th + (k a^2/4)(3 - Th^2)/Th^3 cos 2th, th = kx - wt, a = H/2."""
    k = wavenumber(T, h, g)
    a = 0.5 * H
    Th = math.tanh(k * h)
    th = k * np.asarray(x) - 2 * math.pi / T * np.asarray(t)
    return a * np.cos(th) + k * a * a / 4 * (3 - Th * Th) / Th ** 3 * np.cos(2 * th)


def stokes3(H, T, h, g=G):
    """Third-order Stokes wave (Fenton 1985): k and the coefficients for a period T.

    k solves omega = k c with c = sqrt(g Th / k) [1 + eps^2 (2 + 7 s^2) / (4 (1 - s)^2)],
    eps = kH/2, s = sech 2kh.  Returns a dict with k, c, eps, B22, B31.
    """
    omega = 2 * math.pi / T
    k = wavenumber(T, h, g)
    for _ in range(100):
        eps = 0.5 * k * H
        s = 1.0 / math.cosh(2 * k * h)
        c = math.sqrt(g * math.tanh(k * h) / k) * (1 + eps ** 2 * (2 + 7 * s * s) / (4 * (1 - s) ** 2))
        k_new = omega / c
        if abs(k_new - k) < 1e-14 * k:
            k = k_new
            break
        k = 0.5 * (k + k_new)
    eps = 0.5 * k * H
    s = 1.0 / math.cosh(2 * k * h)
    B22 = (1 + 2 * s) / (2 * (1 - s)) / math.tanh(k * h)
    B31 = -3 * (1 + 3 * s + 3 * s * s + 2 * s ** 3) / (8 * (1 - s) ** 3)
    return {"k": k, "c": omega / k, "eps": eps, "B22": B22, "B31": B31}


def stokes3_eta(x, t, H, T, h, g=G):
    """k eta = eps cos th + eps^2 B22 cos 2th + eps^3 B31 (cos th - cos 3th)."""
    st = stokes3(H, T, h, g)
    th = st["k"] * np.asarray(x) - 2 * math.pi / T * np.asarray(t)
    e = st["eps"]
    return (e * np.cos(th) + e * e * st["B22"] * np.cos(2 * th)
            + e ** 3 * st["B31"] * (np.cos(th) - np.cos(3 * th))) / st["k"]


# --------------------------------------------------------------------- standing wave at a wall
def standing_wall_pressure(z, t, a, T, h, rho=1000.0, g=G):
    """Second-order dynamic wall pressure p + rho g z of a standing wave (docs/oracles.md 4).

    Returns ``(total, parts)``: parts are the mean, first- and second-harmonic amplitudes
    (each a function of z only): p_dyn = mean + p1 cos wt + p2 cos 2wt.
    """
    k = wavenumber(T, h, g)
    w = 2 * math.pi / T
    S = math.sinh(k * h)
    C = math.cosh(k * h)
    Z = k * (np.asarray(z, dtype=np.float64) + h)
    q = rho * a * a * w * w / 8.0
    mean = q * (2 - np.cosh(2 * Z)) / S ** 2
    p1 = rho * g * a * np.cosh(Z) / C
    p2 = q * (np.cosh(2 * Z) * (3 / S ** 4 + 1 / S ** 2) - 2 / S ** 2 - 4)
    tt = np.asarray(t, dtype=np.float64)
    return mean + p1 * np.cos(w * tt) + p2 * np.cos(2 * w * tt), {"mean": mean, "p1": p1, "p2": p2}


def standing_wall_eta(t, a, T, h, g=G):
    """eta_w = a cos wt + (k a^2/8)(3/Th^3 - 1/Th) cos 2wt + (k a^2/4) coth 2kh."""
    k = wavenumber(T, h, g)
    Th = math.tanh(k * h)
    w = 2 * math.pi / T
    tt = np.asarray(t, dtype=np.float64)
    return (a * np.cos(w * tt) + k * a * a / 8 * (3 / Th ** 3 - 1 / Th) * np.cos(2 * w * tt)
            + k * a * a / 4 / math.tanh(2 * k * h))


def porous_wall_reflection(k, B, G):
    """Reflection coefficient R of a thin porous wall in front of a chamber of width B
    closed by a solid wall (docs/oracles.md section 7; a Chwang and Yu type plane-wave model,
    no evanescent modes, no top cover):

        R = (1 - G + i G cot kB) / (1 + G + i G cot kB)

    G is the wall's (complex) porous-effect parameter; G = 0 is a solid wall (R = 1).
    Returns the complex R (|R| is the reflection coefficient K_r).
    """
    cot = 1.0 / np.tan(k * B)
    return (1 - G + 1j * G * cot) / (1 + G + 1j * G * cot)


def goda_wall(H, T, h, g=G, rho=1000.0, crest=None):
    """Goda's (2000) design pressures on a vertical wall for a wave of height H, normal
    incidence (beta = 0) and no impulsive part (docs/oracles.md section 6):

        p1 = alpha1 rho g H,  alpha1 = 0.6 + 0.5 [(4 pi h/L) / sinh(4 pi h/L)]^2   (SWL)
        p3 = alpha3 p1,       alpha3 = 1/cosh(2 pi h/L)                            (toe)
        eta* = 1.5 H                                 (height where p vanishes above the SWL)

    and the horizontal force per unit width, F = (p1 + p3) h / 2 + p1 eta_c (1 - eta_c /
    (2 eta*)), with eta_c = min(eta*, crest) the wall's height above the SWL.  Calibrated for
    design (irregular) waves: an order of magnitude for a regular wave, not an oracle.
    """
    L = wavelength(T, h, g)
    q = 4 * math.pi * h / L
    alpha1 = 0.6 + 0.5 * (q / math.sinh(q)) ** 2
    p1 = alpha1 * rho * g * H
    p3 = p1 / math.cosh(2 * math.pi * h / L)
    eta_star = 1.5 * H
    ec = eta_star if crest is None else min(eta_star, crest)
    F = 0.5 * (p1 + p3) * h + p1 * ec * (1 - ec / (2 * eta_star))
    return {"p1": p1, "p3": p3, "eta_star": eta_star, "F": F, "alpha1": alpha1}
