"""Command line: ``psph run | check | scenes | sweep | bench | plot``.

Every failure ends with exit status 1 and one line on stderr naming the cause.
"""
import argparse
import os
import shutil
import sys
from pathlib import Path

from . import __version__
from . import scene as scenes
from .scene import SceneError


def _describe(sim, scene, ranks, threads):
    nf = sim.reducer.sum(len(sim.x))
    ng = sim.n_ghosts
    t_end = scene["time"]["t_end"]
    dt0 = sim.cfl * sim.h / sim.c0
    return {
        "fluid particles": nf, "ghost particles": ng, "dx (m)": sim.dx, "h (m)": sim.h,
        "c0 (m/s)": round(sim.c0, 4), "dt estimate (s)": f"{dt0:.4g}",
        "steps estimate": int(t_end / dt0) + 1, "diffusion": scene["numerics"]["diffusion"],
        "gauge points": len(sim.gauges.x), "ranks": ranks, "threads per rank": threads,
        "ranks advice": f"about {max(1, nf // 20000)} rank(s) of >= 20k particles each",
    }


def cmd_check(args):
    from .runner import threads_per_rank
    from .sanity import scene_warnings
    from .simulation import Simulation
    path, scene = scenes.load(args.scene, args.set or [])
    sim = Simulation(scene, settle_start=False)
    threads, _ = threads_per_rank(scene, sim.reducer.size)
    if sim.reducer.rank == 0:
        print(f"scene {path}: valid")
        for k, v in _describe(sim, scene, sim.reducer.size, threads).items():
            print(f"  {k:18s} {v}")
        if scene["initial"]["settle"] > 0:
            print(f"  {'settling':18s} {scene['initial']['settle']:g} s of still water "
                  "before t = 0 (a run does it; the check does not)")
        from .structures import caisson_layout, describe
        for c in scene["structure"]:
            print("  structure          " + describe(c, caisson_layout(
                c, scene["water"]["bed"], scene["water"]["depth"])))
        for warning in scene_warnings(scene):
            print(f"  warning: {warning}")
    return 0


def cmd_scenes(args):
    if args.copy:
        src = scenes.scene_path(args.copy)
        dest = Path(args.to or f"{args.copy}.toml")
        shutil.copyfile(src, dest)
        print(f"copied {src} -> {dest}")
        return 0
    for name in scenes.shipped_scenes():
        text = Path(scenes.scene_path(name)).read_text().splitlines()
        first = next((ln[1:].strip() for ln in text if ln.startswith("#")), "")
        print(f"{name:28s} {first}")
    return 0


def cmd_run(args):
    from .runner import run_scene
    return run_scene(args.scene, out=args.out, overrides=args.set or [],
                     restart=getattr(args, "restart", None))


def cmd_sweep(args):
    from .sweep import parse_vary, read_csv, run_sweep
    window = None
    if args.window:
        try:
            window = [float(v) for v in args.window.split(",")]
        except ValueError:
            window = None
        if window is None or len(window) != 2 or not window[1] > window[0]:
            raise SceneError(f"--window {args.window!r}: expected T0,T1 in s with T1 > T0")
    if args.jobs < 1:
        raise SceneError(f"--jobs {args.jobs}: must be >= 1")
    metrics = None
    if args.metric:
        metrics = [m.strip() for spec in args.metric for m in spec.split(",") if m.strip()]
    gauges = [g.strip() for g in (args.gauges or "").split(",") if g.strip()]
    out = args.out or str(Path("runs") / "sweeps" / Path(args.scene).stem)
    rows = run_sweep(args.scene, parse_vary(args.vary or []), out, sets=args.set or [],
                     metrics=metrics, reference=args.reference, gauges=gauges, window=window,
                     jobs=args.jobs, lowpass=args.lowpass)
    if rows is not None and (Path(out) / "sweep.csv").exists():
        done = read_csv(Path(out) / "sweep.csv")
        failed = sum(str(r["status"]).startswith("failed") for r in done)
        print(f"sweep: {len(done)} cells ({failed} failed) -> {Path(out) / 'sweep.csv'}")
    return 0


def cmd_bench(args):
    from .bench import main as bench_main
    return bench_main(args)


def cmd_plot(args):
    from .plots import plot_run
    for f in plot_run(args.dir[0], others=args.dir[1:], out=args.out):
        print(f)
    return 0


def build_parser():
    ap = argparse.ArgumentParser(prog="psph", description="SPH numerical wave flume")
    ap.add_argument("--version", action="version", version=f"psph {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scene (a shipped name or a TOML path)")
    r.add_argument("scene")
    r.add_argument("--out", help="output directory (overrides output.dir)")
    r.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override a scene value (repeatable)")
    r.add_argument("--restart", metavar="DIR",
                   help="continue from DIR/checkpoint.h5 (output goes to DIR unless --out)")
    r.set_defaults(func=cmd_run)
    c = sub.add_parser("check", help="validate a scene and print what would run")
    c.add_argument("scene")
    c.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE")
    c.set_defaults(func=cmd_check)
    s = sub.add_parser("scenes", help="list shipped scenes, or copy one out")
    s.add_argument("--copy", metavar="NAME", help="copy a shipped scene to the current directory")
    s.add_argument("--to", metavar="PATH", help="destination of --copy")
    s.set_defaults(func=cmd_scenes)
    w = sub.add_parser("sweep", help="run a grid of scenes (--vary) and tabulate cost and error")
    w.add_argument("scene")
    w.add_argument("--vary", action="append", metavar="SECTION.KEY=V1,V2,...",
                   help="a key and its values (repeatable: the cross product is run)")
    w.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="an override of every cell (repeatable)")
    w.add_argument("--metric", action="append", metavar="NAME",
                   help="erms, harmonic, m0hf, standing, band (comma-separated or repeated; "
                        "default: what applies to the scene)")
    w.add_argument("--reference", metavar="DIR", help="run directory erms compares with "
                   "(default: second-order theory for a wave scene)")
    w.add_argument("--gauges", metavar="NAMES", help="comma-separated gauge names of the metrics "
                   "(default: every dp gauge)")
    w.add_argument("--window", metavar="T0,T1", help="analysis window of the metrics (s)")
    w.add_argument("--lowpass", type=int, default=0, metavar="N",
                   help="erms against --reference on dp low-passed to the wave's first N "
                        "harmonics (default 0: raw)")
    w.add_argument("--jobs", type=int, default=1,
                   help="cells run at once as one-rank subprocesses (default 1: one after "
                        "another, each on the sweep's ranks)")
    w.add_argument("--out", help="sweep folder (default runs/sweeps/<scene>)")
    w.set_defaults(func=cmd_sweep)
    b = sub.add_parser("bench", help="performance benchmark")
    b.add_argument("--sizes", default="40000,160000",
                   help="comma-separated fluid particle counts (default 40000,160000)")
    b.add_argument("--steps", type=int, default=5, help="RK4 steps timed per repeat")
    b.add_argument("--repeats", type=int, default=5, help="repeats (the median is reported)")
    b.add_argument("--diffusion", default="MO", help="formulations to time, comma-separated, or 'all'")
    b.add_argument("--kernel", default="gaussian",
                   help="kernels to time, comma-separated, each NAME or NAME:H_OVER_DX "
                        "(numerics.kernel: gaussian, wendland), e.g. gaussian,wendland:1.7")
    b.add_argument("--h-over-dx", type=float, default=4.0 / 3.0,
                   help="h/dx of the kernels given without one (default 4/3)")
    b.add_argument("--xsph", type=float, default=None,
                   help="numerics.xsph of the tank (default: the scene default; 0 times the "
                        "variant without the XSPH sums)")
    b.add_argument("--wall-contact", default=None, metavar="KAPPAS",
                   help="numerics.wall_contact of the tank, comma-separated to compare (default: "
                        "the scene default; 0 times the step without the contact force)")
    b.add_argument("--rounds", type=int, default=1,
                   help="repeat the whole set of cases this many times, interleaved, and "
                        "report each case's median round (for comparisons on a noisy machine)")
    b.add_argument("--json", help="also write the figures to this JSON file")
    b.set_defaults(func=cmd_bench)
    p = sub.add_parser("plot", help="figures of a run directory (several: overlaid)")
    p.add_argument("dir", nargs="+")
    p.add_argument("--out", help="where the figures go (default DIR/plots of the first run)")
    p.set_defaults(func=cmd_plot)
    return ap


def main(argv=None):
    """The ``psph`` program; ``argv`` given (tests, scripts): only returns the status."""
    args = build_parser().parse_args(argv)
    try:
        code = args.func(args)
        if argv is None:
            _end_after_failed_write(code)
        return code
    except SceneError as exc:
        print(f"psph: scene error: {exc}", file=sys.stderr)
        return 1
    except RuntimeError as exc:  # SimulationError and other run-time causes
        print(f"psph: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("psph: interrupted", file=sys.stderr)
        return 130


def _end_after_failed_write(code):
    """A process whose HDF5 writes failed (a full disk) ends here, without the HDF5
    library's exit clean-up, which would retry the failed writes and crash (segfault)."""
    from .io.hdf5 import FAILED_WRITE
    if not FAILED_WRITE["failed"]:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    from .parallel.reducer import world
    if world().Get_size() > 1:
        world().Abort(code or 1)
    os._exit(code)


if __name__ == "__main__":
    sys.exit(main())
