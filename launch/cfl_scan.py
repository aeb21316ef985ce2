"""Stable CFL range of RK4 with frozen diffusion, by experiment (docs/model.md, Time integration).

Runs the standing-wave scene at d/dx = 20 for one period at each CFL number and reports
whether it completed, the max speed at the end and the period-mean wall pressure error:

    .venv/bin/python launch/cfl_scan.py
"""
import math

import numpy as np

from psph import scene as S
from psph.simulation import Simulation, SimulationError, run_loop


def main():
    for cfl in (0.5, 1.0, 1.5, 1.8, 1.95):
        for form in ("MO", "AN"):
            _, sc = S.load("standing_wave", [f"numerics.cfl={cfl}", "numerics.dx=0.025",
                                             f"numerics.diffusion={form}", "time.t_end=2.4"])
            sim = Simulation(sc)
            try:
                run_loop(sim, sc["time"]["t_end"])
                d = sim.diagnostics()
                ok = d["umax"] < 0.2 * math.sqrt(9.81 * 0.5)
                print(f"CFL {cfl:4.2f} {form}: completed, max|u| = {d['umax']:.4f} m/s "
                      f"({'stable' if ok else 'UNSTABLE'}), rho range "
                      f"[{sim.rho.min():.2f}, {sim.rho.max():.2f}]", flush=True)
            except SimulationError as exc:
                print(f"CFL {cfl:4.2f} {form}: failed: {exc}", flush=True)
            del sim
    np.seterr(all="warn")


if __name__ == "__main__":
    main()
