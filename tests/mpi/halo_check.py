"""Halo exchange and migration on synthetic slabs (run by tests/test_mpi.py under mpiexec).

Rank r of n owns the unit slab [r, r + 1) with five particles at r + 0.05, 0.25, 0.5, 0.75,
0.95 (id = 10 x position in tenths-of-units); the halo width is 0.3.

Halo, before and after (rank 1 of 3; ``o`` owned, ``h`` halo copies)::

    0 |  o   o   o   o   o  | 2         ->     h  h | o o o o o | h  h
    r=1   .05 .25 .5  .75 .95                  .75 .95           .05 .25 (of ranks 0 and 2)

Migration, before and after every particle moves by +0.3 (rank 1)::

    0 |  o  o  o  o [o]| 2 ...        ->     [o o] from rank 0 | o o o | [o o] to rank 2

Assertions are collective: every rank reports, rank 0 prints every failure, and all ranks
exit with the same status, so one failing rank cannot leave the others waiting.
"""
import sys

import numpy as np

from psph.parallel.decomposition import uniform_cuts
from psph.parallel.halo import SlabNeighbours
from psph.parallel.reducer import world
from vote import collective_result


def main():
    comm = world()
    rank, size = comm.Get_rank(), comm.Get_size()
    cuts = uniform_cuts(0.0, float(size), size)
    nb = SlabNeighbours(comm, cuts, 0.3)
    x = rank + np.array([0.05, 0.25, 0.5, 0.75, 0.95])
    ids = np.round(100 * x).astype(np.int64)
    fields = np.vstack([x, ids.astype(np.float64)])
    errors = []

    nb.plan(x)
    halo = nb.exchange(fields).copy()  # the returned view lives until the next exchange
    want = []
    if rank > 0:
        want += [rank - 0.25, rank - 0.05]
    if rank < size - 1:
        want += [rank + 1.05, rank + 1.25]
    if not np.allclose(np.sort(halo[0]), np.sort(want)):
        errors.append(f"halo x {np.sort(halo[0]).tolist()} != {want}")
    if not np.array_equal(halo[1], np.round(100 * halo[0])):
        errors.append("halo ids do not travel with their particles")
    # a second exchange reuses the plan and the persistent buffers
    halo2 = nb.exchange(fields * 2.0)
    if not np.allclose(halo2[0], 2.0 * halo[0]):
        errors.append("second exchange with the same plan differs")

    moved = x + 0.3
    keep, arrived = nb.migrate(moved, np.vstack([moved, ids.astype(np.float64)]))
    mine = np.concatenate([moved[keep], arrived[0]])
    lo, hi = nb.lo, nb.hi
    last = rank == size - 1
    if not np.all((mine >= lo) & ((mine < hi) | last)):
        errors.append(f"after migration rank {rank} holds {mine.tolist()} outside [{lo}, {hi})")
    all_ids = comm.allgather(np.concatenate([ids[keep], arrived[1].astype(np.int64)]))
    total = np.sort(np.concatenate(all_ids))
    expect = np.sort(np.round(100 * (np.arange(size)[:, None] + np.array(
        [0.05, 0.25, 0.5, 0.75, 0.95])[None])).astype(np.int64).ravel())
    if not np.array_equal(total, expect):
        errors.append("migration lost or duplicated particles")

    return collective_result(comm, errors, f"halo and migration OK on {size} ranks")


if __name__ == "__main__":
    sys.exit(main())
