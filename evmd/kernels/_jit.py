"""The one place where kernels are compiled.

``kernel`` is numba.njit with on-disk caching and, where this numba accepts it, without the
runtime's reference counting. The kernels never allocate: they only read and write arrays
that the Python caller owns for the whole call, so the atomic incref/decref numba emits at
every use of an array argument is pure overhead (about a third of the time per event,
measured: 314 -> 210 ns per prediction at N=2000, eta=0.7). ``_nrt`` is a private numba
option; if a numba release drops it we fall back to the default, which is slower but gives
bitwise the same results. EVMD_NUMBA_NRT=1 forces the default (for debugging).

Cache key. numba's own key of a cached kernel is the defining file, the signature, the CPU
and the bytecode; it leaves out the compile options (``_nrt``, ``inline``) and the
llvmlite version, and its file key sees only the defining module. Both matter here:

* the kernels inline each other across modules (engine.predict inlines cells.scan_block and
  dynamics.pair_contact_ds): with numba's key, editing cells.py left engine.predict running
  the old code from the cache (seen: a reverted experiment kept its speed until the cache was
  deleted);
* with numba's key, EVMD_NUMBA_NRT=1 on a warm cache loaded the NRT-off machine code.

So the freshness stamp of every kernel (``cache_stamp``) is the SHA-256 of all kernel sources
plus the numba and llvmlite versions, the numba settings that change code generation
(NUMBA_OPT, NUMBA_BOUNDSCHECK) and the decorator's options; and the cache file name carries a
tag of everything but the sources, so the NRT-on and NRT-off caches live side by side instead
of overwriting each other.

Private numba internals used (tested with numba 0.68.1 / llvmlite 0.50.0; pyproject.toml
bounds numba to that minor release): the ``_nrt`` option, ``caching.CacheImpl`` (``_CacheImpl`` before 0.61) with its
``_locator_classes``, ``caching.CompileResultCacheImpl`` / ``FunctionCache`` and the
dispatcher's ``_cache`` attribute. They are checked once at import (``_check_internals``);
if one is not as expected, evmd warns once and uses numba's default (per-file cache key,
NRT on): slower and the cache must then be deleted by hand after editing a kernel module,
but the results are bitwise the same. ``ParamsRef`` (the Params by reference) uses numba's
extension API (``register_model``, ``infer_getattr`` with
``typing.templates.AttributeTemplate``, ``lower_getattr_generic``, ``intrinsic``) and the
``cgutils`` helpers ``alloca_once`` and ``gep_inbounds``.
"""

import functools
import hashlib
import os
import warnings
from pathlib import Path

import llvmlite
import numba as nb
import numpy as np
from numba.core import caching

KERNEL_DIR = Path(__file__).resolve().parent


def sources_stamp(directory=KERNEL_DIR):
    """SHA-256 over the names and contents of every ``*.py`` in ``directory``: the part of
    the cache key of every kernel defined there that follows the sources."""
    h = hashlib.sha256()
    for path in sorted(Path(directory).glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


_STAMP = sources_stamp()


def _options_key(options) -> tuple:
    """Compile options as a hashable, ordered key."""
    return tuple(sorted((str(k), repr(v)) for k, v in dict(options).items()))


def cache_stamp(options) -> tuple:
    """Freshness stamp of a kernel compiled with ``options`` (the njit keyword arguments):
    kernel sources, numba and llvmlite versions, code-generation settings and options. A
    cached kernel whose stamp differs is compiled again."""
    return _stamp_of_key(_options_key(options))


def _stamp_of_key(options_key: tuple) -> tuple:
    return ("evmd-kernels", _STAMP, ("numba", nb.__version__),
            ("llvmlite", llvmlite.__version__),
            ("config", ("OPT", repr(nb.config.OPT)), ("BOUNDSCHECK", repr(nb.config.BOUNDSCHECK))),
            ("options", options_key))


def _tag(stamp) -> str:
    """Short tag of a stamp without its sources part: in the cache file name, so that the
    caches of different options or versions do not overwrite each other."""
    return hashlib.sha256(repr(stamp[2:]).encode()).hexdigest()[:10]


class _KernelsStamp:
    """Mixin for numba cache locators: the freshness stamp of a kernel is that of the
    whole kernels package with the kernel's options (``_stamp``, set per subclass)."""

    _stamp = None

    def get_source_stamp(self):
        return self._stamp

    def get_disambiguator(self):
        return f"{super().get_disambiguator()}-{_tag(self._stamp)}"


@functools.lru_cache(maxsize=None)
def _cache_class(options_key: tuple):
    """A numba FunctionCache whose locators (numba's own, in numba's order) carry the stamp
    of ``options_key``. Raises AttributeError/TypeError if numba's classes are not as
    expected."""
    impl_base = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # numba < 0.61
    stamp = _stamp_of_key(options_key)
    mixin = type("_Stamp", (_KernelsStamp,), {"_stamp": stamp, "__module__": __name__})
    locators = [type("Kernels" + b.__name__, (mixin, b), {"__module__": __name__})
                for b in impl_base._locator_classes]

    class _Impl(caching.CompileResultCacheImpl):
        _locator_classes = locators

    class _Cache(caching.FunctionCache):
        _impl_class = _Impl

    return _Cache


def _cache_probe(a):  # a function for _check_internals to attach a cache to
    return a


def _check_internals() -> bool:
    """Whether this numba's cache classes and dispatcher are as this module expects: a cache
    built from ``_cache_class`` carries the stamp into numba's index file and the dispatcher
    reads its cache from ``_cache``."""
    try:
        cache = _cache_class(())(_cache_probe)
        locator = cache._impl.locator
        disp = nb.njit(_cache_probe)
        if not isinstance(disp._cache, caching.NullCache):
            return False
        disp._cache = cache
        return (isinstance(locator, _KernelsStamp)
                and cache._cache_file._source_stamp == cache_stamp({})
                and _tag(cache_stamp({})) in cache._cache_file._index_name
                and disp.stats.cache_path == cache.cache_path
                and callable(disp.enable_caching))
    except Exception:  # any change of the private layout
        return False


CACHE_OK = _check_internals()
if not CACHE_OK:
    warnings.warn(f"evmd: numba {nb.__version__}'s cache classes are not as evmd expects; "
                  f"kernels are cached with numba's default key (per file, compile options "
                  f"ignored): after editing evmd/kernels/ or changing EVMD_NUMBA_NRT delete "
                  f"evmd/kernels/__pycache__", stacklevel=2)


def _enable_cache(dispatcher, options):
    """Give ``dispatcher`` a numba function cache keyed on all kernel sources and options."""
    if not CACHE_OK:
        dispatcher.enable_caching()
    else:
        dispatcher._cache = _cache_class(_options_key(options))(dispatcher.py_func)


def _nrt_off_supported():
    if os.environ.get("EVMD_NUMBA_NRT", "") == "1":
        return False
    try:
        @nb.njit(_nrt=False)
        def _probe(a):
            a[0] += 1.0
            return a[0]

        if _probe(np.zeros(1)) == 1.0:
            return True
    except Exception:  # numba without the option
        pass
    warnings.warn(f"evmd: numba {nb.__version__} does not accept the private option "
                  f"_nrt=False; kernels run with reference counting (slower, same results)",
                  stacklevel=2)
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
        _enable_cache(dispatcher, opts)
        return dispatcher

    return wrap(fn) if fn is not None else wrap


def cache_is_warm(dispatchers=None) -> bool:
    """Whether ``dispatchers`` (default: the event-loop kernels a run compiles first,
    engine.start and engine.advance) are compiled in this process or have machine code for
    this CPU in the on-disk cache, fresh for the current sources and options. False when in
    doubt (the answer only decides whether to say that compiling takes a while)."""
    if dispatchers is None:
        from evmd.kernels import engine
        dispatchers = (engine.start, engine.advance)
    try:
        for d in dispatchers:
            if d.overloads:
                continue
            index = d._cache._cache_file._load_index()
            magic = d.targetctx.codegen().magic_tuple()
            if not any(key[1] == magic for key in index):
                return False
        return True
    except Exception:  # numba's default cache (NullCache) or another layout
        return False


COMPILE_NOTICE = "evmd: compiling the kernels (first use; cached afterwards)..."


def announce_compilation(stream=None) -> bool:
    """Print COMPILE_NOTICE once to ``stream`` (default stderr) if the kernels are not
    compiled yet (cache_is_warm() False); returns whether it printed."""
    import sys

    if cache_is_warm():
        return False
    print(COMPILE_NOTICE, file=stream or sys.stderr, flush=True)
    return True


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


@intrinsic
def array_at(typingctx, address, shape, dtype):
    """The C-contiguous array of ``dtype`` and ``shape`` (a tuple of ints) at ``address`` (an
    integer, e.g. ``arr.ctypes.data``), owned by nobody: a kernel that is not inlined can take
    an array as one word, its address, instead of its descriptor (9 words for a 2-D array,
    all copied onto the stack at every call; docs/performance.md, "Call overhead"). The
    caller keeps the array alive and C-contiguous. (numba.carray does this too, but not in
    kernels compiled without NRT.)"""
    ndim = len(shape)
    dt = dtype.instance_type if isinstance(dtype, types.NumberClass) else dtype.dtype
    aryty = types.Array(dt, ndim, "C")
    sig = aryty(address, shape, dtype)

    def codegen(context, builder, signature, args):
        from numba.np.arrayobj import populate_array

        ary = context.make_array(aryty)(context, builder)
        data = builder.inttoptr(args[0], context.get_data_type(dt).as_pointer())
        shapes = [context.cast(builder, v, t, types.intp)
                  for v, t in zip(cgutils.unpack_tuple(builder, args[1], count=ndim),
                                  signature.args[1])]
        itemsize = context.get_constant(types.intp,
                                        context.get_abi_sizeof(context.get_data_type(dt)))
        strides = [itemsize]
        for k in range(ndim - 1, 0, -1):
            strides.insert(0, builder.mul(strides[0], shapes[k]))
        populate_array(ary, data=data, shape=shapes, strides=strides, itemsize=itemsize,
                       meminfo=None)
        return ary._getvalue()

    return sig, codegen


# ----------------------------------------------------------------------------- Params by reference
from numba.core import extending as _ext  # noqa: E402
from numba.core.typing.templates import AttributeTemplate as _AttributeTemplate  # noqa: E402


class ParamsRef(types.Type):
    """A named tuple of scalars (the Params) held by reference: one word, a pointer to the
    tuple in the stack frame of the kernel that made it (``by_ref``). Its fields read as the
    tuple's (``p.gamma``). A call passes the Params member by member through the stack
    (25 words at every call of a handler that is not inlined); a ParamsRef is one word.
    It lives as long as that frame: made in an event loop's entry point, passed down only."""

    def __init__(self, tuple_type):
        self.tuple_type = tuple_type
        super().__init__(name=f"ParamsRef({tuple_type})")

    @property
    def key(self):
        return self.tuple_type


@_ext.register_model(ParamsRef)
class _ParamsRefModel(_ext.models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, dmm.lookup(fe_type.tuple_type).get_value_type()
                         .as_pointer())


@_ext.infer_getattr
class _ParamsRefFields(_AttributeTemplate):
    key = ParamsRef

    def generic_resolve(self, typ, attr):
        fields = typ.tuple_type.fields
        if attr in fields:
            return typ.tuple_type.types[fields.index(attr)]


@_ext.lower_getattr_generic(ParamsRef)
def _params_ref_field(context, builder, typ, value, attr):
    k = typ.tuple_type.fields.index(attr)
    return builder.load(cgutils.gep_inbounds(builder, value, 0, k))


@intrinsic
def by_ref(typingctx, tup):
    """The named tuple ``tup`` as a ParamsRef (a copy in this kernel's stack frame). Call it
    in the non-inlined kernel whose frame outlives every use (an event loop's entry point) and
    only pass the result down: returned from a non-inlined kernel it would point into a
    dead frame (numba cannot refuse that), so nothing returns or stores it."""
    if not isinstance(tup, types.BaseNamedTuple):
        return None
    sig = ParamsRef(tup)(tup)

    def codegen(context, builder, signature, args):
        slot = cgutils.alloca_once(builder, args[0].type)
        builder.store(args[0], slot)
        return slot

    return sig, codegen

