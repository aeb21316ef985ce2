"""Slab neighbours over mpi4py: halo exchange at every RK stage, migration, redistribution.

Rank r owns the particles with ``cuts[r] <= x < cuts[r + 1]`` and keeps, read-only, a copy of
its neighbours' particles within ``width`` of its faces (the *halo*).  Everything here works
on plain NumPy arrays; the physics never sees a rank.

One wide halo, one exchange per stage
-------------------------------------
A pair term of an owned particle reads fluid within 3h.  It also reads ghosts within 3h whose
MLS nodes lie up to 6h away (a mirror image) and gather fluid within 3h of the node, and for
AN/HY the renormalised gradient of every neighbour, which reads 3h further.  psph sends
fluid within ``width`` = 15h (+ a margin) of each face once per stage and lets every rank
recompute ghosts and gradients of its halo region itself.  The alternative, a 3h halo with a
second exchange of ghost values and gradients, halves the bytes but doubles the messages
and chains them (MLS -> exchange -> gradient -> exchange); at the message sizes of a slab
(hundreds of particles) latency dominates, so one message pair per face and stage wins
(docs/parallel.md has the measured cost model).

Before and after :meth:`SlabNeighbours.exchange` on rank 1 of 3 (``|`` are slab faces, ``o``
owned, ``h`` halo copies, W the halo width)::

    rank 0          rank 1          rank 2               rank 0      rank 1       rank 2
    o o o o o |  o o o o o o  | o o o o o      ->     ...o o | h h o o o o o o h h | o o...
                                                              <W>              <W>
"""
import numpy as np
from mpi4py import MPI

from .decomposition import slab_bounds

#: Halo fields exchanged at every stage, one row each of the packed (nfield, n) array.
HALO_FIELDS = ("x", "z", "u", "w", "rho", "m", "beta")


class _Buffer:
    """A grow-only float64 buffer handed out as contiguous (rows, n) views."""

    def __init__(self):
        self.data = np.empty(0)

    def view(self, rows, n):
        need = rows * n
        if self.data.size < need:
            self.data = np.empty(max(need, int(1.5 * self.data.size)))
        return self.data[:need].reshape(rows, n)


class SlabNeighbours:
    """The Cartesian communicator of the slabs and what moves between adjacent ones.

    Parameters
    ----------
    comm : mpi4py communicator
        The run's communicator (size 1 is a serial run: no neighbours, nothing is sent).
    cuts : float64[size + 1]
        Slab faces (:mod:`psph.parallel.decomposition`).
    width : float
        Halo width (m).
    """

    def __init__(self, comm, cuts, width):
        size = comm.Get_size()
        self.cart = comm.Create_cart([size], periods=[False], reorder=False)
        self.rank = self.cart.Get_rank()
        self.size = size
        self.left, self.right = self.cart.Shift(0, 1)
        self.width = float(width)
        self.set_cuts(cuts)
        self._send = [_Buffer(), _Buffer()]
        self._recv = [_Buffer(), _Buffer()]
        self._halo = _Buffer()
        self.bytes_sent = 0
        self.messages = 0
        self.comm_s = 0.0
        self.send_left = np.zeros(0, dtype=np.int64)
        self.send_right = np.zeros(0, dtype=np.int64)
        self.n_from = [0, 0]

    def set_cuts(self, cuts):
        self.cuts = np.asarray(cuts, dtype=np.float64)
        self.lo, self.hi = slab_bounds(self.cuts, self.rank)

    # ------------------------------------------------------------------ halo
    def plan(self, x):
        """Choose, once per step, which owned particles go to each neighbour's halo.

        Particles move far less than the halo margin within one step, so the lists (and the
        receive counts exchanged here) hold for all four stages.
        """
        self.send_left = (np.flatnonzero(x < self.lo + self.width)
                          if self.left != MPI.PROC_NULL else np.zeros(0, dtype=np.int64))
        self.send_right = (np.flatnonzero(x >= self.hi - self.width)
                           if self.right != MPI.PROC_NULL else np.zeros(0, dtype=np.int64))
        self.n_from = self._swap_counts(len(self.send_left), len(self.send_right), 11)
        self.messages += 2 * ((self.left != MPI.PROC_NULL) + (self.right != MPI.PROC_NULL))
        return self.n_from[0] + self.n_from[1]

    def _swap_counts(self, to_left, to_right, tag):
        """Tell each neighbour how many rows it will get; returns [from_left, from_right]."""
        counts = np.array([to_left, to_right], dtype=np.int64)
        from_right = np.zeros(1, dtype=np.int64)
        from_left = np.zeros(1, dtype=np.int64)
        t0 = MPI.Wtime()
        self.cart.Sendrecv(counts[0:1], dest=self.left, sendtag=tag, recvbuf=from_right,
                           source=self.right, recvtag=tag)
        self.cart.Sendrecv(counts[1:2], dest=self.right, sendtag=tag + 1, recvbuf=from_left,
                           source=self.left, recvtag=tag + 1)
        self.comm_s += MPI.Wtime() - t0
        return [int(from_left[0]), int(from_right[0])]

    def exchange(self, fields):
        """Send the planned columns of ``fields`` (float64[nfield, n_owned]); return the halo.

        Returns float64[nfield, n_halo]: the left neighbour's particles, then the right's
        (a view into a persistent buffer, valid until the next call).
        """
        nfield = fields.shape[0]
        nl, nr = len(self.send_left), len(self.send_right)
        out_l = self._send[0].view(nfield, nl)
        out_r = self._send[1].view(nfield, nr)
        np.take(fields, self.send_left, axis=1, out=out_l)
        np.take(fields, self.send_right, axis=1, out=out_r)
        fl, fr = self.n_from
        halo = self._halo.view(nfield, fl + fr)
        in_l = self._recv[0].view(nfield, fl)
        in_r = self._recv[1].view(nfield, fr)
        t0 = MPI.Wtime()
        self.cart.Sendrecv(out_l, dest=self.left, sendtag=21, recvbuf=in_r, source=self.right,
                           recvtag=21)
        self.cart.Sendrecv(out_r, dest=self.right, sendtag=22, recvbuf=in_l, source=self.left,
                           recvtag=22)
        self.comm_s += MPI.Wtime() - t0
        self.bytes_sent += 8 * nfield * (nl + nr)
        self.messages += (self.left != MPI.PROC_NULL) + (self.right != MPI.PROC_NULL)
        halo[:, :fl] = in_l
        halo[:, fl:] = in_r
        return halo

    # ------------------------------------------------------------------ migration
    def migrate(self, x, columns):
        """Hand particles that left the slab to the neighbour that now owns them.

        Parameters
        ----------
        x : float64[n]
            Positions after the step.
        columns : float64[nfield, n]
            Every per-particle field, packed (integers bit-cast to float64 by the caller).

        Returns
        -------
        (keep, arrived) : bool[n], float64[nfield, n_in]
            Which particles stay, and the packed particles that arrived.

        Before and after on rank 1 (``a`` crossed the left face, ``b`` the right one)::

            rank 0 |  a o o o b  | rank 2     ->     rank 0 a | o o o | b rank 2

        A particle that jumped past a whole slab is reported by the caller's escape check;
        here it would be handed to the adjacent rank, which sends it on at the next step.
        """
        go_left = (x < self.lo) if self.left != MPI.PROC_NULL else np.zeros(len(x), bool)
        go_right = (x >= self.hi) if self.right != MPI.PROC_NULL else np.zeros(len(x), bool)
        keep = ~(go_left | go_right)
        nfield = columns.shape[0]
        out_l = np.ascontiguousarray(columns[:, go_left])
        out_r = np.ascontiguousarray(columns[:, go_right])
        n_l, n_r = self._swap_counts(out_l.shape[1], out_r.shape[1], 31)
        in_r = np.empty((nfield, n_r))
        in_l = np.empty((nfield, n_l))
        t0 = MPI.Wtime()
        self.cart.Sendrecv(out_l, dest=self.left, sendtag=33, recvbuf=in_r, source=self.right,
                           recvtag=33)
        self.cart.Sendrecv(out_r, dest=self.right, sendtag=34, recvbuf=in_l, source=self.left,
                           recvtag=34)
        self.comm_s += MPI.Wtime() - t0
        return keep, np.concatenate([in_l, in_r], axis=1)

    def redistribute(self, x, columns, cuts):
        """Send every particle to its owner under new faces ``cuts`` (any distance away).

        Used when the slabs are re-cut for load balance; rare, so a pickled all-to-all.
        Returns the packed particles this rank owns afterwards.
        """
        from .decomposition import owner_of
        dest = owner_of(x, np.asarray(cuts))
        parts = [np.ascontiguousarray(columns[:, dest == r]) for r in range(self.size)]
        t0 = MPI.Wtime()
        got = self.cart.alltoall(parts)
        self.comm_s += MPI.Wtime() - t0
        self.set_cuts(cuts)
        return np.concatenate(got, axis=1)
