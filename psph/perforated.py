"""Analysis of perforated-caisson runs: face profiles, forces, slot flow, reflection.

Reads a run directory (``summary.json``, ``gauges.csv`` and ``gauge_points.csv``); the gauge
positions come from the run's record of them (:func:`psph.analysis.read_gauge_points`) or, for
a caisson's faces, from the resolved scene (:class:`psph.gauges.Gauges` rebuilds them exactly
as the run placed them), never from the gauge names.  Every formula is stated in docs/validation/perforated.md.
"""
import json
from pathlib import Path

import numpy as np

from . import structures, waves
from .analysis import lowpass_harmonics, read_gauge_points, read_gauges
from .gauges import Gauges
from .scene import as_raw


def vertical_wall_equivalent(scene):
    """The raw scene of the same flume with each caisson replaced by a solid vertical
    breakwater whose face is the caisson's seaward face (the reference of the force and
    reflection comparison), with a ``wall`` gauge every dx up its face."""
    raw = as_raw(scene)
    bed, depth = scene["water"]["bed"], scene["water"]["depth"]
    for c in scene["structure"]:
        L = structures.caisson_layout(c, bed, depth)
        raw["solid"].append({"type": "rectangle", "name": f"{c['name']}:block",
                             "x": [L["x_sea"], L["x_end"]],
                             "z": [bed - structures.BED_OVERLAP, L["z_top"]], "structure": True})
        raw["gauge"].append({"type": "wall", "name": "wall", "start": [L["x_sea"], bed],
                             "end": [L["x_sea"], L["z_top"]]})
    raw["scene"]["name"] = scene["scene"]["name"] + "_vertical"
    raw["structure"] = []
    return raw


def run_scene(run_dir):
    """The resolved scene a run used (from its summary.json)."""
    return json.loads((Path(run_dir) / "summary.json").read_text())["resolved_scene"]


def caisson_points(scene):
    """The face gauges of each caisson, with their positions (rebuilt from the scene).

    Returns a list, one dict per caisson: ``name``, ``layout``
    (:func:`psph.structures.caisson_layout`), and ``faces``: face -> dict with ``names``
    (gauge names, in order along the face), ``s`` (the coordinate along it: z for the
    vertical faces, x for the horizontal ones) and ``parts`` (index lists of the points on
    each solid piece, for integrals).  Faces: ``sea``, ``front``, ``back``, ``cover``,
    ``floor``; ``holes``: per slot the names of its ``sea``, ``mid`` and ``chamber`` points.
    """
    g = Gauges(scene, scene["numerics"]["dx"])
    pos = dict(zip(g.names, zip(g.x, g.z)))
    bed, depth = scene["water"]["bed"], scene["water"]["depth"]
    out = []
    for c in scene["structure"]:
        L = structures.caisson_layout(c, bed, depth)
        pieces = structures.front_pieces(L)
        spans = {"sea": [(bed, L["z_floor"])] + pieces + [(L["z_cover"], L["z_top"])],
                 "front": pieces, "back": [(L["z_floor"], L["z_cover"])],
                 "cover": [(L["x_front"], L["x_back"])], "floor": [(L["x_front"], L["x_back"])]}
        faces = {}
        for face, parts in spans.items():
            names = [n for n, entry in zip(g.names, g.entries) if entry == f"{c['name']}:{face}"]
            axis = 1 if face in ("sea", "front", "back") else 0
            sv = np.array([pos[n][axis] for n in names])
            order = np.argsort(sv, kind="stable")
            names = [names[i] for i in order]
            sv = sv[order]
            tol = 1e-9 + 1e-6 * depth
            idx = [np.flatnonzero((sv >= lo - tol) & (sv <= hi + tol)) for lo, hi in parts]
            faces[face] = {"names": names, "s": sv, "parts": idx}
        holes = [{k: f"{c['name']}:hole{i}:{k}" for k in ("sea", "mid", "chamber")}
                 for i in range(len(L["holes"]))]
        out.append({"name": c["name"], "layout": L, "faces": faces, "holes": holes,
                    "structure": c})
    return out


def submerged_face_gauges(scene, faces=("sea", "front", "back")):
    """The names of the caissons' face gauges at or below the SWL on ``faces``, in the order
    of :func:`caisson_points` (each face from the bottom up): the points whose e_RMS the
    sweeps' Fig. 8 on the caissons compares (docs/sweeps.md, erms)."""
    swl = scene["water"]["bed"] + scene["water"]["depth"]
    tol = 1e-9 + 1e-6 * scene["water"]["depth"]
    names = []
    for c in caisson_points(scene):
        for face in faces:
            f = c["faces"][face]
            names += [n for n, s in zip(f["names"], f["s"]) if s <= swl + tol]
    return names


def loading_window(scene):
    """The window (t0, t_end) in which the waves load the caissons of a regular-wave run:
    from the arrival of the wave front at the nearest caisson's seaward face, x / c_g with
    c_g the wave's group velocity and the piston at rest at x = 0, to the end of the run.

    Unlike :func:`analysis_window` it keeps the build-up of the wave train: it is the window
    of comparisons between runs of the same scene (which share the transient), for the
    short scenes whose record ends before a clean periodic window begins."""
    wm = scene["wavemaker"]
    cg = waves.group_velocity(wm["period"], scene["water"]["depth"], scene["physics"]["g"])
    x = min(c["x"] for c in scene["structure"])
    return x / cg, scene["time"]["t_end"]


def analysis_window(scene, x_probe, x_reflector):
    """The clean window (t0, t1) at ``x_probe`` of a regular-wave run in a flume whose
    piston rests at x = 0 and whose structure faces the waves at ``x_reflector``.

    With the group velocity c_g of the wave: the wave reflected by the structure has
    passed the probe after (2 x_r - x_p)/c_g, plus the ramp and one period for its front
    to fill in; the waves re-reflected by the paddle come back after (2 x_r + x_p)/c_g.
    The window is trimmed to a whole number of periods, ending at t1 = min(that,
    t_end - T/4): the last quarter period is left out, where the analysis filter
    (:func:`psph.analysis.lowpass`) smooths the record's end.
    """
    wm = scene["wavemaker"]
    T = wm["period"]
    cg = waves.group_velocity(T, scene["water"]["depth"], scene["physics"]["g"])
    ramp = wm["ramp"] or T
    t0 = (2 * x_reflector - x_probe) / cg + ramp + T
    t1 = min((2 * x_reflector + x_probe) / cg, scene["time"]["t_end"] - 0.25 * T)
    n = int(np.floor((t1 - t0) / T + 1e-9))
    if n < 1:
        return t1 - T, t1
    return t1 - n * T, t1


def _integral(s, v, parts):
    """Trapezoid integral of v(s) over each part (index lists); v may be (n, nt)."""
    total = 0.0
    for idx in parts:
        if len(idx) > 1:
            total = total + np.trapezoid(v[idx], s[idx], axis=0)
    return total


#: Harmonics of the wave kept in the analysed series: the paper's m = 3-4 real harmonics;
#: above them the gauges carry the acoustic noise of slot jets and impacts (spikes of
#: 10 kPa in a 1 kPa signal at a slot's lip by the SWL, docs/validation/perforated.md).
HARMONICS = 4


#: the slot's loss law is fitted only where the jet's dynamic pressure reaches this share of
#: the drop across the slot (:func:`slot_fit`)
SLOT_FIT_MIN_JET = 0.01


def jet_pressure(u, rho0):
    """Bernoulli's estimate of the drop across a slot, 1/2 rho0 u |u| (signed with the jet
    velocity ``u``; docs/validation/perforated.md, Slots)."""
    return 0.5 * rho0 * u * np.abs(u)


def slot_fit(t, drop, u, rho0, thickness, sel):
    """``(a, b, R^2, fit)`` of the slot's loss law fitted by least squares over ``sel``:

        drop = a (1/2 rho0 u |u|) + b rho0 t_f du/dt

    (a: the loss coefficient, b t_f: the added length of the inertia term; t_f the wall's
    ``thickness``), ``fit`` the law over the whole record.  Where the jet's 1/2 rho0 u^2 stays
    below :data:`SLOT_FIT_MIN_JET` of the largest |drop| over ``sel`` (the slot's middle dry
    in the window: its gauge reads u = 0 but for the low-pass's smear), or the two terms
    cannot be told apart, a, b and R^2 are NaN."""
    bern = jet_pressure(u, rho0)
    dudt = np.gradient(u, t)
    A = np.stack([bern[sel], rho0 * thickness * dudt[sel]], axis=1)
    coef, _, rank, _ = np.linalg.lstsq(A, drop[sel], rcond=None)
    if rank < 2 or np.abs(bern[sel]).max() < SLOT_FIT_MIN_JET * np.abs(drop[sel]).max():
        return float("nan"), float("nan"), float("nan"), np.full(len(t), np.nan)
    resid = drop[sel] - A @ coef
    r2 = 1.0 - float(np.sum(resid ** 2) / max(np.sum((drop[sel] - drop[sel].mean()) ** 2), 1e-300))
    return float(coef[0]), float(coef[1]), r2, coef[0] * bern + coef[1] * rho0 * thickness * dudt


def caisson_analysis(run_dir, harmonics=HARMONICS):
    """Pressures, forces and slot flow on the caissons of a run (per unit width).

    Every series is first low-passed: the first ``harmonics`` harmonics pass, a cosine
    roll-off from (harmonics + 1/2)/T to (harmonics + 2)/T (:func:`psph.analysis.lowpass`;
    ``harmonics = None``: the raw samples); ``raw_peak`` keeps the raw force maxima.

    Returns a dict with ``scene``, ``t``, ``window`` (at the front wall,
    :func:`analysis_window`) and per caisson (list ``caissons``):

    * ``profiles``: per face (sea, front, back) the instant of its largest load in the
      window (dp integrated along the face: the crest on it), dp along the face at that
      instant (the seed paper's Figs. 5-6, "at the instants of maximum SWL pressure": each
      wall at its own instant) and the point nearest the SWL (``swl_point``);
    * ``forces``: horizontal force series (N/m, +x = landward) of the front wall
      (seaward face minus chamber face over the perforated height), the back wall (its
      chamber face) and the whole caisson (seaward face minus front chamber face plus back
      wall), and their maxima and minima in the window; from dp, so the still-water load
      is left out;
    * ``face_stats``: per face the mean of the window-mean dp over its points, and the
      extremes of dp;
    * ``slots``: per slot the pressure drop dp_sea - dp_chamber, the velocity u at the
      slot's middle, Bernoulli's estimate 1/2 rho u|u|, and the least-squares fit
      dp_drop = a (1/2 rho u|u|) + b rho t_f du/dt (a: the loss coefficient, b t_f: the
      inertial length) with its coefficient of determination.
    """
    run_dir = Path(run_dir)
    scene = run_scene(run_dir)
    t, raw_cols = read_gauges(run_dir / "gauges.csv")
    T = scene["wavemaker"]["period"]
    if harmonics:
        names = list(raw_cols)
        filtered = lowpass_harmonics(t, np.array([raw_cols[n] for n in names]), T, harmonics)
        cols = dict(zip(names, filtered))
    else:
        cols = raw_cols
    rho0 = scene["physics"]["rho0"]
    out = {"scene": scene, "t": t, "caissons": [], "harmonics": harmonics}
    for c in caisson_points(scene):
        L = c["layout"]
        win = analysis_window(scene, L["x_sea"], L["x_sea"])
        sel = (t >= win[0]) & (t <= win[1])
        res = {"name": c["name"], "layout": L, "window": win, "profiles": {}, "slots": []}
        dp = {}
        for face, f in c["faces"].items():
            dp[face] = np.array([cols[n + ":dp"] for n in f["names"]])
        # per face: the mean over its points of the window-mean dp (a formulation that
        # does not keep the hydrostatic balance shows it as a drift), and the extremes
        res["face_stats"] = {face: {"mean": float(dp[face][:, sel].mean()),
                                    "min": float(dp[face][:, sel].min()),
                                    "max": float(dp[face][:, sel].max())}
                             for face in dp if len(dp[face])}
        for face in ("sea", "front", "back"):
            # each face at the instant of its own largest load (dp integrated along it):
            # the crest on it.  The largest dp at the point nearest the SWL picks the same
            # instant on a solid face, but where that point is a slot's lip (caisson 1's
            # slot at the SWL) it peaks with the slot's jet, in the wave's trough.
            f = c["faces"][face]
            k = int(np.argmin(np.abs(f["s"] - L["swl"])))
            load = np.asarray(_integral(f["s"], dp[face], f["parts"]), dtype=np.float64)
            j = np.flatnonzero(sel)[int(np.argmax(load[sel]))]
            res["profiles"][face] = {"z": f["s"], "dp": dp[face][:, j], "t": float(t[j]),
                                     "swl_point": f["names"][k]}
        sea, front, back = c["faces"]["sea"], c["faces"]["front"], c["faces"]["back"]
        sea_perforated = [idx for (lo, hi), idx in zip(
            [(None, None)] + structures.front_pieces(L) + [(None, None)], sea["parts"])
            if lo is not None]
        f_front = (_integral(sea["s"], dp["sea"], sea_perforated)
                   - _integral(front["s"], dp["front"], front["parts"]))
        f_back = _integral(back["s"], dp["back"], back["parts"])
        f_total = (_integral(sea["s"], dp["sea"], sea["parts"])
                   - _integral(front["s"], dp["front"], front["parts"]) + f_back)
        raw = {face: np.array([raw_cols[n + ":dp"] for n in f["names"]])
               for face, f in c["faces"].items()}
        raw_total = (_integral(sea["s"], raw["sea"], sea["parts"])
                     - _integral(front["s"], raw["front"], front["parts"])
                     + _integral(back["s"], raw["back"], back["parts"]))
        res["forces"] = {}
        for key, v in (("front", f_front), ("back", f_back), ("total", f_total)):
            v = np.asarray(v, dtype=np.float64)
            res["forces"][key] = {"F": v, "max": float(v[sel].max()), "min": float(v[sel].min())}
        res["forces"]["total"]["raw_peak"] = float(np.asarray(raw_total)[sel].max())
        tf = c["structure"]["front_thickness"]
        for i, hole in enumerate(c["holes"]):
            drop = cols[hole["sea"] + ":dp"] - cols[hole["chamber"] + ":dp"]
            u = cols[hole["mid"] + ":u"]
            bern = jet_pressure(u, rho0)
            loss, inertia, r2, fit = slot_fit(t, drop, u, rho0, tf, sel)
            lo, hi = L["holes"][i]
            res["slots"].append({"z": 0.5 * (lo + hi) - L["swl"], "drop": drop, "u": u,
                                 "bernoulli": bern, "fit": fit, "loss": loss,
                                 "inertia": inertia, "r2": r2,
                                 "drop_max": float(np.abs(drop[sel]).max()),
                                 "bernoulli_max": float(np.abs(bern[sel]).max()),
                                 "u_max": float(np.abs(u[sel]).max())})
        out["caissons"].append(res)
    return out


def wall_analysis_flat(run_dir, prefix="wall", harmonics=HARMONICS):
    """Force and profile on a solid vertical wall gauged by a ``wall`` gauge (the vertical
    breakwater of :func:`vertical_wall_equivalent`): positions from the scene, the series
    low-passed as in :func:`caisson_analysis`."""
    run_dir = Path(run_dir)
    scene = run_scene(run_dir)
    t, cols = read_gauges(run_dir / "gauges.csv")
    if harmonics:
        T = scene["wavemaker"]["period"]
        names = list(cols)
        cols = dict(zip(names, lowpass_harmonics(t, np.array([cols[n] for n in names]), T,
                                                 harmonics)))
    points = read_gauge_points(run_dir)
    names = [n for n, pt in points.items() if pt["gauge"] == prefix and pt["type"] == "wall"]
    z = np.array([points[n]["z"] for n in names])
    x = points[names[0]]["x"]
    dp = np.array([cols[n + ":dp"] for n in names])
    win = analysis_window(scene, x, x)
    sel = (t >= win[0]) & (t <= win[1])
    F = np.trapezoid(dp, z, axis=0)
    swl = scene["water"]["bed"] + scene["water"]["depth"]
    k = int(np.argmin(np.abs(z - swl)))
    j = np.flatnonzero(sel)[int(np.argmax(dp[k][sel]))]
    return {"scene": scene, "t": t, "window": win, "z": z, "F": F,
            "F_max": float(F[sel].max()), "F_min": float(F[sel].min()),
            "profile": dp[:, j], "profile_t": float(t[j])}


def reflection(run_dir, names=("wg1", "wg2", "wg3"), x_reflector=None):
    """Incident and reflected first-harmonic wave amplitudes from three wave gauges
    (:func:`psph.analysis.incident_reflected`) over their clean window.

    The window is the one of the gauge nearest the paddle (the last to be reached by the
    re-reflected wave is the farthest; the nearest sees it first).  Returns a dict with
    ``a_i``, ``a_r``, ``K_r``, the window, and ``K_r_pairs``: the three two-gauge estimates
    (Goda and Suzuki), whose spread is the measurement's uncertainty reported in docs.
    """
    from .analysis import incident_reflected
    run_dir = Path(run_dir)
    scene = run_scene(run_dir)
    t, cols = read_gauges(run_dir / "gauges.csv")
    xs = {g["name"]: g["x"] for g in structures.gauge_entries(scene) if g["type"] == "wave"}
    x = np.array([xs[n] for n in names])
    if x_reflector is None:
        x_reflector = min(structures.caisson_layout(c, scene["water"]["bed"],
                                                    scene["water"]["depth"])["x_sea"]
                          for c in scene["structure"]) if scene["structure"] else None
    win = analysis_window(scene, float(x.min()), x_reflector)
    sel = (t >= win[0]) & (t <= win[1])
    eta = np.array([cols[n + ":eta"][sel] for n in names])
    T = scene["wavemaker"]["period"]
    d = scene["water"]["depth"]
    res = incident_reflected(t[sel], eta, x, T, d, scene["physics"]["g"])
    for key in ("c_i", "c_r"):  # complex: not for the JSON report
        res.pop(key)
    pairs = []
    for a, b in ((0, 1), (1, 2), (0, 2)):
        pairs.append(incident_reflected(t[sel], eta[[a, b]], x[[a, b]], T, d,
                                        scene["physics"]["g"])["K_r"])
    res.update({"window": win, "x": x, "K_r_pairs": pairs})
    return res
