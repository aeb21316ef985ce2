import os

# Tests share a 2-core machine: keep numba to what the machine has.
os.environ.setdefault("NUMBA_NUM_THREADS", str(min(2, os.cpu_count() or 1)))
