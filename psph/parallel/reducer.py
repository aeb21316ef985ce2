"""Global reductions over the run's communicator.

One object serves serial and parallel runs alike: a serial run is a communicator of size 1.
Every reduction tolerates ranks that own nothing (they contribute the operation's identity).
"""
import numpy as np
from mpi4py import MPI


def world():
    """The communicator a run uses by default."""
    return MPI.COMM_WORLD


class Reducer:
    """Collective max/min/sum of scalars, and the any-rank-failed vote."""

    def __init__(self, comm):
        self.comm = comm
        self.rank = comm.Get_rank()
        self.size = comm.Get_size()

    def max(self, value):
        """Global maximum; ``-inf`` stands for an empty rank."""
        return self.comm.allreduce(float(value), op=MPI.MAX)

    def min(self, value):
        """Global minimum; ``+inf`` stands for an empty rank."""
        return self.comm.allreduce(float(value), op=MPI.MIN)

    def sum(self, value):
        """Global sum of a scalar or of a NumPy array (element-wise)."""
        if isinstance(value, np.ndarray):
            out = np.empty_like(value)
            self.comm.Allreduce(np.ascontiguousarray(value), out, op=MPI.SUM)
            return out
        return self.comm.allreduce(value, op=MPI.SUM)

    def max_flags(self, flags):
        """Element-wise logical OR of a few booleans over all ranks (one Allreduce)."""
        local = np.asarray(flags, dtype=np.int32)
        out = np.empty_like(local)
        self.comm.Allreduce(local, out, op=MPI.MAX)
        return [bool(v) for v in out]

    def first_error(self, message):
        """Collective: the lowest failing rank's message (or None when every rank is fine).

        Each rank passes its own error message or None; all ranks get the same answer, so they
        all stop together instead of leaving the others blocked in a later collective.
        """
        flags = self.comm.allgather(message)
        for rank, msg in enumerate(flags):
            if msg is not None:
                return f"rank {rank}: {msg}" if self.size > 1 else msg
        return None
