"""The one place where kernels are compiled.

``kernel`` is numba.njit with on-disk caching and, where this numba accepts it, without the
runtime's reference counting. The kernels never allocate: they only read and write arrays
that the Python caller owns for the whole call, so the atomic incref/decref numba emits at
every use of an array argument is pure overhead (about a third of the time per event,
measured: 314 -> 210 ns per prediction at N=2000, eta=0.7). ``_nrt`` is a private numba
option; if a numba release drops it we fall back to the default, which is slower but gives
bitwise the same results. EVMD_NUMBA_NRT=1 forces the default (for debugging).
"""

import os

import numba as nb


def _nrt_off_supported():
    if os.environ.get("EVMD_NUMBA_NRT", "") == "1":
        return False
    try:
        @nb.njit(_nrt=False)
        def _probe(a):
            a[0] += 1.0
            return a[0]

        import numpy as np

        return _probe(np.zeros(1)) == 1.0
    except Exception:  # numba without the option
        return False


NRT_OFF = _nrt_off_supported()
_OPTS = {"cache": True}
if NRT_OFF:
    _OPTS["_nrt"] = False


def kernel(fn=None, *, inline=False):
    """Decorator for kernel functions (``@kernel`` or ``@kernel(inline=True)``)."""
    opts = dict(_OPTS)
    if inline:
        opts["inline"] = "always"

    def wrap(f):
        return nb.njit(**opts)(f)

    return wrap(fn) if fn is not None else wrap
