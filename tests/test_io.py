"""run.h5, run.xdmf and checkpoint.h5: round trip, restart, signals, refusal (issue 5)."""
import json
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest

from psph import analysis
from psph.io.hdf5 import CheckpointError, has_mpio, read_checkpoint
from psph.parallel.reducer import world

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
MPIEXEC = BIN / "mpiexec"
PSPH = [sys.executable, "-m", "psph.cli"]
# a short, cheap version of the standing wave: 800 particles
SMALL = ["--set", "numerics.dx=0.025", "--set", "output.progress_s=0"]


def _env(threads=1):
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    env.pop("PSPH_INJECT_FAULT", None)
    return env


def _psph(*args, ranks=None, timeout=300):
    cmd = list(PSPH) + list(args)
    if ranks:
        cmd = [str(MPIEXEC), "-n", str(ranks)] + cmd
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=_env())


def _checkpoint_arrays(path):
    with h5py.File(path, "r") as f:
        order = np.argsort(f["id"][...])
        return {k: f[k][...][order] for k in ("id", "x", "z", "u", "w", "rho")}, dict(f.attrs)


@pytest.mark.parametrize("driver", ["gather"] + (["mpio"] if has_mpio() else []))
@pytest.mark.parametrize("ranks", [1, 2, 3])
def test_round_trip_with_an_empty_rank(tmp_path, driver, ranks):
    """What is written is what was in memory, for every field, with rank 1 owning no rows."""
    if driver == "mpio" and ranks == 1:
        pytest.skip("mpio with one rank is the same code path as with two")
    cmd = [str(MPIEXEC), "-n", str(ranks), sys.executable, str(ROOT / "tests/mpi/io_check.py"),
           str(tmp_path), driver]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=_env())
    assert res.returncode == 0, res.stdout + res.stderr[-2000:]
    assert "OK" in res.stdout


def test_run_h5_holds_the_final_state_and_xdmf_references_it(tmp_path):
    out = tmp_path / "run"
    r = _psph("run", "standing_wave", "--out", str(out), *SMALL, "--set", "time.t_end=0.05")
    assert r.returncode == 0, r.stderr
    summ = json.loads((out / "summary.json").read_text())
    with h5py.File(out / "run.h5", "r") as f, h5py.File(out / "checkpoint.h5", "r") as c:
        snaps = sorted(f["snapshots"])
        assert len(snaps) == summ["snapshots"] >= 2
        last = f[f"snapshots/{snaps[-1]}"]
        assert last.attrs["step"] == summ["steps"] == c.attrs["step"]
        order = np.argsort(last["id"][...])
        co = np.argsort(c["id"][...])
        assert np.array_equal(last["position"][...][order, 0], c["x"][...][co])
        assert np.array_equal(last["rho"][...][order], c["rho"][...][co])
        assert f["gauges/p"].shape[1] == len(json.loads(f["gauges"].attrs["names"]))
        assert json.loads(f.attrs["scene"])["scene"]["name"] == "standing_wave"
    # the gauges' positions are in the output, one row per dp column then the wave gauges
    points = analysis.read_gauge_points(out)
    _, cols = analysis.read_gauges(out / "gauges.csv")
    assert [n + ":dp" for n, pt in points.items() if pt["type"] != "wave"] == [
        c for c in cols if c.endswith(":dp")]
    wall = summ["resolved_scene"]["gauge"][0]
    rows = [pt for pt in points.values() if pt["gauge"] == wall["name"]]
    assert [pt["z"] for pt in rows] == pytest.approx(
        np.linspace(wall["start"][1], wall["end"][1], len(rows)), abs=1e-15)
    assert all(pt["x"] == wall["start"][0] for pt in rows)
    with h5py.File(out / "run.h5", "r") as f:
        # every DataItem of the XDMF names an existing dataset of the stated shape
        tree = ET.parse(out / "run.xdmf")
        items = tree.getroot().iter("DataItem")
        n_items = 0
        for item in items:
            fname, dpath = item.text.strip().split(":", 1)
            assert fname == "run.h5"
            dims = tuple(int(d) for d in item.attrib["Dimensions"].split())
            assert f[dpath].shape == dims, dpath
            n_items += 1
        grids = [g for g in tree.getroot().iter("Grid") if g.attrib.get("GridType") == "Uniform"]
        assert len(grids) == len(snaps) and n_items == 9 * len(snaps)


def test_xdmf_opens_in_meshio(tmp_path):
    """A real XDMF reader walks the whole time series."""
    meshio = pytest.importorskip("meshio")
    out = tmp_path / "run"
    r = _psph("run", "hydrostatic", "--out", str(out), "--set", "numerics.dx=0.05",
              "--set", "time.t_end=0.02")
    assert r.returncode == 0, r.stderr
    with meshio.xdmf.TimeSeriesReader(str(out / "run.xdmf")) as reader:
        points, cells = reader.read_points_cells()
        assert points.shape[0] == 400
        times = []
        for k in range(reader.num_steps):
            t, point_data, _ = reader.read_data(k)
            times.append(t)
            assert point_data["p"].shape == (400,)
    assert times == sorted(times) and len(times) >= 2


@pytest.mark.parametrize("ranks, ranks_restart", [(1, 1), (2, 2), (2, 1)])
def test_restart_continues_bitwise(tmp_path, ranks, ranks_restart):
    """Stopped at step N and restarted gives bitwise the state of an uninterrupted run at
    step 2N on the same ranks, and round-off on another rank count."""
    n = 30
    full, half = tmp_path / "full", tmp_path / "half"
    big = ["--set", "time.t_end=10"]
    r = _psph("run", "standing_wave", "--out", str(full), *SMALL, *big,
              "--set", f"time.max_steps={2 * n}", ranks=ranks)
    assert r.returncode == 0, r.stderr
    r = _psph("run", "standing_wave", "--out", str(half), *SMALL, *big,
              "--set", f"time.max_steps={n}", ranks=ranks)
    assert r.returncode == 0, r.stderr
    assert json.loads((half / "summary.json").read_text())["status"].startswith("stopped")
    r = _psph("run", "standing_wave", "--restart", str(half), *SMALL, *big,
              "--set", f"time.max_steps={2 * n}", ranks=ranks_restart)
    assert r.returncode == 0, r.stderr
    a, sa = _checkpoint_arrays(full / "checkpoint.h5")
    b, sb = _checkpoint_arrays(half / "checkpoint.h5")
    assert sa["step"] == sb["step"] == 2 * n
    for k in a:
        if ranks == ranks_restart:
            assert np.array_equal(a[k], b[k]), k
        else:
            assert np.allclose(a[k], b[k], rtol=1e-12, atol=1e-12 * np.abs(a[k]).max()), k
    # the gauge series continues without a gap or a repeat
    g = np.loadtxt(half / "gauges.csv", delimiter=",", skiprows=1)[:, 0]
    assert np.all(np.diff(g) > 0)


def test_sigterm_leaves_a_valid_checkpoint_and_says_so(tmp_path):
    out = tmp_path / "run"
    cmd = list(PSPH) + ["run", "standing_wave", "--out", str(out), *SMALL,
                        "--set", "time.t_end=100"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env())
    # wait until it is stepping (the first snapshot exists), then stop it
    deadline = time.time() + 120
    while not (out / "run.xdmf").exists() and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    summ = json.loads((out / "summary.json").read_text())
    assert summ["status"].startswith("interrupted: SIGTERM")
    with h5py.File(out / "checkpoint.h5", "r") as f:
        assert f.attrs["complete"] == 1 and f.attrs["step"] == summ["steps"] > 0
    # and it restarts from there
    r = _psph("run", "standing_wave", "--restart", str(out), *SMALL,
              "--set", f"time.max_steps={summ['steps'] + 3}", "--set", "time.t_end=100")
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "summary.json").read_text())["steps"] == summ["steps"] + 3


def test_killed_checkpoint_write_keeps_the_previous_one(tmp_path, monkeypatch):
    """A write that dies half-way (here: an exception after the first dataset) leaves only
    a .tmp file; the previous checkpoint is untouched and still restarts."""
    from psph.io import hdf5
    out = tmp_path / "run"
    r = _psph("run", "standing_wave", "--out", str(out), *SMALL, "--set", "time.max_steps=5",
              "--set", "time.t_end=10")
    assert r.returncode == 0, r.stderr
    before = (out / "checkpoint.h5").read_bytes()
    calls = {"n": 0}
    real = hdf5._Rows.write

    def dying(self, *args, **kw):
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError("simulated kill during the checkpoint write")
        return real(self, *args, **kw)

    monkeypatch.setattr(hdf5._Rows, "write", dying)
    state = {"t": 9.0, "step": 99, "scene_hash": "x", "cuts": np.array([-np.inf, np.inf])}
    parts = {k: np.zeros(3) for k in hdf5.CHECKPOINT_FIELDS}
    with pytest.raises(OSError):
        hdf5.write_checkpoint(out / "checkpoint.h5", world(), "gather", state, parts)
    assert (out / "checkpoint.h5").read_bytes() == before
    monkeypatch.undo()
    r = _psph("run", "standing_wave", "--restart", str(out), *SMALL, "--set", "time.max_steps=7",
              "--set", "time.t_end=10")
    assert r.returncode == 0, r.stderr


def test_damaged_or_mismatched_checkpoint_is_refused(tmp_path):
    out = tmp_path / "run"
    r = _psph("run", "standing_wave", "--out", str(out), *SMALL, "--set", "time.max_steps=3",
              "--set", "time.t_end=10")
    assert r.returncode == 0, r.stderr
    # another scene (dx differs): refused by the hash
    r = _psph("run", "standing_wave", "--restart", str(out), "--set", "time.t_end=10")
    assert r.returncode == 1
    assert "belongs to another scene" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    # damaged: truncated to half its size
    ck = out / "checkpoint.h5"
    data = ck.read_bytes()
    ck.write_bytes(data[: len(data) // 2])
    r = _psph("run", "standing_wave", "--restart", str(out), *SMALL, "--set", "time.t_end=10")
    assert r.returncode == 1 and "damaged" in r.stderr
    with pytest.raises(CheckpointError, match="no checkpoint"):
        read_checkpoint(tmp_path / "nowhere.h5", world(), "x")
    # incomplete: the 'complete' attribute is missing
    ck.write_bytes(data)
    with h5py.File(ck, "a") as f:
        del f.attrs["complete"]
    with pytest.raises(CheckpointError, match="not completely written"):
        read_checkpoint(ck, world(), "x")
