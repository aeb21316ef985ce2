"""Particle snapshots (``run.h5`` + ``run.xdmf``) and checkpoints, written by every rank.

Two drivers give the same file layout (docs/output.md):

* ``mpio``: h5py built against MPI-enabled HDF5; every rank writes its own rows of each
  dataset, at offsets from an exclusive scan of the per-rank counts.
* ``gather``: serial h5py; rank 0 gathers the rows (in rank order, so the offsets are the
  same) and writes them.

``auto`` picks ``mpio`` when h5py has MPI support and the run has more than one rank, and
``gather`` otherwise (a one-rank run gains nothing from MPI-IO).  The choice is a matter of
I/O only: the layout, and therefore every reader, is the same.
"""
import hashlib
import json
import os
import sys
from pathlib import Path

import h5py
import numpy as np

from .output import OutputError, describe_os_error, write_text_atomic

#: Version of the run.h5 / checkpoint.h5 layout (an attribute of both files).
LAYOUT_VERSION = 1

#: Set once an HDF5 write of this process has failed (a full disk).  The HDF5 library then
#: holds unwritable cached metadata that it would flush again, and crash on, at interpreter
#: exit; :func:`psph.cli.main` ends such a process without that clean-up (docs/reliability.md).
FAILED_WRITE = {"failed": False}
#: files whose writes failed: kept open, never closed (closing one again crashes HDF5 1.10
#: in H5F__close_cb); the process ends without HDF5's clean-up (:data:`FAILED_WRITE`)
_ABANDONED = []


def _abandon(f):
    if f is not None:
        _ABANDONED.append(f)


def _quiet_unraisable(hook_args, default=sys.unraisablehook):
    """A failed write makes h5py's object finalisers raise the same error again (printed as
    tracebacks); those are dropped, anything else goes to the default hook."""
    exc = hook_args.exc_value
    if isinstance(exc, RuntimeError) and "file write failed" in str(exc):
        FAILED_WRITE["failed"] = True
        return
    default(hook_args)


def _quiet_excepthook(kind, value, tb, default=sys.excepthook):
    """The same finalisers print a full traceback through sys.excepthook first: dropped."""
    if isinstance(value, RuntimeError) and "file write failed" in str(value):
        FAILED_WRITE["failed"] = True
        return
    default(kind, value, tb)


sys.unraisablehook = _quiet_unraisable
sys.excepthook = _quiet_excepthook


def has_mpio():
    """True when this h5py was built against MPI-enabled HDF5."""
    return bool(h5py.get_config().mpi)


def choose_driver(requested, comm):
    """``mpio`` or ``gather`` for ``output.hdf5_driver`` (``auto``, ``mpio``, ``gather``)."""
    if requested == "mpio" and not has_mpio():
        raise RuntimeError("output.hdf5_driver = 'mpio': this h5py has no MPI support "
                           "(docs/output.md says how to build it); use 'auto' or 'gather'")
    if requested == "auto":
        return "mpio" if has_mpio() and comm.Get_size() > 1 else "gather"
    return requested


def _layout(comm, n_local):
    """Global row count and this rank's offset (exclusive scan of the counts)."""
    counts = comm.allgather(int(n_local))
    offset = int(sum(counts[:comm.Get_rank()]))
    return int(sum(counts)), offset, counts


class _Rows:
    """Write each rank's rows of 1-D or (n, k) datasets with either driver."""

    def __init__(self, comm, driver, compression):
        self.comm = comm
        self.driver = driver
        self.compression = None if compression == "none" else compression
        #: gather: the first failed write of rank 0 (a full disk), kept so that rank 0 goes
        #: on joining the gathers of the other ranks; :meth:`vote` then stops them all.
        #: mpio: a failed collective write raises at once (the run aborts every rank).
        self.error = None
        self.path = None

    def op(self, fn, *args, **kw):
        """Run one file operation of this rank; under gather an OSError is kept in
        :attr:`error` and later operations are skipped (returns None)."""
        if self.driver == "mpio":
            return fn(*args, **kw)
        if self.error is not None:
            return None
        try:
            return fn(*args, **kw)
        except (OSError, RuntimeError) as exc:  # h5py raises both for a failed write
            self.error = describe_os_error(self.path, exc)
            FAILED_WRITE["failed"] = True
            return None

    def vote(self):
        """Collective: raise :class:`OutputError` on every rank if rank 0 failed a write."""
        if self.driver == "mpio":
            return
        err = self.comm.bcast(self.error, root=0)
        if err:
            raise OutputError(err)

    def open(self, path, mode="w"):
        """Open ``path`` (collective for mpio; rank 0 only for gather, None elsewhere)."""
        self.path = path
        if self.driver == "mpio":
            return h5py.File(path, mode, driver="mpio", comm=self.comm)
        return self.op(h5py.File, path, mode) if self.comm.Get_rank() == 0 else None

    def write(self, group, name, local, offset, total):
        """Create dataset ``name`` of ``total`` rows in ``group`` and fill it by rank."""
        local = np.ascontiguousarray(local)
        shape = (total,) + local.shape[1:]
        kw = {}
        if self.compression and total > 0:
            kw = {"compression": self.compression, "chunks": (min(total, 65536),) + local.shape[1:]}
        if self.driver == "mpio":
            dset = group.create_dataset(name, shape=shape, dtype=local.dtype, **kw)
            _collective_write(dset, offset, local)
            return dset
        parts = self.comm.gather(local, root=0)
        if group is None:
            return None
        data = np.concatenate(parts) if parts else local
        return self.op(group.create_dataset, name, data=data.reshape(shape), **kw)


def _collective_write(dset, offset, local):
    """Collective H5Dwrite of this rank's rows, including ranks that own none.

    Workaround kept here on purpose: h5py's high-level ``dset[a:b] = x`` skips the HDF5
    call when the selection is empty, so a rank that owns no particles never enters the
    collective H5Dwrite and the others hang (h5py issue #965, open since 2017; Dedalus and
    caput carry the same workaround).  Every rank therefore calls the low-level write, with
    a ``select_none`` file and memory space when it has nothing to write.  Collective
    transfer is also what HDF5 requires for compressed (filtered) parallel writes.
    """
    fspace = dset.id.get_space()
    n = local.shape[0]
    tail = local.shape[1:]
    if n == 0:
        fspace.select_none()
        mspace = h5py.h5s.create_simple((1,) + tail)
        mspace.select_none()
        buf = np.zeros((1,) + tail, dtype=local.dtype)
    else:
        fspace.select_hyperslab((offset,) + (0,) * len(tail), (n,) + tail)
        mspace = h5py.h5s.create_simple(local.shape)
        buf = local
    dxpl = h5py.h5p.create(h5py.h5p.DATASET_XFER)
    dxpl.set_dxpl_mpio(h5py.h5fd.MPIO_COLLECTIVE)
    dset.id.write(mspace, fspace, buf, dxpl=dxpl)


# ---------------------------------------------------------------------------- run.h5
SNAPSHOT_FIELDS = {
    # name: (unit, description)
    "position": ("m", "particle position (x, z)"),
    "velocity": ("m/s", "particle velocity (u, w)"),
    "rho": ("kg/m^3", "density"),
    "p": ("Pa", "pressure p = c0^2 (rho - rho0)"),
    "id": ("", "global particle id (lattice index)"),
    "beta": ("", "diffusion flag beta of the renormalised gradient (HY: 0 near structures)"),
    "rank": ("", "MPI rank that owned the particle"),
    "mass": ("kg/m", "particle mass per unit width"),
}


class RunFile:
    """``run.h5``: particle snapshots and the gauge series, with ``run.xdmf`` beside it.

    Layout::

        /                         attrs: layout_version, psph_version, scene (JSON), units
        /snapshots/NNNNNN/        attrs: t (s), step; datasets of SNAPSHOT_FIELDS, N rows
        /topology/vertices        (N,) polyvertex connectivity 0..N-1 of the first snapshot (for
                                  XDMF readers; a later snapshot with fewer rows, after escaped
                                  particles were removed, reads its first rows as a hyperslab)
        /gauges/t                 (n_samples,)
        /gauges/p, /gauges/dp     (n_samples, n_points), attrs: names (the CSV prefixes)
        /gauges/eta               (n_samples, n_wave_gauges), attrs: wave_names
        /gauges/u, /gauges/w      (n_samples, n_velocity_points), attrs: velocity_names

    The file is flushed after every snapshot, so a killed run keeps what it wrote.
    """

    def __init__(self, path, comm, driver, compression, meta, gauge_names, resume_before=None,
                 wave_names=(), velocity_names=()):
        """``resume_before = t``: reopen an existing file of a restarted run, dropping the
        snapshots and gauge samples at or after t (written after the checkpoint)."""
        self.path = Path(path)
        self.comm = comm
        self.rows = _Rows(comm, driver, compression)
        self.driver = driver
        self.snapshots = []  # (name, t, step, n_rows)
        self.gauge_names = list(gauge_names)
        self.wave_names = list(wave_names)
        self.velocity_names = list(velocity_names)
        #: gauge quantity -> number of columns; every sample carries all of them
        self.widths = {"p": len(self.gauge_names), "dp": len(self.gauge_names),
                       "eta": len(self.wave_names), "u": len(self.velocity_names),
                       "w": len(self.velocity_names)}
        self.gauge_t = []
        self.gauge_rows = {q: [] for q in self.widths}
        self.gauge_written = 0
        self.gauge_offset = 0
        self.topology_n = 0  # rows of /topology/vertices; 0 until the first snapshot
        if resume_before is not None and self.path.exists():
            self._reopen(resume_before)
            return
        self.f = self.rows.open(self.path, "w")
        if self.f is not None:
            self.rows.op(self._create, meta)
        self.rows.vote()

    def _create(self, meta):
        self.f.attrs["layout_version"] = LAYOUT_VERSION
        for k, v in meta.items():
            self.f.attrs[k] = v
        self.f.attrs["units"] = json.dumps({k: u for k, (u, _) in SNAPSHOT_FIELDS.items()})
        self.f.create_group("snapshots")
        g = self.f.create_group("gauges")
        g.create_dataset("t", shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,))
        for q, n in self.widths.items():
            g.create_dataset(q, shape=(0, n), maxshape=(None, None), dtype="f8",
                             chunks=(256, max(n, 1)))
        g.attrs["names"] = json.dumps(self.gauge_names)
        g.attrs["wave_names"] = json.dumps(self.wave_names)
        g.attrs["velocity_names"] = json.dumps(self.velocity_names)

    def _reopen(self, t_resume):
        # rank 0 reads what survives; everyone then applies the same (collective) edits
        keep = None
        if self.comm.Get_rank() == 0:
            with h5py.File(self.path, "r") as f:
                snaps = [(k, float(g.attrs["t"]), int(g.attrs["step"]), int(g["id"].shape[0]))
                         for k, g in sorted(f["snapshots"].items())]
                tg = f["gauges/t"][...]
                n_top = int(f["topology/vertices"].shape[0]) if "topology" in f else 0
            cut = t_resume * (1 - 1e-12)
            keep = ([sn for sn in snaps if sn[1] < cut], [sn[0] for sn in snaps if sn[1] >= cut],
                    int(np.sum(tg < cut)), n_top)
        kept, drop, n_gauge, self.topology_n = self.comm.bcast(keep, root=0)
        self.f = self.rows.open(self.path, "a")
        if self.f is not None:
            self.rows.op(self._truncate, drop, n_gauge)
        self.rows.vote()
        self.snapshots = kept
        # earlier samples stay in the file; the buffer indexes only new ones
        self.gauge_offset = n_gauge

    def _truncate(self, drop, n_gauge):
        for name in drop:
            del self.f[f"snapshots/{name}"]
        g = self.f["gauges"]
        g["t"].resize((n_gauge,))
        for q, n in self.widths.items():
            if q not in g:  # a file written before the quantity existed
                g.create_dataset(q, shape=(n_gauge, n), maxshape=(None, None), dtype="f8",
                                 chunks=(256, max(n, 1)), fillvalue=np.nan)
            g[q].resize((n_gauge, n))

    def last_step(self):
        """Step of the latest snapshot (None before the first)."""
        return self.snapshots[-1][2] if self.snapshots else None

    def add_gauges(self, t, p, dp, eta=(), u=(), w=()):
        """Buffer one gauge sample (every rank holds the same reduced values)."""
        self.gauge_t.append(t)
        for q, v in (("p", p), ("dp", dp), ("eta", eta), ("u", u), ("w", w)):
            self.gauge_rows[q].append(np.asarray(v, dtype=np.float64))

    def _flush_gauges(self):
        new = len(self.gauge_t) - self.gauge_written
        if self.f is None or new <= 0:
            self.gauge_written = len(self.gauge_t)
            return
        self.rows.op(self._append_gauges, self.gauge_written, len(self.gauge_t))
        self.gauge_written = len(self.gauge_t)

    def _append_gauges(self, a, b):
        g = self.f["gauges"]
        o = self.gauge_offset
        # resize is collective under mpio; every rank has the same samples
        g["t"].resize((o + b,))
        for q, n in self.widths.items():
            g[q].resize((o + b, n))
        if self.driver != "mpio" or self.comm.Get_rank() == 0:
            g["t"][o + a:o + b] = np.asarray(self.gauge_t[a:b])
            for q, n in self.widths.items():
                if n:
                    g[q][o + a:o + b] = np.vstack(self.gauge_rows[q][a:b])

    def flush_gauges(self):
        """Write the buffered gauge samples and flush the file (collective): a checkpoint
        calls it, so a restart finds every sample taken before the checkpoint."""
        self._flush_gauges()
        if self.f is not None:
            self.rows.op(self.f.flush)
        self.rows.vote()

    def write_snapshot(self, step, t, fields):
        """Write one snapshot of this rank's particles (collective).

        ``fields`` maps every name of :data:`SNAPSHOT_FIELDS` to this rank's rows.  A failed
        write (a full disk) raises :class:`OutputError` on every rank.
        """
        n_local = len(fields["id"])
        total, offset, _ = _layout(self.comm, n_local)
        name = f"{len(self.snapshots):06d}"
        op = self.rows.op
        if not self.topology_n:
            # polyvertex connectivity 0..N-1, shared by every snapshot (N only ever falls)
            self.rows.write(op(self.f.require_group, "topology") if self.f is not None else None,
                            "vertices", np.arange(offset, offset + n_local, dtype=np.int64),
                            offset, total)
            self.topology_n = total
        grp = op(self.f.create_group, f"snapshots/{name}") if self.f is not None else None
        if grp is not None:
            op(grp.attrs.__setitem__, "t", t)
            op(grp.attrs.__setitem__, "step", step)
        for key in SNAPSHOT_FIELDS:
            dset = self.rows.write(grp, key, fields[key], offset, total)
            if dset is not None:
                op(dset.attrs.__setitem__, "unit", SNAPSHOT_FIELDS[key][0])
        self._flush_gauges()
        if self.f is not None:
            op(self.f.flush)
        entry = (name, t, step, total)
        if self.comm.Get_rank() == 0:  # skipped by op when the data write failed
            self.rows.path = self.path.with_suffix(".xdmf")
            op(write_xdmf, self.path.with_suffix(".xdmf"), self.path.name,
               self.snapshots + [entry], self.topology_n)
            self.rows.path = self.path
        self.rows.vote()  # one collective for the data and the XDMF
        self.snapshots.append(entry)

    def close(self, failing=False):
        """Write what is buffered and close (collective).  ``failing``: the run is stopping
        for an error already reported, so a failure here (a full disk) is ignored."""
        if self.rows.error is None:
            self._flush_gauges()
        if self.f is not None:
            if self.rows.error is not None:
                _abandon(self.f)
            else:
                try:
                    self.f.close()
                except (OSError, RuntimeError):
                    _abandon(self.f)
                    if not failing:
                        raise
            self.f = None


def read_snapshots(path, fields=("position", "velocity", "mass")):
    """Every snapshot of a run.h5 as ``(t, step, {field: array})``, in time order."""
    out = []
    with h5py.File(path, "r") as f:
        for _name, g in sorted(f["snapshots"].items()):
            out.append((float(g.attrs["t"]), int(g.attrs["step"]),
                        {k: g[k][...] for k in fields}))
    return out


def write_xdmf(path, h5_name, snapshots, topology_n=None):
    """XDMF 3 time series of polyvertex grids, one per snapshot (for ParaView).

    A snapshot with fewer rows than ``topology_n`` (the length of /topology/vertices) reads
    the first rows of it through a HyperSlab. Written atomically (temporary file, then
    rename) so a reader never sees half a file.
    """
    lines = ['<?xml version="1.0" ?>', '<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>',
             '<Xdmf Version="3.0">', "  <Domain>",
             '    <Grid Name="particles" GridType="Collection" CollectionType="Temporal">']
    for name, t, _step, n in snapshots:
        base = f"{h5_name}:/snapshots/{name}"
        lines += [
            f'      <Grid Name="snapshot_{name}" GridType="Uniform">',
            f'        <Time Value="{t!r}"/>',
            f'        <Topology TopologyType="Polyvertex" NumberOfElements="{n}" '
            'NodesPerElement="1">',
            *_vertices_item(h5_name, n, topology_n),
            "        </Topology>",
            '        <Geometry GeometryType="XY">',
            f'          <DataItem Dimensions="{n} 2" NumberType="Float" Precision="8" '
            f'Format="HDF">{base}/position</DataItem>',
            "        </Geometry>",
            '        <Attribute Name="velocity" AttributeType="Vector" Center="Node">',
            f'          <DataItem Dimensions="{n} 2" NumberType="Float" Precision="8" '
            f'Format="HDF">{base}/velocity</DataItem>',
            "        </Attribute>",
        ]
        for field, ntype, prec in (("rho", "Float", 8), ("p", "Float", 8), ("beta", "Float", 8),
                                   ("mass", "Float", 8), ("id", "Int", 8), ("rank", "Int", 4)):
            lines += [
                f'        <Attribute Name="{field}" AttributeType="Scalar" Center="Node">',
                f'          <DataItem Dimensions="{n}" NumberType="{ntype}" Precision="{prec}" '
                f'Format="HDF">{base}/{field}</DataItem>',
                "        </Attribute>",
            ]
        lines.append("      </Grid>")
    lines += ["    </Grid>", "  </Domain>", "</Xdmf>", ""]
    write_text_atomic(path, "\n".join(lines))


def _vertices_item(h5_name, n, topology_n):
    ref = f"{h5_name}:/topology/vertices"
    if not topology_n or n >= topology_n:
        return [f'          <DataItem Dimensions="{n}" NumberType="Int" Precision="8" '
                f'Format="HDF">{ref}</DataItem>']
    return [f'          <DataItem ItemType="HyperSlab" Dimensions="{n}" Type="HyperSlab">',
            f'            <DataItem Dimensions="3 1" Format="XML">0 1 {n}</DataItem>',
            f'            <DataItem Dimensions="{topology_n}" NumberType="Int" Precision="8" '
            f'Format="HDF">{ref}</DataItem>',
            "          </DataItem>"]


# ---------------------------------------------------------------------------- checkpoint
CHECKPOINT_FIELDS = ("id", "x", "z", "u", "w", "rho", "m", "beta")


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used (damaged, or from another scene)."""


def _digest(array):
    """Checksum of an array's bytes (BLAKE2b, 16 bytes, hex)."""
    return hashlib.blake2b(np.ascontiguousarray(array).tobytes(), digest_size=16).hexdigest()


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _state_digest(attrs):
    """Checksum of a checkpoint's scalar state (every attribute but the checksums and the
    ``complete`` mark), from values as HDF5 returns them, so writer and reader agree."""
    core = {k: _plain(v) for k, v in attrs.items()
            if k != "complete" and not k.startswith("checksum")}
    return hashlib.blake2b(json.dumps(core, sort_keys=True).encode(),
                           digest_size=16).hexdigest()


def write_checkpoint(path, comm, driver, state, particles):
    """Write ``checkpoint.h5`` atomically: a temporary file, then a rename by rank 0.

    ``state`` holds the scalars (t, step, ...), ``cuts``, and ``scene_hash``; ``particles``
    this rank's arrays of :data:`CHECKPOINT_FIELDS`, written in rank order with their
    per-rank counts so the same rank count reads back exactly its own rows in their order.
    Each dataset carries the checksums of its per-rank blocks (``checksum:<name>``, JSON
    list in rank order) and the scalars one of their own (``checksum:state``), verified by
    :func:`read_checkpoint`.  Killing the run during the write, or a failed write (a full
    disk, :class:`OutputError` on every rank), leaves the previous checkpoint untouched; the
    new one only replaces it once complete (``complete`` is the last attribute written).
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    rows = _Rows(comm, driver, "none")
    n_local = len(particles["id"])
    total, offset, counts = _layout(comm, n_local)
    digests = {key: comm.allgather(_digest(particles[key])) for key in CHECKPOINT_FIELDS}
    f = rows.open(tmp, "w")

    def head():
        f.attrs["layout_version"] = LAYOUT_VERSION
        for k, v in state.items():
            f.attrs[k] = v
        f.attrs["rank_counts"] = np.asarray(counts, dtype=np.int64)
        for key, d in digests.items():
            f.attrs[f"checksum:{key}"] = json.dumps(d)

    if f is not None:
        rows.op(head)
    for key in CHECKPOINT_FIELDS:
        rows.write(f, key, particles[key], offset, total)

    def tail():
        # the state's checksum over the attributes as stored (read back, not as passed)
        f.attrs["checksum:state"] = _state_digest(dict(f.attrs))
        f.attrs["complete"] = 1
        f.close()

    if f is not None:
        rows.op(tail)
    try:
        rows.vote()
    except OutputError:
        if comm.Get_rank() == 0:
            _abandon(f)
            tmp.unlink(missing_ok=True)
        raise
    comm.Barrier()
    if comm.Get_rank() == 0:
        os.replace(tmp, path)
    comm.Barrier()


def _verify(path, f, arrays, state):
    """Refuse a checkpoint whose checksums do not match its data (CheckpointError naming the
    dataset); a checkpoint written before checksums existed passes with a note."""
    if "checksum:state" not in f.attrs:
        return "no checksums (written by an older psph): not verified"
    if _state_digest(dict(f.attrs)) != f.attrs["checksum:state"]:
        raise CheckpointError("its state attributes (t, step, cuts, ...) fail their checksum: "
                              "the file is damaged")
    counts = [int(c) for c in state["rank_counts"]]
    edges = np.concatenate([[0], np.cumsum(counts)])
    for key in CHECKPOINT_FIELDS:
        want = json.loads(f.attrs[f"checksum:{key}"])
        data = arrays[key]
        if len(want) != len(counts) or edges[-1] != len(data):
            raise CheckpointError(f"dataset {key!r} has {len(data)} rows, its checksums "
                                  f"describe {int(edges[-1])}: the file is damaged")
        for r, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
            if _digest(data[a:b]) != want[r]:
                raise CheckpointError(f"dataset {key!r} fails its checksum (rows {a}..{b - 1}, "
                                      f"written by rank {r}): the file is damaged")
    return None


def read_checkpoint(path, comm, scene_hash):
    """Read a checkpoint on every rank; refuse a damaged or mismatched one.

    Returns ``(state, arrays)`` with the whole particle arrays (each rank then keeps its
    slab) and the attributes as a dict.  Nothing is written, so a refused restart leaves
    the run folder as it was.
    """
    path = Path(path)
    err = note = None
    state = arrays = None
    if comm.Get_rank() == 0:
        try:
            with h5py.File(path, "r") as f:
                if int(f.attrs.get("complete", 0)) != 1:
                    raise CheckpointError("it was not completely written")
                if int(f.attrs.get("layout_version", -1)) != LAYOUT_VERSION:
                    raise CheckpointError(f"layout version {f.attrs.get('layout_version')} "
                                          f"!= {LAYOUT_VERSION}")
                state = {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                         for k, v in f.attrs.items() if not k.startswith("checksum")}
                arrays = {k: f[k][...] for k in CHECKPOINT_FIELDS}
                note = _verify(path, f, arrays, state)
            if state.get("scene_hash") != scene_hash:
                raise CheckpointError(
                    f"it belongs to another scene (hash {state.get('scene_hash')!r}, this "
                    f"scene {scene_hash!r}); only time.t_end, time.max_steps, output.* and "
                    f"parallel.* may change on restart")
        except FileNotFoundError:
            err = f"restart: no checkpoint at {path}"
        except CheckpointError as exc:
            err = f"restart: checkpoint {path} refused: {exc}; nothing was written"
        except (OSError, KeyError, ValueError, TypeError) as exc:
            err = f"restart: checkpoint {path} is damaged or not a psph checkpoint ({exc})"
        if note and not err:
            print(f"psph: note: checkpoint {path}: {note}", flush=True)
    err = comm.bcast(err, root=0)
    if err:
        raise CheckpointError(err)
    state = comm.bcast(state, root=0)
    arrays = comm.bcast(arrays, root=0)
    return state, arrays
