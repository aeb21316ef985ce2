"""Run files written by rank 0: ``summary.json`` (atomic) and ``gauges.csv`` (streamed)."""
import errno
import json
import math
import os
import re
import shutil
from pathlib import Path


class OutputError(RuntimeError):
    """An output file or folder that cannot be written (not a folder, no permission, disk
    full); the message names the path and, for a full disk, the free space."""


def check_out_dir(out_dir):
    """Refuse an output folder that cannot be used, before anything is written.

    ``out_dir`` must be a folder or not exist yet, in which case its first existing ancestor
    must be a writable folder.  Raises :class:`OutputError` naming the path.
    """
    path = Path(out_dir)
    if path.exists():
        if not path.is_dir():
            raise OutputError(f"output folder {str(path)!r}: is a file, not a folder")
        if not os.access(path, os.W_OK | os.X_OK):
            raise OutputError(f"output folder {str(path)!r}: not writable")
        return
    parent = path.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"output folder {str(path)!r}: cannot be created, {str(parent)!r} "
                          f"is a file")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"output folder {str(path)!r}: cannot be created in {str(parent)!r} "
                          f"(not writable)")


def make_out_dir(out_dir):
    """Create the output folder (rank 0); an OSError becomes an :class:`OutputError`."""
    try:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"output folder {str(out_dir)!r}: cannot be created "
                          f"({exc.strerror})") from None


def free_bytes(path):
    """Free bytes on the file system holding ``path`` (its nearest existing ancestor)."""
    p = Path(path).absolute()
    while not p.exists():
        p = p.parent
    return shutil.disk_usage(p).free


def is_disk_full(exc):
    """Whether an exception (OSError, or h5py's RuntimeError) says the disk is full."""
    return (getattr(exc, "errno", None) in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)
            or "No space left" in str(exc) or "errno = 28" in str(exc))


def describe_os_error(path, exc):
    """One line for an OSError writing ``path``; a full disk says how much is free.  HDF5's
    messages name the file they failed on, which is then preferred over ``path``."""
    named = re.search(r"filename = '([^']+)'", str(exc))
    if named:
        path = named.group(1)
    if is_disk_full(exc):
        try:
            free = f"{free_bytes(path) / 1024:.0f} kB free"
        except OSError:
            free = "free space unknown"
        return f"disk full writing {path} ({free})"
    reason = getattr(exc, "strerror", None) or str(exc)
    return f"cannot write {path} ({reason})"


def write_text_atomic(path, text):
    """Write ``text`` through a temporary file, fsync and a rename, so a reader never sees
    half a file."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)  # a full disk leaves no half-written temporary behind
        raise


def write_json_atomic(path, data):
    """Write JSON through a temporary file and a rename, so a reader never sees half a file."""
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=True, default=float) + "\n")


GAUGE_POINT_FIELDS = ("name", "gauge", "type", "x", "z")


def write_gauge_points(path, rows):
    """Write the gauges' positions (:meth:`psph.gauges.Gauges.point_table`) as CSV, through a
    temporary file and a rename; x and z at full precision (repr).  An OSError (a full
    disk) becomes an :class:`OutputError`."""
    lines = [",".join(GAUGE_POINT_FIELDS)]
    lines += [f"{r['name']},{r['gauge']},{r['type']},{float(r['x'])!r},{float(r['z'])!r}"
              for r in rows]
    try:
        write_text_atomic(path, "\n".join(lines) + "\n")
    except OSError as exc:
        raise OutputError(describe_os_error(Path(path), exc)) from None


#: where a generated docs page ends and the hand-written text below it begins
PAGE_MARK = "<!-- generated above, written by hand below -->"


def write_generated_page(path, text):
    """Write a generated page, keeping the hand-written text below :data:`PAGE_MARK` of the
    page already there: ``text`` + newline + mark + that text."""
    path = Path(path)
    old = path.read_text() if path.exists() else ""
    tail = old.split(PAGE_MARK, 1)[1] if PAGE_MARK in old else ""
    path.write_text(text + "\n" + PAGE_MARK + tail)


class SpaceReserve:
    """A small file that holds disk space back for the last words of a failing run.

    Created at the start of a run (rank 0); when a write fails for a full disk, releasing it
    frees enough room for summary.json to say what happened.  Removed at the end of the run.
    """

    SIZE = 64 * 1024
    NAME = ".psph-reserve"

    def __init__(self, out_dir):
        self.path = Path(out_dir) / self.NAME
        try:
            with open(self.path, "wb") as fh:
                fh.write(b"\0" * self.SIZE)
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:
            self.release()
            raise OutputError(describe_os_error(self.path, exc)) from None

    def release(self):
        try:
            self.path.unlink()
        except OSError:
            pass

    @classmethod
    def release_in(cls, out_dir):
        """Release the reserve of ``out_dir`` from any rank (the file is shared)."""
        try:
            (Path(out_dir) / cls.NAME).unlink()
        except OSError:
            pass


class GaugeWriter:
    """Appends one row per sample to gauges.csv, flushed to the operating system at once.

    Rows already written survive a failed run, and a rank killed by MPI_Abort loses none
    (the file is only ever appended to).  A failed write (a full disk) is kept in
    :attr:`error` and stops further writes; the run loop votes on it and stops every rank.
    """

    def __init__(self, path, columns, flush_every=1, resume_before=None):
        """``resume_before = t``: keep an existing file's rows with time < t and append
        (a restart from a checkpoint at t drops what the killed run wrote after it)."""
        path = Path(path)
        self.path = path
        self.error = None
        kept = []
        if resume_before is not None and path.exists():
            lines = path.read_text().splitlines()
            kept = [ln for ln in lines[1:] if ln and float(ln.split(",", 1)[0])
                    < resume_before * (1 - 1e-12) - 1e-300]
        tmp = path.with_name(path.name + ".tmp")
        try:
            with open(tmp, "w", newline="") as fh:
                fh.write(",".join(["t"] + list(columns)) + "\n")
                fh.writelines(ln + "\n" for ln in kept)
            os.replace(tmp, path)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise OutputError(describe_os_error(path, exc)) from None
        self.fh = open(path, "a", newline="")
        self.flush_every = flush_every
        self.rows = 0
        self.good = self.fh.tell()  # bytes of complete rows on disk

    def write(self, t, values):
        if self.error is not None:
            return
        try:
            self.fh.write(",".join([repr(float(t))] + [repr(float(v)) for v in values]) + "\n")
            self.rows += 1
            if self.rows % self.flush_every == 0:
                self.fh.flush()
                self.good = self.fh.tell()
        except OSError as exc:
            self._failed(exc)

    def flush(self):
        if self.error is None:
            try:
                self.fh.flush()
                self.good = self.fh.tell()
            except OSError as exc:
                self._failed(exc)

    def _failed(self, exc):
        """Keep the error and cut the file back to its last complete row (a full disk may
        have taken half of one); truncating needs no space."""
        self.error = describe_os_error(self.path, exc)
        try:
            os.truncate(self.path, self.good)
        except OSError:
            pass

    def close(self):
        self.flush()
        try:
            self.fh.close()
        except OSError:
            pass  # a full disk: the rows before it are on disk, and self.error says so
        if self.error is not None:
            try:
                os.truncate(self.path, self.good)
            except OSError:
                pass


def read_stroke(path):
    """A paddle displacement file: ``(t, X)`` arrays from two columns (comma or whitespace
    separated; blank lines, ``#`` comments and one header line before the data allowed).

    Raises ValueError with the line number for a line that is not two finite numbers, a time
    that does not increase, or fewer than 4 samples.
    """
    import numpy as np
    t, x = [], []
    header_done = False
    with open(path) as fh:
        for no, line in enumerate(fh, start=1):
            text = line.split("#", 1)[0].strip()
            if not text:
                continue
            parts = [p for p in re.split(r"[,;\s]+", text) if p]
            try:
                vals = [float(p) for p in parts]
            except ValueError:
                if not header_done and not t:
                    header_done = True  # the header line
                    continue
                raise ValueError(f"line {no}: {text[:60]!r} is not two numbers t, X") from None
            header_done = True
            if len(vals) != 2:
                raise ValueError(f"line {no}: {len(vals)} columns, expected 2 (t, X)")
            if not all(map(math.isfinite, vals)):
                raise ValueError(f"line {no}: {text[:60]!r} is not finite")
            if t and not vals[0] > t[-1]:
                raise ValueError(f"line {no}: t = {vals[0]!r} s does not come after the previous "
                                 f"t = {t[-1]!r} s (times must increase)")
            t.append(vals[0])
            x.append(vals[1])
    if len(t) < 4:
        raise ValueError(f"{len(t)} samples, at least 4 needed")
    return np.array(t), np.array(x)
