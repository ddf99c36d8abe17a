"""The one place where kernels are compiled.

``kernel`` is numba.njit with on-disk caching and, where this numba accepts it, without the
runtime's reference counting. The kernels never allocate: they only read and write arrays
that the Python caller owns for the whole call, so the atomic incref/decref numba emits at
every use of an array argument is pure overhead (about a third of the time per event,
measured: 314 -> 210 ns per prediction at N=2000, eta=0.7). ``_nrt`` is a private numba
option; if a numba release drops it we fall back to the default, which is slower but gives
bitwise the same results. EVMD_NUMBA_NRT=1 forces the default (for debugging).

The on-disk cache is keyed on the sources of *all* kernel modules, not only the module that
defines a kernel. numba's own key is the defining file alone, but the kernels inline each
other across modules (engine.predict inlines cells.scan_block and dynamics.pair_contact_ds):
with numba's key, editing cells.py left engine.predict running the old code from the cache
(seen: a reverted experiment kept its speed until the cache was deleted).
"""

import hashlib
import os
import warnings
from pathlib import Path

import numba as nb
from numba.core import caching

KERNEL_DIR = Path(__file__).resolve().parent


def sources_stamp(directory=KERNEL_DIR):
    """SHA-256 over the names and contents of every ``*.py`` in ``directory``: the cache key
    of every kernel defined there."""
    h = hashlib.sha256()
    for path in sorted(Path(directory).glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


_STAMP = sources_stamp()


class _KernelsStamp:
    """Mixin for numba cache locators: the freshness stamp of a kernel is that of the
    whole kernels package."""

    def get_source_stamp(self):
        return ("evmd-kernels", _STAMP)


def _cache_class():
    """A numba FunctionCache whose locators (numba's own, in numba's order) carry the
    package-wide stamp; None if this numba's (private) cache classes are not as expected."""
    try:
        impl_base = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # numba < 0.61
        locators = [type("Kernels" + b.__name__, (_KernelsStamp, b), {"__module__": __name__})
                    for b in impl_base._locator_classes]

        class _Impl(caching.CompileResultCacheImpl):
            _locator_classes = locators

        class _Cache(caching.FunctionCache):
            _impl_class = _Impl

        return _Cache
    except (AttributeError, TypeError):
        warnings.warn("evmd: this numba's cache classes are not as expected; kernels are "
                      "cached per file, so after editing evmd/kernels/ delete its __pycache__")
        return None


_CACHE = _cache_class()


def _enable_cache(dispatcher):
    """Give ``dispatcher`` a numba function cache keyed on all kernel sources."""
    if _CACHE is None:
        dispatcher.enable_caching()
    else:
        dispatcher._cache = _CACHE(dispatcher.py_func)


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
_OPTS = {}
if NRT_OFF:
    _OPTS["_nrt"] = False


def kernel(fn=None, *, inline=False):
    """Decorator for kernel functions (``@kernel`` or ``@kernel(inline=True)``)."""
    opts = dict(_OPTS)
    if inline:
        opts["inline"] = "always"

    def wrap(f):
        dispatcher = nb.njit(**opts)(f)
        _enable_cache(dispatcher)
        return dispatcher

    return wrap(fn) if fn is not None else wrap


# --- a hardware hint the kernels use (numba has no prefetch of its own)
from llvmlite import binding as _llvm  # noqa: E402
from llvmlite import ir  # noqa: E402
from numba.core import cgutils, types  # noqa: E402
from numba.extending import intrinsic  # noqa: E402

# the intrinsic's name carries its pointer type: opaque "ptr" since LLVM 15, "i8*" before
_PREFETCH = "llvm.prefetch.p0" if _llvm.llvm_version_info[0] >= 15 else "llvm.prefetch.p0i8"


@intrinsic
def prefetch_row(typingctx, arr, row):
    """Hint the CPU to start loading the cache line of arr[row] (arr[row, 0] for a 2-D
    array) while other work goes on (llvm.prefetch: read, keep in all cache levels). No
    bounds check is needed (a prefetch never faults) and results do not change."""
    sig = types.void(arr, row)

    def codegen(context, builder, signature, args):
        aryty, rowty = signature.args
        ary = context.make_array(aryty)(context, builder, args[0])
        zero = context.get_constant(types.intp, 0)
        idx = context.cast(builder, args[1], rowty, types.intp)
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary,
                                       [idx] + [zero] * (aryty.ndim - 1))
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fn = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]),
            _PREFETCH)
        builder.call(fn, [builder.bitcast(ptr, i8p), i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return sig, codegen
