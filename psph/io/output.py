"""Run files written by rank 0: ``summary.json`` (atomic) and ``gauges.csv`` (streamed)."""
import json
import os
from pathlib import Path


def write_json_atomic(path, data):
    """Write JSON through a temporary file and a rename, so a reader never sees half a file."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as fh:
        json.dump(data, fh, indent=2, sort_keys=True, default=float)
        fh.write("\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class GaugeWriter:
    """Appends one row per sample to gauges.csv, flushing every ``flush_every`` rows.

    Rows already written survive a failed run: the file is only ever appended to.
    """

    def __init__(self, path, columns, flush_every=50, resume_before=None):
        """``resume_before = t``: keep an existing file's rows with time < t and append
        (a restart from a checkpoint at t drops what the killed run wrote after it)."""
        path = Path(path)
        kept = []
        if resume_before is not None and path.exists():
            lines = path.read_text().splitlines()
            kept = [ln for ln in lines[1:] if ln and float(ln.split(",", 1)[0])
                    < resume_before * (1 - 1e-12) - 1e-300]
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "w", newline="") as fh:
            fh.write(",".join(["t"] + list(columns)) + "\n")
            fh.writelines(ln + "\n" for ln in kept)
        os.replace(tmp, path)
        self.fh = open(path, "a", newline="")
        self.flush_every = flush_every
        self.rows = 0

    def write(self, t, values):
        self.fh.write(",".join([repr(float(t))] + [repr(float(v)) for v in values]) + "\n")
        self.rows += 1
        if self.rows % self.flush_every == 0:
            self.fh.flush()

    def close(self):
        self.fh.flush()
        self.fh.close()
