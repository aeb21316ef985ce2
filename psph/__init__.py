"""psph: an MPI-parallel weakly compressible SPH wave flume for loads on breakwaters."""
__version__ = "0.1.0"
