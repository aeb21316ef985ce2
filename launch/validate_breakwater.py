"""Vertical breakwater (issue 6): small-amplitude verification and the paper's case.

1. ``vertical_breakwater_small`` (H = 0.02 m) at dx = 2 m/74, 2/111, 2/148 (about d/20,
   d/30, d/40; the wall on a lattice line): first- and second-
   harmonic amplitudes of the wall's dynamic pressure at z/d = 0.79 and 0.93 (below SWL),
   against second-order standing-wave theory with a = H (docs/oracles.md section 4), over the
   analysis window (the last 6 periods, before re-reflected waves return).
2. ``vertical_breakwater`` (H = 0.1 m) with MO, AN and HY at delta = 0.1: m0hf/m0 along the
   wall, dp series and spectra overlaid (the paper's Figs. 2-4), with run times.

    NUMBA_NUM_THREADS=2 .venv/bin/python launch/validate_breakwater.py [--replot]
    .venv/bin/python launch/validate_breakwater.py --off-lattice   # only the dx = 0.0135 m run

3. ``--off-lattice``: ``vertical_breakwater_small`` at dx = 0.0135 m, whose wall at x = 2 m is
   0.15 dx off the multiples of dx, against theory and the on-lattice d/40 run (2 m/148,
   within 0.1 % of the same dx); stored as ``small_off_lattice`` in breakwater.json.

Every run on 2 ranks.  About 20 minutes on the 2-core VM.  Writes docs/validation/breakwater.json and the figures
docs/validation/breakwater_*.png (psph plot of the runs, overlaid).
"""
import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from psph.analysis import harmonics, read_gauges, wall_analysis
from psph.plots import plot_run, theory_amplitudes

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "validation"
D = 0.54
HEIGHTS = (0.79, 0.93)
#: deeper points of the wall profile also reported
PROFILE_HEIGHTS = (0.25, 0.5)
#: columns between paddle and wall (2 m / dx): d/20, d/30, d/40 with the wall on a lattice line
RESOLUTIONS = (74, 111, 148)
RANKS = 2
FORMS = ("MO", "AN", "HY")


def run(scene, out, sets):
    bin_ = Path(sys.executable).parent
    cmd = [str(bin_ / "mpiexec"), "-n", str(RANKS), str(bin_ / "psph"), "run", scene, "--out", str(out),
           "--set", "output.progress_s=60", "--set", "output.particles=false"]
    for kv in sets:
        cmd += ["--set", kv]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    return time.perf_counter() - t0


def small_amplitude(out):
    a = wall_analysis(out)
    sc = a["scene"]
    rows = []
    profile = {p["z_d"]: k for k, p in a["points"].items() if k.startswith("profile:")}
    for zd in PROFILE_HEIGHTS + HEIGHTS:
        if zd in HEIGHTS:
            name = f"wall:front:z{zd:g}"
        else:  # the profile point nearest to zd
            near = min(profile, key=lambda z: abs(z - zd))
            name, zd = profile[near], near
        p = a["points"][name]
        th1, th2 = theory_amplitudes(sc, zd)
        rows.append({"z_d": zd, "gauge": name, "p1": float(p["amp"][0]), "p2": float(p["amp"][1]),
                     "p1_theory": float(th1), "p2_theory": float(th2),
                     "p1_error": float(p["amp"][0] / th1 - 1),
                     "p2_error": float(p["amp"][1] / th2 - 1)})
    # the standing-wave amplitude the wall actually saw (first harmonic of eta at the wall)
    t, cols = read_gauges(Path(out) / "gauges.csv")
    sel = t >= a["window"][0]
    _, amp, _ = harmonics(t[sel], cols["wg_wall:eta"][sel], sc["wavemaker"]["period"])
    return rows, float(amp[0])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default=str(ROOT / "runs" / "validate_breakwater"))
    ap.add_argument("--replot", action="store_true")
    ap.add_argument("--off-lattice", action="store_true")
    args = ap.parse_args()
    runs = Path(args.runs)
    if args.off_lattice:
        out = runs / "small_dx0.0135"
        wall = run("vertical_breakwater_small", out, ["numerics.dx=0.0135"])
        rows, a_wall = small_amplitude(out)
        res = json.loads((DOCS / "breakwater.json").read_text())
        res["small_off_lattice"] = {"dx": 0.0135, "wall_s": wall, "rows": rows, "a_wall": a_wall}
        (DOCS / "breakwater.json").write_text(json.dumps(res, indent=1))
        on = res["small"][-1]["rows"]
        for r, r_on in zip(rows, on):
            print(f"z/d {r['z_d']}: p1 {r['p1']:.2f} Pa ({100 * r['p1_error']:+.1f} % of theory; "
                  f"on-lattice d/40 {100 * r_on['p1_error']:+.1f} %)", flush=True)
        return
    res = {"small": [], "paper": []}
    old = json.loads((DOCS / "breakwater.json").read_text()) if args.replot else None
    for n in RESOLUTIONS:
        out = runs / f"small_n{n}"
        wall = old["small"][RESOLUTIONS.index(n)]["wall_s"] if old else run(
            "vertical_breakwater_small", out, [f"numerics.dx={2.0 / n!r}"])
        rows, a_wall = small_amplitude(out)
        summ = json.loads((out / "summary.json").read_text())
        res["small"].append({"d_over_dx": D / (2.0 / n), "dx": 2.0 / n, "wall_s": wall, "rows": rows,
                             "a_wall": a_wall, "particles": summ["particles"],
                             "steps": summ["steps"]})
        print(f"small dx = 2/{n} (d/{D * n / 2:.0f}): {wall:.0f} s; " + "; ".join(
            f"z/d {r['z_d']}: p1 {r['p1']:.2f} Pa ({100 * r['p1_error']:+.1f} %), p2 {r['p2']:.2f} "
            f"Pa ({100 * r['p2_error']:+.1f} %)" for r in rows) + f"; wall eta amplitude {a_wall:.4f} m",
            flush=True)
    dirs = []
    for form in FORMS:
        out = runs / f"paper_{form}"
        wall = old["paper"][FORMS.index(form)]["wall_s"] if old else run(
            "vertical_breakwater", out, [f"numerics.diffusion={form}", "numerics.delta=0.1"])
        a = wall_analysis(out)
        prof = sorted((p["z_d"], p["m0hf"]) for k, p in a["points"].items()
                      if k.startswith("profile:") and p["wet"])
        below = [m for z, m in prof if z < 1.0]
        across = [m for z, m in prof if 0.9 <= z <= 1.1]
        pts = {k: {"p1": float(v["amp"][0]), "p2": float(v["amp"][1]), "m0hf": v["m0hf"]}
               for k, v in a["points"].items() if k.startswith("wall:")}
        summ = json.loads((out / "summary.json").read_text())
        res["paper"].append({"form": form, "wall_s": wall, "points": pts,
                             "m0hf_below_swl_median": float(np.median(below)),
                             "m0hf_across_swl_median": float(np.median(across)),
                             "max_wet_z_d": prof[-1][0] if prof else None,
                             "particles": summ["particles"], "steps": summ["steps"]})
        dirs.append(out)
        print(f"paper {form}: {wall:.0f} s; m0hf/m0 median below SWL {np.median(below):.2e}, "
              f"across SWL {np.median(across):.2e}", flush=True)
    DOCS.mkdir(parents=True, exist_ok=True)
    (DOCS / "breakwater.json").write_text(json.dumps(res, indent=1))
    figs = plot_run(dirs[0], others=dirs[1:], out=runs / "compare")
    for f in figs:
        shutil.copyfile(f, DOCS / f"breakwater_{Path(f).name}")
    small_figs = plot_run(runs / f"small_n{RESOLUTIONS[-1]}", out=runs / "small_plots")
    for f in small_figs:
        if "profile" in Path(f).name or "series" in Path(f).name:
            shutil.copyfile(f, DOCS / f"breakwater_small_{Path(f).name}")


if __name__ == "__main__":
    main()
