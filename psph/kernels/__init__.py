"""Numba kernels on plain arrays: no MPI, no I/O."""
