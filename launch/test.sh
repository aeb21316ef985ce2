#!/usr/bin/env bash
# The whole test suite (what .ci/run calls).  Bootstraps .venv/ on first use.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/launch/bootstrap.sh"
cd "$root"
exec .venv/bin/python -m pytest -q "$@"
