"""``psph run``: wires a scene, the simulation loop and the output files together."""
import os
import sys
import time
from pathlib import Path

import numba

from . import __version__
from . import scene as scenes
from .io.output import GaugeWriter, write_json_atomic
from .parallel.reducer import world
from .simulation import Simulation, SimulationError, run_loop


def _summary(sim, scene, path, status, wall_s, threads):
    nf = sim.reducer.sum(len(sim.x))
    mass = sim.reducer.sum(float(sim.m.sum()))
    return {
        "status": status, "psph_version": __version__, "scene": str(path),
        "ranks": sim.reducer.size, "threads_per_rank": threads, "particles": nf,
        "ghosts": len(sim.ghosts["x"]), "steps": sim.step_count, "t_end": sim.t,
        "dt_mean": sim.dt_sum / max(sim.step_count, 1), "c0": sim.c0, "wall_s": wall_s,
        "particle_steps_per_s": nf * sim.step_count / max(wall_s, 1e-12),
        "mass_drift": abs(mass - sim.mass0) / sim.mass0,
        "pair_interactions": sim.pair_count,
        "resolved_scene": scene,
    }


def run_scene(name_or_path, out=None, overrides=(), restart=None, comm=None):
    """Run a scene to its end time; returns the process exit status (0 on success)."""
    comm = comm if comm is not None else world()
    rank, size = comm.Get_rank(), comm.Get_size()
    path, scene = scenes.load(name_or_path, overrides)
    if size > 1:
        # every rank would build and advance the whole flume: refuse rather than waste ranks
        raise scenes.SceneError("ranks: the MPI slab decomposition is not built yet; run "
                                "psph with one rank (numba threads use the cores)")
    cores = os.cpu_count() or 1
    threads = scene["numerics"]["threads"] or max(1, cores // size)
    if threads * size > cores and rank == 0:
        print(f"psph: warning: {size} ranks x {threads} threads exceed the {cores} cores",
              file=sys.stderr)
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    out_dir = Path(out or scene["output"]["dir"] or Path("runs") / scene["scene"]["name"])
    if rank == 0:
        out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    sim = Simulation(scene, comm=comm)
    writer = GaugeWriter(out_dir / "gauges.csv", sim.gauges.columns()) if rank == 0 else None
    if rank == 0:
        write_json_atomic(out_dir / "summary.json",
                          _summary(sim, scene, path, "running", 0.0, threads))
        print(f"psph {__version__}: {scene['scene']['name']}: {sim.reducer.sum(len(sim.x))} "
              f"fluid, {len(sim.ghosts['x'])} ghosts, c0 = {sim.c0:.3f} m/s, "
              f"{size} rank(s) x {threads} thread(s) -> {out_dir}", flush=True)

    def on_gauges(t, p):
        if writer is not None:
            dp = sim.gauges.dynamic(p, sim.rho0, sim.g)
            row = [v for pair in zip(p, dp) for v in pair]
            writer.write(t, row)

    def on_progress(info):
        if rank == 0:
            print(f"step {info['step']:7d}  t = {info['t']:.4f} s  dt = {info['dt']:.3e} s  "
                  f"elapsed {info['elapsed']:.1f} s  ETA {info['eta']:.1f} s  "
                  f"{info['particle_steps_per_s']:.3e} particle-steps/s", flush=True)

    status = "completed"
    code = 0
    try:
        run_loop(sim, scene["time"]["t_end"], on_gauges=on_gauges, on_progress=on_progress,
                 progress_s=scene["output"]["progress_s"], gauge_dt=scene["output"]["gauge_dt"])
    except SimulationError as exc:
        status = f"failed: {exc}"
        code = 1
        if rank == 0:
            print(f"psph: run failed: {exc}", file=sys.stderr)
    wall = time.perf_counter() - t0
    if writer is not None:
        writer.close()
    if rank == 0:
        summ = _summary(sim, scene, path, status, wall, threads)
        write_json_atomic(out_dir / "summary.json", summ)
        if code == 0:
            print(f"done: {sim.step_count} steps to t = {sim.t:.4f} s in {wall:.1f} s, "
                  f"{summ['particle_steps_per_s']:.3e} particle-steps/s, "
                  f"mass drift {summ['mass_drift']:.2e}", flush=True)
    return code
