"""Output cost: one run.h5 snapshot and one checkpoint of 1e6 particles (issue 5).

    .venv/bin/python launch/bench_output.py [--particles 1000000]
    .venv/bin/mpiexec -n 2 .venv/bin/python launch/bench_output.py     (mpio and gather)

Synthetic rows (the layout of a real snapshot), split evenly over the ranks; medians of 3
writes per driver into a temporary directory.  The share of run time spent in output at the
default cadence is in each run's summary.json (``output_share``).
"""
import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from psph.io.hdf5 import CHECKPOINT_FIELDS, RunFile, has_mpio, write_checkpoint
from psph.parallel.reducer import world


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    comm = world()
    rank, size = comm.Get_rank(), comm.Get_size()
    n = args.particles // size + (1 if rank < args.particles % size else 0)
    rng = np.random.default_rng(rank)
    rows = {"position": rng.random((n, 2)), "velocity": rng.random((n, 2)), "rho": rng.random(n),
            "p": rng.random(n), "id": np.arange(n, dtype=np.int64), "beta": rng.random(n),
            "rank": np.full(n, rank, dtype=np.int32), "mass": rng.random(n)}
    parts = {k: rng.random(n) for k in CHECKPOINT_FIELDS}
    parts["id"] = np.arange(n, dtype=np.int64)
    drivers = ["gather"] + (["mpio"] if has_mpio() and size > 1 else [])
    tmp = Path(comm.bcast(tempfile.mkdtemp() if rank == 0 else None))
    for driver in drivers:
        snap, ck = [], []
        for rep in range(args.repeats):
            comm.Barrier()
            rf = RunFile(tmp / f"{driver}{rep}.h5", comm, driver, "none", {}, [])
            t0 = time.perf_counter()
            rf.write_snapshot(0, 0.0, rows)
            rf.close()
            comm.Barrier()
            snap.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            write_checkpoint(tmp / f"ck_{driver}{rep}.h5", comm, driver,
                             {"t": 0.0, "step": 0, "scene_hash": "x", "cuts": np.zeros(size + 1)},
                             parts)
            ck.append(time.perf_counter() - t0)
        if rank == 0:
            mb = (tmp / f"{driver}0.h5").stat().st_size / 1e6
            s, c = statistics.median(snap), statistics.median(ck)
            print(f"{driver:6s} {size} rank(s): snapshot of {args.particles:.0e} particles "
                  f"({mb:.0f} MB) {s:.3f} s = {mb / s:.0f} MB/s; checkpoint {c:.3f} s")


if __name__ == "__main__":
    main()
