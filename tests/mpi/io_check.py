"""run.h5 and checkpoint.h5 round trip on synthetic rows, rank 1 owning none.

    mpiexec -n N python tests/mpi/io_check.py DIR DRIVER      (DRIVER: gather or mpio)

Every rank writes its rows (rank r owns 3 + 2r of them, except rank 1, which owns none:
the case that hangs a naive collective write); rank 0 reads both files back with serial
h5py and compares them with the gathered originals.  The result is voted, so all ranks
exit with the same status.
"""
import json
import sys
from pathlib import Path

import h5py
import numpy as np

from psph.io.hdf5 import SNAPSHOT_FIELDS, RunFile, read_checkpoint, write_checkpoint
from psph.parallel.reducer import world
from vote import collective_result


def rows_of(rank):
    n = 0 if rank == 1 else 3 + 2 * rank
    rng = np.random.default_rng(rank)
    ids = rank * 1000 + np.arange(n, dtype=np.int64)
    return {"position": rng.random((n, 2)), "velocity": rng.random((n, 2)), "rho": rng.random(n),
            "p": rng.random(n), "id": ids, "beta": rng.random(n),
            "rank": np.full(n, rank, dtype=np.int32), "mass": rng.random(n)}


def main():
    out, driver = Path(sys.argv[1]), sys.argv[2]
    comm = world()
    rank, size = comm.Get_rank(), comm.Get_size()
    mine = rows_of(rank)
    errors = []
    rf = RunFile(out / "run.h5", comm, driver, "gzip" if driver == "gather" else "none",
                 {"scene": json.dumps({"name": "io_check"})}, ["g:a", "g:b"])
    for k in range(2):
        rf.add_gauges(0.1 * k, [1.0 + k, 2.0], [3.0, 4.0 + k])
        rf.write_snapshot(k, 0.1 * k, {key: v * (k + 1) if key in ("rho", "p") else v
                                       for key, v in mine.items()})
    rf.close()
    parts = {"id": mine["id"], "x": mine["position"][:, 0], "z": mine["position"][:, 1],
             "u": mine["velocity"][:, 0], "w": mine["velocity"][:, 1], "rho": mine["rho"],
             "m": mine["mass"], "beta": mine["beta"]}
    state = {"t": 1.5, "step": 7, "scene_hash": "abc", "cuts": np.arange(size + 1.0)}
    write_checkpoint(out / "checkpoint.h5", comm, driver, state, parts)
    st, arrays = read_checkpoint(out / "checkpoint.h5", comm, "abc")
    everyone = [rows_of(r) for r in range(size)]
    want = {k: np.concatenate([e[k] for e in everyone]) for k in SNAPSHOT_FIELDS}
    a = int(sum(len(rows_of(r)["id"]) for r in range(rank)))
    if not np.array_equal(arrays["id"][a:a + len(mine["id"])], mine["id"]):
        errors.append("checkpoint rows of this rank are not where the counts say")
    if st["step"] != 7 or list(st["rank_counts"]) != [len(e["id"]) for e in everyone]:
        errors.append(f"checkpoint attributes wrong: {st}")
    if rank == 0:
        with h5py.File(out / "run.h5", "r") as f:
            if sorted(f["snapshots"]) != ["000000", "000001"]:
                errors.append(f"snapshots {sorted(f['snapshots'])}")
            for k in range(2):
                g = f[f"snapshots/{k:06d}"]
                for key in SNAPSHOT_FIELDS:
                    expect = want[key] * (k + 1) if key in ("rho", "p") else want[key]
                    if not np.array_equal(g[key][...], expect):
                        errors.append(f"snapshot {k} {key} differs from memory")
                    if g[key].dtype != expect.dtype:
                        errors.append(f"{key} dtype {g[key].dtype} != {expect.dtype}")
            if not np.array_equal(f["gauges/p"][...], [[1.0, 2.0], [2.0, 2.0]]):
                errors.append("gauge series differ")
        if not np.array_equal(arrays["x"], want["position"][:, 0]):
            errors.append("checkpoint x differs")
    return collective_result(comm, errors, f"io round trip OK ({driver}, {size} ranks)")


if __name__ == "__main__":
    sys.exit(main())
