"""``psph plot DIR [DIR ...]``: figures of runs from their gauges.csv (matplotlib, Agg).

One directory: ``plots/gauges_dp.png`` always; for wave runs with wall gauges also the dp
series at the chosen heights, their power spectra, the m0hf/m0 profile along the wall
(eq. 19) and the pressure profile at the instant of the largest SWL pressure against
second-order standing-wave theory (the paper's Figs. 2-4).  Several directories: the same
figures overlaid, one line per run (labelled by its diffusion formulation), in ``--out``.
"""
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402

from . import waves  # noqa: E402
from .analysis import read_gauges, wall_analysis  # noqa: E402

#: heights (z/d) of the paper's vertical-breakwater gauges
PAPER_HEIGHTS = ("z0.79", "z0.93", "z1.07")


def _label(run_dir):
    try:
        sc = json.loads((Path(run_dir) / "summary.json").read_text())["resolved_scene"]
        return f"{sc['numerics']['diffusion']} (dx = {sc['numerics']['dx']:g})"
    except (OSError, KeyError, ValueError):
        return Path(run_dir).name


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _gauges_dp(run_dir, out):
    t, cols = read_gauges(Path(run_dir) / "gauges.csv")
    try:  # a structure's face gauges have their own figures (caisson_figures)
        sc = json.loads((Path(run_dir) / "summary.json").read_text())["resolved_scene"]
        own = tuple(f"{c['name']}:" for c in sc.get("structure", []))
    except (OSError, KeyError, ValueError):
        own = ()
    dp = {k[:-3]: v for k, v in cols.items() if k.endswith(":dp") and not k.startswith("profile:")
          and not (own and k.startswith(own))}
    if not dp:
        return []
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for name, v in dp.items():
        ax.plot(t, v, lw=0.8, label=name)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("dp (Pa)")
    ax.set_title(f"dynamic pressure at the gauges: {Path(run_dir).name}")
    if len(dp) <= 12:
        ax.legend(fontsize=7, ncol=2)
    return [_save(fig, out / "gauges_dp.png")]


def _theory(scene):
    """Second-order standing-wave profile function for the scene's wave (a = H)."""
    wm = scene["wavemaker"]
    d = scene["water"]["depth"]
    return lambda z_rel, t: waves.standing_wall_pressure(z_rel, t, wm["height"], wm["period"], d,
                                                         scene["physics"]["rho0"],
                                                         scene["physics"]["g"])


def wall_figures(run_dirs, out):
    """The four wall figures for one run or overlaid for several; returns the paths."""
    results = []
    for d in run_dirs:
        try:
            a = wall_analysis(d)
        except (KeyError, OSError, ValueError):
            continue
        if a["scene"]["wavemaker"]["type"] == "none" or not a["points"]:
            continue
        results.append((_label(d), a))
    if not results:
        return []
    written = []
    sc = results[0][1]["scene"]
    T = sc["wavemaker"]["period"]
    d = sc["water"]["depth"]
    theory = _theory(sc)
    # 1. dp series at the paper's heights
    heights = [h for h in PAPER_HEIGHTS if any(k.endswith(h) and k.startswith("wall:")
                                               for k in results[0][1]["points"])]
    if heights:
        fig, axes = plt.subplots(len(heights), 1, figsize=(9, 2.4 * len(heights)), sharex=True)
        axes = np.atleast_1d(axes)
        for ax, hgt in zip(axes, heights):
            for label, a in results:
                name = next(k for k in a["points"] if k.startswith("wall:") and k.endswith(hgt))
                ax.plot(a["t"], a["points"][name]["dp"], lw=0.8, label=label)
            ax.axvspan(*results[0][1]["window"], color="0.9", zorder=-1)
            ax.set_ylabel(f"dp (Pa), z/d = {hgt[1:]}")
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=7)
        axes[-1].set_xlabel("t (s)  (shaded: analysis window)")
        written.append(_save(fig, out / "wall_dp_series.png"))
        # 2. spectra
        fig, axes = plt.subplots(1, len(heights), figsize=(4 * len(heights), 3.4))
        axes = np.atleast_1d(axes)
        for ax, hgt in zip(axes, heights):
            for label, a in results:
                name = next(k for k in a["points"] if k.startswith("wall:") and k.endswith(hgt))
                p = a["points"][name]
                ax.semilogy(p["f"] * T, np.maximum(p["S"], 1e-12), lw=0.8, label=label)
            ax.set_xlabel("f T")
            ax.set_title(f"z/d = {hgt[1:]}")
            ax.set_xlim(0, 12)
            ax.grid(alpha=0.3)
        axes[0].set_ylabel("S (Pa^2 s)")
        axes[0].legend(fontsize=7)
        written.append(_save(fig, out / "wall_spectra.png"))
    # 3. m0hf/m0 along the wall, bottom to the highest wetted point
    fig, ax = plt.subplots(figsize=(4.5, 5))
    for label, a in results:
        prof = sorted((p["z_d"], p["m0hf"]) for k, p in a["points"].items()
                      if k.startswith("profile:") and p["wet"])
        if prof:
            ax.plot([m for _, m in prof], [z for z, _ in prof], "o-", ms=2, lw=0.8, label=label)
    ax.axhline(1.0, color="k", lw=0.5, ls=":")
    ax.set_xscale("log")
    ax.set_xlabel("m0hf / m0 (eq. 19, m = 3)")
    ax.set_ylabel("z / d")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    written.append(_save(fig, out / "wall_m0hf_profile.png"))
    # 4. profile at the instant of the largest SWL pressure, with 2nd-order theory
    fig, ax = plt.subplots(figsize=(4.5, 5))
    for label, a in results:
        if "profile" in a:
            ax.plot(a["profile"]["dp"], a["profile"]["z_d"], lw=1.0,
                    label=f"{label}, t = {a['profile']['t']:.2f} s")
    zr = np.linspace(-d, 0.0, 60)
    tt = np.linspace(0, T, 200)
    swl_p = theory(0.0 * tt, tt)[0]
    t_max = tt[int(np.argmax(swl_p))]
    ax.plot(theory(zr, t_max)[0], zr / d + 1, "k--", lw=1.0, label="2nd-order standing wave")
    ax.axhline(1.0, color="k", lw=0.5, ls=":")
    ax.set_xlabel("dp (Pa)")
    ax.set_ylabel("z / d")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    written.append(_save(fig, out / "wall_profile.png"))
    return written


def _has_structures(run_dir):
    try:
        return bool(json.loads((Path(run_dir) / "summary.json").read_text())
                    ["resolved_scene"].get("structure"))
    except (OSError, KeyError, ValueError):
        return False


def caisson_figures(run_dirs, out):
    """Perforated-caisson figures, one run or several overlaid (docs/validation/perforated.md):

    * ``caisson_profiles.png``: dp along the seaward face, the front wall's chamber face and
      the back wall, each at the instant of its own largest load (the crest on it; the seed
      paper's Figs. 5-6);
    * ``caisson_forces.png``: horizontal force per unit width on the front wall, the back
      wall and the whole caisson;
    * ``caisson_slots.png``: pressure drop across each slot against Bernoulli's
      1/2 rho u|u| from the velocity in the slot;
    * ``caisson_field.png`` (first run, if it has snapshots): the dp field around the caisson
      at the snapshot nearest the instant of the largest load on the seaward face (Fig. 7).
    """
    from .perforated import caisson_analysis
    results = []
    for d in run_dirs:
        try:
            results.append((_label(d), caisson_analysis(d)))
        except (KeyError, OSError, ValueError):
            continue
    if not results:
        return []
    written = []
    sc = results[0][1]["scene"]
    d = sc["water"]["depth"]
    bed = sc["water"]["bed"]
    for ci in range(len(results[0][1]["caissons"])):
        tag = "" if ci == 0 else f"_{ci}"
        fig, axes = plt.subplots(1, 3, figsize=(11, 5), sharey=True)
        titles = {"sea": "front wall, seaward face", "front": "front wall, chamber face",
                  "back": "back wall, chamber face"}
        for ax, face in zip(axes, ("sea", "front", "back")):
            for label, a in results:
                c = a["caissons"][ci]
                pr = c["profiles"][face]
                ax.plot(pr["dp"], (pr["z"] - bed) / d, "o-", ms=2, lw=0.8,
                        label=f"{label}, t = {pr['t']:.2f} s")
            L = results[0][1]["caissons"][ci]["layout"]
            for lo, hi in L["holes"]:
                ax.axhspan((lo - bed) / d, (hi - bed) / d, color="0.85", zorder=-1)
            ax.axhline((L["swl"] - bed) / d, color="k", lw=0.5, ls=":")
            ax.axhline((L["z_floor"] - bed) / d, color="0.5", lw=0.5, ls="--")
            ax.axvline(0.0, color="k", lw=0.5)
            ax.set_title(titles[face], fontsize=9)
            ax.set_xlabel("dp (Pa)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6)
        axes[0].set_ylabel("z / d  (grey: slots; dashed: chamber floor)")
        written.append(_save(fig, out / f"caisson_profiles{tag}.png"))
        fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for ax, key in zip(axes, ("front", "back", "total")):
            for label, a in results:
                c = a["caissons"][ci]
                ax.plot(a["t"], c["forces"][key]["F"], lw=0.8,
                        label=f"{label}: max {c['forces'][key]['max']:.0f} N/m")
            ax.axvspan(*results[0][1]["caissons"][ci]["window"], color="0.92", zorder=-1)
            ax.set_ylabel(f"F_{key} (N/m)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        axes[-1].set_xlabel("t (s)  (+: landward; shaded: analysis window)")
        written.append(_save(fig, out / f"caisson_forces{tag}.png"))
        slots = results[0][1]["caissons"][ci]["slots"]
        fig, axes = plt.subplots(len(slots), 1, figsize=(9, 2.6 * len(slots)), sharex=True)
        axes = np.atleast_1d(axes)
        a0 = results[0][1]
        for ax, sl in zip(axes, slots):
            ax.plot(a0["t"], sl["drop"], lw=0.8, label="dp_sea - dp_chamber")
            ax.plot(a0["t"], sl["bernoulli"], lw=0.8, label="1/2 rho u|u| (slot middle)")
            ax.plot(a0["t"], sl["fit"], lw=0.6, ls="--",
                    label=f"fit: loss {sl['loss']:.2f}, inertia {sl['inertia']:.3g} "
                          f"(R^2 {sl['r2']:.2f})")
            ax.set_ylabel(f"slot at SWL{sl['z']:+.3f} m (Pa)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        axes[-1].set_xlabel(f"t (s)  ({results[0][0]})")
        written.append(_save(fig, out / f"caisson_slots{tag}.png"))
    field = _field_figure(Path(run_dirs[0]), results[0][1], out)
    if field:
        written.append(field)
    return written


def _field_figure(run_dir, a, out):
    """dp of the particles near the first caisson at the snapshot nearest the instant of
    the largest load on its seaward face (the crest at the front wall; the paper's Fig. 7)."""
    import h5py
    path = run_dir / "run.h5"
    if not path.exists():
        return None
    c = a["caissons"][0]
    t_hit = c["profiles"]["sea"]["t"]
    L = c["layout"]
    sc = a["scene"]
    rho0, g = sc["physics"]["rho0"], sc["physics"]["g"]
    with h5py.File(path, "r") as f:
        snaps = [(abs(float(gr.attrs["t"]) - t_hit), k) for k, gr in f["snapshots"].items()]
        if not snaps:
            return None
        _, key = min(snaps)
        gr = f["snapshots"][key]
        t_snap = float(gr.attrs["t"])
        pos = gr["position"][...]
        p = gr["p"][...]
    x, z = pos[:, 0], pos[:, 1]
    dp = p - rho0 * g * np.maximum(L["swl"] - z, 0.0)
    span = L["x_end"] - L["x_sea"]
    near = (x > L["x_sea"] - 2 * span) & (x < L["x_end"] + 0.1 * span)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    lim = max(float(np.percentile(np.abs(dp[near]), 99)), 1.0)
    scat = ax.scatter(x[near], z[near], c=dp[near], s=4, cmap="RdBu_r", vmin=-lim, vmax=lim, lw=0)
    from .structures import caisson_solids
    entry = next(s_ for s_ in sc["structure"] if s_["name"] == c["name"])
    for piece in caisson_solids(entry, L):
        ax.add_patch(plt.Rectangle((piece["x"][0], piece["z"][0]), piece["x"][1] - piece["x"][0],
                                   piece["z"][1] - piece["z"][0], color="0.4"))
    fig.colorbar(scat, ax=ax, label="dp (Pa)")
    ax.set_xlim(L["x_sea"] - 2 * span, L["x_end"] + 0.1 * span)
    ax.set_ylim(L["z_bed"], L["z_top"] + 0.05)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title(f"dp at t = {t_snap:.2f} s (largest load on the seaward face at {t_hit:.2f} s), "
                 f"{sc['numerics']['diffusion']}", fontsize=9)
    return _save(fig, out / "caisson_field.png")


def plot_run(run_dir, others=(), out=None):
    """Figures of one run, or of several overlaid; returns the paths written."""
    dirs = [Path(run_dir)] + [Path(o) for o in others]
    out = Path(out) if out else dirs[0] / "plots"
    out.mkdir(parents=True, exist_ok=True)
    written = []
    if len(dirs) == 1:
        written += _gauges_dp(dirs[0], out)
    if _has_structures(dirs[0]):
        written += caisson_figures(dirs, out)
    else:
        written += wall_figures(dirs, out)
    return written


def theory_amplitudes(scene, z_d):
    """First- and second-harmonic dynamic-pressure amplitudes of 2nd-order theory at z/d."""
    wm = scene["wavemaker"]
    d = scene["water"]["depth"]
    _, parts = waves.standing_wall_pressure(np.asarray(z_d) * d - d, 0.0, wm["height"],
                                            wm["period"], d, scene["physics"]["rho0"],
                                            scene["physics"]["g"])
    return np.abs(parts["p1"]), np.abs(parts["p2"])





def beta_figure(scene, path, window=None):
    """The particles of a scene at t = 0 coloured by HY's beta (the paper's Fig. 1), with the
    ghosts (grey) and the gauge points (red); ``window = (x0, x1, z0, z1)`` zooms in."""
    from .simulation import Simulation
    sim = Simulation(scene)
    fig, ax = plt.subplots(figsize=(9, 5))
    ms = max(2.0, 60.0 * sim.dx)
    gh = sim.ghosts
    ax.scatter(gh["x"], gh["z"], s=ms, c="0.7", marker="s", lw=0, label="ghosts")
    sc = ax.scatter(sim.x, sim.z, s=ms, c=sim.beta, cmap="viridis", vmin=0, vmax=1, lw=0)
    ax.plot(sim.gauges.x, sim.gauges.z, "r.", ms=2, label="gauges")
    fig.colorbar(sc, ax=ax, label="beta (0: MO, 1: AN)")
    if window is not None:
        ax.set_xlim(window[0], window[1])
        ax.set_ylim(window[2], window[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title(f"{scene['scene']['name']}: {scene['numerics']['diffusion']} zones, "
                 f"dx = {sim.dx:.4g} m")
    ax.legend(fontsize=7, loc="lower left")
    return _save(fig, path)


def _metric_columns(rows, metrics):
    keys = []
    for m in metrics:
        keys += ({"standing": ["period_error", "amplitude_error", "decay_ratio"],
                  "band": ["band", "band_rms"], "harmonic": ["p1_error"]}.get(m, [m]))
    return [k for k in keys if any(np.isfinite(float(r.get(k, np.nan))) for r in rows)]


def _completed_values(rows, key):
    """``key`` of each row as a float, NaN for a cell that did not complete: a failed run's
    metrics come from its record up to the failure and are not a result to plot or rank."""
    return [float(r.get(key, np.nan)) if str(r["status"]) == "completed" else float("nan")
            for r in rows]


def _tick_label(value):
    """A varied value as a short tick label: numbers to 4 significant digits."""
    try:
        return f"{float(value):.4g}"
    except (TypeError, ValueError):
        return str(value)


def sweep_figure(rows, varied, metrics, path):
    """``sweep.png`` of ``psph sweep``: each metric against the first varied key, one line
    per combination of the others (blown-up cells marked x at the axis), and, with an error
    metric, the error against wall time with the Pareto front."""
    from .sweep import pareto_front
    keys = _metric_columns(rows, metrics)
    errors = [k for k in ("p1_error", "erms", "period_error") if k in keys]
    panels = len(keys) + (1 if errors else 0)
    if not panels:
        return None
    fig, axes = plt.subplots(1, panels, figsize=(4.6 * panels, 3.8), squeeze=False)
    first, others = varied[0], varied[1:]
    groups = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in others), []).append(r)
    xs = list(dict.fromkeys(r[first] for r in rows))
    for ax, key in zip(axes[0], keys):
        for label, grp in groups.items():
            pos = [xs.index(r[first]) for r in grp]
            val = _completed_values(grp, key)
            name = ", ".join(f"{k.split('.')[-1]}={v}" for k, v in zip(others, label)) or key
            ax.plot(pos, val, "o-", label=name)
            failed = [p for p, r in zip(pos, grp) if str(r["status"]).startswith("failed")]
            if failed:
                ax.plot(failed, [0] * len(failed), "kx", ms=9)
        ax.set_xticks(range(len(xs)), [_tick_label(x) for x in xs])
        ax.set_xlabel(first)
        ax.set_ylabel(key + (" (Pa)" if key == "erms" else ""))
        ax.grid(alpha=0.3)
        if len(groups) > 1 and ax is axes[0][0]:
            ax.legend(fontsize=6)
    if panels > len(keys):
        ax = axes[0][-1]
        cost = [float(r.get("wall_s", np.nan)) for r in rows]
        if errors[0] != "period_error":  # the first harmonic's error, else e_RMS
            err_key = errors[0]
            err = np.abs(_completed_values(rows, err_key))
        else:  # the standing wave: the worse of its period and amplitude errors
            err_key = "max(period, amplitude error)"
            err = np.maximum(np.abs(_completed_values(rows, "period_error")),
                             np.abs(_completed_values(rows, "amplitude_error")))
        ax.plot(cost, err, "o", color="0.6")
        front = pareto_front(cost, err)
        ax.plot([cost[i] for i in front], [err[i] for i in front], "r-o", label="Pareto front")
        for i in front:
            ax.annotate(str(int(rows[i]["cell"])), (cost[i], err[i]), fontsize=7)
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel(f"|{err_key}|")
        ax.set_xscale("log")
        ax.set_yscale("log")
        # the minor ticks' labels of a log axis overlap; an axis spanning less than a decade
        # has no major tick, so it gets one at every 1-9 x 10^k instead
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        positive = [c for c in cost if np.isfinite(c) and c > 0]
        if positive and max(positive) < 10 * min(positive):
            ax.xaxis.set_major_locator(matplotlib.ticker.LogLocator(subs=np.arange(1.0, 10.0)))
            ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3, which="both")
    return _save(fig, path)


def impact_figure(run_dirs, labels, out):
    """p* at the Lobovsky sensors 2-4 of dam-break runs over the experiment's 2.5-97.5 %
    band and median (psph.impact), one panel a sensor; written to ``out``."""
    import math

    from .analysis import LOBOVSKY_SENSORS, lobovsky_band
    from .impact import read_run

    runs = [read_run(d)[1:] for d in run_dirs]
    fig, axs = plt.subplots(len(LOBOVSKY_SENSORS), 1, figsize=(10, 9), sharex=True)
    for ax, name in zip(axs, LOBOVSKY_SENSORS):
        te, lo, med, hi = lobovsky_band(name)
        ax.fill_between(te, lo, hi, color="0.8", label="experiment 2.5-97.5 %")
        ax.plot(te, med, "k", lw=1.2, label="experiment median")
        for (t, cols, rho0, g, H), label in zip(runs, labels):
            if name + ":p" in cols:
                ax.plot(t * math.sqrt(g / H), cols[name + ":p"] / (rho0 * g * H), lw=0.6,
                        label=label)
        ax.set_xlim(2.0, 7.0)
        ax.set_ylim(-1.0, 4.0)
        ax.set_ylabel(f"{name}: p / (rho g H)")
        ax.grid(alpha=0.3)
    axs[0].legend(ncol=3, fontsize=8)
    axs[-1].set_xlabel("t sqrt(g/H)")
    fig.tight_layout()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
