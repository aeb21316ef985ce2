"""Output files: summary.json, gauges.csv (h5py/XDMF later)."""
