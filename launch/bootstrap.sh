#!/usr/bin/env bash
# Create .venv/ in the repo (once) and install psph with its test and MPI runtime extras.
# Quick when already done: a stamp file records the pyproject.toml it installed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
py="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$py" -m venv .venv
fi
stamp=.venv/.psph-installed
if [ ! -f "$stamp" ] || ! cmp -s pyproject.toml "$stamp"; then
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -e ".[test,mpich]"
  cp pyproject.toml "$stamp"
fi
