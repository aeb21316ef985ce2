"""``psph plot DIR``: figures of a run from its gauges.csv (matplotlib, Agg backend)."""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .analysis import read_gauges  # noqa: E402


def plot_run(run_dir):
    """Write plots/gauges_dp.png (dynamic pressure at every gauge point); return the paths."""
    run_dir = Path(run_dir)
    t, cols = read_gauges(run_dir / "gauges.csv")
    out = run_dir / "plots"
    out.mkdir(exist_ok=True)
    written = []
    dp = {k[:-3]: v for k, v in cols.items() if k.endswith(":dp")}
    if dp:
        fig, ax = plt.subplots(figsize=(9, 4.5))
        for name, v in dp.items():
            ax.plot(t, v, lw=0.8, label=name)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("dp (Pa)")
        ax.set_title(f"dynamic pressure at the gauges: {run_dir.name}")
        if len(dp) <= 12:
            ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        path = out / "gauges_dp.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
