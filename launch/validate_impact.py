"""Impact loads: the Lobovsky et al. (2014) dam break at three resolutions, three
formulations, on 1 and 2 ranks, and each candidate cause of the impact ringing moved one at a
time from the shipped scene's settings.

    python launch/validate_impact.py --run                  # the runs (runs/impact/NAME)
    python launch/validate_impact.py --run --only large_H20 # some of them
    python launch/validate_impact.py --run --psph TREE      # ... with the psph of TREE
    python launch/validate_impact.py --run --only ensemble  # the wall contact's realisations
    python launch/validate_impact.py                        # writes docs/validation/impact.md

Each run is ``psph run dam_break --set ...`` in a subprocess (finished runs are kept); the
metrics are :func:`psph.impact.run_metrics`, the figure :func:`psph.plots.impact_figure`.
"""
import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from performance import run_psph  # noqa: E402  (launch/: the psph of a tree, in a subprocess)
from psph import impact, plots  # noqa: E402
from psph.io.output import write_generated_page  # noqa: E402
from psph.sweep import ensemble, realisation_settings  # noqa: E402

RUNS = ROOT / "runs" / "impact"
DOCS = ROOT / "docs" / "validation"
#: snapshots every 0.02 s for the front position; no progress lines
COMMON = ["output.snapshot_dt=0.02", "output.progress_s=600", "output.checkpoint_wall_s=600"]
H = 0.3

#: name -> (ranks, --set overrides of the shipped scene, what the row varies)
CONFIGS = {
    "base": (1, [], "the shipped scene: MO, Gaussian h = 4/3 dx, H/40, CFL 1.8, lone_support 0.25"),
    "AN": (1, ["numerics.diffusion=AN"], "formulation"),
    "HY": (1, ["numerics.diffusion=HY"], "formulation (MO zone at the right wall)"),
    "H20": (1, [f"numerics.dx={H / 20}"], "resolution"),
    "H80": (1, [f"numerics.dx={H / 80}"], "resolution"),
    "base_2ranks": (2, [], "ranks"),
    "H20_2ranks": (2, [f"numerics.dx={H / 20}"], "ranks"),
    "H80_2ranks": (2, [f"numerics.dx={H / 80}"], "ranks"),
    "alpha0.05": (1, ["numerics.alpha=0.05"], "artificial viscosity"),
    "alpha0.1": (1, ["numerics.alpha=0.1"], "artificial viscosity"),
    "delta0.2": (1, ["numerics.delta=0.2"], "density diffusion strength"),
    "xsph0": (1, ["numerics.xsph=0"], "XSPH"),
    "cfl1": (1, ["numerics.cfl=1.0"], "time step"),
    "c0x2": (1, ["physics.u_max=6.86"], "sound speed (c0 doubled)"),
    "wendland": (1, ["numerics.kernel=wendland", "numerics.h_over_dx=2"], "kernel"),
    "friction": (1, ["numerics.wall_friction=smooth"], "wall friction (smooth wall's log law)"),
}
#: the 0.6 m column in the 3.22 m tank (dam_break_large): name -> (ranks, --set overrides)
LARGE = {f"large_H{n}" + ("_2ranks" if r > 1 else ""): (r, [f"numerics.dx={0.6 / n}"])
         for n in (20, 40, 80) for r in (1, 2)}
#: realisations of the shipped scene: variant -> (what it varies, --set overrides); the wall
#: contact at the scene's 0.06, none and the piston flumes' 0.3, the lone-particle rule off,
#: the Wendland kernel at h = 2 dx (the same support radius, 4 dx, as the Gaussian's 3 h at
#: h = 4/3 dx), CFL 1 and the smooth wall's friction
REALISATIONS = 4
WENDLAND = ["numerics.kernel=wendland", "numerics.h_over_dx=2"]
FRICTION = ["numerics.wall_friction=smooth"]
NO_LONE = ["numerics.lone_support=0"]
VARIANTS = {"contact0.06": ("the scene (kappa 0.06, lone_support 0.25)", []),
            "scene_H80": ("the same at H/80", [f"numerics.dx={H / 80}"]),
            "contact0": ("kappa 0", ["numerics.wall_contact=0"]),
            "contact0.3": ("kappa 0.3", ["numerics.wall_contact=0.3"]),
            "nolone": ("the scene without the lone-particle rule (lone_support 0)", NO_LONE),
            "wendland": ("Wendland, h = 2 dx", WENDLAND),
            "wendland_H20": ("the same at H/20", WENDLAND + [f"numerics.dx={H / 20}"]),
            "wendland_H80": ("the same at H/80", WENDLAND + [f"numerics.dx={H / 80}"]),
            "wendland_nolone": ("Wendland, h = 2 dx, without the lone-particle rule",
                                WENDLAND + NO_LONE),
            "cfl1": ("the scene at CFL 1", ["numerics.cfl=1.0"]),
            "friction": ("the scene with wall friction", FRICTION),
            "wendland_friction": ("Wendland, h = 2 dx, with wall friction", WENDLAND + FRICTION)}
#: realisations of a variant other than REALISATIONS (an H/80 run costs six of H/40)
VARIANT_REALISATIONS = {"scene_H80": 2, "wendland_H80": 2}
ENSEMBLE = {v: [f"{v}_r{k}" for k in range(1, VARIANT_REALISATIONS.get(v, REALISATIONS) + 1)]
            for v in VARIANTS}
ENSEMBLE_RUNS = {
    name: (1, VARIANTS[v][1] + realisation_settings(k))
    for v, names in ENSEMBLE.items() for k, name in enumerate(names, 1)}
#: every run: name -> (ranks, --set overrides of its scene)
SPECS = {name: spec[:2] for name, spec in CONFIGS.items()} | LARGE | ENSEMBLE_RUNS
#: the ensemble table's metrics: (label, key in psph.impact.run_metrics, format)
ENSEMBLE_METRICS = (("band, wall", "mean_band", ".3f"), ("band, inside", "inner_mean_band", ".3f"),
                    ("RMS, wall", "mean_rms", ".2f"),
                    ("max after impact, wall", "mean_after_max", ".2f"),
                    ("max after impact, inside", "inner_mean_after_max", ".2f"),
                    ("peak, wall", "mean_peak", ".2f"),
                    ("ring, wall", "mean_ring", ".3f"), ("plateau, wall", "mean_plateau", ".2f"),
                    ("front error", "front_error", ".3f"),
                    ("front: best delay (t*), its error", "front_delay", ".2f"),
                    ("run-up, sheet (H)", "runup_sheet", ".2f"),
                    ("run-up, top (H)", "runup_top", ".2f"))


def run(tree, names):
    for name in names:
        scene = "dam_break_large" if name in LARGE else "dam_break"
        ranks, sets = SPECS[name]
        d = RUNS / name
        if (d / "summary.json").exists():
            continue
        args = ["run", scene, "--out", str(d)]
        for s in COMMON + sets:
            args += ["--set", s]
        run_psph(tree, args, ranks=ranks)


def _f(v, fmt=".2f"):
    return "-" if v is None or v != v else format(v, fmt)


def page(rows):
    lines = ["# Impact loads: the Lobovsky et al. (2014) dam break", "",
             "Generated by `launch/validate_impact.py` (metrics: `psph.impact`, "
             "docs/validation/impact.json). Sensors 2-4 on the downstream wall (z = 15, 30, "
             "80 mm), p* = p / (rho g H), t* = t sqrt(g/H), H = 0.3 m; experiment: median and "
             "2.5-97.5 % band over about 100 repetitions. Values are means over the three "
             "sensors; `exp` columns are the experiment's.", "",
             "| run | varies | ranks | status | wall s | steps | wall returns | "
             "band: wall, inside | RMS: wall, inside | "
             "peak (exp 97.5 %) | max after impact: wall, inside (exp 97.5 %) | "
             "ring: wall, inside (exp) | "
             "plateau (exp) | arrival t* (exp) | front error |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, (ranks, _, what) in CONFIGS.items():
        m = rows.get(name)
        if m is None:
            lines.append(f"| {name} | {what} | {ranks} | not run | | | | | | | | | | | |")
            continue
        lines.append(
            f"| {name} | {what} | {ranks} | {m['status']} | {_f(m['wall_s'], '.1f')} | "
            f"{m['steps']} | {m.get('wall_returns', '-')} | {_f(m.get('mean_band'), '.3f')}, "
            f"{_f(m.get('inner_mean_band'), '.3f')} | "
            f"{_f(m.get('mean_rms'))}, {_f(m.get('inner_mean_rms'))} | "
            f"{_f(m.get('mean_peak'), '.1f')} ({_f(m.get('mean_exp_peak_hi'))}) | "
            f"{_f(m.get('mean_after_max'), '.1f')}, {_f(m.get('inner_mean_after_max'), '.1f')} "
            f"({_f(m.get('mean_exp_after_hi'))}) | "
            f"{_f(m.get('mean_ring'))}, {_f(m.get('inner_mean_ring'))} "
            f"({_f(m.get('mean_exp_ring'), '.3f')}) | "
            f"{_f(m.get('mean_plateau'))} ({_f(m.get('mean_exp_plateau'))}) | "
            f"{_f(m.get('mean_t_arrival'))} ({_f(m.get('mean_exp_t_arrival'))}) | "
            f"{_f(m.get('front_error'), '.3f')} |")
    lines += ["", "Per sensor, the shipped scene (`base`), on the wall and 15 mm inside:", "",
              "| sensor | where | band | RMS | peak at t* | exp peak (97.5 %) at t* | ring | "
              "plateau | exp plateau |", "|---|---|---|---|---|---|---|---|---|"]
    base = rows.get("base", {})
    for where, group in (("wall", "sensors"), ("inside", "inner")):
        for name, m in base.get(group, {}).items():
            lines.append(f"| {name} | {where} | {m['band']:.3f} | {m['rms']:.2f} | "
                         f"{m['peak']:.1f} at {m['t_peak']:.2f} | {m['exp_peak']:.2f} "
                         f"({m['exp_peak_hi']:.2f}) at {m['exp_t_peak']:.2f} | "
                         f"{m['ring']:.2f} | {m['plateau']:.2f} | {m['exp_plateau']:.2f} |")
    lines += ["", "![p* at sensors 2-4 against the experiment's band](impact_sensors.png)", "",
              "## The 0.6 m column in the 3.22 m tank (`dam_break_large`)", "",
              "No experiment: the gauge on the wall at z = 0.16 m and the one 20 mm inside "
              "(p* with H = 0.6 m), and the front against Lobovsky's in the same scaled "
              "units.", "",
              "| run | ranks | status | wall s | steps | wall returns | peak, wall | "
              "max after impact, wall | ring: wall, inside | plateau: wall, inside | "
              "front error |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, (ranks, _) in LARGE.items():
        m = rows.get(name)
        if m is None:
            lines.append(f"| {name} | {ranks} | not run | | | | | | | | |")
            continue
        wall, inner = m["gauges"].get("wall", {}), m["gauges"].get("wall_inner", {})
        lines.append(
            f"| {name} | {ranks} | {m['status']} | {_f(m['wall_s'], '.1f')} | {m['steps']} | "
            f"{m.get('wall_returns', '-')} | {_f(wall.get('peak'), '.1f')} | "
            f"{_f(wall.get('after_max'), '.1f')} | {_f(wall.get('ring'))}, "
            f"{_f(inner.get('ring'))} | {_f(wall.get('plateau'))}, {_f(inner.get('plateau'))} | "
            f"{_f(m.get('front_error'), '.3f')} |")
    lines += [""] + ensemble_section(rows)
    return "\n".join(lines)


def _pm(stat, fmt):
    """``mean +- std`` of one :func:`psph.sweep.ensemble` entry."""
    return f"{_f(stat['mean'], fmt)} +- {_f(stat['std'], fmt)}"


def ensemble_section(rows):
    """The table of the realisations: mean +- std over each variant's runs."""
    exp_after = _f(rows.get("base", {}).get("mean_exp_after_hi"))
    lines = ["## Realisations: the wall contact, the lone-particle rule, the kernel and the "
             "wall friction", "",
             "The shipped scene (`base`: wall contact kappa 0.06, lone particles in tension set "
             "to rho0 at `numerics.lone_support = 0.25`) and its variants: kappa "
             "(`numerics.wall_contact`) none and the piston flumes' 0.3, the lone-particle rule "
             "off, the Wendland kernel at h = 2 dx (`numerics.kernel = \"wendland\"`, "
             "`numerics.h_over_dx = 2`), CFL 1 (`numerics.cfl = 1`), the smooth wall's friction "
             "(`numerics.wall_friction = \"smooth\"`), several realisations each: the runs "
             "start with every particle moved by up to 1e-3 dx, a seed per realisation "
             "(`psph.sweep.realisation_settings`, `initial.perturbation`), which changes "
             "nothing of the model and gives another draw of the chaotic run-up. Mean +- standard "
             "deviation over the realisations; wall returns and particles removed (thrown out "
             "of the tank) per run; the run-up on the right wall (`psph.impact.runup`, from the "
             "snapshots every 0.02 s) over H. The experiment's 97.5 % curve's largest value in "
             f"the 0.1 s after the impact (mean over the sensors) is {exp_after}.", "",
             "| variant | runs | wall returns / removed | "
             + " | ".join(m[0] for m in ENSEMBLE_METRICS)
             + " |", "|---|---|---|" + "---|" * len(ENSEMBLE_METRICS)]
    for variant, names in ENSEMBLE.items():
        label = VARIANTS[variant][0]
        ms = [rows[n] for n in names if n in rows]
        done = [m for m in ms if m["status"] == "completed"]
        if not done:
            lines.append(f"| {label} | {len(ms)}, none completed | |"
                         + " |" * len(ENSEMBLE_METRICS))
            continue
        stats = ensemble(done, [m[1] for m in ENSEMBLE_METRICS] + ["front_delay_error"])
        # the delay's column also gives the error left at that delay
        cells = [_pm(stats[key], fmt)
                 + (f"; {_pm(stats['front_delay_error'], '.3f')}" if key == "front_delay" else "")
                 for _, key, fmt in ENSEMBLE_METRICS]
        returns = ", ".join(f"{m.get('wall_returns', '-')} / {m.get('escaped', '-')}"
                            for m in ms)
        failed = len(ms) - len(done)
        runs = f"{len(ms)}" + (f", {failed} failed (not in the means)" if failed else "")
        lines.append(f"| {label} | {runs} | {returns} | " + " | ".join(cells) + " |")
    lines.append("")
    return lines


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", action="store_true", help="make the runs that are missing")
    ap.add_argument("--psph", default=str(ROOT), help="the psph checkout to run")
    ap.add_argument("--only", help="comma-separated configurations (default: all)")
    args = ap.parse_args()
    every = list(SPECS)
    names = args.only.split(",") if args.only else every
    if names == ["ensemble"]:
        names = list(ENSEMBLE_RUNS)
    if args.run:
        run(Path(args.psph), names)
        return 0
    rows = {n: impact.run_metrics(RUNS / n) for n in every
            if (RUNS / n / "summary.json").exists() and (RUNS / n / "gauges.csv").exists()}
    (DOCS / "impact.json").write_text(json.dumps(rows, indent=1) + "\n")
    shown = [n for n in ("base", "AN", "HY", "wendland", "friction", "H80") if n in rows]
    plots.impact_figure([RUNS / n for n in shown], shown, DOCS / "impact_sensors.png")
    write_generated_page(DOCS / "impact.md", page(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
