"""The fluid particles a rank owns: one set of field arrays for the step, the halo, migration,
re-cuts, checkpoints and output.

Every particle carries a global id (its lattice id from :func:`psph.geometry.fluid_particles`),
so any rank count builds the same particles; the rows a rank holds change order (cell sort)
and membership (migration) but never content.
"""
import numpy as np

#: per-particle fields that travel with a particle, in the order of the packed rows
FIELDS = ("x", "z", "u", "w", "rho", "m", "beta")

#: ids travel as two float64 rows of 37 and 26 bits, each exactly representable
_ID_LOW_BITS = 26


def split_id(ids):
    """int64 ids as two exactly representable float64 rows (for packed transfers)."""
    ids = np.asarray(ids, dtype=np.int64)
    return ((ids >> _ID_LOW_BITS).astype(np.float64),
            (ids & ((1 << _ID_LOW_BITS) - 1)).astype(np.float64))


def join_id(hi, lo):
    """Inverse of :func:`split_id`."""
    return (hi.astype(np.int64) << _ID_LOW_BITS) | lo.astype(np.int64)


class ParticleState:
    """``id`` and the :data:`FIELDS` of a rank's particles, as contiguous float64 arrays."""

    def __init__(self, id, **fields):
        self.id = np.ascontiguousarray(id, dtype=np.int64)
        for name in FIELDS:
            setattr(self, name, np.ascontiguousarray(fields[name], dtype=np.float64))
        self._pack = np.empty((len(FIELDS), 0))

    def __len__(self):
        return len(self.x)

    @classmethod
    def from_arrays(cls, arrays, rows=slice(None)):
        """The rows ``rows`` of a dict of arrays holding ``id`` and every field (a checkpoint)."""
        return cls(arrays["id"][rows], **{name: arrays[name][rows] for name in FIELDS})

    def arrays(self):
        """``{"id": ..., field: ...}``: the state as a dict (the arrays themselves, not copies)."""
        out = {"id": self.id}
        for name in FIELDS:
            out[name] = getattr(self, name)
        return out

    def packed(self, stage=()):
        """The fields as rows of a persistent buffer (for the halo exchange).

        ``stage``: arrays that replace the leading fields (x, z, u, w, rho of an RK stage).
        """
        n = len(self.x)
        if self._pack.shape[1] != n:
            self._pack = np.empty((len(FIELDS), n))
        for row, name in enumerate(FIELDS):
            self._pack[row] = stage[row] if row < len(stage) else getattr(self, name)
        return self._pack

    def columns(self):
        """The fields and the id (two rows) of every particle: what migration moves."""
        hi, lo = split_id(self.id)
        return np.vstack([self.packed(), hi[None], lo[None]])

    def set_columns(self, columns):
        """Replace the state by packed columns (:meth:`columns`' layout)."""
        nf = len(FIELDS)
        for row, name in enumerate(FIELDS):
            setattr(self, name, np.ascontiguousarray(columns[row]))
        self.id = join_id(columns[nf], columns[nf + 1])

    def take(self, index):
        """Keep the rows ``index`` (an order or a mask), in that order."""
        self.id = np.ascontiguousarray(self.id[index])
        for name in FIELDS:
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[index]))
