"""Hydrostatic tank under each density-diffusion formulation (issue 4, docs/model.md, Density diffusion).

Runs the shipped ``hydrostatic`` scene (H = 1 m tank) with MO, AN, GR, FE and HY at
delta = 0.1 to t sqrt(g/H) = 100 and records the potential-energy drift, the particles' rms
pressure error and the vertical drift of the top row.  For HY the right wall is flagged as a
structure, so the top row splits into the MO zone (within 3h of that wall) and the AN zone
(beyond 6h).  Writes docs/validation/diffusion.json, diffusion_hydrostatic.png and the table
between the markers of docs/validation/diffusion.md:

    NUMBA_NUM_THREADS=2 .venv/bin/python launch/validate_diffusion.py [--dx 0.025] [--tstar 100]

About 3 minutes per formulation at dx = H/40 on the 2-core VM.
"""
import argparse
import json
import math
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from psph import scene as S  # noqa: E402
from psph.analysis import HydrostaticMonitor  # noqa: E402
from psph.simulation import Simulation  # noqa: E402

DOCS = Path(__file__).resolve().parents[1] / "docs" / "validation"
FORMS = ("MO", "AN", "GR", "FE", "HY")
BEGIN, END = "<!-- diffusion-table:begin -->", "<!-- diffusion-table:end -->"


def run(form, dx, tstar, every):
    over = [f"numerics.diffusion={form}", "numerics.delta=0.1", f"numerics.dx={dx!r}",
            ]
    if form == "HY":
        over.append("solid.2.structure=true")
    _, sc = S.load("hydrostatic", over)
    H = sc["water"]["depth"]
    t_end = tstar / math.sqrt(sc["physics"]["g"] / H)
    sim = Simulation(sc)
    h = sim.h
    zones = {}
    if form == "HY":
        zones = {"MO_zone": lambda x, z: x > 1.0 - 3 * h,
                 "AN_zone": lambda x, z: x < 1.0 - 6 * h}
    mon = HydrostaticMonitor(sim, zones)
    mon.record()
    t0 = time.perf_counter()
    next_t = every
    while sim.t < t_end * (1 - 1e-12):
        sim.step(t_stop=t_end)
        if sim.t >= next_t - 1e-12:
            mon.record()
            next_t += every
    wall = time.perf_counter() - t0
    last = mon.rows[-1]
    print(f"{form}: {sim.step_count} steps in {wall:.0f} s; " + ", ".join(
        f"{k} {v:.3e}" for k, v in last.items() if k != "t"), flush=True)
    return {"form": form, "dx": dx, "tstar": tstar, "steps": sim.step_count, "wall_s": wall,
            "particles": len(sim.x), "rows": mon.rows}


def table(results):
    lines = ["| formulation | E_p drift / (M g H) | p rms / (rho0 g H) | top-row dz / H | "
             "max speed / sqrt(gH) | steps | wall (s) |", "|---|---|---|---|---|---|---|"]
    for r in results:
        last = r["rows"][-1]
        dz = f"{last['dz_surface']:+.2e}"
        if "dz_MO_zone" in last:
            dz += f" (MO zone {last['dz_MO_zone']:+.2e}, AN zone {last['dz_AN_zone']:+.2e})"
        lines.append(f"| {r['form']} | {last['ep_drift']:.2e} | {last['p_rms']:.2e} | {dz} | "
                     f"{last['umax']:.2e} | {r['steps']} | {r['wall_s']:.0f} |")
    return "\n".join(lines)


def figure(results, path):
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for r in results:
        t = [row["t"] for row in r["rows"]]
        ts = [ti * math.sqrt(9.81) for ti in t]
        axes[0].semilogy(ts, [max(row["ep_drift"], 1e-12) for row in r["rows"]], label=r["form"])
        axes[1].semilogy(ts, [row["p_rms"] for row in r["rows"]], label=r["form"])
        axes[2].plot(ts, [row["dz_surface"] for row in r["rows"]], label=r["form"])
        if "dz_MO_zone" in r["rows"][-1]:
            axes[2].plot(ts, [row["dz_MO_zone"] for row in r["rows"]], "k:", label="HY, MO zone")
            axes[2].plot(ts, [row["dz_AN_zone"] for row in r["rows"]], "k--",
                         label="HY, AN zone")
    axes[0].set_ylim(1e-7, 1.0)
    axes[1].set_ylim(1e-4, 1.0)
    axes[0].set_ylabel("|E_p - E_p0| / (M g H)")
    axes[1].set_ylabel("p rms error / (rho0 g H)")
    axes[2].set_ylabel("top-row vertical drift / H")
    for ax in axes:
        ax.set_xlabel("t sqrt(g/H)")
        ax.grid(alpha=0.3)
    axes[2].legend(fontsize=8)
    fig.suptitle(f"Hydrostatic tank, dx = H/{1 / results[0]['dx']:.0f}, delta = 0.1")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.025)
    ap.add_argument("--tstar", type=float, default=100.0)
    ap.add_argument("--forms", default=",".join(FORMS))
    ap.add_argument("--every", type=float, default=0.1, help="record interval (s)")
    ap.add_argument("--replot", action="store_true", help="redraw from diffusion.json only")
    args = ap.parse_args()
    if args.replot:
        results = json.loads((DOCS / "diffusion.json").read_text())
    else:
        results = [run(f, args.dx, args.tstar, args.every) for f in args.forms.split(",")]
    DOCS.mkdir(parents=True, exist_ok=True)
    (DOCS / "diffusion.json").write_text(json.dumps(results, indent=1))
    figure(results, DOCS / "diffusion_hydrostatic.png")
    page = DOCS / "diffusion.md"
    tab = table(results)
    print(tab)
    if page.exists() and BEGIN in page.read_text():
        text = page.read_text()
        head, rest = text.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        page.write_text(head + BEGIN + "\n" + tab + "\n" + END + tail)


if __name__ == "__main__":
    main()
