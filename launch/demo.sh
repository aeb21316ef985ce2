#!/usr/bin/env bash
# The main job (README Quick start): the vertical-breakwater case of the seed paper at a coarse
# resolution (dx = 2 m / 74, about d/20, 1500 fluid particles), on all cores through mpiexec, then its
# figures.  Bootstraps .venv/ on first use.  Usage: launch/demo.sh [OUT_DIR] [extra --set ...]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/launch/bootstrap.sh"
cd "$root"
out="${1:-runs/demo}"
shift || true
ranks="$(nproc)"
.venv/bin/mpiexec -n "$ranks" .venv/bin/psph run vertical_breakwater --out "$out" \
  --set numerics.dx=0.027027027027027029 --set output.progress_s=10 "$@"
.venv/bin/psph plot "$out"
