#!/usr/bin/env bash
# The main job (README Quick start): the vertical-breakwater case of the seed paper at a coarse
# resolution (dx = 2 m / 74, about d/20, 1500 fluid particles), on all cores, then its figures.
# One rank with a numba thread per core: at this size it ran 13.1-17.7 s (median 16.0) against
# 15.7-20.3 s (median 17.5) for one rank per core, to t = 3 s, four runs each (docs/performance.md).
# Bootstraps .venv/ on first use.  Usage: launch/demo.sh [OUT_DIR] [extra --set ...]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/launch/bootstrap.sh"
cd "$root"
out="${1:-runs/demo}"
shift || true
.venv/bin/mpiexec -n 1 .venv/bin/psph run vertical_breakwater --out "$out" \
  --set numerics.dx=0.027027027027027029 --set output.progress_s=10 "$@"
.venv/bin/psph plot "$out"
