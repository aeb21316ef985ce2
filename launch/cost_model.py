"""Measured cost model of the slab decomposition and its prediction for big flumes (issue 3).

Measures on this machine (run with two ranks):
    .venv/bin/mpiexec -n 2 .venv/bin/python launch/cost_model.py measure
  a ping-pong of 8 B - 4 MB messages (latency alpha and bandwidth beta of MPI here);
then, with the compute figures of launch/scaling.py (docs/scaling.json), predicts:
    .venv/bin/python launch/cost_model.py predict [--particles 1e7] [--flume-length 30]
the step time, halo bytes, messages and parallel efficiency for 8 to 256 ranks.  Writes
docs/cost_model.json; docs/parallel.md quotes the table.

Model (per RK4 step, per rank, blocking exchanges, no overlap):
  T = t_c N/P (1 + phi 2 w R / (N/P))                      compute, halo overhead phi
    + 4 stages x 2 faces x (alpha + B/beta) + 2 x 2 (alpha + b/beta)   halo + migration
    + 4 collectives x ceil(log2 P) x alpha                  dt, error vote, flags
  B = w R x 7 fields x 8 bytes (halo of one face), w = 16 h / dx = 21.3 columns,
  R = rows (d/dx), t_c = compute per particle-step on one core (measured).
"""
import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def measure():
    import numpy as np
    from mpi4py import MPI
    comm = MPI.COMM_WORLD
    rank = comm.Get_rank()
    other = 1 - rank
    def pingpong(buf, reps):
        for _ in range(reps):
            if rank == 0:
                comm.Send(buf, dest=other)
                comm.Recv(buf, source=other)
            else:
                comm.Recv(buf, source=other)
                comm.Send(buf, dest=other)

    rows = []
    pingpong(np.zeros(1), 100)  # the first messages set up the shared-memory channel
    for size in [8, 64, 512, 4096, 32768, 262144, 1048576, 4194304]:
        reps = 200 if size <= 32768 else 30
        comm.Barrier()
        t0 = MPI.Wtime()
        pingpong(np.zeros(size // 8), reps)
        dt = (MPI.Wtime() - t0) / (2 * reps)
        rows.append({"bytes": size, "one_way_s": dt})
    if rank == 0:
        alpha = sorted(r["one_way_s"] for r in rows[:3])[1]
        big = rows[-1]
        beta = big["bytes"] / (big["one_way_s"] - alpha)
        out = {"pingpong": rows, "alpha_s": alpha, "beta_Bps": beta}
        (DOCS / "pingpong.json").write_text(json.dumps(out, indent=1))
        for r in rows:
            print(f"{r['bytes']:>9d} B  {1e6 * r['one_way_s']:9.2f} us")
        print(f"alpha = {1e6 * alpha:.2f} us, beta = {beta / 1e9:.2f} GB/s")


def predict(args):
    sc = json.loads((DOCS / "scaling.json").read_text())
    t_c = sc["median_s"]["1 rank"] / (sc["particles"] * sc["steps"])
    here = json.loads((DOCS / "pingpong.json").read_text())
    N = args.particles
    d = 0.54
    dx = math.sqrt(args.flume_length * d / N)
    R = d / dx
    w = 16 * 4 / 3  # halo width 16 h in columns
    B = w * R * 7 * 8
    b = 0.01 * R * 10 * 8  # migration: ~1 % of a column crosses each face per step
    nets = {"this VM (shared memory, measured)": (here["alpha_s"], here["beta_Bps"]),
            "cluster (assumed: alpha 2 us, beta 10 GB/s)": (2e-6, 10e9)}
    table = []
    for P in [1, 8, 16, 32, 64, 128, 256]:
        per = N / P
        cols = per / R
        row = {"ranks": P, "particles_per_rank": per, "slab_columns": cols,
               "halo_fraction": (2 * w * R / per) if P > 1 else 0.0,
               "halo_bytes_per_face_stage": B if P > 1 else 0.0,
               "messages_per_step": (4 * 2 + 2 * 2 + 2 * 2) if P > 1 else 0}
        comp = t_c * per * (1 + args.phi * row["halo_fraction"])
        row["compute_s"] = comp
        for name, (alpha, beta) in nets.items():
            if P == 1:
                comm = 0.0
            else:
                comm = (4 * 2 * (alpha + B / beta) + 2 * 2 * (alpha + b / beta) + 2 * 2 * alpha
                        + 4 * math.ceil(math.log2(P)) * alpha)
            row[f"comm_s [{name}]"] = comm
            row[f"efficiency [{name}]"] = (t_c * N) / (P * (comp + comm))
        row["slab_ok"] = cols >= w
        table.append(row)
    out = {"t_c_s": t_c, "N": N, "dx": dx, "rows_R": R, "halo_columns": w, "phi": args.phi,
           "table": table, "networks": {k: list(v) for k, v in nets.items()}}
    (DOCS / "cost_model.json").write_text(json.dumps(out, indent=1))
    print(f"t_c = {1e6 * t_c:.2f} us per particle-step (1 core); N = {N:.0e}, flume "
          f"{args.flume_length} m x {d} m, dx = {1e3 * dx:.2f} mm, R = {R:.0f} rows; halo "
          f"{w:.1f} columns = {B / 1e3:.0f} kB per face and stage")
    keys = list(nets)
    print(f"{'P':>4} {'per rank':>9} {'cols':>6} {'halo %':>7} {'compute s':>10} "
          f"{'comm VM s':>10} {'eff VM':>7} {'comm cl s':>10} {'eff cl':>7}")
    for r in table:
        print(f"{r['ranks']:4d} {r['particles_per_rank']:9.0f} {r['slab_columns']:6.0f} "
              f"{100 * r['halo_fraction']:7.1f} {r['compute_s']:10.4f} "
              f"{r[f'comm_s [{keys[0]}]']:10.5f} {r[f'efficiency [{keys[0]}]']:7.3f} "
              f"{r[f'comm_s [{keys[1]}]']:10.5f} {r[f'efficiency [{keys[1]}]']:7.3f}"
              + ("" if r["slab_ok"] else "  (slab narrower than the halo: refused)"))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=["measure", "predict"])
    ap.add_argument("--particles", type=float, default=1e7)
    ap.add_argument("--flume-length", type=float, default=30.0)
    ap.add_argument("--phi", type=float, default=0.2,
                    help="cost of a halo particle relative to an owned one (binning, MLS)")
    args = ap.parse_args()
    return measure() if args.mode == "measure" else predict(args)


if __name__ == "__main__":
    sys.exit(main())
