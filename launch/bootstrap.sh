#!/usr/bin/env bash
# Create .venv/ in the repo (once) and install psph with its test extras and an MPI stack.
# Quick when already done: a stamp file records what it installed.
#
# Two MPI/HDF5 flavours (never both in one venv: one process must not load two MPIs):
#   wheels  mpi4py + the MPICH runtime from PyPI wheels, serial h5py (the default; seconds)
#   mpio    mpi4py and h5py built against Debian's MPICH and MPI-enabled HDF5
#           (apt-get install libhdf5-mpich-dev); about 7 minutes the first time, then pip's
#           wheel cache makes it quick.  .venv/bin/mpiexec then points at Debian's mpiexec.
# PSPH_MPI=wheels|mpio chooses; by default mpio is used when libhdf5-mpich-dev is installed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
py="${PYTHON:-python3}"
hdf5_mpich=/usr/lib/x86_64-linux-gnu/hdf5/mpich
flavour="${PSPH_MPI:-}"
if [ -z "$flavour" ]; then
  if [ -f "$hdf5_mpich/libhdf5.so" ] && command -v mpicc.mpich >/dev/null 2>&1; then
    flavour=mpio
  else
    flavour=wheels
  fi
fi
if [ ! -x .venv/bin/python ]; then
  "$py" -m venv .venv
fi
stamp=.venv/.psph-installed
want="$(cat pyproject.toml; echo "flavour=$flavour")"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi
pip=(.venv/bin/python -m pip install -q)
"${pip[@]}" --upgrade pip
if [ "$flavour" = mpio ]; then
  echo "bootstrap: building mpi4py and h5py against Debian's MPICH + parallel HDF5 (first time: minutes)" >&2
  .venv/bin/python -m pip uninstall -q -y mpich mpi4py h5py >/dev/null 2>&1 || true
  "${pip[@]}" "setuptools>=77" Cython pkgconfig numpy
  MPICC=mpicc.mpich "${pip[@]}" --no-binary mpi4py "mpi4py>=3.1"
  CC=mpicc.mpich HDF5_MPI=ON HDF5_DIR="$hdf5_mpich" \
    "${pip[@]}" --no-binary h5py --no-build-isolation "h5py>=3.8"
  "${pip[@]}" -e ".[test]"
  # a wrapper, not a symlink: hydra looks for hydra_pmi_proxy next to the path it was run as
  rm -f .venv/bin/mpiexec
  printf '#!/bin/sh\nexec %s "$@"\n' "$(command -v mpiexec.mpich)" > .venv/bin/mpiexec
  chmod +x .venv/bin/mpiexec
else
  rm -f .venv/bin/mpiexec
  .venv/bin/python -m pip uninstall -q -y mpi4py h5py >/dev/null 2>&1 || true
  "${pip[@]}" --only-binary mpi4py,h5py -e ".[test,mpich]"
fi
printf '%s' "$want" > "$stamp"
