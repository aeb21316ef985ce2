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
from .simulation import Simulation, SimulationError, run_loop, stability_warnings


def _summary(sim, scene, path, status, wall_s, threads):
    """The summary.json dict (collective: every rank calls it, rank 0 writes it)."""
    nf = sim.reducer.sum(len(sim.x))
    mass = sim.reducer.sum(float(sim.m.sum()))
    comm_s = sim.reducer.max(sim.slabs.comm_s)
    return {
        "status": status, "psph_version": __version__, "scene": str(path),
        "ranks": sim.reducer.size, "threads_per_rank": threads, "particles": nf,
        "ghosts": sim.n_ghosts, "steps": sim.step_count, "t_end": sim.t,
        "dt_mean": sim.dt_sum / max(sim.step_count, 1), "c0": sim.c0, "wall_s": wall_s,
        "particle_steps_per_s": nf * sim.step_count / max(wall_s, 1e-12),
        "mass_drift": abs(mass - sim.mass0) / sim.mass0,
        "pair_interactions": sim.reducer.sum(sim.pair_count),
        "halo_bytes": sim.reducer.sum(sim.slabs.bytes_sent),
        "halo_messages": sim.reducer.sum(sim.slabs.messages),
        "comm_s_max_rank": comm_s, "rebalances": sim.rebalances,
        "resolved_scene": scene,
    }


def _fault_hook(rank):
    """``PSPH_INJECT_FAULT=RANK:STEP`` makes RANK raise at STEP: the fault-handling test's hook."""
    spec = os.environ.get("PSPH_INJECT_FAULT", "")
    if not spec:
        return None
    fault_rank, fault_step = (int(v) for v in spec.split(":"))

    def on_step(sim):
        if rank == fault_rank and sim.step_count == fault_step:
            raise RuntimeError(f"injected fault (PSPH_INJECT_FAULT) at step {fault_step}")
    return on_step


def _abort_run(comm, out_dir, exc):
    """A rank hit an unexpected error: say so, record it, and stop every rank.

    The other ranks are (or soon will be) blocked in a collective that this rank will never
    join, so waiting for them would hang; MPI_Abort ends the whole job.  This rank writes the
    failure into summary.json itself (atomically, so the last good file is never truncated).
    """
    rank, size = comm.Get_rank(), comm.Get_size()
    msg = f"rank {rank}: {type(exc).__name__}: {exc}" if size > 1 else f"{type(exc).__name__}: {exc}"
    print(f"psph: error: {msg}", file=sys.stderr, flush=True)
    if out_dir is not None:
        path = Path(out_dir) / "summary.json"
        try:
            import json
            summ = json.loads(path.read_text()) if path.exists() else {}
        except (OSError, ValueError):
            summ = {}
        summ["status"] = f"failed: {msg}"
        try:
            write_json_atomic(path, summ)
        except OSError:
            pass
    if size > 1:
        comm.Abort(1)
    return 1


def run_scene(name_or_path, out=None, overrides=(), restart=None, comm=None):
    """Run a scene to its end time; returns the process exit status (0 on success).

    Collective.  A :class:`SimulationError` (blow-up, escape) is voted on by all ranks, so
    they stop together and write the summary; any other exception on one rank aborts the
    job with that rank's message (:func:`_abort_run`).
    """
    comm = comm if comm is not None else world()
    rank, size = comm.Get_rank(), comm.Get_size()
    path, scene = scenes.load(name_or_path, overrides)
    cores = os.cpu_count() or 1
    threads = scene["numerics"]["threads"] or max(1, cores // size)
    if threads * size > cores and rank == 0:
        print(f"psph: warning: {size} ranks x {threads} threads exceed the {cores} cores",
              file=sys.stderr)
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    if rank == 0:
        for warning in stability_warnings(scene):
            print(f"psph: warning: {warning}", file=sys.stderr)
    out_dir = Path(out or scene["output"]["dir"] or Path("runs") / scene["scene"]["name"])
    if rank == 0:
        out_dir.mkdir(parents=True, exist_ok=True)
    try:
        return _run(comm, path, scene, out_dir, threads)
    except (scenes.SceneError, SimulationError, KeyboardInterrupt):
        raise  # the same on every rank (set-up checks, voted blow-ups): a clean exit
    except Exception as exc:  # noqa: BLE001 - any failure must stop every rank
        return _abort_run(comm, out_dir, exc)


def _run(comm, path, scene, out_dir, threads):
    rank, size = comm.Get_rank(), comm.Get_size()
    t0 = time.perf_counter()
    sim = Simulation(scene, comm=comm)
    writer = GaugeWriter(out_dir / "gauges.csv", sim.gauges.columns()) if rank == 0 else None
    summ = _summary(sim, scene, path, "running", 0.0, threads)
    n_fluid = summ["particles"]
    if rank == 0:
        write_json_atomic(out_dir / "summary.json", summ)
        print(f"psph {__version__}: {scene['scene']['name']}: {n_fluid} "
              f"fluid, {summ['ghosts']} ghosts, c0 = {sim.c0:.3f} m/s, "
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
                 progress_s=scene["output"]["progress_s"], gauge_dt=scene["output"]["gauge_dt"],
                 on_step=_fault_hook(rank))
    except SimulationError as exc:
        status = f"failed: {exc}"
        code = 1
        if rank == 0:
            print(f"psph: run failed: {exc}", file=sys.stderr)
    wall = time.perf_counter() - t0
    if writer is not None:
        writer.close()
    summ = _summary(sim, scene, path, status, wall, threads)
    if rank == 0:
        write_json_atomic(out_dir / "summary.json", summ)
        if code == 0:
            print(f"done: {sim.step_count} steps to t = {sim.t:.4f} s in {wall:.1f} s, "
                  f"{summ['particle_steps_per_s']:.3e} particle-steps/s, "
                  f"mass drift {summ['mass_drift']:.2e}", flush=True)
    return code
