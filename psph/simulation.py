"""The simulation loop: builds particles and ghosts from a resolved scene and advances them.

One RK4 step (MODEL.md section 4, eq. 6), with the diffusive term D frozen over the step:

    k_s = M(y_s) + D(y^n),  y_2 = y^n + dt/2 k_1,  y_3 = y^n + dt/2 k_2,  y_4 = y^n + dt k_3,
    y^{n+1} = y^n + dt/6 (k_1 + 2 k_2 + 2 k_3 + k_4).

Each evaluation of M bins fluid and ghosts into cells, fills the ghosts from their MLS nodes
and gathers the pair sums (:mod:`psph.kernels`).  The loop never asks how many ranks there are:
global quantities go through :class:`psph.parallel.reducer.Reducer`.
"""
import math
import time

import numpy as np

from . import geometry
from .kernels import diffusion as kdiff
from .kernels.kernel import H_OVER_DX, SUPPORT
from .kernels.mls import mls_interpolate
from .kernels.neighbours import bin_particles, cell_size, grid_for
from .kernels.rates import fluid_rates
from .kernels.walls import fill_ghosts
from .parallel.reducer import Reducer, world


class SimulationError(RuntimeError):
    """A run that cannot go on (blow-up, particle escape); the message says where."""


def _polygon(entry):
    if entry["type"] == "rectangle":
        return geometry.rectangle(entry["x"][0], entry["x"][1], entry["z"][0], entry["z"][1])
    return np.asarray(entry["vertices"], dtype=np.float64)


def sound_speed(scene):
    """c0 from the scene, or eq. 2: c0 = 10 max(u_max, sqrt(g d))."""
    phys = scene["physics"]
    if phys["c0"] > 0:
        return phys["c0"]
    return 10.0 * max(phys["u_max"], math.sqrt(phys["g"] * scene["water"]["depth"]))


def beta_field(scene, x, z, structures, h):
    """Per-particle weight beta of the renormalised gradient (MODEL.md section 3).

    MO, GR, FE, none: 0.  AN: 1.  HY: 0 within ``hy_mo_width`` of a structure wall, a linear
    ramp over ``hy_ramp_width``, 1 beyond (defaults 3h each); 1 everywhere without structures.
    """
    kind = scene["numerics"]["diffusion"]
    if kind == "AN":
        return np.ones_like(x)
    if kind != "HY":
        return np.zeros_like(x)
    mo = scene["numerics"]["hy_mo_width"] or SUPPORT * h
    ramp = scene["numerics"]["hy_ramp_width"] or SUPPORT * h
    r = geometry.distance_to_solids(x, z, structures)
    return np.clip((r - mo) / ramp, 0.0, 1.0)


class Gauges:
    """Point pressure gauges (MLS over fluid within 3h); wall gauges are rows of points."""

    def __init__(self, scene, dx):
        self.names = []
        qx, qz = [], []
        bed = scene["water"]["bed"]
        d = scene["water"]["depth"]
        for g in scene["gauge"]:
            if g["type"] == "point":
                self.names.append(g["name"])
                qx.append(g["x"])
                qz.append(g["z"])
            else:
                a = np.array(g["start"])
                b = np.array(g["end"])
                step = g["spacing"] or dx
                n = max(int(round(np.linalg.norm(b - a) / step)), 0) + 1
                pts = [a + s * (b - a) for s in np.linspace(0.0, 1.0, n)]
                # label by height above the bed in units of d (z0.79 as in the paper);
                # points of a horizontal segment share a height and are numbered instead
                labels = [f"z{round((pt[1] - bed) / d, 3):g}" for pt in pts]
                if len(set(labels)) < len(labels):
                    labels = [f"s{i:03d}" for i in range(len(pts))]
                for pt, label in zip(pts, labels):
                    self.names.append(f"{g['name']}:{label}")
                    qx.append(pt[0])
                    qz.append(pt[1])
        self.x = np.array(qx, dtype=np.float64)
        self.z = np.array(qz, dtype=np.float64)
        self.swl = bed + d

    def columns(self):
        """CSV column names: ``<gauge>:p`` and ``<gauge>:dp`` for every point."""
        cols = []
        for n in self.names:
            cols += [f"{n}:p", f"{n}:dp"]
        return cols

    def dynamic(self, p, rho0, g):
        """dp = p - rho0 g (SWL - z) below the still-water level, p above (MODEL.md sec. 6)."""
        return p - rho0 * g * np.maximum(self.swl - self.z, 0.0)


class Simulation:
    """A scene's particles, ghosts and gauges, and the RK4 loop that advances them."""

    def __init__(self, scene, comm=None):
        self.scene = scene
        self.comm = comm if comm is not None else world()
        self.reducer = Reducer(self.comm)
        num = scene["numerics"]
        phys = scene["physics"]
        self.dx = num["dx"]
        self.h = H_OVER_DX * self.dx
        self.rho0 = phys["rho0"]
        self.g = phys["g"]
        self.gx, self.gz = 0.0, -self.g
        self.c0 = sound_speed(scene)
        self.cfl = num["cfl"]
        self.alpha = num["alpha"]
        self.eps_xsph = num["xsph"]
        self.no_slip = num["wall_slip"] == "no"
        self.diffusion = num["diffusion"]
        self.mode = kdiff.FORMULATIONS[self.diffusion]
        self.delta = num["delta"]
        self.cell = cell_size(self.h)

        regions = [_polygon(f) for f in scene["fluid"]]
        self.solids = [_polygon(s) for s in scene["solid"]]
        self.structures = [p for p, s in zip(self.solids, scene["solid"]) if s["structure"]]
        self.id, self.x, self.z = geometry.fluid_lattice(regions, self.solids, self.dx)
        if len(self.x) == 0:
            raise SimulationError("the fluid regions contain no particle at this dx")
        extent = np.concatenate(regions + self.solids)
        wet_box = (extent[:, 0].min(), extent[:, 0].max(), extent[:, 1].min())
        gh = geometry.wall_ghosts(self.solids, list(range(len(self.solids))), self.dx,
                                  SUPPORT * self.h, wet_box=wet_box)
        self.ghosts = gh
        ng = len(gh["x"])
        self.ghost_m = np.full(ng, self.rho0 * self.dx ** 2)
        self.ghost_uw = np.zeros(ng)
        self.ghost_ww = np.zeros(ng)
        self.ghost_awx = np.zeros(ng)
        self.ghost_awz = np.zeros(ng)
        self._initial_state()
        self.beta = beta_field(scene, self.x, self.z, self.structures, self.h)
        self.ghost_beta = beta_field(scene, gh["x"], gh["z"], self.structures, self.h)
        self.gauges = Gauges(scene, self.dx)

        allx = np.concatenate([self.x, gh["x"], *[p[:, 0] for p in self.solids]])
        allz = np.concatenate([self.z, gh["z"], *[p[:, 1] for p in self.solids]])
        # room above for run-up and splashes; a particle beyond the box is an escape
        span_z = allz.max() - allz.min()
        self.box = (allx.min() - self.cell, allx.max() + self.cell,
                    allz.min() - self.cell, allz.max() + max(span_z, 4 * self.cell))
        self.grid = grid_for(np.array(self.box[:2]), np.array(self.box[2:]), self.cell)
        self.t = 0.0
        self.step_count = 0
        self.dt = 0.0
        self.dt_sum = 0.0
        self.pair_count = 0
        self.mass0 = self.reducer.sum(float(self.m.sum()))

    # ------------------------------------------------------------------ set-up
    def _initial_state(self):
        """Fluid at rest (hydrostatic) or a linear standing wave, in weakly compressible balance.

        The lattice is the *reference* (incompressible) configuration; a particle at reference
        height zeta above the bed carries m = rho0 V0 and the hydrostatic pressure
        p = rho0 g (d - zeta).  With rho = rho0 + p/c0^2 its volume shrinks to m/rho, so the
        column is compressed to match:
        dz/dzeta = rho0/rho  =>  z = (c0^2/g) ln[(1 + g d/c0^2) / (1 + g (d - zeta)/c0^2)].
        Then V_j = m_j/rho_j equals the local spacing, the SPH pressure gradient balances
        gravity in the interior, and the bottom pressure is exactly rho0 g d.
        For the standing wave (ORACLES.md section 3) the columns are first stretched to
        d + eta, eta = a cos k(x - x0), and the linear dynamic pressure
        rho0 g a cosh(k zeta)/cosh(kd) cos k(x - x0) is added (it replaces the head rho0 g eta
        of the raised surface, so p vanishes at the free surface to first order).
        """
        sc = self.scene
        d = sc["water"]["depth"]
        bed = sc["water"]["bed"]
        n = len(self.x)
        self.u = np.zeros(n)
        self.w = np.zeros(n)
        vol = np.full(n, self.dx ** 2)
        ini = sc["initial"]
        zeta = self.z - bed
        p_dyn = np.zeros(n)
        if ini["type"] == "standing_wave":
            x0, x1 = ini["tank"] or [float(self.x.min() - 0.5 * self.dx),
                                     float(self.x.max() + 0.5 * self.dx)]
            k = ini["mode"] * math.pi / (x1 - x0)
            a = ini["amplitude"]
            eta = a * np.cos(k * (self.x - x0))
            stretch = (d + eta) / d
            zeta = zeta * stretch
            vol *= stretch
            p_dyn = (self.rho0 * self.g * a * np.cosh(k * zeta) / math.cosh(k * d)
                     * np.cos(k * (self.x - x0)))
        p_hyd = self.rho0 * self.g * (d - zeta)
        if self.g > 0:
            e = self.g / self.c0 ** 2
            self.z = bed + np.log((1 + e * d) / (1 + e * (d - zeta))) / e
        else:
            self.z = bed + zeta
        p = p_hyd + p_dyn
        self.rho = self.rho0 + p / self.c0 ** 2
        self.m = self.rho0 * vol

    # ------------------------------------------------------------------ evaluation
    def _sources(self, x, z, u, w, rho):
        """Bin fluid + ghosts, fill the ghosts from their nodes, return sorted source arrays."""
        nf = len(x)
        gh = self.ghosts
        ng = len(gh["x"])
        xmin, zmin, ncx, ncz = self.grid
        allx = np.concatenate([x, gh["x"]])
        allz = np.concatenate([z, gh["z"]])
        order, cell_start, cell_of = bin_particles(allx, allz, xmin, zmin, self.cell, ncx, ncz)
        p = self.c0 ** 2 * (rho - self.rho0)
        kind = np.concatenate([np.zeros(nf, np.int8), np.ones(ng, np.int8)])
        s = {
            "x": allx[order], "z": allz[order], "kind": kind[order],
            "order": order, "cell_start": cell_start, "cell_of": cell_of,
        }
        # fluid values in sorted order; ghost slots are filled after the MLS step
        vals = np.zeros((3, nf + ng))
        vals[0, :nf] = p
        vals[1, :nf] = u
        vals[2, :nf] = w
        vals = vals[:, order]
        rho_all = np.concatenate([rho, np.full(ng, self.rho0)])
        m_all = np.concatenate([self.m, self.ghost_m])
        srho = rho_all[order]
        sm = m_all[order]
        inv = np.empty(nf + ng, dtype=np.int64)
        inv[order] = np.arange(nf + ng)
        s["inv"] = inv
        if ng:
            node_vals = np.empty((3, ng))
            status = np.empty(ng, dtype=np.int64)
            # ghost slots still hold rho0 here; MLS reads only the fluid entries
            mls_interpolate(gh["node_x"], gh["node_z"], s["x"], s["z"], sm / srho, s["kind"],
                            vals, xmin, zmin, self.cell, ncx, cell_start, self.h, node_vals,
                            status)
            gp = np.empty(ng)
            grho = np.empty(ng)
            gu = np.empty(ng)
            gw = np.empty(ng)
            fill_ghosts(node_vals, status, gh["ds"], gh["nx"], gh["nz"], self.ghost_uw,
                        self.ghost_ww, self.ghost_awx, self.ghost_awz, self.gx, self.gz,
                        self.rho0, self.c0, self.no_slip, gp, grho, gu, gw)
            gpos = inv[nf:]
            vals[0, gpos] = gp
            vals[1, gpos] = gu
            vals[2, gpos] = gw
            srho[gpos] = grho
            s["ghost_status"] = status
        s["p"] = vals[0]
        s["u"] = vals[1]
        s["w"] = vals[2]
        s["rho"] = srho
        s["V"] = sm / srho
        s["vals"] = vals
        s["fluid_p"] = p
        return s

    def _rates(self, x, z, u, w, rho, s):
        nf = len(x)
        drho = np.empty(nf)
        ax = np.empty(nf)
        az = np.empty(nf)
        vx = np.empty(nf)
        vz = np.empty(nf)
        pim = np.empty(nf)
        npairs = fluid_rates(x, z, u, w, rho, s["fluid_p"], s["cell_of"][:nf], s["x"], s["z"],
                             s["u"], s["w"], s["p"], s["V"], self.grid[2], s["cell_start"],
                             self.h, self.c0, self.rho0, self.alpha, self.eps_xsph, self.gx,
                             self.gz, drho, ax, az, vx, vz, pim)
        self.pair_count += npairs
        return vx, vz, ax, az, drho, pim

    def _diffusion(self, x, z, rho, s, dt):
        """The frozen term D_i from the start-of-step state (MODEL.md section 3)."""
        nf = len(x)
        D = np.zeros(nf)
        if self.mode == kdiff.NONE:
            return D
        nall = len(s["x"])
        sbeta = np.concatenate([self.beta, self.ghost_beta])[s["order"]]
        sgx = np.zeros(nall)
        sgz = np.zeros(nall)
        if self.mode == kdiff.MORRIS and np.any(sbeta > 0):
            ill = np.zeros(nall, dtype=np.int64)
            scell = s["cell_of"][s["order"]]
            kdiff.renormalised_gradient(s["x"], s["z"], s["rho"], s["V"], sbeta, scell,
                                        self.grid[2], s["cell_start"], self.h, sgx, sgz, ill)
        fpos = s["inv"][:nf]
        if self.mode == kdiff.MORRIS:
            coef = self.delta * self.h * self.c0
        elif self.mode == kdiff.GR:
            lam = self._lambda
            coef = 2.0 * (self.delta * (self.c0 + lam) / (self.cfl * self.c0)) * dt
        else:
            coef = self.scene["numerics"]["delta_fe"] * self.c0
        kdiff.diffusion_rate(x, z, rho, s["fluid_p"], self.beta, s["cell_of"][:nf], s["x"],
                             s["z"], s["rho"], s["p"], s["V"], sbeta, sgx, sgz, sgx[fpos],
                             sgz[fpos], self.grid[2], s["cell_start"], self.h, self.c0, coef,
                             self.mode, D)
        return D

    def time_step(self, u, w, ax, az, pim):
        """dt = min(CFL h/(c0 + lambda), 0.25 sqrt(h/|a|max), 0.125 h^2/nu, dt_max) (eq. 10).

        lambda = max_i (|u_i| + h max_j |pi_ij|) (MODEL.md's reading of eq. 10),
        nu = alpha h c0 / 8 the artificial viscosity's kinematic viscosity.
        """
        lam_local = float(np.max(np.sqrt(u * u + w * w) + self.h * pim)) if len(u) else 0.0
        amax_local = float(np.max(np.sqrt(ax * ax + az * az))) if len(u) else 0.0
        lam = self.reducer.max(lam_local)
        amax = self.reducer.max(amax_local)
        self._lambda = lam
        dt = self.cfl * self.h / (self.c0 + lam)
        if amax > 0:
            dt = min(dt, 0.25 * math.sqrt(self.h / amax))
        nu = self.alpha * self.h * self.c0 / 8.0
        if nu > 0:
            dt = min(dt, 0.125 * self.h ** 2 / nu)
        dt_max = self.scene["time"]["dt_max"]
        if dt_max > 0:
            dt = min(dt, dt_max)
        return dt

    def _reorder(self):
        """Sort fluid particles by cell so the pair loops walk memory in order."""
        xmin, zmin, ncx, ncz = self.grid
        order, _, _ = bin_particles(self.x, self.z, xmin, zmin, self.cell, ncx, ncz)
        for name in ("id", "x", "z", "u", "w", "rho", "m", "beta"):
            setattr(self, name, getattr(self, name)[order])

    def step(self, t_stop=None):
        """Advance one RK4 step; returns the sources of the start-of-step state."""
        self._reorder()
        x0, z0, u0, w0, r0 = self.x, self.z, self.u, self.w, self.rho
        s = self._sources(x0, z0, u0, w0, r0)
        k1 = self._rates(x0, z0, u0, w0, r0, s)
        dt = self.time_step(u0, w0, k1[2], k1[3], k1[5])
        if t_stop is not None and self.t + dt > t_stop:
            dt = max(t_stop - self.t, 1e-300)
        D = self._diffusion(x0, z0, r0, s, dt)
        acc = [np.array(k1[i]) for i in range(4)] + [k1[4] + D]
        kp = k1
        for frac, weight in ((0.5, 2.0), (0.5, 2.0), (1.0, 1.0)):
            xs = x0 + frac * dt * kp[0]
            zs = z0 + frac * dt * kp[1]
            us = u0 + frac * dt * kp[2]
            ws = w0 + frac * dt * kp[3]
            rs = r0 + frac * dt * (kp[4] + D)
            kp = self._rates(xs, zs, us, ws, rs, self._sources(xs, zs, us, ws, rs))
            for i in range(4):
                acc[i] += weight * kp[i]
            acc[4] += weight * (kp[4] + D)
        self.x = x0 + dt / 6.0 * acc[0]
        self.z = z0 + dt / 6.0 * acc[1]
        self.u = u0 + dt / 6.0 * acc[2]
        self.w = w0 + dt / 6.0 * acc[3]
        self.rho = r0 + dt / 6.0 * acc[4]
        self.t += dt
        self.dt = dt
        self.dt_sum += dt
        self.step_count += 1
        self._check_state()
        return s

    def _check_state(self):
        """Stop with step, time and place on NaN or on a particle leaving the flume's box."""
        msg = None
        bad = ~(np.isfinite(self.x) & np.isfinite(self.z) & np.isfinite(self.u)
                & np.isfinite(self.w) & np.isfinite(self.rho))
        what = "non-finite state"
        if not bad.any():
            x0, x1, z0, z1 = self.box
            bad = (self.x < x0) | (self.x > x1) | (self.z < z0) | (self.z > z1)
            what = "particle escaped the flume"
        if not bad.any():
            bad = self.rho <= 0
            what = "non-positive density"
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            msg = (f"{what} at step {self.step_count}, t = {self.t:.6g} s: particle id "
                   f"{int(self.id[i])} at (x, z) = ({self.x[i]:.4g}, {self.z[i]:.4g}) m "
                   f"({int(bad.sum())} particles affected)")
        err = self.reducer.first_error(msg)
        if err is not None:
            raise SimulationError(err)

    # ------------------------------------------------------------------ measurements
    @property
    def p(self):
        """Fluid pressure from the linear state equation p = c0^2 (rho - rho0)."""
        return self.c0 ** 2 * (self.rho - self.rho0)

    def sample_gauges(self, s=None):
        """Pressure p at every gauge point from the sorted sources ``s`` (current state if None).

        The MLS moments of a gauge near a slab face need a halo; in one process they are exact.
        """
        if len(self.gauges.x) == 0:
            return np.zeros(0)
        if s is None:
            s = self._sources(self.x, self.z, self.u, self.w, self.rho)
        out = np.empty((1, len(self.gauges.x)))
        status = np.empty(len(self.gauges.x), dtype=np.int64)
        xmin, zmin, ncx, ncz = self.grid
        mls_interpolate(self.gauges.x, self.gauges.z, s["x"], s["z"], s["V"], s["kind"],
                        s["vals"][:1], xmin, zmin, self.cell, ncx, s["cell_start"], self.h, out,
                        status)
        return out[0]

    def diagnostics(self):
        """Global mass, momentum, energies and max speed."""
        r = self.reducer
        m = self.m
        return {
            "mass": r.sum(float(m.sum())),
            "px": r.sum(float((m * self.u).sum())),
            "pz": r.sum(float((m * self.w).sum())),
            "Lz": r.sum(float((m * (self.x * self.w - self.z * self.u)).sum())),
            "Ek": r.sum(float((0.5 * m * (self.u ** 2 + self.w ** 2)).sum())),
            "Ep": r.sum(float((m * self.g * self.z).sum())),
            "umax": r.max(float(np.sqrt(self.u ** 2 + self.w ** 2).max()) if len(m) else 0.0),
        }

    def particles_inside_solids(self):
        """Number of fluid particles inside any solid polygon."""
        return self.reducer.sum(int(geometry.inside_any(self.x, self.z, self.solids).sum())
                                if self.solids else 0)


def run_loop(sim, t_end, on_gauges=None, on_progress=None, progress_s=5.0, gauge_dt=0.0):
    """Advance ``sim`` to ``t_end``, sampling gauges every ``gauge_dt`` (0: every step).

    ``on_gauges(t, p)`` receives each sample; ``on_progress(info)`` a dict on the cadence.
    """
    t_wall0 = time.perf_counter()
    last = t_wall0
    next_gauge = sim.t
    nf_global = sim.reducer.sum(len(sim.x))
    steps0 = sim.step_count
    while sim.t < t_end * (1 - 1e-12):
        want = on_gauges is not None and sim.t >= next_gauge - 1e-12
        s = sim.step(t_stop=t_end)
        if want:
            # sample the start-of-step state, which the step already binned
            p_g = sim.sample_gauges(s)
            on_gauges(sim.t - sim.dt, p_g)
            next_gauge += gauge_dt if gauge_dt > 0 else 0.0
        now = time.perf_counter()
        if on_progress is not None and now - last >= progress_s:
            last = now
            elapsed = now - t_wall0
            rate = nf_global * (sim.step_count - steps0) / max(elapsed, 1e-12)
            frac = sim.t / t_end
            on_progress({"step": sim.step_count, "t": sim.t, "dt": sim.dt, "elapsed": elapsed,
                         "eta": elapsed * (1 - frac) / max(frac, 1e-12),
                         "particle_steps_per_s": rate})
    if on_gauges is not None:
        on_gauges(sim.t, sim.sample_gauges())
    return time.perf_counter() - t_wall0
