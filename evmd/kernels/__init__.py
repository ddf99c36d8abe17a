"""numba kernels of evmd (private). Public entry points live in evmd.simulation."""
