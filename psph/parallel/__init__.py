"""MPI layer (mpi4py only): decomposition, reductions, fault handling."""
