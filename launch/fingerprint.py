"""Fingerprint of the shipped scenes for refactoring: particles and gauges after a few steps.

    python launch/fingerprint.py write OUT.npz      # on the tree before a change
    python launch/fingerprint.py write NEW.npz      # after it
    python launch/fingerprint.py compare OUT.npz NEW.npz

Run ``write`` under ``mpiexec -n 2`` too: the cases re-cut the slabs every 7 steps and so
exercise migration, re-cuts and the halo.  A change meant to preserve behaviour (a
refactoring) must give bitwise the same arrays; ``compare`` names every array that differs.
"""
import sys

import numpy as np

from psph import scene as scenes
from psph.parallel.reducer import world
from psph.simulation import Simulation

#: (scene, overrides, steps): every wall kind (thin plates with slots, the piston, a dam break
#: against a wall, a standing wave), every density-diffusion family
CASES = [
    ("hydrostatic", ["numerics.dx=0.05"], 120),
    ("standing_wave", ["numerics.dx=0.05"], 120),
    ("dam_break", ["numerics.dx=0.02"], 120),
    ("vertical_breakwater_small", ["numerics.dx=0.04", "numerics.diffusion=HY"], 120),
    ("perforated_1_small", ["numerics.diffusion=HY"], 60),
    ("wave_flume", ["numerics.dx=0.04", "numerics.diffusion=AN"], 90),
]


def write(out):
    comm = world()
    record = {}
    for name, sets, steps in CASES:
        sim = Simulation(scenes.load(name, sets + ["parallel.rebalance_every=7"])[1], comm=comm)
        samples = [sim.sample_gauges(sim.step()) for _ in range(steps)]
        samples.append(sim.sample_gauges())
        parts = sim.gather_particles()
        if comm.Get_rank() == 0:
            record[f"{name}:gauges"] = np.array(samples)
            record.update({f"{name}:{k}": v for k, v in parts.items() if k != "rank"})
            record[f"{name}:clock"] = np.array([sim.t, sim.wall_returns, sim.pair_count])
            print(f"{name}: {len(parts['x'])} particles, t = {sim.t:.6g} s", flush=True)
    if comm.Get_rank() == 0:
        np.savez(out, **record)


def compare(a_path, b_path):
    a, b = np.load(a_path), np.load(b_path)
    if set(a.files) != set(b.files):
        print(f"different arrays: {sorted(set(a.files) ^ set(b.files))}")
        return 1
    differ = [k for k in a.files if not np.array_equal(a[k], b[k])]
    print("bitwise identical" if not differ else f"differ: {differ}")
    return 1 if differ else 0


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "write":
        write(sys.argv[2])
    elif len(sys.argv) == 4 and sys.argv[1] == "compare":
        sys.exit(compare(sys.argv[2], sys.argv[3]))
    else:
        sys.exit(__doc__)
