"""Wall-treatment test cases as scene dicts (docs/validation/walls.md).

Each builder returns a *raw* scene (the TOML structure as a dict) for
:func:`psph.scene.resolve`; tests and ``launch/validate_walls.py`` run them.  All are closed
tanks of still water (or a standing wave) whose exact answer is hydrostatic: p = rho0 g (d - z)
on every wetted face, the water at rest; :func:`reflection_flume` is a wave flume whose
wall's reflection is measured (docs/validation/reflection.md).
"""
import math

import numpy as np

WALL = 0.15  # wall thickness of the tanks (m), more than the support at the dx used here


def _tank_solids(x0, x1, z0, top):
    return [
        {"type": "rectangle", "name": "floor", "x": [x0 - WALL, x1 + WALL], "z": [z0 - WALL, z0]},
        {"type": "rectangle", "name": "left", "x": [x0 - WALL, x0], "z": [z0 - WALL, top]},
        {"type": "rectangle", "name": "right", "x": [x1, x1 + WALL], "z": [z0 - WALL, top]},
    ]


def offset_tank(offset, dx=0.025, depth=1.0, width=1.0, kind="hydrostatic", t_end=3.0,
                diffusion="MO", amplitude=0.02):
    """A closed tank with every wall off the multiples of dx by ``offset`` dx.

    The left wall sits at x = offset dx, the floor at z = offset dx and the right wall at
    x = width + 2 offset dx (so the width is no multiple of dx either).  Gauges: ``right`` on
    the right wall at a quarter of the depth, ``left`` on the left wall at mid-depth,
    ``bottom`` mid-floor.  ``kind = "standing_wave"`` starts the first mode of amplitude
    ``amplitude`` (docs/oracles.md section 3).
    """
    x0 = offset * dx
    z0 = offset * dx
    x1 = x0 + width + offset * dx
    raw = {
        "scene": {"name": f"offset_tank_{offset:g}"},
        "time": {"t_end": t_end},
        "numerics": {"dx": dx, "diffusion": diffusion},
        "water": {"depth": depth, "bed": z0},
        "fluid": [{"type": "rectangle", "x": [x0, x1], "z": [z0, z0 + depth]}],
        "solid": _tank_solids(x0, x1, z0, z0 + 1.5 * depth),
        "gauge": [
            {"type": "point", "name": "right", "x": x1, "z": z0 + 0.25 * depth},
            {"type": "point", "name": "left", "x": x0, "z": z0 + 0.5 * depth},
            {"type": "point", "name": "bottom", "x": 0.5 * (x0 + x1), "z": z0},
        ],
        "output": {"gauge_dt": 0.01},
    }
    if kind == "standing_wave":
        raw["initial"] = {"type": "standing_wave", "amplitude": amplitude, "mode": 1,
                          "tank": [x0, x1]}
        raw["gauge"][0]["z"] = z0 + 0.5 * depth
    return raw


def slope_tank(run, dx=0.025, depth=0.5, t_end=None):
    """Still water over a plane slope of ``run`` : 1 (horizontal : vertical) that leaves the
    floor 1 m from the left wall and rises to 1.5 d.  Gauges every dx along the sloping face
    below the water (``slope`` wall gauge), from 2 dx above its toe to 3 dx below the SWL."""
    toe = 1.0
    top = 1.5 * depth
    crest = toe + top * run
    wet_end = toe + depth * run
    slope = {"type": "polygon", "name": "slope",
             "vertices": [[toe, 0.0], [crest + WALL, 0.0], [crest + WALL, top], [crest, top]]}
    s = 1.0 / math.hypot(run, 1.0)
    raw = {
        "scene": {"name": f"slope_1_{run:g}"},
        "time": {"t_end": t_end or 20.0 * math.sqrt(depth / 9.81)},
        "numerics": {"dx": dx, "diffusion": "AN"},
        "water": {"depth": depth},
        "fluid": [{"type": "polygon", "vertices": [[0.0, 0.0], [toe, 0.0], [wet_end, depth],
                                                   [0.0, depth]]}],
        "solid": [
            {"type": "rectangle", "name": "floor", "x": [-WALL, crest + WALL], "z": [-WALL, 0.0]},
            {"type": "rectangle", "name": "left", "x": [-WALL, 0.0], "z": [-WALL, top]},
            slope,
        ],
        "gauge": [{"type": "wall", "name": "slope", "start": [toe + 2 * dx * run * s, 2 * dx * s],
                   "end": [toe + (depth - 3 * dx) * run, depth - 3 * dx]}],
        "output": {"gauge_dt": 0.02},
    }
    return raw


def v_tank(dx=0.025, depth=0.5, t_end=None):
    """Still water in a V-shaped tank whose two faces rise at 45 degrees from its bottom
    vertex at (0, 0).  Gauges along the left face below the water."""
    top = 1.5 * depth
    w = WALL
    left = {"type": "polygon", "name": "left",
            "vertices": [[0.0, 0.0], [-top, top], [-top - w, top], [-top - w, -w], [0.0, -w]]}
    right = {"type": "polygon", "name": "right",
             "vertices": [[0.0, -w], [top + w, -w], [top + w, top], [top, top], [0.0, 0.0]]}
    raw = {
        "scene": {"name": "v_tank"},
        "time": {"t_end": t_end or 20.0 * math.sqrt(depth / 9.81)},
        "numerics": {"dx": dx, "diffusion": "AN"},
        "water": {"depth": depth},
        "fluid": [{"type": "polygon", "vertices": [[0.0, 0.0], [depth, depth], [-depth, depth]]}],
        "solid": [left, right],
        "gauge": [{"type": "wall", "name": "face", "start": [-2 * dx, 2 * dx],
                   "end": [-(depth - 3 * dx), depth - 3 * dx]}],
        "output": {"gauge_dt": 0.02},
    }
    return raw


def plate_tank(dx=0.02, left_level=0.4, right_level=0.25, thickness=None, t_end=2.0,
               plate_x=0.5, width=1.0, slot=None):
    """A tank split by a vertical plate ``thickness`` (default 2 dx) thick standing on the
    floor and rising above the water: water at ``left_level`` on its left and
    ``right_level`` on its right (0: that side dry).  ``slot = (z0, z1)`` cuts an opening
    through the plate (two plate pieces).  Wall gauges every dx on both faces of the plate
    (``plate_left``, ``plate_right``), from dx up to 3 dx below each side's level."""
    thickness = thickness or 2 * dx
    top = 1.2 * max(left_level, right_level) + 0.1
    xa, xb = plate_x, plate_x + thickness
    solids = _tank_solids(0.0, width, 0.0, top)
    if slot is None:
        solids.append({"type": "rectangle", "name": "plate", "x": [xa, xb], "z": [-WALL, top]})
    else:
        solids.append({"type": "rectangle", "name": "plate_low", "x": [xa, xb], "z": [-WALL, slot[0]]})
        solids.append({"type": "rectangle", "name": "plate_high", "x": [xa, xb], "z": [slot[1], top]})
    fluid = []
    gauges = []
    if left_level > 0:
        fluid.append({"type": "rectangle", "x": [0.0, xa], "z": [0.0, left_level]})
        if slot is None:
            gauges.append({"type": "wall", "name": "plate_left", "start": [xa, dx],
                           "end": [xa, left_level - 3 * dx]})
    if right_level > 0:
        fluid.append({"type": "rectangle", "x": [xb, width], "z": [0.0, right_level]})
        if slot is None:
            gauges.append({"type": "wall", "name": "plate_right", "start": [xb, dx],
                           "end": [xb, right_level - 3 * dx]})
    return {
        "scene": {"name": "plate_tank"},
        "time": {"t_end": t_end},
        "numerics": {"dx": dx, "diffusion": "AN"},
        "water": {"depth": max(left_level, right_level)},
        "fluid": fluid,
        "solid": solids,
        "gauge": gauges,
        "output": {"gauge_dt": 0.02},
    }


def block_tank(width, dx=0.4 / 30, depth=0.4, top=0.3, x0=0.5, slot=None, t_end=2.0):
    """Still water ``depth`` deep in a 1 m tank drawn as *one* fluid region over a solid
    ``width`` wide standing on the floor from ``x0``: a submerged block up to ``top``, or,
    with ``slot = (z0, z1)``, a plate rising above the water with an opening through it.
    Its faces miss the region's uniform lattice (x0 = 37.5 dx at the default dx), so the
    fill's node lines are cut at them (docs/model.md, Solid walls, item 5).  Wall gauges every
    dx on the solid's two side faces below ``top`` (``left``, ``right``) and, for a block,
    along its top (``top``)."""
    xb = x0 + width
    solids = _tank_solids(0.0, 1.0, 0.0, 1.5 * depth)
    if slot is None:
        solids.append({"type": "rectangle", "name": "block", "x": [x0, xb], "z": [-WALL, top]})
    else:
        top = depth
        solids.append({"type": "rectangle", "name": "plate_low", "x": [x0, xb],
                       "z": [-WALL, slot[0]]})
        solids.append({"type": "rectangle", "name": "plate_high", "x": [x0, xb],
                       "z": [slot[1], 1.5 * depth]})
    gauges = [{"type": "wall", "name": "left", "start": [x0, dx], "end": [x0, top - dx]},
              {"type": "wall", "name": "right", "start": [xb, dx], "end": [xb, top - dx]}]
    if slot is None:
        gauges.append({"type": "wall", "name": "top", "start": [x0 + 0.5 * dx, top],
                       "end": [xb - 0.5 * dx, top]})
    return {
        "scene": {"name": "block_tank"},
        "time": {"t_end": t_end},
        "numerics": {"dx": dx, "diffusion": "AN"},
        "water": {"depth": depth},
        "fluid": [{"type": "rectangle", "x": [0.0, 1.0], "z": [0.0, depth]}],
        "solid": solids,
        "gauge": gauges,
        "output": {"gauge_dt": 0.02},
    }


def step_tank(dx=0.025, depth=0.6, step_height=0.25, t_end=None):
    """A hydrostatic tank 1.2 m long with a step (0.6 m long, ``step_height`` high) on the right
    half of its floor: a re-entrant corner at the step's foot, a salient one at its edge.
    Wall gauges along the step's vertical face and along its top."""
    x_step = 0.6
    raw = {
        "scene": {"name": "step_tank"},
        "time": {"t_end": t_end or 20.0 * math.sqrt(depth / 9.81)},
        "numerics": {"dx": dx, "diffusion": "AN"},
        "water": {"depth": depth},
        "fluid": [{"type": "rectangle", "x": [0.0, 1.2], "z": [0.0, depth]}],
        "solid": _tank_solids(0.0, 1.2, 0.0, 1.5 * depth) + [
            {"type": "rectangle", "name": "step", "x": [x_step, 1.2], "z": [-WALL, step_height]}],
        "gauge": [
            {"type": "wall", "name": "step_face", "start": [x_step, dx], "end": [x_step, step_height - dx]},
            {"type": "wall", "name": "step_top", "start": [x_step + dx, step_height],
             "end": [1.2 - dx, step_height]},
        ],
        "output": {"gauge_dt": 0.02},
    }
    return raw


def run_at_rest(raw, window=0.3, levels=None):
    """Run a still-water case and compare its gauges with hydrostatics.

    ``levels``: {gauge-name prefix: still-water level} for gauges whose water is not at the
    scene's SWL (the low side of a plate).

    Returns a dict: ``names, x, z`` of the gauge points, ``gauges`` the entry (or structure
    face) each belongs to, ``p`` (mean over the last
    ``window`` fraction of the run), ``exact`` = rho0 g (SWL - z), ``err`` = (p - exact) /
    (rho0 g d), ``umax`` / sqrt(g d) at the end, ``inside`` (fluid particles inside solids),
    ``wall_returns``, ``wall_contacts``, ``mass_drift`` and ``wall_s``.  Serial (one rank).
    """
    import time

    import numpy as np

    from .scene import resolve
    from .simulation import Simulation, run_loop

    scene = resolve(raw)
    sim = Simulation(scene)
    rows = []
    t0 = time.perf_counter()
    m0 = sim.diagnostics()["mass"]
    t_end = scene["time"]["t_end"]
    run_loop(sim, t_end, on_gauges=lambda t, p: rows.append((t, *p)),
             gauge_dt=scene["output"]["gauge_dt"])
    wall = time.perf_counter() - t0
    a = np.array(rows)
    p = a[a[:, 0] >= (1 - window) * t_end, 1:].mean(axis=0)
    phys = scene["physics"]
    d = scene["water"]["depth"]
    g = sim.gauges
    swl = np.full(len(g.z), g.swl)
    for prefix, level in (levels or {}).items():
        swl[[n.startswith(prefix) for n in g.names]] = level
    exact = phys["rho0"] * phys["g"] * np.maximum(swl - g.z, 0.0)
    diag = sim.diagnostics()
    return {"names": list(g.names), "gauges": list(g.entries), "x": g.x, "z": g.z, "p": p,
            "exact": exact,
            "err": (p - exact) / (phys["rho0"] * phys["g"] * d),
            "umax": diag["umax"] / math.sqrt(phys["g"] * d),
            "inside": sim.particles_inside_solids(), "wall_returns": sim.wall_returns,
            "wall_contacts": sim.wall_contacts,
            "mass_drift": abs(diag["mass"] - m0) / m0, "wall_s": wall,
            "fluid": len(sim.x), "ghosts": len(sim.ghosts["x"]), "t_end": t_end}


def standing_wave_offset_overrides(offset, dx=0.0125):
    """``--set`` overrides that move the shipped standing wave's left wall (and its gauges)
    ``offset`` dx off the multiples of dx and its right wall 2 ``offset`` dx off."""
    x0 = offset * dx
    x1 = 1.0 + 2 * offset * dx
    return [f"fluid.0.x=[{x0!r}, {x1!r}]", f"solid.0.x=[{x0 - 0.1!r}, {x1 + 0.1!r}]",
            f"solid.1.x=[{x0 - 0.1!r}, {x0!r}]", f"solid.2.x=[{x1!r}, {x1 + 0.1!r}]",
            f"initial.tank=[{x0!r}, {x1!r}]", f"gauge.0.start=[{x0!r}, 0.0]",
            f"gauge.0.end=[{x0!r}, 0.5]", f"numerics.dx={dx!r}"]


def standing_wave_at_offset(offset, dx=0.0125):
    """Run the shipped standing wave with its walls ``offset`` dx off the lattice.

    Returns a dict: ``period_ratio`` (linear theory / fitted, from the centre of mass),
    ``force_ratio`` (first-harmonic amplitude of the wall force int dp dz below the SWL over
    linear theory, docs/oracles.md section 3) and ``wall_s``.
    """
    from .analysis import (fit_damped_cosine, record_standing_wave, standing_wave_theory,
                           standing_wave_wall_amplitudes)

    sc, sim, t, p, xc, wall = record_standing_wave(standing_wave_offset_overrides(offset, dx))
    _, _, omega0 = standing_wave_theory(sc)
    fit = fit_damped_cosine(t, xc, omega0)
    amp, _, _ = standing_wave_wall_amplitudes(sc, sim.gauges.z, t, p, fit["omega"], fit["gamma"])
    return {"period_ratio": omega0 / fit["omega"], "force_ratio": amp, "wall_s": wall,
            "wall_returns": sim.wall_returns}


def caisson_tank(dx=0.4 / 30, front_thickness=0.03, t_end=2.0, diffusion="AN", holes=2,
                 chamber_width=0.2, cover_clearance=0.08):
    """Still water (d = 0.4 m) in a short tank closed on the left by a wall and on the right
    by perforated caisson 1 of docs/validation/perforated.md (x0 = 0.6 m): every face gauge
    should read rho0 g (SWL - z) and the water stay at rest."""
    depth = 0.4
    x0 = 0.6
    return {
        "scene": {"name": "caisson_tank"},
        "time": {"t_end": t_end},
        "numerics": {"dx": dx, "diffusion": diffusion},
        "water": {"depth": depth},
        "fluid": [{"type": "rectangle", "x": [0.0, x0], "z": [0.0, depth]}],
        "solid": [
            {"type": "rectangle", "name": "floor", "x": [-WALL, x0 + 0.5], "z": [-WALL, 0.0]},
            {"type": "rectangle", "name": "left", "x": [-WALL, 0.0], "z": [-WALL, 0.7]},
        ],
        "structure": [{"type": "perforated_caisson", "name": "caisson", "x": x0,
                       "chamber_width": chamber_width, "chamber_depth": 0.2,
                       "cover_clearance": cover_clearance, "porosity": 0.2, "holes": holes,
                       "front_thickness": front_thickness}],
        "output": {"gauge_dt": 0.02},
    }


# wave gauges of the reflection flume: three near the paddle (a), three 0.8-1.1 m off the wall (b)
REFLECTION_GAUGES = {"a": (0.9, 1.02, 1.2), "b": (2.9, 3.02, 3.2)}


def reflection_flume(name, d_over_dx=20, length=4.0, t_end=17.0, overrides=None):
    """``vertical_breakwater_small``'s paddle, wave (H = 0.02 m, T = 0.8 s, d = 0.54 m) and
    wall, the wall moved to ``length`` m so that the wall's reflection can be measured
    before the paddle's re-reflection comes back (docs/validation/reflection.md).

    Wave gauges ``a1-3`` and ``b1-3`` at :data:`REFLECTION_GAUGES` and ``wall`` 0.01 m off
    the wall; dx = d / ``d_over_dx``; ``overrides`` ({key: value} of ``[numerics]``) change
    the scene's numerics (HY, the wall flagged a structure).  Returns the raw scene.
    """
    from . import scene as scenes
    _, sc = scenes.load("vertical_breakwater_small")
    raw = scenes.as_raw(sc)
    raw["fluid"][0]["x"] = [0.0, length]
    for s in raw["solid"]:
        if s["name"] == "floor":
            s["x"] = [-0.6, length + 0.25]
        if s["name"] == "breakwater":
            s["x"] = [length, length + 0.25]
    raw["gauge"] = [{"type": "point", "name": "wall:front:z0.93", "x": length, "z": 0.5022}]
    for group, xs in REFLECTION_GAUGES.items():
        raw["gauge"] += [{"type": "wave", "name": f"{group}{i + 1}", "x": x}
                         for i, x in enumerate(xs)]
    raw["gauge"].append({"type": "wave", "name": "wall", "x": length - 0.01})
    raw["time"]["t_end"] = t_end
    raw["numerics"]["dx"] = sc["water"]["depth"] / d_over_dx
    raw["numerics"].update(overrides or {})
    raw["output"]["particles"] = False
    raw["output"]["progress_s"] = 60.0
    raw["scene"]["name"] = "reflection_" + name
    return raw


def reflection_budget(t, cols, period, depth, length=4.0, near_window=(4.0, 8.8),
                      after=(10.4, 16.8)):
    """Where a reflection flume's wave is lost: on the way, or at the wall.

    The near group's (a) incident amplitude a_near over ``near_window`` (only the generated wave
    has passed it) and, at the far group, the lagged reflection K = |c_r(t)| / |c_i(t - lag)|
    over ``after`` (:func:`psph.analysis.wall_reflection`) with the incident amplitude
    a_far it used.  The wave's spatial decay rate between the groups,
    kappa = ln(a_near / a_far) / (mean x_far - mean x_near), then takes the round trip's
    share off K: K_wall = K exp(kappa round_trip), what the wall itself reflects if the
    reflected wave decays as the incident one does.  Returns a dict of these.
    """
    from .analysis import incident_reflected, wall_reflection
    near, far = (np.asarray(REFLECTION_GAUGES[g]) for g in ("a", "b"))
    sel = (t >= near_window[0]) & (t <= near_window[1])
    eta_n = np.array([cols[f"a{i + 1}:eta"] for i in range(len(near))])
    a_near = incident_reflected(t[sel], eta_n[:, sel], near, period, depth)["a_i"]
    eta_f = np.array([cols[f"b{i + 1}:eta"] for i in range(len(far))])
    refl = wall_reflection(t, eta_f, far, length, period, depth, after)
    kappa = math.log(a_near / refl["a_incident"]) / (far.mean() - near.mean())
    return {"a_near": a_near, "a_far": refl["a_incident"], "decay_per_m": kappa,
            "K": refl["K"], "K_se": refl["K_se"], "round_trip": refl["round_trip"],
            "K_wall": refl["K"] * math.exp(kappa * refl["round_trip"]),
            "windows": len(refl["K_windows"])}


#: packet_flume's gauges (m from the paddle): two for the packet's decay, one where the
#: passes are weighed
PACKET_GAUGES = {"near": 1.5, "mid": 3.0, "far": 3.5}

# wave gauges of the progressive flume: three near the paddle, three 0.8 m further on
PROGRESSIVE_GAUGES = {"a": (0.5, 0.62, 0.8), "b": (1.3, 1.42, 1.6)}


def progressive_flume(name, d_over_dx=20, t_end=32.0, overrides=None, initial=None):
    """The small breakwater's paddle and wave in a flume whose far end absorbs: the wall
    moved to 5 m behind a damping zone over 3-5 m (sigma = 10 1/s), so that for the
    40 periods of the absorption check (docs/validation/wavemaker.md) the gauges see the
    generated wave alone, and whatever changes it over time is the paddle's or the water's.
    Wave gauges ``a1-3``, ``b1-3`` at :data:`PROGRESSIVE_GAUGES` and ``wg_paddle`` (0.3 m);
    ``overrides`` and ``initial`` ({key: value}) change ``[numerics]`` and ``[initial]``.
    Returns the raw scene."""
    raw = reflection_flume("progressive_" + name, d_over_dx, length=5.0, t_end=t_end,
                           overrides=overrides)
    raw["damping"] = {"x": [3.0, 5.0], "sigma": 10.0}
    raw["gauge"] = [{"type": "wave", "name": "wg_paddle", "x": 0.3}]
    for group, xs in PROGRESSIVE_GAUGES.items():
        raw["gauge"] += [{"type": "wave", "name": f"{group}{i + 1}", "x": x}
                         for i, x in enumerate(xs)]
    raw["initial"].update(initial or {})
    return raw


def packet_flume(name, d_over_dx=20, periods=7, absorption_gain=None, length=6.0,
                 t_end=34.5, overrides=None):
    """:func:`reflection_flume` 6 m long with a packet of ``periods`` periods (the paddle
    then rests: ``wavemaker.duration``), single wave gauges at :data:`PACKET_GAUGES`, and the
    absorber's gauges ``wg_paddle`` (0.3 m) and ``wg_a`` (0.5 m); with ``absorption_gain``
    the paddle absorbs (``separation``) at that gain.  The flume is long enough that each
    gauge sees the packet pass alone: generated, reflected by the far wall, re-reflected by
    the paddle (docs/validation/wavemaker.md, A packet).  Returns the raw scene."""
    raw = reflection_flume("packet_" + name, d_over_dx, length=length, t_end=t_end,
                           overrides=overrides)
    T = raw["wavemaker"]["period"]
    raw["wavemaker"]["duration"] = (periods - 1) * T  # the one-period ramp down follows
    raw["gauge"] = [g for g in raw["gauge"] if g["type"] != "wave"]
    raw["gauge"] += [{"type": "wave", "name": n, "x": x} for n, x in PACKET_GAUGES.items()]
    raw["gauge"] += [{"type": "wave", "name": "wg_paddle", "x": 0.3},
                     {"type": "wave", "name": "wg_a", "x": 0.5}]
    if absorption_gain is not None:
        raw["wavemaker"].update({"absorption": "separation", "absorption_gauge": "wg_paddle",
                                 "absorption_gauge_far": "wg_a",
                                 "absorption_gain": absorption_gain})
    return raw


def packet_budget(t, cols, scene, length=6.0):
    """What the far wall and the paddle send back of a :func:`packet_flume`'s packet.

    A pass reaches a gauge at x at the linear group velocity c_g: generated at x / c_g,
    reflected by the wall (at ``length``) at (2 length - x) / c_g, re-reflected by the paddle
    at (2 length + x) / c_g.  The packet spreads as it goes: its spectrum is about 1 / D wide
    (D its duration at the paddle), so after a travel time t_s its group is longer by
    t_s / (D f).  Each pass is weighed over its length so spread plus a period either side
    (:func:`psph.analysis.packet_energy`), and no further than a period before the next
    pass arrives.  The decay rate kappa comes from the
    generated pass at ``near`` and ``far``, kappa = ln(E_near / E_far) / (2 (x_far - x_near));
    at ``mid`` the wall's pass over the generated one gives K_wall e^(-kappa L_1), the
    paddle's pass over the wall's K_paddle e^(-kappa L_2) (L_1 = 2 (length - x),
    L_2 = 2 x: the round trips).  Both are returned as measured (``K_wall_seen``,
    ``K_paddle_seen``) and with the decay taken off (``K_wall``, ``K_paddle``).  With
    ``mid`` at the flume's centre both round trips are the same length, and
    ``paddle_over_wall`` = K_paddle_seen / K_wall_seen is K_paddle / K_wall without kappa
    (the decay of a generated pass, whose spectrum is the broadest the packet has).
    """
    from .analysis import packet_energy
    from .waves import group_velocity
    wm = scene["wavemaker"]
    T = wm["period"]
    cg = group_velocity(T, scene["water"]["depth"])
    span = wm["duration"] + (wm["ramp"] or T)

    def energy(name, travelled, then):
        """The pass at gauge ``name`` that has travelled ``travelled(x)`` m from the paddle,
        the next one ``then(x)`` m."""
        x = PACKET_GAUGES[name]
        t0, t_next = travelled(x) / cg, then(x) / cg
        spread = t0 * T / span
        return packet_energy(t, cols[f"{name}:eta"], T,
                             (t0 - T - 0.5 * spread, min(t0 + span + T + 0.5 * spread,
                                                         t_next - T)))

    def out(x):
        return x

    def wall(x):
        return 2 * length - x

    def paddle(x):
        return 2 * length + x

    def wall_again(x):
        return 4 * length - x
    e_near, a_near = energy("near", out, wall)
    e_far, _ = energy("far", out, wall)
    kappa = math.log(e_near / e_far) / (2 * (PACKET_GAUGES["far"] - PACKET_GAUGES["near"]))
    xm = PACKET_GAUGES["mid"]
    e_gen, _ = energy("mid", out, wall)
    e_wall, _ = energy("mid", wall, paddle)
    e_back, _ = energy("mid", paddle, wall_again)
    seen_wall, seen_paddle = math.sqrt(e_wall / e_gen), math.sqrt(e_back / e_wall)
    return {"a_near": a_near, "decay_per_m": kappa,
            "K_wall_seen": seen_wall, "K_paddle_seen": seen_paddle,
            "K_wall": seen_wall * math.exp(kappa * 2 * (length - xm)),
            "K_paddle": seen_paddle * math.exp(kappa * 2 * xm),
            "paddle_over_wall": seen_paddle / seen_wall}


def standing_wave_decay(mode, d_over_dx=20, diffusion="AN", structure_walls=False,
                        alpha=0.002, depth=0.54, wavelength=1.0, periods=10, overrides=None,
                        paddle_at_rest=False):
    """Decay of a closed tank's standing wave of mode ``mode`` and wavelength ``wavelength``
    (tank length mode x wavelength / 2), the reflection flume's wave (docs/validation/
    reflection.md).

    Same wavelength, depth and numerics for every mode, so the bulk loses the same per
    unit time while each wall reflection's share of the rate goes as 1 / mode: if the walls
    lost a fraction of each wave, the shorter tank would decay faster.  HY needs
    ``structure_walls`` (every wall flagged a structure) to differ from AN; ``overrides``
    ({key: value} of ``[numerics]``) change the rest of the numerics.  The decay rate
    gamma and omega come from a damped cosine fitted to the centre of mass after half a
    period.  With ``paddle_at_rest`` the left wall is a wave flume's paddle, 0.3 m thick and
    standing on the floor, driven as the wavemaker (``wavemaker.type = "file"``) by a stroke
    that stays at 0: the moving-solid machinery at rest, to compare with a fixed wall
    (docs/validation/wavemaker.md).  Returns a dict ``gamma``, ``omega``,
    ``omega_linear``, ``two_nu_k2`` (the artificial viscosity's share, docs/oracles.md
    section 3), ``wall_s``.
    """
    import tempfile
    from pathlib import Path
    from . import scene as scenes
    from .analysis import artificial_viscosity, fit_damped_cosine, record_standing_wave
    _, sc = scenes.load("standing_wave")
    raw = scenes.as_raw(sc)
    ell = mode * wavelength / 2
    raw["water"]["depth"] = depth
    raw["initial"].update({"mode": mode, "tank": [0.0, ell], "amplitude": 0.01})
    raw["fluid"][0].update({"x": [0.0, ell], "z": [0.0, depth]})
    for s in raw["solid"]:
        if s["name"] == "floor":
            s["x"] = [-0.6 if paddle_at_rest else -0.1, ell + 0.1]
        if s["name"] == "left" and paddle_at_rest:  # standing on the floor, as in the flumes
            s["x"], s["z"] = [-0.3, 0.0], [0.0, depth + 0.36]
        elif s["name"] == "left":
            s["z"] = [-0.1, depth + 0.36]
        if s["name"] == "right":
            s["x"], s["z"] = [ell, ell + 0.1], [-0.1, depth + 0.36]
        s["structure"] = bool(structure_walls)
    raw["gauge"] = []
    raw["numerics"].update({"dx": depth / d_over_dx, "alpha": alpha, "diffusion": diffusion,
                            **(overrides or {})})
    k = 2 * math.pi / wavelength
    omega0 = math.sqrt(sc["physics"]["g"] * k * math.tanh(k * depth))
    raw["time"]["t_end"] = periods * 2 * math.pi / omega0
    raw["scene"]["name"] = f"standing_wave_mode{mode}"
    raw["output"]["gauge_dt"] = 0.01
    with tempfile.TemporaryDirectory() as tmp:
        if paddle_at_rest:
            stroke = Path(tmp) / "rest.csv"
            stroke.write_text("t,x\n" + "".join(f"{t:g},0\n" for t in
                                                 np.linspace(0.0, raw["time"]["t_end"] + 1, 9)))
            raw["wavemaker"] = {"type": "file", "solid": "left", "file": str(stroke)}
        _, sim, ts, _, xc, wall = record_standing_wave(scene=scenes.resolve(raw))
    keep = ts > math.pi / omega0
    fit = fit_damped_cosine(ts[keep], xc[keep] - xc[keep].mean(), omega0)
    nu = artificial_viscosity(sim.scene, sim.c0)
    return {"gamma": fit["gamma"], "omega": fit["omega"], "omega_linear": omega0,
            "two_nu_k2": 2 * nu * k * k, "wall_s": wall}
