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
