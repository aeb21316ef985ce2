"""Where one RHS evaluation spends its time (40k-particle tank): binning/sorting, ghost MLS and
fill, the pair loop.  ``.venv/bin/python launch/profile_rhs.py``"""
import numpy as np

from psph.bench import _median_time, tank_scene
from psph.kernels.mls import mls_interpolate
from psph.simulation import Simulation


def median(fn):
    return _median_time(fn, 7)


sim = Simulation(tank_scene(40000))
sim.step()
st = (sim.x, sim.z, sim.u, sim.w, sim.rho)
s = sim._sources(*st)
gh = sim.ghosts
xmin, zmin, ncx, ncz = sim.grid
out = np.empty((3, len(gh["x"])))
status = np.empty(len(gh["x"]), dtype=np.int64)
t_src = median(lambda: sim._sources(*st))
t_mls = median(lambda: mls_interpolate(gh["node_x"], gh["node_z"], gh["node_x"], gh["node_z"], s["x"],
                                       s["z"], s["V"], s["kind"], s["vx"], s["vz"], s["group"], s["vals"],
                                       xmin, zmin, sim.cell, ncx, s["cell_start"], s["walls"], sim.h, out,
                                       status))
t_rates = median(lambda: sim._rates(*st, s))
tot = t_src + t_rates
print(f"RHS {1e3 * tot:.2f} ms: sources (bin, sort, ghost MLS + fill) {1e3 * t_src:.2f} ms "
      f"({100 * t_src / tot:.0f} %, of which ghost MLS {1e3 * t_mls:.2f} ms), "
      f"pair loop {1e3 * t_rates:.2f} ms ({100 * t_rates / tot:.0f} %)")
