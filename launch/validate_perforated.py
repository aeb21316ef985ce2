"""Perforated caissons 1 and 2 (the seed paper's sec. 3.2): runs and docs/validation/perforated.md.

    .venv/bin/python launch/validate_perforated.py --run [CELL ...]   # missing runs, 2 ranks each
    .venv/bin/python launch/validate_perforated.py                    # analysis, figures, page

Runs go to runs/validation/perforated/<cell>; a cell that completed or that the model stopped
(``psph.sweep.run_state``) is not run again.  The cells: both caissons with HY, AN and MO at
delta = 0.1; the same flume with a solid vertical wall at the caisson's seaward face; HY at
three resolutions; caisson 1 with a 0.04 m front wall (the least certain choice); two
realisations of each HY cell at the scenes' dx (``psph.sweep.realisation_settings``).  About
100 minutes in all on the 2-core VM with nothing else running.
"""
import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from psph import scene as scenes  # noqa: E402
from psph.io.output import write_generated_page  # noqa: E402
from psph.perforated import vertical_wall_equivalent  # noqa: E402
from psph.sweep import ensemble, realisation_settings, run_state  # noqa: E402

RUNS = ROOT / "runs" / "validation" / "perforated"
DOCS = ROOT / "docs" / "validation"
RANKS = 2
#: snapshots every 0.05 s for the field figure (Fig. 7) of the HY runs
FIELD = ["output.snapshot_dt=0.05"]
NOFIELD = ["output.particles=false"]

#: cell -> (scene, --set overrides); in the order they are run
CELLS = {
    "p1_HY": ("perforated_1", FIELD),
    "p2_HY": ("perforated_2", FIELD),
    "p1_AN": ("perforated_1", ["numerics.diffusion=AN"] + NOFIELD),
    "p1_MO": ("perforated_1", ["numerics.diffusion=MO"] + NOFIELD),
    "p2_AN": ("perforated_2", ["numerics.diffusion=AN"] + NOFIELD),
    "p2_MO": ("perforated_2", ["numerics.diffusion=MO"] + NOFIELD),
    "p1_wall": ("perforated_1:vertical", NOFIELD),
    "p1_HY_d24": ("perforated_1", ["numerics.dx=0.016666666666666666"] + NOFIELD),
    "p1_HY_front004": ("perforated_1", ["structure.0.front_thickness=0.04"] + NOFIELD),
    "p1_HY_d36": ("perforated_1", ["numerics.dx=0.011111111111111112"] + NOFIELD),
    "p2_wall": ("perforated_2:vertical", NOFIELD),
    "p2_HY_d30": ("perforated_2", ["numerics.dx=0.013333333333333334"] + NOFIELD),
    "p2_HY_d42": ("perforated_2", ["numerics.dx=0.009523809523809525"] + NOFIELD),
}
#: realisations of the HY cells at the scenes' dx (psph.sweep.realisation_settings): the
#: scatter that a difference between single cells must exceed to be a finding
REALISATIONS = 2
for _p in ("p1", "p2"):
    for _k in range(1, REALISATIONS + 1):
        CELLS[f"{_p}_HY_r{_k}"] = (f"perforated_{_p[1]}", realisation_settings(_k) + NOFIELD)


def scene_file(name):
    if not name.endswith(":vertical"):
        return name
    base = name.split(":")[0]
    _, resolved = scenes.load(base)
    path = RUNS / f"{base}_vertical.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(scenes.to_toml(vertical_wall_equivalent(resolved)))
    return str(path)


def done(cell):
    """A cell that completed or that the model stopped (psph.sweep.run_state) is not rerun."""
    return run_state(RUNS / cell) == "done"


def run_cell(cell):
    name, sets = CELLS[cell]
    bin_ = Path(sys.executable).parent
    cmd = [str(bin_ / "mpiexec"), "-n", str(RANKS), str(bin_ / "psph"), "run", scene_file(name),
           "--out", str(RUNS / cell), "--set", "output.progress_s=60"]
    for kv in sets:
        cmd += ["--set", kv]
    t0 = time.perf_counter()
    with open(RUNS / f"{cell}.log", "w") as log:
        rc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT).returncode
    print(f"{cell}: rc {rc} in {time.perf_counter() - t0:.0f} s", flush=True)


def _load(cell):
    if not done(cell):
        return None
    from psph.perforated import caisson_analysis, reflection, wall_analysis_flat
    d = RUNS / cell
    summ = json.loads((d / "summary.json").read_text())
    out = {"cell": cell, "dir": d, "summary": summ, "scene": summ["resolved_scene"]}
    if cell.endswith("_wall"):
        out["wall"] = wall_analysis_flat(d)
        out["refl"] = reflection(d, x_reflector=out["wall"]["scene"]["gauge"][-1]["start"][0])
    else:
        out["caisson"] = caisson_analysis(d)
        out["refl"] = reflection(d)
    return out


def _profile_error(run, ref, face):
    """RMS difference (Pa) of dp along a face at the two runs' own instants, on the run's
    points (the reference interpolated in z)."""
    a = run["caisson"]["caissons"][0]["profiles"][face]
    b = ref["caisson"]["caissons"][0]["profiles"][face]
    return float(np.sqrt(np.mean((a["dp"] - np.interp(a["z"], b["z"], b["dp"])) ** 2)))


def _rest_check():
    from psph import cases
    r = cases.run_at_rest(cases.caisson_tank(t_end=2.0), window=0.3)
    names = np.array(r["names"])
    entries = np.array(r["gauges"])  # the caisson's face gauges are the entries caisson:<face>
    wet = r["exact"] > 0
    rows = []
    for face in ("sea", "front", "back", "floor", "cover"):
        m = wet & (entries == f"caisson:{face}")
        if m.any():
            e = np.abs(r["err"][m])
            rows.append((face, int(m.sum()), float(np.median(e)), float(e.max()),
                         names[m][int(np.argmax(e))]))
    return r, rows


def _swl_dp(run):
    """dp on the seaward face at its point nearest the SWL, at the face's own instant."""
    cs = run["caisson"]["caissons"][0]
    pr = cs["profiles"]["sea"]
    return float(pr["dp"][int(np.argmin(np.abs(pr["z"] - cs["layout"]["swl"])))])


def _realisations(runs):
    """The table of the HY cells' realisations: each run's K_r and force maxima, and their
    mean +- standard deviation (population) per caisson."""
    lines = ["## Realisations", "",
             "The HY cells at the scenes' dx and their realisations: the same scene with every "
             "particle moved at the start by up to 1e-3 dx, a seed per realisation "
             "(`psph.sweep.realisation_settings`, `initial.perturbation`). Their spread is "
             "the scatter a difference between single cells must exceed to be a finding.", "",
             "| caisson | runs | K_r | F_total max (N/m) | F_front max | F_back max | "
             "seaward dp at SWL (Pa) | wall returns |", "|---|---|---|---|---|---|---|---|"]
    for p in ("p1", "p2"):
        cells = [c for c in [f"{p}_HY"] + [f"{p}_HY_r{k}" for k in range(1, REALISATIONS + 1)]
                 if c in runs]
        if not cells:
            continue
        cols = {"K_r": [], "total": [], "front": [], "back": [], "swl": [], "returns": []}
        for c in cells:
            rr = runs[c]
            cs = rr["caisson"]["caissons"][0]
            cols["K_r"].append(rr["refl"]["K_r"])
            for f in ("total", "front", "back"):
                cols[f].append(cs["forces"][f]["max"])
            cols["swl"].append(_swl_dp(rr))
            cols["returns"].append(rr["summary"]["wall_returns"])

        stats = ensemble([dict(zip(cols, v)) for v in zip(*cols.values())], list(cols))

        def cell(key, fmt):
            each = ", ".join(format(x, fmt) for x in cols[key])
            return f"{each} ({format(stats[key]['mean'], fmt)} +- {format(stats[key]['std'], fmt)})"
        lines.append(f"| {p} | {len(cells)} | {cell('K_r', '.3f')} | {cell('total', '.0f')} | "
                     f"{cell('front', '.0f')} | {cell('back', '.0f')} | {cell('swl', '.0f')} | "
                     f"{', '.join(str(v) for v in cols['returns'])} |")
    return lines + [""]


def report():
    import matplotlib
    matplotlib.use("Agg")
    from psph import waves
    from psph.plots import beta_figure, caisson_figures
    runs = {c: _load(c) for c in CELLS}
    runs = {c: r for c, r in runs.items() if r is not None}
    failed = {c: json.loads((RUNS / c / "summary.json").read_text()) for c in CELLS
              if c not in runs and (RUNS / c / "summary.json").exists()}
    lines = ["# Perforated caissons 1 and 2", "",
             "Generated by `.venv/bin/python launch/validate_perforated.py` from the runs under",
             "`runs/validation/perforated/` (`--run` makes them: 2 ranks each on the 2-core VM).",
             "Every number below is read from those runs.", ""]
    # the beta figures
    for name in ("perforated_1", "perforated_2"):
        _, sc = scenes.load(name)
        c = sc["structure"][0]
        beta_figure(sc, DOCS / f"{name}_beta.png",
                    window=(c["x"] - 0.25, c["x"] + c["front_thickness"] + c["chamber_width"]
                            + c["back_thickness"] + 0.05, 0.1, 0.4 + c["cover_clearance"] + 0.08))
    lines += ["![HY zones, caisson 1](perforated_1_beta.png)", "",
              "*HY's beta at t = 0 around caisson 1 (`psph.plots.beta_figure`): the MO zone (beta = 0)"
              " follows every face of the caisson, inside the chamber and round the slots; ghosts"
              " grey, gauges red.*", ""]
    r, rows = _rest_check()
    lines += ["## At rest", "",
              "Still water against caisson 1 (`psph.cases.caisson_tank`, dx = d/30, slots 2.1 dx, "
              "front wall 2.25 dx), 2 s, AN, serial. Error = (p - rho0 g (SWL - z)) / (rho0 g d), "
              "mean over the last 30 %.", "",
              "| face | points | median error | max error | worst gauge |", "|---|---|---|---|---|"]
    lines += [f"| {f} | {n} | {100 * md:.2f} % | {100 * mx:.2f} % | `{w}` |" for f, n, md, mx, w in rows]
    lines += ["", f"Largest speed at the end {r['umax']:.4f} sqrt(g d); wall returns "
              f"{r['wall_returns']}; particles inside solids {r['inside']}; mass drift "
              f"{r['mass_drift']:.1e}; {r['wall_s']:.0f} s.", ""]
    # the run table
    lines += ["## Runs", "",
              "| cell | diffusion | dx (m) | fluid | steps | wall s | wall returns | inside | "
              "escaped | lone resets | mass drift | F_total max (N/m) | F_front max | F_back max | K_r |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for cell, rr in runs.items():
        sm = rr["summary"]
        num = rr["scene"]["numerics"]
        if "caisson" in rr:
            fc = rr["caisson"]["caissons"][0]["forces"]
            forces = f"{fc['total']['max']:.0f} | {fc['front']['max']:.0f} | {fc['back']['max']:.0f}"
        else:
            forces = f"{rr['wall']['F_max']:.0f} | - | -"
        lines.append(f"| {cell} | {num['diffusion']} | {num['dx']:.4g} | {sm['particles']} | "
                     f"{sm['steps']} | {sm['wall_s']:.0f} | {sm['wall_returns']} | "
                     f"{sm['particles_inside_solids']} | {sm.get('escaped', 0)} | "
                     f"{sm.get('lone_resets', 0)} | "
                     f"{sm['mass_drift']:.1e} | {forces} | "
                     f"{rr['refl']['K_r']:.3f} |")
    lines.append("")
    for cell, sm in failed.items():
        lines += [f"**{cell} did not complete** ({sm['resolved_scene']['numerics']['diffusion']}, "
                  f"dx = {sm['resolved_scene']['numerics']['dx']:.4g} m): {sm['status']}; "
                  f"{sm['steps']} steps, {sm['wall_returns']} wall returns, "
                  f"{sm.get('escaped', 0)} escaped. It is left out of the tables below.", ""]
    # reflection
    lines += ["## Reflection", "",
              "K_r from wg1-wg3 (Mansard and Funke's three-gauge least squares at the wave "
              "frequency, `psph.analysis.incident_reflected`) over the gauges' clean window; the "
              "spread of the three two-gauge estimates (Goda and Suzuki) is the measurement's "
              "uncertainty. The linear porous-wall model (docs/oracles.md section 7) gives |R| for "
              "a resistive wall parameter G at the caisson's kB, as the trend.", "",
              "| cell | window (s) | a_i (m) | K_r | two-gauge K_r | kB | model |R|, G = 0.5 / 1 / 2 |",
              "|---|---|---|---|---|---|---|"]
    for cell, rr in runs.items():
        if not cell.endswith(("_HY", "_wall")):
            continue
        sc = rr["scene"]
        T = sc["wavemaker"]["period"]
        k = waves.wavenumber(T, sc["water"]["depth"])
        if sc["structure"]:
            B = sc["structure"][0]["chamber_width"]
            model = " / ".join(f"{abs(waves.porous_wall_reflection(k, B, G)):.2f}" for G in (0.5, 1.0, 2.0))
            kb = f"{k * B:.3f}"
        else:
            model, kb = "1 (solid)", "-"
        f = rr["refl"]
        lines.append(f"| {cell} | {f['window'][0]:.2f}-{f['window'][1]:.2f} | {f['a_i']:.4f} | "
                     f"{f['K_r']:.3f} | {', '.join(f'{v:.3f}' for v in f['K_r_pairs'])} | {kb} | {model} |")
    lines.append("")
    lines += _realisations(runs)
    # forces against the vertical wall and Goda
    lines += ["## Forces", "",
              "Horizontal force per unit width from dp (+ landward), maximum over the window at the "
              "front wall. Goda (docs/oracles.md section 6) for a vertical wall with the same wave, "
              "crest limited to the caisson's top: an order of magnitude.", "",
              "| caisson | HY caisson total | HY front wall | HY back wall | vertical wall (same flume) | Goda |",
              "|---|---|---|---|---|---|"]
    for p in ("p1", "p2"):
        if f"{p}_HY" not in runs:
            continue
        rr = runs[f"{p}_HY"]
        sc = rr["scene"]
        wm = sc["wavemaker"]
        L = rr["caisson"]["caissons"][0]["layout"]
        goda = waves.goda_wall(wm["height"], wm["period"], sc["water"]["depth"],
                               crest=L["z_top"] - L["swl"])["F"]
        fc = rr["caisson"]["caissons"][0]["forces"]
        wall = runs.get(f"{p}_wall")
        wv = f"{wall['wall']['F_max']:.0f}" if wall else "not run"
        lines.append(f"| {p} | {fc['total']['max']:.0f} | {fc['front']['max']:.0f} | "
                     f"{fc['back']['max']:.0f} | {wv} | {goda:.0f} |")
    lines.append("")
    # the horizontal parts and the hydrostatic balance
    lines += ["## Horizontal parts", "",
              "Window-mean dp averaged over each face's gauges (a formulation that loses the "
              "hydrostatic balance shows a drift here), and the extremes of dp on the chamber "
              "floor and the cover's underside (series low-passed to four harmonics).", "",
              "| cell | seaward mean | chamber floor mean | chamber floor min | cover max | back wall mean |",
              "|---|---|---|---|---|---|"]
    for cell, rr in runs.items():
        if "caisson" not in rr:
            continue
        fs = rr["caisson"]["caissons"][0]["face_stats"]
        lines.append(f"| {cell} | {fs['sea']['mean']:.0f} | {fs['floor']['mean']:.0f} | "
                     f"{fs['floor']['min']:.0f} | {fs['cover']['max']:.0f} | {fs['back']['mean']:.0f} |")
    lines.append("")
    # slots
    lines += ["## Flow through the slots", "",
              "Pressure drop dp_sea - dp_chamber at each slot's centre line against Bernoulli's "
              "1/2 rho u|u| from the MLS velocity in the middle of the slot, and the fit "
              "drop = a (1/2 rho u|u|) + b rho t_f du/dt over the window (HY runs).", "",
              "| cell | slot (z - SWL, m) | max |drop| (Pa) | max 1/2 rho u^2 (Pa) | max |u| (m/s) | a | b | R^2 |",
              "|---|---|---|---|---|---|---|---|"]
    for cell in ("p1_HY", "p2_HY"):
        if cell not in runs:
            continue
        for sl in runs[cell]["caisson"]["caissons"][0]["slots"]:
            lines.append(f"| {cell} | {sl['z']:+.3f} | {sl['drop_max']:.0f} | {sl['bernoulli_max']:.0f} | "
                         f"{sl['u_max']:.3f} | "
                         + " | ".join("-" if np.isnan(sl[k]) else f"{sl[k]:.2f}"
                                      for k in ("loss", "inertia", "r2")) + " |")
    lines.append("")
    # formulations and convergence
    lines += ["## Formulations and resolution", "",
              "RMS difference (Pa) of the dp profiles (each face at the instant of its own largest "
              "load) against the finest HY run of the same caisson, and the seaward dp at the "
              "point nearest the SWL at that instant.", "",
              "| cell | vs | seaward | front chamber | back wall | seaward dp at SWL (Pa) | wall s |",
              "|---|---|---|---|---|---|---|"]
    for p, finest in (("p1", "p1_HY_d36"), ("p2", "p2_HY_d42")):
        ref = runs.get(finest) or runs.get(f"{p}_HY")
        if ref is None:
            continue
        for cell, rr in runs.items():
            if not cell.startswith(p) or "caisson" not in rr or rr is ref:
                continue
            errs = " | ".join(f"{_profile_error(rr, ref, f):.1f}" for f in ("sea", "front", "back"))
            lines.append(f"| {cell} | {ref['cell']} | {errs} | {_swl_dp(rr):.0f} | "
                         f"{rr['summary']['wall_s']:.0f} |")
    lines.append("")
    # figures
    for p in ("p1", "p2"):
        forms = [RUNS / f"{p}_{f}" for f in ("HY", "AN", "MO") if f"{p}_{f}" in runs]
        if forms:
            out = DOCS / f"perforated_{p[1]}"
            out.mkdir(parents=True, exist_ok=True)
            for path in caisson_figures(forms, out):
                lines.append(f"![{path.stem}](perforated_{p[1]}/{path.name})")
                lines.append("")
        conv = [RUNS / c for c in (f"{p}_HY_d24", f"{p}_HY_d30", f"{p}_HY", f"{p}_HY_d36", f"{p}_HY_d42")
                if c in runs]
        if len(conv) > 1:
            out = DOCS / f"perforated_{p[1]}_convergence"
            out.mkdir(parents=True, exist_ok=True)
            for path in caisson_figures(conv, out):
                if "profiles" in path.name or "forces" in path.name:
                    lines.append(f"![{path.stem} (resolutions)](perforated_{p[1]}_convergence/{path.name})")
                    lines.append("")
    page = DOCS / "perforated.md"
    write_generated_page(page, "\n".join(lines) + "\n")
    (DOCS / "perforated.json").write_text(json.dumps(
        {c: {"summary": {k: r["summary"][k] for k in ("wall_s", "steps", "particles", "wall_returns",
                                                      "mass_drift", "particles_inside_solids")},
             "K_r": r["refl"]["K_r"], "K_r_pairs": r["refl"]["K_r_pairs"]} for c, r in runs.items()},
        indent=1))
    print(f"wrote {page}")


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--run", nargs="*", metavar="CELL", help="run the missing cells (all, or these)")
    args = ap.parse_args()
    RUNS.mkdir(parents=True, exist_ok=True)
    if args.run is not None:
        for cell in args.run or list(CELLS):
            if not done(cell):
                run_cell(cell)
        return
    report()


if __name__ == "__main__":
    main()
