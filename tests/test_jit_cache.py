"""The numba cache of every kernel is keyed on the sources of all kernel modules.

Kernels inline each other across modules (engine.predict inlines cells.scan_block), and
numba's own cache key is only the defining file: an edit of cells.py would otherwise leave
engine.predict running stale object code from the cache.
"""

import importlib
import pkgutil
import shutil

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
        assert locator.get_source_stamp() == ("evmd-kernels", _jit.sources_stamp()), name


def test_stamp_changes_with_any_kernel_file(tmp_path):
    src = tmp_path / "kernels"
    shutil.copytree(_jit.KERNEL_DIR, src, ignore=shutil.ignore_patterns("__pycache__"))
    base = _jit.sources_stamp(src)
    assert base == _jit.sources_stamp(_jit.KERNEL_DIR)
    for f in ("cells.py", "dynamics.py", "calendar.py"):
        path = src / f
        text = path.read_text()
        path.write_text(text + "\n# edited\n")
        assert _jit.sources_stamp(src) != base, f
        path.write_text(text)
        assert _jit.sources_stamp(src) == base, f
