"""The initial state of the fluid: still water, a linear standing wave or a rigid rotation,
in weakly compressible balance (docs/model.md, Initial state)."""
import math

import numpy as np


def initial_state(scene, fill, reducer, c0):
    """Velocity, position, density and mass of the filled particles at t = 0.

    The fill (:func:`psph.geometry.fluid_particles`) is the *reference* (incompressible)
    configuration.  Each column of a fluid region is still water from its foot to its
    top: with d its height and zeta a particle's reference height above its foot, the
    particle carries m = rho0 V0 and the hydrostatic pressure p = rho0 g (d - zeta).  With
    rho = rho0 + p/c0^2 its volume shrinks to m/rho, so the column is compressed to match:
    dz/dzeta = rho0/rho  =>  z = (c0^2/g) ln[(1 + g d/c0^2) / (1 + g (d - zeta)/c0^2)].
    Then V_j = m_j/rho_j equals the local spacing, the SPH pressure gradient balances
    gravity in the interior, and the pressure at the foot is exactly rho0 g d.  Columns
    of a flat tank have d = water.depth; those of a water column, a slope or the two
    sides of a plate their own.
    For the standing wave (docs/oracles.md section 3) the columns are first stretched to
    d + eta, eta = a cos k(x - x0), and the linear dynamic pressure
    rho0 g a cosh(k zeta)/cosh(kd) cos k(x - x0) is added (it replaces the head rho0 g eta
    of the raised surface, so p vanishes at the free surface to first order).
    The rotation (u, w) = omega (-(z - z_c), x - x_c) about the fluid's centroid is a
    kinematic test state (particles cross slab faces both ways); it adds no pressure.

    Parameters
    ----------
    scene : dict
        The resolved scene.
    fill : dict
        This rank's part of the fill: ``x``, ``z``, ``vol``, ``bottom``, ``surface``.
    reducer : psph.parallel.reducer.Reducer
        For the global extent (standing wave) and centroid (rotation).
    c0 : float
        The sound speed.

    Returns
    -------
    dict
        ``u``, ``w``, ``z``, ``rho``, ``m`` (float64 arrays of the fill's length).
    """
    rho0 = scene["physics"]["rho0"]
    g = scene["physics"]["g"]
    dx = scene["numerics"]["dx"]
    x, z = fill["x"], fill["z"]
    n = len(x)
    r = reducer
    u = np.zeros(n)
    w = np.zeros(n)
    vol = fill["vol"].copy()
    ini = scene["initial"]
    if ini["type"] == "standing_wave":  # the theory's flat tank of depth water.depth
        bed = scene["water"]["bed"]
        d = scene["water"]["depth"]
    else:
        bed = fill["bottom"]
        d = fill["surface"] - fill["bottom"]
    zeta = z - bed
    p_dyn = np.zeros(n)
    if ini["type"] == "standing_wave":
        x0, x1 = ini["tank"] or [r.min(float(x.min()) if n else math.inf) - 0.5 * dx,
                                 r.max(float(x.max()) if n else -math.inf) + 0.5 * dx]
        k = ini["mode"] * math.pi / (x1 - x0)
        a = ini["amplitude"]
        eta = a * np.cos(k * (x - x0))
        stretch = (d + eta) / d
        zeta = zeta * stretch
        vol *= stretch
        p_dyn = rho0 * g * a * np.cosh(k * zeta) / math.cosh(k * d) * np.cos(k * (x - x0))
    elif ini["type"] == "rotation":
        count = r.sum(n)
        xc = r.sum(float(x.sum())) / count
        zc = r.sum(float(z.sum())) / count
        u = -ini["omega"] * (z - zc)
        w = ini["omega"] * (x - xc)
    p_hyd = rho0 * g * (d - zeta)
    if g > 0:
        e = g / c0 ** 2
        z = bed + np.log((1 + e * d) / (1 + e * (d - zeta))) / e
    else:
        z = bed + zeta
        p_hyd = np.zeros(n)
    p = p_hyd + p_dyn
    return {"u": u, "w": w, "z": z, "rho": rho0 + p / c0 ** 2, "m": rho0 * vol}
