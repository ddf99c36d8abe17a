"""numba kernels of evmd (private). The Python side that builds and runs them: evmd.model."""
