"""The simulation loop: builds particles and ghosts from a resolved scene and advances them.

One RK4 step (docs/model.md, Time integration, eq. 6), with the diffusive term D frozen over the step:

    k_s = M(y_s) + D(y^n),  y_2 = y^n + dt/2 k_1,  y_3 = y^n + dt/2 k_2,  y_4 = y^n + dt k_3,
    y^{n+1} = y^n + dt/6 (k_1 + 2 k_2 + 2 k_3 + k_4).

Each evaluation of M bins fluid and ghosts into cells, fills the ghosts from their MLS nodes
and gathers the pair sums (:mod:`psph.kernels`).  The loop never asks how many ranks there are:
global quantities go through :class:`psph.parallel.reducer.Reducer`.
"""
import json
import math
import sys
import time

import numpy as np

from . import geometry
from .boundaries import Boundaries, scene_polygons
from .gauges import Gauges
from .initial import initial_state
from .kernels.kernel import SUPPORTS, W_array, support_radius
from .kernels.neighbours import SKIN, bin_particles
from .packing import jitter, pack_fill, settle
from .parallel.decomposition import balanced_cuts, imbalance, slab_bounds, uniform_cuts
from .parallel.halo import SlabNeighbours
from .parallel.reducer import Reducer, world
from .particles import FIELDS, ParticleState
from .rhs import RightHandSide, sound_speed  # noqa: F401  (sound_speed: public here too)
from .sanity import check_scene
from .structures import fluid_entries, solid_entries
from .timing import PhaseTimer
from .waves import AbsorbingPiston, IrregularPiston, PistonFile, PistonSignal


class SimulationError(RuntimeError):
    """A run that cannot go on (blow-up, particle escape); the message says where.

    ``failure``: the same facts as a dict (``cause``, ``step``, ``t``, ``id``, ``x``, ``z``)
    for summary.json, when the run loop found them (None for set-up errors).
    """

    def __init__(self, message, failure=None):
        super().__init__(message)
        self.failure = failure


# keys a restart may change: the state up to now does not depend on them (what an escape
# does matters only from the first escape on)
_HASH_FREE = {"time": ("t_end", "max_steps"), "numerics": ("escape",)}
_HASH_NEUTRAL = {("wavemaker", "gain"): 1.0, ("wavemaker", "second_order"): "madsen",
                 ("wavemaker", "irregular_order"): 1, ("wavemaker", "absorption_gauge_far"): "",
                 ("wavemaker", "absorption_gain"): 1.0, ("wavemaker", "duration"): 0.0,
                 ("wavemaker", "file"): "", ("wavemaker", "absorption"): "none",
                 ("wavemaker", "absorption_gauge"): "", ("wavemaker", "hs"): 0.0,
                 ("wavemaker", "tp"): 0.0, ("wavemaker", "gamma"): 3.3, ("wavemaker", "seed"): 0,
                 ("wavemaker", "components"): 200, ("numerics", "ghost_volume"): "pressure",
                 ("numerics", "hy_blend"): "pair", ("initial", "packing"): "slopes",
                 ("initial", "settle"): 0.0}


def scene_hash(scene):
    """Fingerprint of what a checkpoint's state depends on: the resolved scene without
    ``[output]``, ``[parallel]`` and the keys of ``_HASH_FREE`` (``time.t_end``,
    ``time.max_steps``, ``numerics.escape``), which may change on restart."""
    import hashlib
    import json
    core = {k: v for k, v in scene.items() if k not in ("output", "parallel")}
    for section, keys in _HASH_FREE.items():
        core[section] = {k: v for k, v in scene[section].items() if k not in keys}
    # keys added after the first checkpoints were written count only when set to something
    # other than their neutral default, so those checkpoints stay restartable
    for (section, key), neutral in _HASH_NEUTRAL.items():
        if section in core and core[section].get(key) == neutral:
            core[section] = {k: v for k, v in core[section].items() if k != key}
    if scene["wavemaker"]["type"] == "file":
        # the paddle's motion is the file's content, not its name
        try:
            digest = hashlib.sha256(open(scene["wavemaker"]["file"], "rb").read()).hexdigest()
        except OSError:
            digest = None
        core["wavemaker"] = dict(core["wavemaker"], file_sha256=digest)
    text = json.dumps(core, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def piston_motion(scene):
    """The wavemaker's motion: X, U, A at a time (:class:`psph.waves.PistonSignal` for a
    target wave, :class:`psph.waves.PistonFile` for a displacement file,
    :class:`psph.waves.IrregularPiston` for an irregular sea)."""
    wm = scene["wavemaker"]
    if wm["type"] == "file":
        from .io.output import read_stroke
        t, x = read_stroke(wm["file"])
        return PistonFile(t, x, ramp=wm["ramp"])
    if wm["type"] == "irregular":
        return IrregularPiston(wm["hs"], wm["tp"], scene["water"]["depth"], gamma=wm["gamma"],
                               seed=wm["seed"], components=wm["components"],
                               ramp=wm["ramp"] or None, g=scene["physics"]["g"],
                               order=wm["irregular_order"])
    return PistonSignal(wm["gain"] * wm["height"], wm["period"], scene["water"]["depth"],
                        order=wm["order"], ramp=wm["ramp"] or None, g=scene["physics"]["g"],
                        second_order=wm["second_order"], duration=wm["duration"])


def beta_field(scene, x, z, structure_segments, reach):
    """Per-particle weight beta of the renormalised gradient (docs/model.md, Density diffusion).

    MO, GR, FE, none: 0.  AN: 1.  HY: 0 within ``hy_mo_width`` of a structure wall, a linear
    ramp over ``hy_ramp_width``, 1 beyond (defaults: the support radius ``reach`` each); 1
    everywhere without structures.
    ``structure_segments``: the boundary of the union of the structures
    (:func:`geometry.union_boundary`), computed once, since HY calls this every step.
    """
    kind = scene["numerics"]["diffusion"]
    if kind == "AN":
        return np.ones_like(x)
    if kind != "HY":
        return np.zeros_like(x)
    mo = scene["numerics"]["hy_mo_width"] or reach
    ramp = scene["numerics"]["hy_ramp_width"] or reach
    r = geometry.distance_to_segments(x, z, structure_segments)
    return np.clip((r - mo) / ramp, 0.0, 1.0)


def halo_width(kernel, h):
    """Halo width 5R + 2.5h for support R.

    What a pair term reads: R pair reach + the ghost-to-node mirror (a corner ghost at
    (R - dx/2)(1, 1) from its vertex: 2 sqrt(2) (R - dx/2)) + R node support + R for the
    neighbours' renormalised gradients.  5R + 2.5h exceeds that by (2 - 2 sqrt 2) R + 2.5h +
    sqrt(2) dx, at least 1.41 dx for both kernels (R = 3h, 2h), the room left for motion within
    a step.
    """
    return 5.0 * support_radius(kernel, h) + 2.5 * h


def ghost_reach(kernel, h):
    """Ghosts a rank keeps lie within this distance of its slab: R pair reach + R gradient
    reach + h."""
    return 2.0 * support_radius(kernel, h) + h


#: RK4 after the first stage: (fraction of dt at which a stage is evaluated, its weight in
#: the 1/6-weighted sum); the first stage is the start of the step, weight 1.
RK4_STAGES = ((0.5, 2.0), (0.5, 2.0), (1.0, 1.0))


def initial_cuts(scene, reducer, regions, solids, wet_box, dx, box):
    """Slab faces with equal fluid counts: each rank counts the lattice columns of a
    provisional equal-width slab, the counts are summed, and the faces placed on columns
    (``parallel.cuts`` when the scene gives them).  Collective."""
    size = reducer.size
    given = scene["parallel"]["cuts"]
    if given is not None:
        if len(given) != size - 1:
            raise SimulationError(f"parallel.cuts = {given}: {size} ranks need {size - 1} "
                                  f"inner faces")
        return np.concatenate([[-math.inf], given, [math.inf]])
    provisional = uniform_cuts(wet_box[0], wet_box[1], size)
    lo, hi = slab_bounds(provisional, reducer.rank)
    x = geometry.fluid_particles(regions, solids, dx, window=(lo, hi))["x"]
    return column_cuts(x, reducer, dx, box, summed=False)


def column_cuts(x, reducer, dx, box, summed):
    """Faces on lattice columns (multiples of dx) that balance the particle count.

    ``x``: positions counted here; ``summed = False`` when each rank holds only its own,
    so the column counts are added over the ranks first.
    """
    i0 = math.floor(box[0] / dx)
    i1 = math.ceil(box[1] / dx)
    edges = np.arange(i0, i1 + 1) * dx
    counts = np.histogram(np.clip(x, edges[0], edges[-1]), bins=edges)[0].astype(np.float64)
    if not summed:
        counts = reducer.sum(counts)
    return balanced_cuts(edges, counts, reducer.size)


def check_slab_widths(cuts, ranks, halo, box, h, dx):
    """Refuse inner slabs narrower than the halo width (a halo would then skip a rank)."""
    inner = np.diff(cuts[1:-1])
    if len(inner) and inner.min() < halo:
        most = max(int(float(box[1] - box[0]) / halo), 1)
        raise SimulationError(
            f"ranks: {ranks} slabs are too many for this flume: an inner slab "
            f"is {inner.min():.4g} m wide, less than the halo width {halo:.4g} m "
            f"({halo / h:g} h); use at most about {most} ranks at dx = {dx}")


def state_failure(state, box):
    """The first particle in a non-finite state, outside ``box`` or with rho <= 0.

    Returns ``(what, mask)`` of the first check that finds any, else ``(None, None)``.
    """
    bad = ~(np.isfinite(state.x) & np.isfinite(state.z) & np.isfinite(state.u)
            & np.isfinite(state.w) & np.isfinite(state.rho))
    if bad.any():
        return "non-finite state", bad
    x0, x1, z0, z1 = box
    bad = (state.x < x0) | (state.x > x1) | (state.z < z0) | (state.z > z1)
    if bad.any():
        return "particle escaped the flume", bad
    bad = state.rho <= 0
    if bad.any():
        return "non-positive density", bad
    return None, None


def _field(name):
    """A Simulation attribute that is the particle state's field ``name``."""
    return property(lambda self: getattr(self.state, name),
                    lambda self, value: setattr(self.state, name, value),
                    doc=f"The owned particles' ``{name}`` (:class:`psph.particles.ParticleState`).")


class Simulation:
    """A rank's slab of the flume and the RK4 loop that advances it.

    It wires the parts together: the particles (:class:`psph.particles.ParticleState`), the
    walls (:class:`psph.boundaries.Boundaries` for the scene, :class:`~psph.boundaries.LocalWalls`
    for the rank), the right-hand side (:class:`psph.rhs.RightHandSide`), the slabs
    (:class:`psph.parallel.halo.SlabNeighbours`: halo copies at every stage, migrating
    particles after every step) and the gauges (:class:`psph.gauges.Gauges`).  With one rank
    the slab is the whole flume.  Particles carry global lattice ids, so any rank count
    builds the same particles.
    """

    #: per-particle arrays that travel with a particle
    PARTICLE_FIELDS = FIELDS

    id = _field("id")
    x = _field("x")
    z = _field("z")
    u = _field("u")
    w = _field("w")
    rho = _field("rho")
    m = _field("m")
    beta = _field("beta")

    def __init__(self, scene, comm=None, restart=None, settle_start=True):
        """Build the rank's slab from the scene, or from ``restart = (state, arrays)`` read
        by :func:`psph.io.hdf5.read_checkpoint` (same ranks: the same rows in the same
        order, so the continuation is bitwise that of an uninterrupted run).
        ``settle_start`` False leaves out ``initial.settle``'s settling (``psph check``
        describes the run without running any of it)."""
        self.scene = scene
        self.comm = comm if comm is not None else world()
        check_scene(scene, self.comm.Get_size())  # before anything is allocated
        self.reducer = Reducer(self.comm)
        self.timer = PhaseTimer()
        self.rhs = RightHandSide(scene, self.timer)
        rhs = self.rhs
        self.dx, self.h, self.rho0, self.g, self.c0 = rhs.dx, rhs.h, rhs.rho0, rhs.g, rhs.c0
        self.kernel, self.reach, self.cell = rhs.kernel, rhs.reach, rhs.cell
        self.diffusion = rhs.formulation
        self.cfl, self.alpha, self.eps_xsph, self.gx, self.gz = (rhs.cfl, rhs.alpha, rhs.eps_xsph,
                                                                 rhs.gx, rhs.gz)

        self.regions, self.solids, self.wet_box = scene_polygons(scene)
        self.region_surfaces = [f.get("surface") for f in fluid_entries(scene)]
        flagged = [p for p, s in zip(self.solids, solid_entries(scene)) if s["structure"]]
        self.structure_segments = (geometry.union_boundary(flagged) if flagged
                                   else np.zeros((0, 2, 2)))
        wm = scene["wavemaker"]
        self.piston = None
        self.piston_index = None
        self.absorber = None
        self.absorber_gauge = None
        if wm["type"] != "none":
            self.piston_index = [s_["name"] for s_ in scene["solid"]].index(wm["solid"])
            self.piston = piston_motion(scene)
            if wm["absorption"] != "none":
                face = float(self.solids[self.piston_index][:, 0].max())
                gauge = next(g for g in scene["gauge"] if g["name"] == wm["absorption_gauge"])
                far = next((g["x"] - face for g in scene["gauge"]
                            if wm["absorption"] == "separation"
                            and g["name"] == wm["absorption_gauge_far"]), None)
                self.piston = self.absorber = AbsorbingPiston(
                    self.piston, wm["period"], scene["water"]["depth"], gauge["x"] - face,
                    g=self.g, x_far=far, share=wm["absorption_gain"])
        self.piston_x = 0.0
        stroke = self.piston.stroke if self.piston is not None else 0.0
        self.boundaries = Boundaries(self.solids, self.wet_box, self.dx, self.h,
                                     piston_index=self.piston_index, stroke=stroke,
                                     support=SUPPORTS[self.kernel])
        extent = np.concatenate(self.regions + self.solids)
        # room above for run-up and splashes; a particle beyond the box is an escape
        span_z = extent[:, 1].max() - extent[:, 1].min()
        self.box = (extent[:, 0].min() - self.cell, extent[:, 0].max() + self.cell,
                    extent[:, 1].min() - self.cell,
                    extent[:, 1].max() + max(span_z, 4 * self.cell))

        self.halo_width = halo_width(self.kernel, self.h)
        self.rebalance_every = scene["parallel"]["rebalance_every"]
        self.imbalance_limit = scene["parallel"]["imbalance"]
        self.remove_escaped = scene["numerics"]["escape"] == "remove"
        self.t = 0.0
        self.step_count = 0
        self.dt = 0.0
        self.dt_sum = 0.0
        self.steps_at_start = 0  # steps already taken when this process began (restart)
        self.wall_returns = 0  # fluid particles put back out of a solid (this rank)
        self.last_return = None  # (x, z) of the latest of them
        self.escaped = 0  # fluid particles removed beyond the flume's box (this rank)
        self.lone_resets = 0  # lone particles in tension set to rho0 (this rank)
        self.rebalances = 0
        self.pack_iterations = 0
        if restart is None:
            cuts = initial_cuts(scene, self.reducer, self.regions, self.solids, self.wet_box,
                                self.dx, self.box)
            self.slabs = SlabNeighbours(self.comm, cuts, self.halo_width)
            self._check_slab_widths(cuts)
            self._build_local()
            slanted = self.boundaries.slanted
            # a fill meets a slope as a staircase: give back its missing water and pack it
            slopes = len(slanted) > 0 and scene["initial"]["type"] == "hydrostatic"
            # "jitter" and "all" are refused for any other start (psph.scene.resolve)
            everywhere = scene["initial"]["packing"] == "all"
            moved = scene["initial"]["packing"] in ("all", "jitter")
            perturbation = scene["initial"]["perturbation"]
            packing = slopes or everywhere
            fill = geometry.fluid_particles(self.regions, self.solids, self.dx,
                                            surfaces=self.region_surfaces,
                                            window=(self.slabs.lo, self.slabs.hi),
                                            complete=slopes)
            if self.reducer.sum(len(fill["x"])) == 0:
                raise SimulationError("the fluid regions contain no particle at this dx")
            if moved:
                jitter(fill, self.dx, self.boundaries.segments)
            if perturbation > 0:
                jitter(fill, self.dx, self.boundaries.segments, amplitude=perturbation,
                       seed=scene["initial"]["seed"])
            if packing:
                self.pack_iterations = pack_fill(self, fill, slanted, everywhere=everywhere)
            start = initial_state(scene, fill, self.reducer, self.c0)
            self.state = ParticleState(fill["id"], x=fill["x"], **start,
                                       beta=self._beta_at(fill["x"], start["z"]))
            self.mass0 = self.reducer.sum(float(self.m.sum()))
            if packing or moved or perturbation > 0:  # moved particles may have crossed a slab face
                self.timer.reset()  # the packing's stages are set-up, not steps
                self.migrate()
        else:
            self._restore(*restart)
            self._build_local()
        self.gauges = Gauges(scene, self.dx)
        if self.absorber is not None:
            names = ["absorption_gauge"] + (["absorption_gauge_far"]
                                            if wm["absorption"] == "separation" else [])
            self.absorber_gauge = [self.gauges.wave_names.index(wm[n]) for n in names]
        self.gauge_view = self.boundaries.gauge_anchors(*self.gauges.query_points())
        npt = len(self.gauges.x)
        self.gauges.set_open_fraction(geometry.open_fraction(
            self.gauges.x, self.gauges.z, self.gauge_view[0][:npt], self.gauge_view[1][:npt],
            self.solids, support_radius(self.kernel, self.h),
            lambda r: W_array(r, self.h, self.kernel)))
        self.last_sample = self.gauges.empty_sample()
        self.next_gauge = None  # time of the next gauge sample, kept by run_loop
        self.settle_steps, self.settle_s = 0, 0.0
        if restart is None and settle_start and scene["initial"]["settle"] > 0:
            t_wall = time.perf_counter()
            self.settle_steps = settle(self, scene["initial"]["settle"])
            self.settle_s = time.perf_counter() - t_wall
        self.slabs.plan(self.x)

    def _beta_at(self, x, z):
        return beta_field(self.scene, x, z, self.structure_segments, self.reach)

    def _check_slab_widths(self, cuts):
        check_slab_widths(cuts, self.reducer.size, self.halo_width, self.box, self.h, self.dx)

    def _restore(self, state, arrays):
        """Particles and clock from a checkpoint; the rank's rows when the rank count matches,
        else the particles of a freshly balanced slab."""
        size, rank = self.reducer.size, self.reducer.rank
        counts = list(state["rank_counts"])
        if len(counts) == size:
            cuts = np.asarray(state["cuts"], dtype=np.float64)
            a = int(sum(counts[:rank]))
            rows = slice(a, a + counts[rank])
        else:  # every rank read all particles
            cuts = column_cuts(arrays["x"], self.reducer, self.dx, self.box, summed=True)
            lo, hi = slab_bounds(cuts, rank)
            rows = np.flatnonzero((arrays["x"] >= lo) & (arrays["x"] < hi))
        self.slabs = SlabNeighbours(self.comm, cuts, self.halo_width)
        self._check_slab_widths(cuts)
        self.state = ParticleState.from_arrays(arrays, rows)
        self.t = float(state["t"])
        self.step_count = int(state["step"])
        self.steps_at_start = self.step_count
        self.dt_sum = float(state["dt_sum"])
        self.dt = float(state["dt"])
        self.mass0 = float(state["mass0"])
        # run totals; older checkpoints lack them. Rank 0 carries them on.
        if self.reducer.rank == 0:
            self.wall_returns = int(state.get("wall_returns", 0))
            self.escaped = int(state.get("escaped", 0))
            self.lone_resets = int(state.get("lone_resets", 0))
            self.rhs.contacts = int(state.get("wall_contacts", 0))
        if self.absorber is not None and "absorber" in state:
            self.absorber.set_state(json.loads(state["absorber"]))

    def checkpoint_state(self):
        """``(state, particles)`` for :func:`psph.io.hdf5.write_checkpoint`."""
        state = {"t": self.t, "step": self.step_count, "dt_sum": self.dt_sum, "dt": self.dt,
                 "mass0": self.mass0, "cuts": self.slabs.cuts, "scene_hash": scene_hash(self.scene),
                 "ranks": self.reducer.size, "piston_x": self.piston_x,
                 "wall_returns": self.reducer.sum(self.wall_returns),
                 "escaped": self.reducer.sum(self.escaped),
                 "wall_contacts": self.reducer.sum(self.wall_contacts),
                 "lone_resets": self.reducer.sum(self.lone_resets)}
        if self.absorber is not None:
            state["absorber"] = json.dumps(self.absorber.state())
        return state, self.state.arrays()

    # ------------------------------------------------------------------ the rank's slab
    def _build_local(self):
        """This rank's walls (:class:`psph.boundaries.LocalWalls`): its ghosts (the slab
        widened by :func:`ghost_reach`), its cell grid and the grid's visibility tables."""
        reach = ghost_reach(self.kernel, self.h)
        slab = (self.slabs.lo, self.slabs.hi)
        contact = (self.rhs.wall_contact, self.c0, SKIN * self.h)
        friction = (self.rhs.nu, SKIN * self.h) if self.rhs.wall_friction else None
        self.local = self.boundaries.local((slab[0] - reach, slab[1] + reach), slab, self.box,
                                           self.halo_width + self.cell, self.cell, self.rho0,
                                           contact=contact, friction=friction)
        gh = self.local.ghosts
        self.local.beta = self._beta_at(gh["x"], gh["z"])
        self._move_bodies(self.t)

    @property
    def ghosts(self):
        """The rank's ghost particles (dict of arrays, :func:`psph.geometry.face_ghosts`)."""
        return self.local.ghosts

    @property
    def walls(self):
        """The rank's visibility tables ``(wall_start, cell_faces, face_array, allow)``."""
        return self.local.walls

    def _move_bodies(self, t):
        """The piston at time t (prescribed motion, evaluated exactly at every RK stage time)."""
        if self.piston is None:
            return
        X, U, A = self.piston(t)
        self.piston_x = X
        self.local.move(X, U, A)

    def solids_now(self):
        """The solid polygons at the current time (the piston displaced)."""
        if self.piston is None:
            return self.solids
        out = list(self.solids)
        out[self.piston_index] = self.solids[self.piston_index] + np.array([self.piston_x, 0.0])
        return out

    @property
    def n_ghosts(self):
        """Ghosts of the whole flume (each counted by the rank whose slab holds it)."""
        return self.reducer.sum(int(self.local.owned.sum()))

    def migrate(self):
        """Hand particles that crossed a face to the neighbour (ids and all fields travel)."""
        cols = self.state.columns()
        keep, arrived = self.slabs.migrate(self.x, cols)
        self.state.set_columns(np.concatenate([cols[:, keep], arrived], axis=1))
        self.slabs.plan(self.x)

    def rebalance(self):
        """Re-cut the slab faces by particle count when max/mean exceeds ``parallel.imbalance``.

        Returns True when it re-cut.  Ghosts and the grid are rebuilt for the new slab.
        """
        counts = self.comm.allgather(len(self.x))
        if imbalance(counts) <= self.imbalance_limit:
            return False
        cuts = column_cuts(self.x, self.reducer, self.dx, self.box, summed=False)
        self._check_slab_widths(cuts)
        cols = self.slabs.redistribute(self.x, self.state.columns(), cuts)
        self.state.set_columns(cols)
        self._build_local()
        self.slabs.plan(self.x)
        self.rebalances += 1
        return True

    # ------------------------------------------------------------------ evaluation
    @property
    def pair_count(self):
        """Fluid pairs summed by this rank so far."""
        return self.rhs.pair_count

    @property
    def wall_contacts(self):
        """Particle-stages of this rank that felt the wall contact force so far."""
        return self.rhs.contacts

    @property
    def list_rebuilds(self):
        """Stages binned afresh because a source outran the neighbour lists' skin."""
        return self.rhs.list_rebuilds

    def sources(self, x, z, u, w, rho, base=None):
        """Exchange the halo of the stage state (x, z, u, w, rho of the owned particles) and
        build its sorted sources (:meth:`psph.rhs.RightHandSide.sources`).  Collective."""
        pack = self.state.packed((x, z, u, w, rho))
        halo = self.slabs.exchange(pack)
        self.timer.lap("halo")
        return self.rhs.sources(self.local, pack, halo, base=base)

    def rates(self, x, z, u, w, rho, s, pimax=None):
        """The stage's time derivatives (:meth:`psph.rhs.RightHandSide.rates`)."""
        return self.rhs.rates(x, z, u, w, rho, s, pimax=pimax)

    def diffusion_term(self, x, z, rho, s, dt):
        """The frozen diffusive term (:meth:`psph.rhs.RightHandSide.diffusion`)."""
        return self.rhs.diffusion(x, z, rho, self.beta, s, dt)

    def _reorder(self):
        """Sort owned particles by cell so the pair loops walk memory in order."""
        xmin, zmin, ncx, ncz = self.local.grid
        order, _, _ = bin_particles(self.x, self.z, xmin, zmin, self.cell, ncx, ncz)
        self.state.take(order)

    def step(self, t_stop=None):
        """Advance one RK4 step; returns the sources of the start-of-step state.

        Collective: every rank calls it.  Afterwards particles that crossed a face have
        migrated, and every ``parallel.rebalance_every`` steps the faces may be re-cut.
        """
        T = self.timer
        T.mark()
        if self.diffusion == "HY":
            # beta is a field of position: particles carry the value of where they are
            self.beta = self._beta_at(self.x, self.z)
        self._reorder()
        self.slabs.plan(self.x)
        T.lap("reorder")
        state0 = (self.x, self.z, self.u, self.w, self.rho)
        self._move_bodies(self.t)
        s = self.sources(*state0)
        lone = self.rhs.lone_particles(self.x, self.z, self.rho, s)
        pim = np.empty(len(self.x))
        k1 = self.rates(*state0, s, pimax=pim)
        dt = self.rhs.time_step(self.reducer, self.u, self.w, k1.u, k1.w, pim)
        if t_stop is not None and self.t + dt > t_stop:
            dt = max(t_stop - self.t, 1e-300)
        T.lap("time_step")
        D = self.diffusion_term(self.x, self.z, self.rho, s, dt)
        k = k1._replace(rho=k1.rho + D)  # the diffusive term is frozen over the step
        acc = [np.array(a) for a in k]
        for frac, weight in RK4_STAGES:
            stage = tuple(a0 + frac * dt * ka for a0, ka in zip(state0, k))
            self._move_bodies(self.t + frac * dt)
            T.lap("update")
            kp = self.rates(*stage, self.sources(*stage, base=s))
            k = kp._replace(rho=kp.rho + D)
            for a, ka in zip(acc, k):
                a += weight * ka
        self.x, self.z, self.u, self.w, self.rho = (a0 + dt / 6.0 * a
                                                    for a0, a in zip(state0, acc))
        if len(lone):
            # alone at the step's start: no neighbour to hold it in tension (docs/model.md,
            # Fluid, lone particles)
            self.lone_resets += int(np.count_nonzero(self.rho[lone] < self.rho0))
            self.rho[lone] = np.maximum(self.rho[lone], self.rho0)
        self.t += dt
        self._move_bodies(self.t)
        self.dt = dt
        self.dt_sum += dt
        self.step_count += 1
        T.lap("update")
        self._return_to_fluid(state0[0], state0[1])
        self._check_state()
        self.migrate()
        if self.rebalance_every and self.step_count % self.rebalance_every == 0:
            self.rebalance()
        T.lap("post")
        return s

    # ------------------------------------------------------------------ safety
    def _return_to_fluid(self, x_start=None, z_start=None):
        """Put fluid particles that ended a step inside a solid back out of it
        (:meth:`psph.boundaries.Boundaries.return_to_fluid`); the first is reported on stderr
        and summary.json counts them (``wall_returns``).  Rank-local."""
        if not self.solids:
            return
        U = self.piston(self.t)[1] if self.piston is not None else 0.0
        back = self.boundaries.return_to_fluid(self.x, self.z, self.u, self.w, x_start, z_start,
                                               self.solids_now(), U, self.piston_x)
        if back is None:
            return
        count, (xi, zi) = back
        self.last_return = (xi, zi)
        if self.wall_returns == 0:  # the first one is reported where it happened
            print(f"psph: note: rank {self.reducer.rank}: a fluid particle ended step "
                  f"{self.step_count} (t = {self.t:.6g} s) inside a solid at (x, z) = "
                  f"({xi:.4g}, {zi:.4g}) m and was put back; summary.json counts them "
                  f"(wall_returns)", file=sys.stderr, flush=True)
        self.wall_returns += count

    def _remove(self, gone):
        """Drop the particles flagged in ``gone`` (``numerics.escape = "remove"``), counting
        them; the first is reported on stderr with its place. Rank-local."""
        i0 = int(np.flatnonzero(gone)[0])
        if self.escaped == 0:
            print(f"psph: note: rank {self.reducer.rank}: fluid particle id {int(self.id[i0])} "
                  f"left the flume's box at step {self.step_count} (t = {self.t:.6g} s) at "
                  f"(x, z) = ({self.x[i0]:.4g}, {self.z[i0]:.4g}) m and was removed; "
                  f"summary.json counts them (escaped)", file=sys.stderr, flush=True)
        self.state.take(~gone)
        self.escaped += int(gone.sum())

    def _check_state(self):
        """Stop with step, time and place on NaN or on a particle leaving the flume's box
        (removed instead with ``numerics.escape = "remove"``).  Collective."""
        what, bad = state_failure(self.state, self.box)
        if what == "particle escaped the flume" and self.remove_escaped:
            self._remove(bad)
            what, bad = state_failure(self.state, self.box)
        msg = info = None
        if what is not None:
            i = int(np.flatnonzero(bad)[0])
            msg = (f"{what} at step {self.step_count}, t = {self.t:.6g} s: particle id "
                   f"{int(self.id[i])} at (x, z) = ({self.x[i]:.4g}, {self.z[i]:.4g}) m "
                   f"({int(bad.sum())} particles affected)")
            info = {"cause": what, "step": self.step_count, "t": self.t, "id": int(self.id[i]),
                    "x": float(self.x[i]), "z": float(self.z[i]), "affected": int(bad.sum())}
        err = self.reducer.first_error(msg)
        if err is not None:
            info = next(f for f in self.comm.allgather(info) if f is not None)
            raise SimulationError(err, failure=info)

    # ------------------------------------------------------------------ measurements
    @property
    def p(self):
        """Fluid pressure from the linear state equation p = c0^2 (rho - rho0)."""
        return self.c0 ** 2 * (self.rho - self.rho0)

    @property
    def eta_sample(self):
        """The last sample's wave-gauge elevations (m above the SWL)."""
        return self.last_sample.eta

    @property
    def velocity_sample(self):
        """The last sample's fluid velocity (u, w) at the velocity gauges (m/s)."""
        return self.last_sample.velocity

    def sample_gauges(self, s=None):
        """Pressure p at every gauge point from the sorted sources ``s`` (the current state
        if None); the whole sample (:class:`psph.gauges.GaugeSample`) is kept as
        ``last_sample``.  Collective."""
        if len(self.gauges.query_points()[0]) == 0:
            self.last_sample = self.gauges.empty_sample()
            return np.zeros(0)
        if s is None:
            s = self.sources(self.x, self.z, self.u, self.w, self.rho)
        self.timer.mark()
        self.last_sample = self.gauges.sample(s, self.gauge_view, self.reducer, self.kernel,
                                              self.h, self.cell)
        self.timer.lap("gauges")
        return self.last_sample.p

    def diagnostics(self):
        """Global mass, momentum, energies and max speed."""
        r = self.reducer
        m = self.m
        return {
            "mass": r.sum(float(m.sum())),
            "px": r.sum(float((m * self.u).sum())),
            "pz": r.sum(float((m * self.w).sum())),
            "Lz": r.sum(float((m * (self.x * self.w - self.z * self.u)).sum())),
            "Ek": r.sum(float((0.5 * m * (self.u ** 2 + self.w ** 2)).sum())),
            "Ep": r.sum(float((m * self.g * self.z).sum())),
            "umax": r.max(float(np.sqrt(self.u ** 2 + self.w ** 2).max()) if len(m) else 0.0),
        }

    def particles_inside_solids(self):
        """Number of fluid particles inside any solid polygon."""
        return self.reducer.sum(int(geometry.inside_any(self.x, self.z, self.solids_now()).sum())
                                if self.solids else 0)

    def gather_particles(self, root=0):
        """All ranks' particles on ``root``, sorted by global id (None on other ranks).

        Returns a dict of arrays: ``id`` and :data:`PARTICLE_FIELDS`, plus ``p`` and ``rank``.
        """
        local = dict(self.state.arrays(), rank=np.full(len(self.x), self.reducer.rank))
        parts = self.comm.gather(local, root=root)
        if parts is None:
            return None
        out = {k: np.concatenate([p[k] for p in parts]) for k in local}
        order = np.argsort(out["id"], kind="stable")
        out = {k: v[order] for k, v in out.items()}
        out["p"] = self.c0 ** 2 * (out["rho"] - self.rho0)
        return out


def run_loop(sim, t_end, on_gauges=None, on_progress=None, progress_s=5.0, gauge_dt=0.0,
             on_step=None, next_gauge=None):
    """Advance ``sim`` to ``t_end``, sampling gauges every ``gauge_dt`` (0: every step).

    ``on_gauges(t, p)`` receives each sample; ``on_progress(info)`` a dict on the cadence;
    ``on_step(sim)`` is called after every step and stops the loop by returning True (it
    must return the same on every rank).  Collective: the sampling decision depends only on
    simulated time, which every rank shares.  ``next_gauge``: time of the first sample
    (default: now).  Returns ``(wall_s, next_gauge)``.
    """
    t_wall0 = time.perf_counter()
    last = t_wall0
    next_gauge = sim.t if next_gauge is None else next_gauge
    nf_global = sim.reducer.sum(len(sim.x))
    steps0 = sim.step_count
    t_sim0 = sim.t  # a restarted run's ETA counts only the time simulated since it began
    while sim.t < t_end * (1 - 1e-12):
        want = ((on_gauges is not None or sim.absorber is not None)
                and sim.t >= next_gauge - 1e-12)
        s = sim.step(t_stop=t_end)
        if want:
            # sample the start-of-step state, which the step already binned
            p_g = sim.sample_gauges(s)
            if sim.absorber is not None:
                eta = sim.eta_sample
                sim.absorber.update(sim.t, sim.t - sim.dt, [eta[i] for i in sim.absorber_gauge])
            if on_gauges is not None:
                on_gauges(sim.t - sim.dt, p_g)
            next_gauge += gauge_dt if gauge_dt > 0 else 0.0
        sim.next_gauge = next_gauge  # a checkpoint taken in on_step records it
        if on_step is not None and on_step(sim):
            return time.perf_counter() - t_wall0, next_gauge
        now = time.perf_counter()
        if on_progress is not None and now - last >= progress_s:
            last = now
            elapsed = now - t_wall0
            rate = nf_global * (sim.step_count - steps0) / max(elapsed, 1e-12)
            frac = (sim.t - t_sim0) / max(t_end - t_sim0, 1e-300)
            on_progress({"step": sim.step_count, "t": sim.t, "dt": sim.dt, "elapsed": elapsed,
                         "eta": elapsed * (1 - frac) / max(frac, 1e-12),
                         "particle_steps_per_s": rate})
    if on_gauges is not None:
        on_gauges(sim.t, sim.sample_gauges())
    return time.perf_counter() - t_wall0, next_gauge
