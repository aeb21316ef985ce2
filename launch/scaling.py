"""Strong scaling 1 -> 2 ranks against what two busy cores of this machine allow (issue 3).

A hydrostatic flume (8 m x 0.5 m, ~100k fluid particles, MO) is advanced a fixed number of
RK4 steps in each configuration; every figure is the median of ``--repeats`` runs made in
this one invocation, so they share the machine's state:

* ``1 rank``:          one process, one numba thread (t1);
* ``2 copies``:        two independent 1-rank processes at once (the hardware figure:
                       S_hw = 2 t1 / mean(t_copy), what two busy cores give over one);
* ``2 ranks``:         ``mpiexec -n 2``, one thread each (S = t1 / t2, with the share of
                       wall time each rank spends in halo/migration communication);
* ``1 rank x 2 thr``:  one process with two numba threads, for comparison.

    .venv/bin/python launch/scaling.py [--particles 100000] [--steps 20] [--repeats 3]

The verdict line compares S with 0.9 S_hw (issue 3's threshold).  Writes JSON with --json.
"""
import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

BIN = Path(sys.executable).parent


def flume_scene(n_fluid):
    from psph.scene import resolve
    L, d = 8.0, 0.5
    dx = math.sqrt(L * d / n_fluid)
    wall = 4 * dx
    return resolve({
        "scene": {"name": f"scaling_{n_fluid}"},
        "time": {"t_end": 1.0},
        "numerics": {"dx": dx, "diffusion": "MO"},
        "water": {"depth": d},
        "parallel": {"rebalance_every": 0},
        "fluid": [{"type": "rectangle", "x": [0.0, L], "z": [0.0, d]}],
        "solid": [
            {"type": "rectangle", "x": [-wall, L + wall], "z": [-wall, 0.0]},
            {"type": "rectangle", "x": [-wall, 0.0], "z": [-wall, 1.5 * d]},
            {"type": "rectangle", "x": [L, L + wall], "z": [-wall, 1.5 * d]},
        ],
    })


def worker(args):
    """Advance the flume and print one JSON line of timings (rank 0)."""
    import numba

    from psph.parallel.reducer import world
    from psph.simulation import Simulation
    numba.set_num_threads(args.threads)
    comm = world()
    sim = Simulation(flume_scene(args.particles), comm=comm)
    for _ in range(2):
        sim.step()  # compile, warm the caches
    comm.Barrier()
    c0 = sim.slabs.comm_s
    t0 = time.perf_counter()
    for _ in range(args.steps):
        sim.step()
    comm.Barrier()
    wall = time.perf_counter() - t0
    comm_s = sim.slabs.comm_s - c0
    shares = comm.gather(comm_s / wall)
    n = sim.reducer.sum(len(sim.x))
    bytes_step = sim.reducer.sum(sim.slabs.bytes_sent) / sim.step_count
    if comm.Get_rank() == 0:
        print(json.dumps({"wall_s": wall, "particles": n, "steps": args.steps,
                          "comm_share": shares, "halo_bytes_per_step": bytes_step,
                          "ranks": comm.Get_size(), "threads": args.threads}), flush=True)


def _launch(ranks, threads, args):
    env = dict(os.environ, NUMBA_NUM_THREADS=str(max(threads, 1)))
    cmd = [str(BIN / "mpiexec"), "-n", str(ranks), sys.executable, __file__, "worker",
           "--particles", str(args.particles), "--steps", str(args.steps),
           "--threads", str(threads)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)


def _result(proc):
    out, err = proc.communicate(timeout=1800)
    if proc.returncode != 0:
        raise SystemExit(f"worker failed: {err[-2000:]}")
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", nargs="?", default="report", choices=["report", "worker"])
    ap.add_argument("--particles", type=int, default=100000)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json")
    args = ap.parse_args()
    if args.mode == "worker":
        return worker(args)
    runs = {"1 rank": [], "2 copies": [], "2 ranks": [], "1 rank x 2 thr": []}
    shares = []
    info = None
    for _ in range(args.repeats):
        r = _result(_launch(1, 1, args))
        info = r
        runs["1 rank"].append(r["wall_s"])
        pair = [_launch(1, 1, args), _launch(1, 1, args)]
        runs["2 copies"].append(statistics.mean(_result(p)["wall_s"] for p in pair))
        r2 = _result(_launch(2, 1, args))
        runs["2 ranks"].append(r2["wall_s"])
        shares.append(max(r2["comm_share"]))
        halo_bytes = r2["halo_bytes_per_step"]
        runs["1 rank x 2 thr"].append(_result(_launch(1, 2, args))["wall_s"])
    med = {k: statistics.median(v) for k, v in runs.items()}
    s_hw = 2 * med["1 rank"] / med["2 copies"]
    s = med["1 rank"] / med["2 ranks"]
    s_thr = med["1 rank"] / med["1 rank x 2 thr"]
    n, steps = info["particles"], info["steps"]
    print(f"psph scaling: {n} fluid particles, {steps} RK4 steps, median of {args.repeats}, "
          f"{os.cpu_count()} cores")
    for k, v in med.items():
        print(f"  {k:16s} {v:8.2f} s   {n * steps / v:10.3e} particle-steps/s"
              + ("  (per copy)" if k == "2 copies" else ""))
    print(f"  hardware figure S_hw = 2 t1 / t_copy = {s_hw:.3f}")
    print(f"  2-rank speed-up S = t1 / t2 = {s:.3f}  ({100 * s / s_hw:.1f} % of S_hw)")
    print(f"  2-thread speed-up = {s_thr:.3f}")
    print(f"  communication share of wall time (max over ranks, median) = "
          f"{100 * statistics.median(shares):.2f} %; halo {halo_bytes / 1e6:.3f} MB per step")
    print(f"  verdict: S {'>=' if s >= 0.9 * s_hw else '<'} 0.9 S_hw = {0.9 * s_hw:.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps({"median_s": med, "S_hw": s_hw, "S": s,
                                               "S_threads": s_thr, "comm_share": shares,
                                               "runs": runs, "particles": n, "steps": steps},
                                              indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
