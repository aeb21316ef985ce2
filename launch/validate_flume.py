"""Wave flume check (issue 6): generated height 3 L from the paddle, second-harmonic beating.

Runs the shipped ``wave_flume`` scene twice, with Madsen's second-order stroke
(wavemaker.order = 2) and with a plain sinusoidal one (order = 1), then analyses the wave
gauges over the last three periods:

* H at x = 3 L (crest-to-trough per period, mean of the periods) against the target;
* first- and second-harmonic amplitudes along the flume; the free second harmonic makes the
  latter beat with length 2 pi / |2k - k2|; its spread along x (std / mean) is the measure.

Each second harmonic is also split into bound and free parts (psph.analysis) and compared
with the full second-order theory (psph.waves.PistonSecondOrder).

    .venv/bin/python launch/validate_flume.py [--dx 0.01] [--with-full] [--replot [--wall S ...]]
    .venv/bin/python launch/validate_flume.py --beating [--strokes order1 madsen full] [--replot]
    .venv/bin/python launch/validate_flume.py --calibrated runs/validate_flume_gain114b

About 25 minutes per wave_flume run (2 ranks) at dx = 0.01 on the 2-core VM, 20 minutes per
wave_flume_beating run.  Writes docs/validation/flume.json and flume_harmonics.png,
flume_beating.json and .png (--beating), flume_gain.json (--calibrated), and the tables of
docs/validation/breakwater.md.
"""
import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from psph import waves  # noqa: E402
from psph.analysis import split_second_harmonic, wave_gauge_harmonics  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "validation"
H, T, D = 0.1, 0.8, 0.54


def run(order, dx, out, gain=None, scene="wave_flume", extra=()):
    bin_ = Path(sys.executable).parent
    cmd = [str(bin_ / "mpiexec"), "-n", "2", str(bin_ / "psph"), "run", scene, "--out", str(out),
           "--set", f"wavemaker.order={order}",
           *(["--set", f"numerics.dx={dx!r}"] if dx is not None else []),
           *(["--set", f"wavemaker.gain={gain!r}"] if gain is not None else []),
           *[a for e in extra for a in ("--set", e)],
           "--set", "output.progress_s=60", "--set", "output.particles=false"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    return time.perf_counter() - t0


def split(rows, k_free, x_max):
    """Bound and free second harmonic over the gauges at x <= x_max (psph.analysis)."""
    use = [r for r in rows if r["x"] <= x_max + 1e-9]
    s = split_second_harmonic([r["x"] for r in use], [complex(*r["c1"]) for r in use],
                              [complex(*r["c2"]) for r in use], k_free)
    return {"x_max": x_max, "k_free": k_free, "b": [s["b"].real, s["b"].imag],
            "F": [s["F"].real, s["F"].imag], "F_abs": abs(s["F"]), "bound": s["bound"],
            "ratio": s["ratio"], "residual": s["residual"]}


def best_k_free(rows, x_max, k2):
    """The free wavenumber that fits best within 0.6-1.2 k2 (a steep carrier shifts it)."""
    ks = np.linspace(0.6 * k2, 1.2 * k2, 241)
    return float(min(ks, key=lambda kf: split(rows, kf, x_max)["residual"]))


# paddle stroke: wavemaker.order, other settings, label, line style
STROKES = {"order1": (1, (), "sinusoidal (order 1)", "--"),
           "madsen": (2, ("wavemaker.second_order=madsen",), "Madsen (order 2)", "-"),
           "full": (2, ("wavemaker.second_order=full",), "full second order (evanescent modes)", "-.")}
# wave_flume run folders (and flume.json keys), named before second_order existed
DEEP_DIRS = {"madsen": "order2", "order1": "order1", "full": "full"}


def theory_free(theory, stroke, H, T, D):
    """The free second harmonic (complex, m) that ``theory`` (PistonSecondOrder) predicts."""
    X2 = {"order1": 0.0, "madsen": 1j * waves.madsen_second_harmonic(H, T, D),
          "full": theory.stroke}[stroke]
    return theory.free_wave(X2)


def beating(args):
    """wave_flume_beating: the free second harmonic of each stroke against theory."""
    runs = Path(args.runs or ROOT / "runs" / "beating")
    names = [n for n in STROKES if args.replot and (runs / n / "gauges.csv").exists()
             or not args.replot and n in args.strokes]
    walls = {}
    old = {}
    if (DOCS / "flume_beating.json").exists():
        old = json.loads((DOCS / "flume_beating.json").read_text())
    for n in names:
        if not args.replot:
            order, extra = STROKES[n][:2]
            walls[n] = run(order, None, runs / n, scene="wave_flume_beating", extra=extra)
        else:
            walls[n] = old.get(n, {}).get("wall_s")
    if args.wall:
        walls.update(dict(zip(names, args.wall)))
    sc = json.loads((runs / names[0] / "summary.json").read_text())["resolved_scene"]
    Hb, Tb, Db = sc["wavemaker"]["height"], sc["wavemaker"]["period"], sc["water"]["depth"]
    k = waves.wavenumber(Tb, Db)
    k2 = waves.wavenumber(Tb / 2, Db)
    theory = waves.PistonSecondOrder(Hb, Tb, Db)
    res = {"H": Hb, "T": Tb, "d": Db, "kd": k * Db, "k2": k2,
           "beat_length": 2 * math.pi / abs(k2 - 2 * k), "bound_stokes2": theory.bound}
    fig, ax = plt.subplots(figsize=(8, 3.8))
    for n in names:
        label, style = STROKES[n][2:]
        summary = json.loads((runs / n / "summary.json").read_text())
        t_end = summary["t_end"]
        rows = wave_gauge_harmonics(runs / n, Tb, 3)
        # the free wave starts with the ramp (one period) and travels at its group velocity
        x_max = min(rows[-1]["x"], waves.group_velocity(Tb / 2, Db) * (t_end - 3 * Tb - Tb / 2))
        sp = split(rows, k2, x_max)
        pred = theory_free(theory, n, Hb, Tb, Db)
        res[n] = {"rows": rows, "window": [t_end - 3 * Tb, t_end], "split": sp,
                  "predicted_F": [pred.real, pred.imag], "predicted_ratio": abs(pred) / theory.bound,
                  "wall_s": walls.get(n)}
        print(f"{label}: free 2nd harmonic |F| = {1e3 * sp['F_abs']:.2f} mm "
              f"(arg {math.degrees(math.atan2(sp['F'][1], sp['F'][0])):+.0f} deg), "
              f"{100 * sp['ratio']:.0f} % of the bound {1e3 * sp['bound']:.2f} mm; theory "
              f"{1e3 * abs(pred):.2f} mm (arg {math.degrees(np.angle(pred)):+.0f} deg, "
              f"{100 * abs(pred) / theory.bound:.0f} %); residual {1e3 * sp['residual']:.2f} mm, "
              f"x <= {x_max:.2f} m")
        x = np.array([r["x"] for r in rows])
        line, = ax.plot(x, [1e3 * r["a2"] for r in rows], style, marker="o", ms=3,
                        label=label)
        c1 = np.array([complex(*r["c1"]) for r in rows])
        ax.plot(x, 1e3 * np.abs(theory.bound / (Hb / 2) ** 2 * c1 * c1 + pred * np.exp(1j * k2 * x)),
                ":", color=line.get_color(), lw=1.2)
    ax.set_xlabel("x from the paddle (m)")
    ax.set_ylabel("second-harmonic amplitude (mm)")
    ax.set_title(f"wave_flume_beating: H = {Hb} m, T = {Tb} s, d = {Db} m (kd = {k * Db:.2f}); "
                 f"dotted: theory", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(DOCS / "flume_beating.png", dpi=110)
    (DOCS / "flume_beating.json").write_text(json.dumps(res, indent=1))
    write_beating_table(res, names)


def replace_section(tag, lines):
    """Put ``lines`` between the ``<!-- tag:begin/end -->`` markers of breakwater.md."""
    page = DOCS / "breakwater.md"
    text = page.read_text()
    begin, end = f"<!-- {tag}:begin -->", f"<!-- {tag}:end -->"
    if begin in text:
        head, rest = text.split(begin, 1)
        _, tail = rest.split(end, 1)
        page.write_text(head + begin + "\n" + "\n".join(lines) + "\n" + end + tail)


def write_beating_table(res, names):
    """The beating section of docs/validation/breakwater.md, between its markers."""
    lines = [f"`wave_flume_beating`: H = {res['H']} m, T = {res['T']} s, d = {res['d']} m "
             f"(kd = {res['kd']:.2f}), dx = 0.01 m, AN, alpha = 0.002, 2 ranks; last 3 periods. "
             f"F is the free second harmonic from the split c2 = b c1^2 + F exp(i k2 x) "
             f"(`psph.analysis.split_second_harmonic`, linear k2); theory is "
             f"`psph.waves.PistonSecondOrder` (bound part {1e3 * res['bound_stokes2']:.2f} mm, "
             f"beat length {res['beat_length']:.2f} m).", "",
             "| paddle stroke | run time (s) | measured free F (mm) | F / bound | theory F (mm) "
             "| theory F / bound | fit residual (mm) |",
             "|---|---|---|---|---|---|---|"]
    for n in names:
        r = res[n]
        sp = r["split"]
        pred = complex(*r["predicted_F"])
        arg = math.degrees(math.atan2(sp["F"][1], sp["F"][0]))
        wall = f"{r['wall_s']:.0f}" if r.get("wall_s") else "-"
        lines.append(f"| {STROKES[n][2]} | {wall} | {1e3 * sp['F_abs']:.2f} at {arg:+.0f} deg | "
                     f"{100 * sp['ratio']:.0f} % | {1e3 * abs(pred):.2f} at "
                     f"{math.degrees(np.angle(pred)):+.0f} deg | {100 * r['predicted_ratio']:.0f} % | "
                     f"{1e3 * sp['residual']:.2f} |")
    lines += ["", "![second harmonic along the flume, three strokes](flume_beating.png)"]
    replace_section("beating", lines)


def calibrated(run_dir, wall_s=None):
    """One wave_flume run (a calibrated stroke): H along the flume, H at 3 L, the run's
    counts; writes flume_gain.json."""
    run_dir = Path(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    rows = wave_gauge_harmonics(run_dir, T, 3)
    L = waves.wavelength(T, D)
    at3 = min(rows, key=lambda r: abs(r["x"] - 3 * L))
    band = [r["H"] for r in rows if 1.0 <= r["x"] <= 3.0 + 1e-9]
    res = {"run": str(run_dir), "gain": summary["resolved_scene"]["wavemaker"]["gain"],
           "window": [summary["t_end"] - 3 * T, summary["t_end"]], "x_3L": at3["x"],
           "H_3L": at3["H"], "H_3L_error": at3["H"] / H - 1,
           "H_1_to_3m": [min(band), max(band), float(np.mean(band))], "rows": rows,
           "summary": {k: summary.get(k) for k in ("status", "t_end", "steps", "dt_mean",
                                                   "wall_returns", "escaped", "mass_drift")},
           "wall_s": wall_s or summary.get("wall_s")}
    (DOCS / "flume_gain.json").write_text(json.dumps(res, indent=1))
    print(f"gain {res['gain']}: H at x = {at3['x']:.2f} m = {at3['H']:.4f} m "
          f"({100 * res['H_3L_error']:+.1f} %); H over 1-3 m {min(band):.4f}-{max(band):.4f} m, "
          f"mean {np.mean(band):.4f} m; window {res['window'][0]:.2f}-{res['window'][1]:.2f} s; "
          f"{summary['status']}, escaped {summary.get('escaped')}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calibrated", metavar="DIR",
                    help="analyse one wave_flume run (e.g. with wavemaker.gain) into flume_gain.json")
    ap.add_argument("--dx", type=float, default=0.01)
    ap.add_argument("--runs", default=None, help="run folder (default runs/validate_flume, "
                    "or runs/beating with --beating)")
    ap.add_argument("--beating", action="store_true",
                    help="the wave_flume_beating scene with the strokes of --strokes")
    ap.add_argument("--strokes", nargs="+", default=list(STROKES), choices=list(STROKES))
    ap.add_argument("--with-full", action="store_true",
                    help="wave_flume: also run wavemaker.second_order = full")
    ap.add_argument("--gain", type=float, default=None,
                    help="override wavemaker.gain (default: the scene's value)")
    ap.add_argument("--replot", action="store_true")
    ap.add_argument("--wall", type=float, nargs="+", metavar="S",
                    help="with --replot: run times to report (runs continued from checkpoints): "
                    "ORDER2_S ORDER1_S, or one per stroke with --beating")
    args = ap.parse_args()
    if args.calibrated:
        return calibrated(args.calibrated, args.wall[0] if args.wall else None)
    if args.beating:
        return beating(args)
    runs = Path(args.runs or ROOT / "runs" / "validate_flume")
    if not args.replot:
        cases = [s for s in DEEP_DIRS if s != "full" or args.with_full]
        walls = {DEEP_DIRS[s]: run(STROKES[s][0], args.dx, runs / DEEP_DIRS[s], args.gain,
                                   extra=STROKES[s][1]) for s in cases}
    else:
        cases = [s for s in DEEP_DIRS if (runs / DEEP_DIRS[s] / "gauges.csv").exists()]
        old = json.loads((DOCS / "flume.json").read_text())
        walls = {DEEP_DIRS[s]: old[DEEP_DIRS[s]].get("wall_s")
                 if isinstance(old.get(DEEP_DIRS[s]), dict) else None for s in cases}
        if args.wall:
            walls.update(dict(zip([DEEP_DIRS[s] for s in cases], args.wall)))
    L = waves.wavelength(T, D)
    k = 2 * math.pi / L
    k2 = waves.wavenumber(T / 2, D)
    beat = 2 * math.pi / abs(2 * k - k2)
    st3 = waves.stokes3(H, T, D)
    bound2 = st3["eps"] ** 2 * st3["B22"] / st3["k"]
    theory = waves.PistonSecondOrder(H, T, D)
    res = {"L": L, "beat_length": beat, "bound_a2_stokes3": bound2, "dx": args.dx,
           "H_over_dx": H / args.dx, "k2": k2,
           "theory_free_order1": [theory.spurious.real, theory.spurious.imag],
           "theory_free_madsen": [(f := theory_free(theory, "madsen", H, T, D)).real, f.imag],
           "theory_bound": theory.bound, "theory_k2a": k2 * H / 2}
    summary = json.loads((runs / "order2" / "summary.json").read_text())
    t_end = summary["t_end"]
    res["gain"] = summary["resolved_scene"]["wavemaker"].get("gain", 1.0)  # older runs lack it
    res["window"] = [t_end - 3 * T, t_end]
    for stroke in cases:
        name = DEEP_DIRS[stroke]
        rows = wave_gauge_harmonics(runs / name, T, 3)
        at3 = min(rows, key=lambda r: abs(r["x"] - 3 * L))
        near = [r for r in rows if r["x"] <= 1.8]
        a2 = np.array([r["a2"] for r in near])
        kf = best_k_free(rows, 1.8, k2)
        res[name] = {"rows": rows, "x_3L": at3["x"], "H_3L": at3["H"],
                     "H_3L_error": at3["H"] / H - 1,
                     "a2_mean_near": float(a2.mean()),
                     "a2_spread_near": float(a2.std() / a2.mean()),
                     "split_linear_k2": split(rows, k2, 1.8),
                     "split_best_k": split(rows, kf, 1.8),
                     "theory_F_abs": abs(theory_free(theory, stroke, H, T, D)),
                     "wall_s": walls.get(name)}
        for key in ("split_linear_k2", "split_best_k"):
            sp = res[name][key]
            print(f"  {key}: k_free = {sp['k_free']:.2f} 1/m, |F| = {1e3 * sp['F_abs']:.2f} mm "
                  f"({100 * sp['ratio']:.0f} % of the bound {1e3 * sp['bound']:.2f} mm), "
                  f"residual {1e3 * sp['residual']:.2f} mm")
        print(f"{name}: H at x = {at3['x']:.2f} m (3 L = {3 * L:.2f} m) = {at3['H']:.4f} m "
              f"({100 * (at3['H'] / H - 1):+.1f} % of target); second harmonic for x <= 1.8 m: "
              f"mean {a2.mean() * 1e3:.2f} mm, spread {100 * a2.std() / a2.mean():.0f} % "
              f"(bound Stokes-3 value {bound2 * 1e3:.2f} mm; beat length {beat:.3f} m)")
    DOCS.mkdir(parents=True, exist_ok=True)
    (DOCS / "flume.json").write_text(json.dumps(res, indent=1))
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for stroke in cases:
        _, _, lab, style = STROKES[stroke]
        rows = res[DEEP_DIRS[stroke]]["rows"]
        x = [r["x"] for r in rows]
        axes[0].plot(x, [r["H"] for r in rows], style, marker="o", ms=3, label=lab)
        axes[1].plot(x, [1e3 * r["a2"] for r in rows], style, marker="o", ms=3, label=lab)
    axes[0].axhline(H, color="k", lw=0.6)
    axes[0].axhspan(0.95 * H, 1.05 * H, color="0.9", zorder=-1)
    axes[0].axvline(3 * L, color="k", lw=0.6, ls=":")
    axes[0].set_ylabel("wave height H (m), last 3 periods")
    axes[1].axhline(1e3 * bound2, color="k", lw=0.6, label="bound 2nd harmonic (Stokes 3)")
    axes[1].set_ylabel("second-harmonic amplitude (mm)")
    for ax in axes:
        ax.set_xlabel("x from the paddle (m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"wave flume: H = {H} m, T = {T} s, d = {D} m, dx = {args.dx} m (H/dx = {H / args.dx:.0f})")
    fig.tight_layout()
    fig.savefig(DOCS / "flume_harmonics.png", dpi=110)
    write_table(res, cases)


def write_table(res, cases):
    """The flume section of docs/validation/breakwater.md, between its markers."""
    lines = [f"`wave_flume`: H = {H} m, T = {T} s, d = {D} m (L = {res['L']:.3f} m), dx = "
             f"{res['dx']} m (H/dx = {res['H_over_dx']:.0f}), AN, alpha = 0.002, 2 ranks. H is the "
             f"mean crest-to-trough height of the last 3 periods (t = {res['window'][0]:.1f}-"
             f"{res['window'][1]:.1f} s); stroke gain {res['gain']}; a2 is the "
             f"second-harmonic amplitude of eta from a fit over the same window.", "",
             "| paddle stroke | run time (s) | H at x = 3 L (m) | error vs 0.1 m "
             "| a2 mean, x <= 1.8 m (mm) | a2 spread along x (std/mean) "
             "| free F at the best k_free (mm) | second-order theory F (mm) |",
             "|---|---|---|---|---|---|---|---|"]
    for stroke in cases:
        r = res[DEEP_DIRS[stroke]]
        name = STROKES[stroke][2]
        wall = f"{r['wall_s']:.0f}" if r.get("wall_s") else "-"
        lines.append(f"| {name} | {wall} | {r['H_3L']:.4f} (x = {r['x_3L']:.2f} m) | "
                     f"{100 * r['H_3L_error']:+.1f} % | {1e3 * r['a2_mean_near']:.2f} | "
                     f"{100 * r['a2_spread_near']:.0f} % | {1e3 * r['split_best_k']['F_abs']:.2f} "
                     f"(k_free = {r['split_best_k']['k_free']:.1f} 1/m) | {1e3 * r['theory_F_abs']:.2f} |")
    lines += ["", f"Bound second harmonic of the target (Stokes 3rd order): "
              f"{1e3 * res['bound_a2_stokes3']:.2f} mm. Beat length of a free second harmonic "
              f"against the bound one: 2 pi / |2k - k2| = {res['beat_length']:.3f} m. The free "
              f"second harmonic travels at its own group velocity (about 0.31 m/s), so by the "
              f"start of the window it has reached about {0.31 * res['window'][0]:.1f} m; the "
              f"spread is taken over x <= 1.8 m. F: `split_second_harmonic` over x <= 1.8 m "
              f"with the free wavenumber that fits best in 0.6-1.2 k2 (linear k2 = "
              f"{res['k2']:.2f} 1/m); theory: `PistonSecondOrder`.",
              "", "![wave height and second harmonic along the flume](flume_harmonics.png)"]
    replace_section("flume", lines)


if __name__ == "__main__":
    main()
