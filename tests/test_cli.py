"""The command-line surface of CONTRACT.md: run, check, scenes, errors, failure handling."""
import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

PSPH = [sys.executable, "-m", "psph.cli"]
SPILL = Path(__file__).parent / "scenes" / "spill.toml"


def psph(*args, cwd=None):
    return subprocess.run(PSPH + list(args), capture_output=True, text=True, cwd=cwd,
                          timeout=600)


def test_run_writes_summary_and_gauges(tmp_path):
    out = tmp_path / "run"
    r = psph("run", "hydrostatic", "--out", str(out), "--set", "time.t_end=0.02",
             "--set", "numerics.dx=0.05")
    assert r.returncode == 0, r.stderr
    summ = json.loads((out / "summary.json").read_text())
    for key in ("status", "psph_version", "scene", "ranks", "threads_per_rank", "particles",
                "ghosts", "steps", "t_end", "dt_mean", "c0", "wall_s", "particle_steps_per_s",
                "mass_drift", "resolved_scene"):
        assert key in summ, key
    assert summ["status"] == "completed"
    assert summ["particles"] == 400
    assert summ["t_end"] == pytest.approx(0.02, rel=1e-9)
    assert summ["resolved_scene"]["numerics"]["dx"] == 0.05
    assert summ["resolved_scene"]["numerics"]["cfl"] == 1.0  # a default, recorded
    rows = list(csv.reader(open(out / "gauges.csv")))
    assert rows[0] == ["t", "bottom:p", "bottom:dp"]
    assert len(rows) >= 3
    p_bottom = float(rows[1][1])
    assert p_bottom == pytest.approx(1000 * 9.81 * 1.0, rel=0.02)


@pytest.mark.parametrize("setting, key", [
    ("numerics.cfl=5", "numerics.cfl"),
    ("numerics.diffusion=XY", "numerics.diffusion"),
    ("numerics.bogus=1", "numerics.bogus"),
    ("time.t_end=-1", "time.t_end"),
    ("water.depth=deep", "water.depth"),
])
def test_bad_scene_values_are_refused_naming_the_key(setting, key):
    r = psph("check", "hydrostatic", "--set", setting)
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0], r.stderr


def test_check_reports_what_would_run():
    r = psph("check", "standing_wave")
    assert r.returncode == 0, r.stderr
    assert "fluid particles" in r.stdout and "3200" in r.stdout
    assert "c0" in r.stdout


def test_check_describes_a_settled_start_without_settling():
    """A scene that settles still water before t = 0 (``initial.settle``): the check names the
    settling and leaves it to the run; the Simulation the check builds has taken no settling
    step, the one a run builds has."""
    from psph import scene as S
    from psph.simulation import Simulation
    r = psph("check", "hydrostatic", "--set", "initial.settle=0.05", "--set", "numerics.dx=0.05")
    assert r.returncode == 0, r.stderr
    assert "settling" in r.stdout and "0.05 s of still water" in r.stdout
    _, scene = S.load("hydrostatic", ["initial.settle=0.05", "numerics.dx=0.05"])
    assert Simulation(scene, settle_start=False).settle_steps == 0
    assert Simulation(scene).settle_steps > 0


def test_unknown_scene_name():
    r = psph("run", "no_such_scene")
    assert r.returncode == 1 and "no_such_scene" in r.stderr


def test_scenes_lists_and_copies(tmp_path):
    r = psph("scenes")
    assert "hydrostatic" in r.stdout and "standing_wave" in r.stdout
    r = psph("scenes", "--copy", "hydrostatic", "--to", str(tmp_path / "h.toml"))
    assert r.returncode == 0 and (tmp_path / "h.toml").exists()


def test_a_failing_run_stops_with_step_time_location_and_keeps_output(tmp_path):
    """A run that fails must warn early, stop with one line naming step, time and place,
    mark summary.json failed and keep the gauge rows written before the failure.  The
    failure is tests/scenes/spill.toml: water running out of the flume's box at Mach ~3,
    which fails at t = 0.5-0.6 s whatever the round-off (its header says why not a chaotic
    collapse).  The non-positive density check is unit-tested in test_physics.py."""
    out = tmp_path / "blow"
    r = psph("run", str(SPILL), "--out", str(out))
    assert r.returncode == 1
    err = r.stderr.strip().splitlines()[-1]
    assert "escaped the flume" in err and "step" in err and "t =" in err and "(x, z)" in err, err
    # warned beforehand, with the place (psph.sanity.EarlyWarning)
    lines = r.stderr.splitlines()
    early = [i for i, ln in enumerate(lines) if "early warning" in ln and "(x, z)" in ln]
    assert early and early[0] < len(lines) - 1, r.stderr
    summ = json.loads((out / "summary.json").read_text())
    assert summ["status"].startswith("failed:")
    rows = list(csv.reader(open(out / "gauges.csv")))
    assert len(rows) > 10
    assert all(len(row) == 3 for row in rows)  # no truncated row


def test_delta_an_outside_eq17_range_is_warned():
    """eq. 17 for alpha = 0.01: 3.7e-8 < delta_AN < 0.2198; 0.1 is quiet, 0.5 is warned."""
    ok = psph("check", "standing_wave", "--set", "numerics.diffusion=AN")
    assert ok.returncode == 0 and "warning" not in ok.stdout
    bad = psph("check", "standing_wave", "--set", "numerics.diffusion=AN",
               "--set", "numerics.delta=0.5")
    assert bad.returncode == 0
    assert "numerics.delta = 0.5" in bad.stdout and "eq. 17" in bad.stdout
    mo = psph("check", "standing_wave", "--set", "numerics.delta=0.5")
    assert "warning" not in mo.stdout  # the range is AN's (and HY's), not MO's


def test_every_shipped_scene_loads_and_builds_its_state():
    """Each scene of psph/scenes resolves and its initial particles and ghosts are built
    (a scene edited into an error fails here, not an hour into a validation run).  Without
    the settling (``initial.settle``): it runs the dynamics, which this test is not about."""
    from psph import scene as S
    from psph.simulation import Simulation
    for name in S.shipped_scenes():
        sim = Simulation(S.load(name, ["initial.settle=0"])[1])
        assert len(sim.x) > 0 and np.all(np.isfinite(sim.rho)), name
