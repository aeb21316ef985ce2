"""Post-processing of gauge series (NumPy only): damped-oscillation fits and gauges.csv I/O."""
import csv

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
