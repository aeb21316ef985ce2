#!/usr/bin/env bash
# The main job: bootstraps .venv/, runs the demo scene on all cores and makes its plots.
# Until the MPI slabs and the wave maker land, the demo is the closed-tank standing wave,
# run as one rank with one numba thread per core.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/launch/bootstrap.sh"
cd "$root"
out="${1:-runs/demo}"
.venv/bin/psph run standing_wave --out "$out" --set output.progress_s=10
.venv/bin/psph plot "$out"
