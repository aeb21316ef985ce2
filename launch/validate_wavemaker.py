"""The wavemaker: active absorption over 40 periods, and a 200-period irregular sea.

    python launch/validate_wavemaker.py --run         # three runs, d/20, about 10 min each on 2 cores
    python launch/validate_wavemaker.py --irregular   # irregular_flume, about 15 min on 2 cores
    python launch/validate_wavemaker.py --lone [CASE] # 45 lone-wave runs, about 80 min on 2 cores
    python launch/validate_wavemaker.py --packet      # six packet-flume runs, 8-30 min each on one core
    python launch/validate_wavemaker.py --trains      # two lone-wave trains, 5 min on one core
    python launch/validate_wavemaker.py --drift [NAME]  # three progressive-flume runs, 5-10 min each
    python launch/validate_wavemaker.py               # docs/validation/wavemaker.md + figures

Absorption: the shipped vertical_breakwater_small at d/20 with t_end = 40 T and wave gauges
at x = 0.3 m and 0.5 m (the absorber's), 0.62 and 0.8 m (the paddle's reflection), with a
rigid paddle, the two-gauge (separating) absorber, and the same cancelling SHARE of each
reflected wave.  Irregular:
the shipped irregular_flume.  Lone wave: irregular_flume with a regular first-order wave
(T = 0.8 s, H = 0.02 m, 30 s) and 21 wave gauges over 0.5-4.5 m, in five realisations that
differ only in the paddle's thickness (0.35-0.6 m, beyond the water's reach of its back face:
round-off), for five settings, and one run with a 0.25 m paddle, whose back face's ghosts
the water does reach.  The analysis is psph.analysis
(harmonic_drift, paddle_reflection, sea_state, incident_reflected_spectrum, spatial_decay).
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from psph import analysis  # noqa: E402
from psph.io.output import write_generated_page  # noqa: E402
from psph import scene as scenes  # noqa: E402

RUNS = ROOT / "runs" / "validation" / "wavemaker"
DOCS = ROOT / "docs" / "validation"
PERIODS = 40
GAUGES = {"wg_paddle": 0.3, "wg_a": 0.5, "wg_b": 0.62, "wg_c": 0.8}
SEPARATING = ["wavemaker.absorption=separation", "wavemaker.absorption_gauge=wg_paddle",
              "wavemaker.absorption_gauge_far=wg_a"]
# "scaled": the separating absorber cancelling only SHARE of each reflected wave.  SHARE is
# 1 + Re R of the separating absorber's re-reflection R = -0.258 - 0.024i (a d/20 run of the
# same scene): what the paddle, held still, itself reflects if the correction's wave is
# exact; the report prints the separating case's 1 + Re R beside it
SHARE = {20: 0.74, 30: 0.87}
# the absorption runs: d/20 (dx = 2 m / 74) and the scene's own d/30 (2 m / 111).  At d/30
# the absorbing paddle's foot needs the wall contact of the other piston flumes (0.3): without
# it the separating absorber at gain 0.9 blew up there at t = 21.5 s (wavemaker.md)
ABSORPTION_DX = {20: 2.0 / 74, 30: 2.0 / 111}
ABSORPTION_SETS = {20: [], 30: ["numerics.wall_contact=0.3"]}
# run name: (paddle, d/dx, --set overrides)
CASES = {}
for _n in ABSORPTION_DX:
    _tag = "" if _n == 20 else f"_d{_n}"
    CASES["reflecting" + _tag] = ("reflecting", _n, ABSORPTION_SETS[_n])
    CASES["separating" + _tag] = ("separating", _n, ABSORPTION_SETS[_n] + SEPARATING)
    if SHARE[_n] is not None:
        CASES["scaled" + _tag] = ("scaled", _n, ABSORPTION_SETS[_n] + SEPARATING
                                  + [f"wavemaker.absorption_gain={SHARE[_n]}"])
IRREGULAR = RUNS / "irregular"
ANALYSIS_START = 20.0  # s: the ramp (2 Tp) and the front's travel to the gauges
GAIN_BANDS = [(0.4, 0.6), (0.6, 0.75), (0.75, 0.9), (0.9, 1.1), (1.1, 1.4), (1.4, 1.8)]
PEAK_BAND = (0.75, 0.9)  # Hz, around fp = 0.83 Hz
GAIN_WINDOW = 40.0  # s
LONE = RUNS / "lone"
LONE_WAVE = ["wavemaker.type=piston", "wavemaker.height=0.02", "wavemaker.period=0.8",
             "wavemaker.order=1", "time.t_end=30"]
# the start of the cases marked with it: the square lattice (the scene packs and settles)
LATTICE = ["initial.packing=slopes", "initial.settle=0"]
GAUSS = ["numerics.kernel=gaussian", "numerics.h_over_dx=1.3333333333333333",
         "numerics.alpha=0.002"]
# realisations: paddles of 0.35-0.6 m, all beyond 2R = 0.32 m, so that no water sees their
# back faces: only the ghosts' count, and so the summation order, differs (round-off)
LONE_PADDLES = [0.35, 0.4, 0.45, 0.5, 0.6]
LONE_CASES = {"base": ("the square lattice", LATTICE, LONE_PADDLES),
              "a0": ("alpha = 0", LATTICE + ["numerics.alpha=0"], LONE_PADDLES),
              "wc0": ("wall contact off", LATTICE + ["numerics.wall_contact=0"], LONE_PADDLES),
              "d2": ("delta = 0.2", LATTICE + ["numerics.delta=0.2"], LONE_PADDLES),
              "c40": ("c0 = 40 m/s", LATTICE + ["physics.c0=40"], LONE_PADDLES),
              # under 2R: its back face's ghosts reach the water (psph check warns)
              "p25": ("paddle 0.25 m thick (back-face ghosts in reach)", LATTICE, [0.25]),
              "lattice_settled": ("the square lattice settled 20 s", ["initial.packing=slopes"],
                                  [0.4, 0.5]),
              "packed": ("packed, not settled", ["initial.settle=0"], LONE_PADDLES),
              "settled": ("packed and settled 20 s", [], LONE_PADDLES),
              "jittered_settled": ("moved off the lattice, not packed, settled 20 s",
                                   ["initial.packing=jitter"], LONE_PADDLES),
              # the default kernel (the other flumes'), alpha scaled to keep nu
              "gauss_lattice": ("Gaussian at h/dx = 4/3, the square lattice", GAUSS + LATTICE,
                                [0.4]),
              "gauss_settled": ("Gaussian at h/dx = 4/3, packed and settled 20 s", GAUSS, [0.4])}
LONE_GAUGES = np.round(np.arange(0.5, 4.51, 0.2), 2)
LONE_WINDOW = (15.0, 30.0)  # s: after the front (c_g = 0.66 m/s) has passed 4.5 m


def _kept(run_dir, resolved):
    """True when ``run_dir`` holds a finished run (:func:`psph.sweep.run_state`: completed,
    or stopped by the model; the reports analyse such a run up to where it stopped) of the
    resolved scene ``resolved``."""
    from psph.sweep import run_state
    if run_state(run_dir) != "done":
        return False
    summ = json.loads((Path(run_dir) / "summary.json").read_text())
    return summ["resolved_scene"] == resolved


def _run_unless_kept(scene, out, overrides=(), label=None):
    """Run ``scene`` (a shipped name or a path) with ``overrides`` into ``out``, unless
    ``out`` already holds a completed run of the same resolved scene."""
    from psph.runner import run_scene
    if _kept(out, scenes.load(str(scene), list(overrides))[1]):
        print(f"{label or Path(out).name}: finished, kept")
        return
    run_scene(str(scene), out=str(out), overrides=list(overrides))


def scene_file(d_over_dx=20):
    """The derived scene: the small breakwater with the wavemaker gauges added, at
    ``ABSORPTION_DX[d_over_dx]``."""
    _, sc = scenes.load("vertical_breakwater_small")
    raw = scenes.as_raw(sc)
    raw["gauge"] = [g for g in raw["gauge"] if g["type"] != "wave" or g["name"] == "wg_wall"]
    raw["gauge"] += [{"type": "wave", "name": n, "x": x} for n, x in GAUGES.items()]
    raw["scene"]["name"] = "breakwater_small_wavemaker"
    T = sc["wavemaker"]["period"]
    raw["time"]["t_end"] = PERIODS * T
    raw["numerics"]["dx"] = ABSORPTION_DX[d_over_dx]
    raw["output"]["particles"] = False
    # the rigid paddle's flume resonates (2 m = 2 L) until, at 11.4 s, a particle flies over
    # the wall: removed and counted (summary.json) so that the run goes on
    raw["numerics"]["escape"] = "remove"
    raw["output"]["progress_s"] = 120.0
    RUNS.mkdir(parents=True, exist_ok=True)
    path = RUNS / ("scene.toml" if d_over_dx == 20 else f"scene_d{d_over_dx}.toml")
    path.write_text(f"# vertical_breakwater_small at d/{d_over_dx} for 40 periods, with "
                    "wavemaker gauges\n" + scenes.to_toml(raw))
    return path


def run():
    paths = {}
    for name, (_, n, sets) in CASES.items():
        if n not in paths:
            paths[n] = scene_file(n)
        _run_unless_kept(paths[n], RUNS / name, sets)


def run_irregular():
    _run_unless_kept("irregular_flume", IRREGULAR)


DRIFT = RUNS / "drift"
_WENDLAND = {"kernel": "wendland", "h_over_dx": 2.0, "alpha": 0.002 * (4 / 3) / 2}
_SETTLED = {"packing": "all", "settle": 20.0}
# name: (label, d/dx, [numerics] overrides, [initial] overrides); Wendland's alpha keeps
# nu = alpha h c0 / 8 of the scene's Gaussian at h = 4/3 dx
DRIFT_CASES = {"gauss_lattice": ("the scene's numerics (Gaussian, h = 4/3 dx), square lattice",
                                 20, {}, {}),
               "gauss_lattice_d30": ("the same at d/30", 30, {}, {}),
               "wendland_settled": ("Wendland, h = 2 dx, packed and settled 20 s", 20,
                                    _WENDLAND, _SETTLED)}
DRIFT_REFERENCE = (4.8, 9.6)  # s: six periods after the front has passed both groups
DRIFT_WINDOW = 4  # periods


def drift_scene(name):
    """The progressive flume of DRIFT_CASES[name] (psph.cases.progressive_flume), as a TOML."""
    from psph import cases
    _, n, over, start = DRIFT_CASES[name]
    raw = cases.progressive_flume(name, n, overrides=over, initial=start)
    raw["time"]["t_end"] = PERIODS * raw["wavemaker"]["period"]
    DRIFT.mkdir(parents=True, exist_ok=True)
    path = DRIFT / f"{name}.toml"
    path.write_text(f"# progressive flume {name} (launch/validate_wavemaker.py --drift)\n"
                    + scenes.to_toml(raw))
    return path


def run_drift(names):
    for name in names or DRIFT_CASES:
        _run_unless_kept(drift_scene(name), DRIFT / name)


def drift_report(plt, previous=None):
    """The progressive flume's table and figure: the incident wave at both gauge groups over
    the run (the figure only when the runs are here)."""
    from psph import cases
    from psph.sweep import run_state
    results = dict(previous or {})
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.6), sharey=True)
    drawn = False
    for name in DRIFT_CASES:
        run_dir = DRIFT / name
        if run_state(run_dir) != "done":
            continue
        summ = json.loads((run_dir / "summary.json").read_text())
        sc = summ["resolved_scene"]
        T, d = sc["wavemaker"]["period"], sc["water"]["depth"]
        t, cols = analysis.read_gauges(run_dir / "gauges.csv")
        r = {"run": summ["status"], "wall_s": summ["wall_s"]}
        for group, xs in cases.PROGRESSIVE_GAUGES.items():
            eta = np.array([cols[f"{group}{i + 1}:eta"] for i in range(len(xs))])
            fit = analysis.incident_drift(t, eta, xs, T, d, (DRIFT_REFERENCE[0], t[-1]),
                                          DRIFT_REFERENCE, window_periods=DRIFT_WINDOW)
            late = fit["times"] > DRIFT_REFERENCE[1]
            r[group] = {"a_reference": fit["a_reference"],
                        "times": fit["times"].tolist(), "ratio": fit["ratio"].tolist(),
                        "last": float(np.mean(fit["ratio"][-4:])),
                        "max_drift": float(np.max(np.abs(fit["ratio"][late] - 1.0))),
                        "K_r": float(np.mean(fit["K_r"]))}
            ax[0 if group == "a" else 1].plot(fit["times"], fit["ratio"], "o-", ms=2.5,
                                              label=DRIFT_CASES[name][0])
            drawn = True
        results[name] = r
    if drawn:
        for a, group in zip(ax, cases.PROGRESSIVE_GAUGES):
            a.axhspan(0.95, 1.05, color="0.9")
            a.set_title(f"group {group}: x = "
                        + ", ".join(f"{x:g}" for x in cases.PROGRESSIVE_GAUGES[group]) + " m",
                        fontsize=9)
            a.set_xlabel("t (s)")
            a.grid(alpha=0.3)
        ax[0].set_ylabel("incident first harmonic / t = 4.8-9.6 s")
        ax[0].legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(DOCS / "wavemaker_drift.png", dpi=110)
    plt.close(fig)
    lines = ["## The flume's own wave over 40 periods", "",
             "`psph.cases.progressive_flume`: the same paddle, wave and numerics with the wall "
             "moved to 5 m behind a damping zone over 3-5 m, so that the gauges see the "
             "generated wave alone for the whole run; a rigid paddle. The incident amplitude "
             "(`psph.analysis.incident_drift`, three-gauge fits in "
             f"{DRIFT_WINDOW}-period windows stepped by one period) at "
             + " and ".join(f"group {g} ({', '.join(f'{x:g}' for x in xs)} m)"
                            for g, xs in cases.PROGRESSIVE_GAUGES.items())
             + ", over its value in "
             f"t = {DRIFT_REFERENCE[0]:g}-{DRIFT_REFERENCE[1]:g} s (the absorption table's "
             "clean window); 'last 4' is the mean of the last four windows (t = 26.4-32 s), "
             "'largest drift' the largest |ratio - 1| after 9.6 s; K_r what the far end "
             "sends back, at the group.", "",
             "| case | d/dx | a, reference (mm) | a: last 4 | a: largest drift | "
             "b, reference (mm) | b: last 4 | b: largest drift | K_r at b | run | wall s |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, (label, n, _, _) in DRIFT_CASES.items():
        r = results.get(name)
        if not r:
            continue
        a, b = r["a"], r["b"]
        lines.append(f"| {label} | {n} | {1e3 * a['a_reference']:.2f} | {a['last']:.3f} | "
                     f"{100 * a['max_drift']:.1f} % | {1e3 * b['a_reference']:.2f} | "
                     f"{b['last']:.3f} | {100 * b['max_drift']:.1f} % | {b['K_r']:.3f} | "
                     f"{r['run']} | {r['wall_s']:.0f} |")
    return lines + ["", "![drift](wavemaker_drift.png)", ""], results


PACKET = RUNS / "packet"
# name: (label, absorption_gain or None for a rigid paddle, d/dx, [numerics] overrides,
# [initial] overrides); the wall contact as in the other piston scenes (the paddle's foot
# lost particles without it)
PACKET_CASES = {"rigid": ("rigid paddle, HY", None, 20, {}, {}),
                "rigid_an": ("rigid paddle, AN", None, 20, {"diffusion": "AN"}, {}),
                "gain1": ("absorbing, gain 1, HY", 1.0, 20, {}, {}),
                "gain085": ("absorbing, gain 0.85, HY", 0.85, 20, {}, {}),
                "rigid_d30": ("rigid paddle, HY, d/30", None, 30, {}, {}),
                "rigid_settled": ("rigid paddle, HY, packed and settled 20 s", None, 20, {},
                                  {"packing": "all", "settle": 20.0})}
PACKET_CONTACT = 0.3


def packet_scene(name):
    """The packet flume of PACKET_CASES[name] (psph.cases.packet_flume), written as a TOML."""
    from psph import cases
    label, gain, n, over, start = PACKET_CASES[name]
    raw = cases.packet_flume(name, n, absorption_gain=gain,
                             overrides={"wall_contact": PACKET_CONTACT, **over})
    raw["initial"].update(start)
    PACKET.mkdir(parents=True, exist_ok=True)
    path = PACKET / f"{name}.toml"
    path.write_text(f"# {label}: the packet flume\n" + scenes.to_toml(raw))
    return path


def run_packet(names):
    for name in names or PACKET_CASES:
        _run_unless_kept(packet_scene(name), PACKET / name, label=f"packet {name}")


def lone_scene(thickness):
    """irregular_flume with the paddle ``thickness`` m thick and the lone wave's gauges."""
    _, sc = scenes.load("irregular_flume")
    raw = scenes.as_raw(sc)
    paddle = next(s for s in raw["solid"] if s["name"] == "paddle")
    paddle["x"] = [-thickness, 0.0]
    raw["gauge"] += [{"type": "wave", "name": f"g{x:.1f}", "x": float(x)} for x in LONE_GAUGES]
    LONE.mkdir(parents=True, exist_ok=True)
    path = LONE / f"scene_{round(thickness * 100)}.toml"
    path.write_text(f"# irregular_flume, paddle {thickness} m thick, lone-wave gauges\n"
                    + scenes.to_toml(raw))
    return path


def run_lone(tags=None):
    paths = {}
    for tag, (_, sets, paddles) in LONE_CASES.items():
        if tags and tag not in tags:
            continue
        for th in paddles:
            if th not in paths:
                paths[th] = lone_scene(th)
            _run_unless_kept(paths[th], LONE / f"{tag}_{round(th * 100)}", LONE_WAVE + sets)


def _lone_fit(t, cols, t0, t1, period, depth):
    """psph.analysis.spatial_decay of the lone-wave gauges' records over [t0, t1]."""
    sel = (t >= t0) & (t <= t1)
    return analysis.spatial_decay(t[sel], [cols[f"g{x:.1f}:eta"][sel] for x in LONE_GAUGES],
                                  LONE_GAUGES, period, depth)


TRAINS = RUNS / "trains"
# two 30 s trains of the lone wave on the square lattice, the second sent 15 s after the
# first has stopped, through the water the first one stirred (no initial packing)
TRAIN_STARTS, TRAIN_LENGTH, TRAIN_END = (0.0, 45.0), 30.0, 75.0
TRAIN_WINDOWS = ((10.0, 20.0), (15.0, 30.0))  # s after each train's start


def trains_scene():
    """irregular_flume on the square lattice, its paddle driven by a file of two lone-wave
    trains (psph.waves.packet_trains), with the lone wave's gauges."""
    from psph.waves import packet_trains
    TRAINS.mkdir(parents=True, exist_ok=True)
    t, x = packet_trains(0.02, 0.8, 0.4, TRAIN_STARTS, TRAIN_LENGTH, TRAIN_END + 1.0)
    stroke = TRAINS / "stroke.csv"
    stroke.write_text("t,x\n" + "".join(f"{a:.4f},{b:.9e}\n" for a, b in zip(t, x)))
    raw = scenes.as_raw(scenes.load("irregular_flume", LATTICE)[1])
    raw["gauge"] += [{"type": "wave", "name": f"g{v:.1f}", "x": float(v)} for v in LONE_GAUGES]
    raw["wavemaker"] = {"type": "file", "solid": "paddle", "file": str(stroke)}
    raw["time"]["t_end"] = TRAIN_END
    path = TRAINS / "scene.toml"
    path.write_text("# irregular_flume on the lattice, two lone-wave trains from a file\n"
                    + scenes.to_toml(raw))
    return path


def run_trains():
    _run_unless_kept(trains_scene(), TRAINS / "run", label="trains")


def trains_report(previous=None):
    """The two trains' decay rates (markdown lines); results in the returned dict."""
    results = previous or {}
    run_dir = TRAINS / "run"
    if (run_dir / "summary.json").exists():
        summ = json.loads((run_dir / "summary.json").read_text())
        if summ["status"] == "completed":
            t, cols = analysis.read_gauges(run_dir / "gauges.csv")
            results = {"wall_s": summ["wall_s"], "trains": []}
            for t0 in TRAIN_STARTS:
                row = {"start": t0}
                for lo, hi in TRAIN_WINDOWS:
                    fit = _lone_fit(t, cols, t0 + lo, t0 + hi, 0.8, 0.4)
                    row[f"{lo:g}-{hi:g}"] = {"gamma": fit["gamma"],
                                             "a_near": float(fit["amplitudes"][0]),
                                             "a_far": float(fit["amplitudes"][-1])}
                results["trains"].append(row)
    if not results:
        return [], results
    head = " | ".join(f"gamma {lo:g}-{hi:g} s (1/s) | a at {LONE_GAUGES[0]:g} / {LONE_GAUGES[-1]:g} m (mm)"
                      for lo, hi in TRAIN_WINDOWS)
    lines = ["### Two trains: the second through stirred water", "",
             f"The lone wave (above) on the square lattice as two {TRAIN_LENGTH:g} s trains "
             f"from a paddle file (`psph.waves.packet_trains`), starting at "
             f"{' and '.join(f'{v:g}' for v in TRAIN_STARTS)} s; each train's decay over its "
             f"own windows, in seconds after its start. One run, {results['wall_s']:.0f} s.", "",
             f"| train starts (s) | {head} |", "|---|" + "---|---|" * len(TRAIN_WINDOWS)]
    for row in results["trains"]:
        cells = []
        for lo, hi in TRAIN_WINDOWS:
            r = row[f"{lo:g}-{hi:g}"]
            cells.append(f"{r['gamma']:.3f} | {1e3 * r['a_near']:.2f} / {1e3 * r['a_far']:.2f}")
        lines.append(f"| {row['start']:g} | {' | '.join(cells)} |")
    lines.append("")
    return lines, results


def lone_report(previous=None):
    """The lone wave's decay table (markdown lines); results in the returned dict.

    Without the runs, the table is rebuilt from ``previous`` (the last wavemaker.json's)."""
    from psph.waves import wavenumber
    results = {}
    for tag, (label, _, paddles) in LONE_CASES.items():
        for th in paddles:
            run_dir = LONE / f"{tag}_{round(th * 100)}"
            if not (run_dir / "summary.json").exists():
                continue
            summ = json.loads((run_dir / "summary.json").read_text())
            if summ["status"] != "completed":
                continue
            sc = summ["resolved_scene"]
            T, d = sc["wavemaker"]["period"], sc["water"]["depth"]
            t, cols = analysis.read_gauges(run_dir / "gauges.csv")
            fit = _lone_fit(t, cols, *LONE_WINDOW, T, d)
            nu = analysis.artificial_viscosity(sc, summ["c0"])
            k = wavenumber(T, d)
            results.setdefault(tag, []).append({
                "paddle": th, "kappa": fit["kappa"], "gamma": fit["gamma"],
                "viscous": 2.0 * nu * k * k, "a0": fit["a0"], "wall_s": summ["wall_s"]})
    for tag, rows in (previous or {}).items():  # cases not run here keep the last table's
        results.setdefault(tag, rows)
    lines = ["## A lone short wave: decay along the flume", "",
             "irregular_flume with a regular first-order wave (T = 0.8 s, H = 0.02 m, 30 s), "
             "first harmonic at 21 gauges over 0.5-4.5 m, t = 15-30 s, fitted as "
             "a0 e^(-kappa x) (`spatial_decay`); gamma = kappa c_g. The realisations differ "
             "only in the paddle's thickness (" + ", ".join(f"{p:g}" for p in LONE_PADDLES)
             + " m, all above 2R = 0.32 m, so no water sees its back face): the ghosts' "
             "count, and with it the order of the sums, changes, and the runs part by "
             "round-off. viscous: 2 nu k^2 with nu = alpha h c0 / 8.", "",
             "| setting | gamma per realisation (1/s) | distinct runs | mean +- std (1/s) "
             "| viscous (1/s) | mean - viscous (1/s) | run (s) |",
             "|---|---|---|---|---|---|---|"]
    for tag, (label, _, _) in LONE_CASES.items():
        rows = results.get(tag, [])
        if not rows:
            continue
        g = np.array([r["gamma"] for r in rows])
        std = g.std(ddof=1) if len(g) > 1 else 0.0
        # two paddles can give the same run to the bit (the same order of the sums)
        distinct = len(np.unique(g))
        lines.append(f"| {label} | {', '.join(f'{v:.3f}' for v in g)} | {distinct} | "
                     f"{g.mean():.3f} +- "
                     f"{std:.3f} | {rows[0]['viscous']:.4f} | {g.mean() - rows[0]['viscous']:.3f} "
                     f"| {np.median([r['wall_s'] for r in rows]):.0f} |")
    lines.append("")
    return lines, results


def packet_report(previous=None):
    """The packet flume's table (markdown lines); results in the returned dict.

    Without the runs, the table is rebuilt from ``previous`` (the last wavemaker.json's)."""
    from psph import cases
    results = {}
    for name in PACKET_CASES:
        run_dir = PACKET / name
        if not (run_dir / "summary.json").exists():
            continue
        summ = json.loads((run_dir / "summary.json").read_text())
        t, cols = analysis.read_gauges(run_dir / "gauges.csv")
        res = {"status": summ["status"], "wall_s": summ["wall_s"],
               "returns": summ.get("wall_returns", 0), "escaped": summ.get("escaped", 0)}
        if summ["status"] == "completed":
            res.update(cases.packet_budget(t, cols, summ["resolved_scene"]))
        results[name] = res
    for name, r in (previous or {}).items():  # cases not run here keep the last table's
        results.setdefault(name, r)
    g = cases.PACKET_GAUGES
    lines = ["## A packet: what the paddle sends back", "",
             "`psph.cases.packet_flume`: the small breakwater's wave (H = 0.02 m, T = 0.8 s, "
             "d = 0.54 m, d/20 unless stated) as a 7-period packet (`wavemaker.duration`), the wall moved to "
             "6 m, so that each wave gauge sees the packet pass alone: generated, reflected by "
             "the wall, re-reflected by the paddle. `psph.cases.packet_budget` weighs each pass "
             "by its first-harmonic energy (`psph.analysis.packet_energy`): the decay rate from "
             f"the generated pass at {g['near']:g} and {g['far']:g} m, then at {g['mid']:g} m "
             "the wall's pass over the generated one and the paddle's over the wall's, each a "
             f"round trip of {2 * (6.0 - g['mid']):g} m; 'seen' as measured, the others with "
             "the decay on the round trip taken off. Numerics: the reflection flume's (HY, the "
             f"wall a structure, alpha = 0.002) with `wall_contact = {PACKET_CONTACT:g}`; one "
             "rank, one thread (d/30: two).", "",
             "| case | decay per m | K_wall seen | K_wall | K_paddle seen | K_paddle "
             "| paddle / wall | wall returns | run | wall s |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, (label, *_) in PACKET_CASES.items():
        r = results.get(name)
        if not r:
            continue
        if r["status"] != "completed":
            lines.append(f"| {label} | | | | | | | {r['returns']} | {r['status']} | "
                         f"{r['wall_s']:.0f} |")
            continue
        lines.append(f"| {label} | {100 * r['decay_per_m']:.1f} % | {r['K_wall_seen']:.3f} | "
                     f"{r['K_wall']:.3f} | {r['K_paddle_seen']:.3f} | {r['K_paddle']:.3f} | "
                     f"{r['paddle_over_wall']:.3f} | {r['returns']} | completed | "
                     f"{r['wall_s']:.0f} |")
    lines.append("")
    return lines, results


def regular_report(plt, previous=None):
    """The absorption table (markdown lines) and figure; results in the returned dict.

    Without the runs (a fresh checkout), the table is rebuilt from ``previous`` (the last
    wavemaker.json's results) and the figure is left as it is.
    """
    _, sc = scenes.load("vertical_breakwater_small")
    T, d, H = sc["wavemaker"]["period"], sc["water"]["depth"], sc["wavemaker"]["height"]
    have_runs = any((RUNS / name / "summary.json").exists() for name in CASES)
    if not have_runs and previous:
        return regular_lines(previous, T, d, H), previous
    results = {}
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    for name in CASES:
        run_dir = RUNS / name
        if not (run_dir / "summary.json").exists():
            continue
        summ = json.loads((run_dir / "summary.json").read_text())
        t, cols = analysis.read_gauges(run_dir / "gauges.csv")
        dp = cols["wall:front:z0.79:dp"]
        centres, amps = analysis.harmonic_drift(t, dp, T, window_periods=2)
        clean = (t >= 9.5 - 6 * T) & (t <= 9.5)
        _, a_clean, _ = analysis.harmonics(t[clean], dp[clean], T, n=3)
        late = centres > 9.5
        drift = float(np.max(np.abs(amps[late] / a_clean[0] - 1.0)))
        # windows as long as the clean one (six periods) after it
        after = t >= 9.5
        _, amps6 = analysis.harmonic_drift(t[after], dp[after], T, window_periods=6)
        ratios6 = (amps6 / a_clean[0]).tolist()
        x = np.array([GAUGES[n] for n in ("wg_a", "wg_b", "wg_c")])
        eta = np.array([cols[f"{n}:eta"] for n in ("wg_a", "wg_b", "wg_c")])
        # a run that failed is analysed up to where it stopped
        refl = analysis.paddle_reflection(t, eta, x, T, d, before=(2.5, 5.0),
                                          after=(9.5, min(PERIODS * T, float(t[-1]))))
        results[name] = {"d_over_dx": CASES[name][1], "status": summ["status"],
                         "wall_s": summ["wall_s"],
                         "escaped": summ.get("escaped", 0),
                         "run": ("completed" if summ["status"] == "completed" else
                                 f"{summ['failure']['cause']} at t = {summ['failure']['t']:.1f} s"
                                 if summ.get("failure") else summ["status"]),
                         "a_clean": float(a_clean[0]), "max_drift": drift,
                         "windows6": ratios6,
                         "drift_windows": list(zip(centres.tolist(), (amps / a_clean[0]).tolist())),
                         **refl}
        ax[0].plot(centres / T, amps / a_clean[0], "o-", ms=3, label=name)
        if CASES[name][1] == 20:
            ax[1].plot(t, cols["wg_a:eta"], lw=0.5, label=name)
    ax[0].axhspan(0.95, 1.05, color="0.9")
    ax[0].axvline(9.5 / T, color="0.5", ls=":")
    ax[0].set_xlabel("t / T")
    ax[0].set_ylabel("wall dp first harmonic / clean window's (z/d = 0.79)")
    ax[1].set_xlabel("t (s)")
    ax[1].set_ylabel("eta at x = 0.5 m (m), d/20")
    for a in ax:
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(DOCS / "wavemaker_absorption.png", dpi=110)
    plt.close(fig)
    return regular_lines(results, T, d, H), results


def regular_lines(results, T, d, H):
    """The absorption section's markdown lines from its results."""
    def share_text(n):
        sep = next((results[name] for name, (paddle, m, _) in CASES.items()
                    if paddle == "separating" and m == n and name in results), None)
        return f"{1 + sep['R'][0]:.2f}" if sep else "not run"
    gains = "; ".join(f"d/{n}: {SHARE[n]:g} (its separating run gives {share_text(n)})"
                      for n in ABSORPTION_DX if SHARE[n] is not None)
    lines = ["# Wavemaker: active absorption and irregular seas", "",
             "Generated by `launch/validate_wavemaker.py` (`--run` makes the absorption runs, "
             "`--drift` the progressive flume's, `--packet` the packet flume's, `--irregular` "
             "the irregular sea).", "",
             "## Active absorption", "",
             f"`vertical_breakwater_small` (H = {H:g} m, T = {T:g} s, d = {d:g} m) at d/20 and "
             "at the scene's own d/30 (there with the piston flumes' wall contact, "
             "`numerics.wall_contact = 0.3`, which the scene does not set) for "
             f"{PERIODS} periods: a rigid paddle (`reflecting`), "
             "the two-gauge absorber (`wavemaker.absorption = \"separation\"`, gauges at 0.3 "
             "and 0.5 m; docs/model.md, Solid walls) cancelling all of each reflected wave "
             "(`separating`), and the same cancelling a share of it (`scaled`, "
             "`absorption_gain` = 1 + Re R of the separating case's re-reflection R at that "
             f"resolution; {gains}). "
             "The clean window is the last six periods before the wall's reflection comes back "
             "from the paddle (t = 9.5 s).", "",
             "| paddle | d/dx | wall dp first harmonic, clean window (Pa) | largest drift after "
             "9.5 s (2-period windows) | 6-period windows after 9.5 s / clean | "
             "K_p at the design frequency | fit residual | "
             "generated a (m) | wall K_r after | escaped | run | wall s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in ((n, results[n]) for n in CASES if n in results):
        paddle, n, _ = CASES[name]
        lines.append(f"| {paddle} | {n} | {r['a_clean']:.1f} | "
                     f"{100 * r['max_drift']:.1f} % | "
                     + (", ".join(f"{v:.2f}" for v in r["windows6"]) if "windows6" in r else "-")
                     + f" | {r['K_p']:.3f} | {r['fit_residual']:.3f} | {r['a_generated']:.4f} | "
                     f"{r['K_wall_after']:.3f} | {r['escaped']} | {r['run']} | "
                     f"{r['wall_s']:.0f} |")
    lines += ["", "K_p from three gauges at x = 0.5, 0.62, 0.8 m "
              "(`psph.analysis.paddle_reflection`): the generated wave's complex amplitude c_g "
              "from 2.5-5 s (before the wall's reflection reaches the gauges), then in "
              "two-period windows stepped by one period from 9.5 s to the end, the fit "
              "c_i = c_g + R c_r(t - 2 x/c_g) (the reflected wave one round trip to the "
              "paddle earlier); K_p = |R|, the fit residual is its rms misfit over |c_g|. "
              "The fit takes the generated wave as steady: a flume whose own wave weakens over "
              "the run (the progressive flume below) reads that weakening as part of R, of the "
              "size of the weakening over the wall's reflection seen at the gauges "
              "(tests/test_wavemaker.py).",
              "", "![absorption](wavemaker_absorption.png)", ""]
    return lines


def irregular_report(plt, previous=None):
    """The irregular sea's table (markdown lines) and figure; results in the returned dict.

    Without the run, the tables are rebuilt from ``previous`` (the last wavemaker.json's
    results) and the figure is left as it is."""
    run_dir = IRREGULAR
    if not (run_dir / "summary.json").exists():
        if previous and "scene" in previous:
            return irregular_lines(previous), previous
        return ["## Irregular sea", "", "(not run: `launch/validate_wavemaker.py --irregular`)",
                ""], {}
    summ = json.loads((run_dir / "summary.json").read_text())
    sc = summ["resolved_scene"]
    wm, d = sc["wavemaker"], sc["water"]["depth"]
    Hs, Tp = wm["hs"], wm["tp"]
    comp = np.loadtxt(run_dir / "wavemaker_spectrum.csv", delimiter=",", skiprows=1)
    f_c, S_c = comp[:, 0], comp[:, 1]
    tm01_target = float(np.sum(S_c) / np.sum(S_c * f_c))
    t, cols = analysis.read_gauges(run_dir / "gauges.csv")
    sel = t >= ANALYSIS_START
    # the gauges sample every step; the spectra want uniform samples
    tu = np.arange(t[sel][0], t[sel][-1], 0.02)
    gx = {g["name"]: g["x"] for g in sc["gauge"] if g["type"] == "wave"}
    results = {"Hs": Hs, "Tp": Tp, "Tm01_target": tm01_target,
               "analysed_s": float(tu[-1] - tu[0]), "wall_s": summ["wall_s"],
               "status": summ["status"], "gauge_x": gx,
               "scene": {"gamma": wm["gamma"], "components": wm["components"],
                         "seed": wm["seed"], "depth": d, "dx": sc["numerics"]["dx"],
                         "damping": list(sc["damping"]["x"])}}
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    for name in ("wg1L", "wg2L"):
        eta = np.interp(tu, t, cols[f"{name}:eta"])
        st, (f, S) = analysis.sea_state(tu, eta, f_min=0.25 / Tp)
        results[name] = {"x": gx[name], **st}
        n = 16
        k = (len(S) // n) * n
        ax[0].plot(f[:k].reshape(-1, n).mean(1), S[:k].reshape(-1, n).mean(1), lw=1,
                   label=f"{name} (x = {gx[name]:.2f} m)")
    # phase-resolved: each gauge against the linear prediction of the generated sea there
    from psph.simulation import piston_motion
    sea = piston_motion(sc)
    results["gains"] = {}
    records = {}  # gauge: (its record, the linear prediction there) on tu
    for name in [n for n in ("wg_paddle", "wg1L", "wg2L") if f"{n}:eta" in cols]:
        records[name] = (np.interp(tu, t, cols[f"{name}:eta"]), sea.eta_linear(tu, gx[name]))
        G, C = analysis.transfer_gain(tu, *records[name], GAIN_BANDS)
        results["gains"][name] = {"gain": G.tolist(), "coherence": C.tolist()}
    results["gain_drift"] = {}
    for name in [n for n in ("wg_paddle", "wg1L", "wg2L") if n in records]:
        eta, ref = records[name]
        row = []
        for t0 in np.arange(tu[0], tu[-1] - GAIN_WINDOW + 1e-9, GAIN_WINDOW):
            w_ = (tu >= t0) & (tu < t0 + GAIN_WINDOW)
            G, _ = analysis.transfer_gain(tu[w_], eta[w_], ref[w_], [PEAK_BAND])
            row.append((float(t0), float(G[0])))
        results["gain_drift"][name] = row
    names = ("wg_a", "wg2L", "wg_c")
    etas = np.array([np.interp(tu, t, cols[f"{n}:eta"]) for n in names])
    fp = 1.0 / Tp
    sep = analysis.incident_reflected_spectrum(tu, etas, [gx[n] for n in names], d,
                                               f_band=(0.7 * fp, 2.0 * fp))
    results["damping_zone_K_r"] = sep["K_r"]
    results["separation_kept"] = sep["kept"]
    results["separation_gauges"] = list(names)
    ax[0].plot(f_c, S_c, "k--", lw=1.2, label="target (JONSWAP)")
    ax[0].set_xlim(0, 3.2 * fp)
    ax[0].set_xlabel("f (Hz)")
    ax[0].set_ylabel("S (m^2/Hz), 16 bins averaged")
    ax[0].legend(fontsize=8)
    ax[0].grid(alpha=0.3)
    ok = np.isfinite(sep["K_r_f"]) & (sep["f"] >= 0.5 * fp) & (sep["f"] <= 3 * fp)
    ax[1].plot(sep["f"][ok], sep["K_r_f"][ok], ".", ms=2)
    ax[1].axhline(sep["K_r"], color="k", ls=":", label=f"K_r over 0.7-2 fp = {sep['K_r']:.3f}")
    ax[1].set_ylim(0, 1)
    ax[1].set_xlabel("f (Hz)")
    ax[1].set_ylabel("K_r(f) of the damping zone (Mansard-Funke)")
    ax[1].legend(fontsize=8)
    ax[1].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(DOCS / "wavemaker_irregular.png", dpi=110)
    plt.close(fig)
    return irregular_lines(results), results


def irregular_lines(results):
    """The irregular sea's section (markdown lines) from its results."""
    Hs, Tp, tm01_target = results["Hs"], results["Tp"], results["Tm01_target"]
    sc, gx = results["scene"], results["gauge_x"]
    rows = []
    for name in ("wg1L", "wg2L"):
        st = results[name]
        rows.append(f"| {name} | {gx[name]:.2f} | {st['Hm0']:.4f} | "
                    f"{100 * (st['Hm0'] / Hs - 1):+.1f} % | {st['Tp']:.3f} | "
                    f"{100 * (st['Tp'] / Tp - 1):+.1f} % | {st['Tm01']:.3f} | "
                    f"{100 * (st['Tm01'] / tm01_target - 1):+.1f} % | {st['H13']:.4f} | "
                    f"{st['waves']} |")
    gain_rows = [f"| {name} | {gx[name]:.2f} | " + " | ".join(
        f"{g_:.2f} ({c_:.2f})" for g_, c_ in zip(v["gain"], v["coherence"])) + " |"
        for name, v in results["gains"].items()]
    drift_rows = [f"| {name} | " + " | ".join(f"{g_:.2f}" for _, g_ in row) + " |"
                  for name, row in results["gain_drift"].items()]
    drift_head = " | ".join(f"{t0:.0f}-{t0 + GAIN_WINDOW:.0f} s" for t0, _ in
                            next(iter(results["gain_drift"].values()), []))
    names = results["separation_gauges"]
    return ["## Irregular sea", "",
            f"`irregular_flume`: JONSWAP Hs = {Hs:g} m, Tp = {Tp:g} s, gamma = {sc['gamma']:g}, "
            f"d = {sc['depth']:g} m, {sc['components']} components (seed {sc['seed']}), dx = "
            f"{sc['dx']:g} m, damping zone {sc['damping'][0]:g}-"
            f"{sc['damping'][1]:g} m; {results['analysed_s']:.0f} s "
            f"({results['analysed_s'] / Tp:.0f} Tp) analysed from t = {ANALYSIS_START:g} s, "
            f"{results['wall_s'] / 60:.0f} min on the 2-core VM. Targets: Hm0 = Hs, Tp, and "
            f"T_m01 = {tm01_target:.3f} s of the generated components.", "",
            "| gauge | x (m) | Hm0 (m) | vs Hs | Tp (s) | vs target | T_m01 (s) | vs target "
            "| H_1/3 (m) | waves |", "|---|---|---|---|---|---|---|---|---|---|", *rows, "",
            f"The damping zone's reflection from three gauges at x = "
            f"{', '.join(f'{gx[n]:.2f}' for n in names)} m "
            f"(`psph.analysis.incident_reflected_spectrum`): K_r = "
            f"{results['damping_zone_K_r']:.3f} over 0.7-2 fp (the bins kept hold "
            f"{100 * results['separation_kept']:.0f} % of the energy).", "",
            "Hm0 = 4 sqrt(m0) over f >= 0.25 fp; Tp from the periodogram averaged over 8 bins "
            f"({8 / results['analysed_s']:.3f} Hz), so it is resolved to about "
            f"{100 * 8 / results['analysed_s'] * Tp:.0f} % of fp.", "",
            "![irregular](wavemaker_irregular.png)", "",
            "Phase-resolved gain of each band (`psph.analysis.transfer_gain`): the gauge's "
            "record regressed on the linear prediction of the generated components at the "
            "gauge (`eta_linear`: each component's Biesel wave, at its linear phase speed), "
            "band by band over the analysed record; in brackets the coherence (1: the "
            "prediction explains the whole record up to the gain).", "",
            "| gauge | x (m) | " + " | ".join(f"{lo:g}-{hi:g} Hz" for lo, hi in GAIN_BANDS)
            + " |", "|---|---|" + "---|" * len(GAIN_BANDS), *gain_rows, "",
            f"The peak band's ({PEAK_BAND[0]:g}-{PEAK_BAND[1]:g} Hz) gain in consecutive "
            f"{GAIN_WINDOW:g} s windows:", "",
            f"| gauge | {drift_head} |", "|---|" + "---|" * len(drift_head.split(" | ")),
            *drift_rows, ""]


def report():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    stored = DOCS / "wavemaker.json"
    previous = json.loads(stored.read_text()) if stored.exists() else {}
    reg_lines, reg = regular_report(plt, previous.get("absorption"))
    irr_lines, irr = irregular_report(plt, previous.get("irregular"))
    lone_lines, lone = lone_report(previous.get("lone"))
    train_lines, trains = trains_report(previous.get("trains"))
    packet_lines, packet = packet_report(previous.get("packet"))
    drift_lines, drift = drift_report(plt, previous.get("drift"))
    (DOCS / "wavemaker.json").write_text(json.dumps({"absorption": reg, "irregular": irr,
                                                     "lone": lone, "packet": packet,
                                                     "trains": trains, "drift": drift},
                                                    indent=2, sort_keys=True) + "\n")
    write_generated_page(DOCS / "wavemaker.md", "\n".join(reg_lines + drift_lines
                                                           + packet_lines + irr_lines
                                                           + lone_lines + train_lines))
    print(f"wrote {DOCS / 'wavemaker.md'}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", action="store_true", help="the three absorption runs")
    ap.add_argument("--irregular", action="store_true", help="the irregular sea's run")
    ap.add_argument("--lone", nargs="*", metavar="CASE", choices=list(LONE_CASES),
                    help="the lone wave's runs (all 45 without a CASE)")
    ap.add_argument("--trains", action="store_true", help="the two lone-wave trains' run")
    ap.add_argument("--drift", nargs="*", metavar="NAME", choices=list(DRIFT_CASES),
                    help="the progressive flume's runs (all three without a NAME)")
    ap.add_argument("--packet", nargs="*", metavar="NAME", choices=list(PACKET_CASES),
                    help="the packet flume's runs (all six without a NAME)")
    args = ap.parse_args()
    if args.run:
        run()
    if args.irregular:
        run_irregular()
    if args.lone is not None:
        run_lone(args.lone)
    if args.packet is not None:
        run_packet(args.packet)
    if args.trains:
        run_trains()
    if args.drift is not None:
        run_drift(args.drift)
    report()


if __name__ == "__main__":
    main()
