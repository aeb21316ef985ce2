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

    def __init__(self, path, columns, flush_every=50):
        self.fh = open(path, "w", newline="")
        self.fh.write(",".join(["t"] + list(columns)) + "\n")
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
