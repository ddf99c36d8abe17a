"""The numba cache of every kernel is keyed on the sources of all kernel modules, the
compile options and the numba/llvmlite versions (evmd.kernels._jit).

Kernels inline each other across modules (engine.predict inlines cells.scan_block), and
numba's own cache key is only the defining file: an edit of cells.py would otherwise leave
engine.predict running stale object code from the cache. numba's key also ignores the NRT
switch: EVMD_NUMBA_NRT=1 would load the NRT-off machine code from a warm cache.
"""

import importlib
import json
import os
import pkgutil
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import llvmlite
import numba

import evmd.kernels as K
from evmd.kernels import _jit


def _dispatchers():
    for m in pkgutil.iter_modules(K.__path__):
        mod = importlib.import_module("evmd.kernels." + m.name)
        for name, obj in vars(mod).items():
            if isinstance(obj, numba.core.registry.CPUDispatcher) and obj.__module__ == mod.__name__:
                yield f"{m.name}.{name}", obj


def test_every_kernel_cache_uses_the_package_stamp():
    found = dict(_dispatchers())
    assert "engine.predict" in found and "cells.scan_block" in found
    for name, disp in found.items():
        locator = disp._cache._impl.locator
        assert isinstance(locator, _jit._KernelsStamp), name
        stamp = locator.get_source_stamp()
        assert stamp[:2] == ("evmd-kernels", _jit.sources_stamp()), name
        options = dict(_jit._OPTS, **({"inline": "always"} if disp.targetoptions.get("inline")
                                      == "always" else {}))
        assert stamp == _jit.cache_stamp(options), name
        assert _jit._tag(stamp) in disp._cache._cache_file._index_name, name


def test_stamp_changes_with_any_kernel_file(tmp_path):
    src = tmp_path / "kernels"
    shutil.copytree(_jit.KERNEL_DIR, src, ignore=shutil.ignore_patterns("__pycache__"))
    base = _jit.sources_stamp(src)
    assert base == _jit.sources_stamp(_jit.KERNEL_DIR)
    for f in ("cells.py", "dynamics.py", "blocks.py"):
        path = src / f
        text = path.read_text()
        path.write_text(text + "\n# edited\n")
        assert _jit.sources_stamp(src) != base, f
        path.write_text(text)
        assert _jit.sources_stamp(src) == base, f


def test_stamp_holds_options_and_versions():
    """Options and versions are part of the stamp and of the cache file's tag."""
    off, on = _jit.cache_stamp({"_nrt": False}), _jit.cache_stamp({})
    assert off != on and _jit._tag(off) != _jit._tag(on)
    assert _jit.cache_stamp({"inline": "always"}) != on
    assert ("numba", numba.__version__) in on and ("llvmlite", llvmlite.__version__) in on
    assert _jit.CACHE_OK  # the installed numba is one this module knows


# --------------------------------------------------------------- in fresh interpreters
ROOT = Path(__file__).resolve().parents[1]
KMOD = """
from evmd.kernels._jit import kernel

@kernel
def sumsq(a):
    s = 0.0
    for x in a:
        s += x * x
    return s
"""
REPORT = """
import json, warnings
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    {prelude}
    import numpy as np
    from evmd.kernels import _jit
    import kmod
    value = kmod.sumsq(np.arange(5.0))
st = kmod.sumsq.stats
(cres,) = kmod.sumsq.overloads.values()
try:  # freshly compiled: is reference counting in the code? (a cached one has no IR)
    refcounts = "NRT_decref" in cres.library.get_llvm_str()
except Exception:
    refcounts = None
print(json.dumps({{"hits": sum(st.cache_hits.values()), "misses": sum(st.cache_misses.values()),
                  "nrt_off": _jit.NRT_OFF, "cache_ok": _jit.CACHE_OK, "value": value,
                  "refcounts": refcounts,
                  "cache_class": type(kmod.sumsq._cache).__name__,
                  "warnings": [str(w.message) for w in caught if "evmd" in str(w.message)]}}))
"""


def _fresh(tmp_path, nrt=None, prelude="pass"):
    (tmp_path / "kmod.py").write_text(KMOD)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"),
               PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT)]))
    env.pop("EVMD_NUMBA_NRT", None)
    if nrt is not None:
        env["EVMD_NUMBA_NRT"] = nrt
    code = REPORT.format(prelude=textwrap.indent(textwrap.dedent(prelude), "    ").strip())
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_nrt_switch_does_not_load_the_other_machine_code(tmp_path):
    """Warm the cache with NRT off (the default), then EVMD_NUMBA_NRT=1 must compile anew
    (a cache miss, NRT on), and both caches then live side by side (hits for each)."""
    first = _fresh(tmp_path)
    assert first["nrt_off"] and (first["hits"], first["misses"]) == (0, 1)
    assert first["refcounts"] is False
    again = _fresh(tmp_path)
    assert (again["hits"], again["misses"]) == (1, 0)  # the test can see a cache hit
    nrt = _fresh(tmp_path, nrt="1")
    assert not nrt["nrt_off"]
    assert (nrt["hits"], nrt["misses"]) == (0, 1), "NRT-on run loaded the NRT-off cache"
    assert nrt["refcounts"] is True
    assert (_fresh(tmp_path, nrt="1")["hits"], _fresh(tmp_path)["hits"]) == (1, 1)
    assert first["value"] == nrt["value"] == 30.0
    assert not first["warnings"] and not nrt["warnings"]


def test_falls_back_when_the_cache_classes_change(tmp_path):
    """A numba without the cache classes evmd subclasses: one warning, numba's own cache,
    the same result."""
    res = _fresh(tmp_path, prelude="""
        from numba.core import caching
        del caching.CompileResultCacheImpl
    """)
    assert not res["cache_ok"] and res["cache_class"] == "FunctionCache"
    assert len(res["warnings"]) == 1 and "cache classes" in res["warnings"][0]
    assert res["value"] == 30.0 and res["misses"] == 1


def test_falls_back_when_nrt_option_is_refused(tmp_path):
    """A numba that refuses the private _nrt option: one warning, NRT on, the same result."""
    res = _fresh(tmp_path, prelude="""
        import numba
        _njit = numba.njit
        def njit(*args, **kw):
            if "_nrt" in kw:
                raise KeyError("_nrt")
            return _njit(*args, **kw)
        numba.njit = njit
    """)
    assert res["cache_ok"] and not res["nrt_off"] and res["refcounts"] is True
    assert len(res["warnings"]) == 1 and "_nrt" in res["warnings"][0]
    assert res["value"] == 30.0
