"""Machine-dependent speed choices, decided by a short measurement at first use.

The cache prefetch level (``Params.prefetch``: 0 none, 1 the event disks' rows, the next
event's disk and the calendar rows, 2 also the first disk of every scanned cell) changes only
the speed, never a result (tests/test_ordering.py). Which level pays depends on the CPU and on
how the World's arrays compare with its caches: on an Intel Xeon (2 MB L2) level 2 lost 1-12%
up to N = 20000 and gained 13-15% above; on an AMD EPYC the L2-size rule
(``layout.prefetch_level``) picked level 0 where level 1 was faster (docs/performance.md).
So the level is measured instead of guessed: the first time a World of a given size class
(its bytes rounded to a power of two) meets this CPU and these kernels, a copy of it runs a
few thousand events at each level, interleaved over several rounds (CPU time of this
process), and the level with the highest median event rate is kept. The choice is cached in
a small JSON file next to numba's cache of the kernels, keyed by the CPU model, the kernel
sources' stamp (``_jit.sources_stamp``: a kernel edit measures again) and the size class;
later runs read it. The user's World is not touched (the measurement runs on a copy with its
own random generator), so a run stays a pure function of (config, seed).

The LS growth loop (start-up only, kernels/growth.py) keeps the L2-size rule.
``EVMD_PREFETCH=0|1|2`` fixes the level (no measurement, for benchmarks and debugging);
``EVMD_TUNING_DIR`` moves the cache file. Worlds below an eighth of the L2 size never
measure: everything is in cache there and prefetches only cost (level 0).
"""

from __future__ import annotations

import json
import math
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from . import layout as L
from ._jit import KERNEL_DIR, _STAMP

LEVELS = (0, 1, 2)
ROUNDS = 5             # interleaved rounds of the measurement
MIN_EVENTS = 20_000    # events per level and round (at least; N // 4 for large N)


def _cpu_model():
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine() or "unknown"


def world_bytes(world):
    """Bytes of a World's own arrays (views such as ``link`` not counted)."""
    names = getattr(world, "_fields", [""] * len(world))
    return sum(a.nbytes for name, a in zip(names, world) if name not in L.DERIVED_ARRAYS)


def size_class(nbytes):
    """The power of two nearest to nbytes (log2, an int): Worlds within a factor sqrt(2)
    share a measured level."""
    return int(round(math.log2(max(nbytes, 1))))


def cache_file():
    """Where measured choices are kept: $EVMD_TUNING_DIR, else numba's cache directory of
    the kernels (evmd/kernels/__pycache__ or $NUMBA_CACHE_DIR), else ~/.cache/evmd."""
    name = f"tuning-{_STAMP[:16]}.json"
    env = os.environ.get("EVMD_TUNING_DIR")
    if env:
        return Path(env) / name
    candidates = []
    if os.environ.get("NUMBA_CACHE_DIR"):
        candidates.append(Path(os.environ["NUMBA_CACHE_DIR"]))
    candidates += [KERNEL_DIR / "__pycache__", Path.home() / ".cache" / "evmd"]
    for d in candidates:
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(d, os.W_OK):
            return d / name
    return None


def _load(path):
    if path is None:
        return {}
    try:
        with open(path) as fh:
            d = json.load(fh)
        return d if isinstance(d, dict) else {}
    except (OSError, ValueError):
        return {}


def _store(path, key, entry):
    """Merge one entry into the cache file (atomic replace; a lost race only re-measures)."""
    if path is None:
        return
    d = _load(path)
    d[key] = entry
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tuning-")
        with os.fdopen(fd, "w") as fh:
            json.dump(d, fh, indent=1, sort_keys=True)
        os.replace(tmp, path)
    except OSError:
        pass


_MEMO = {}  # key -> level, for this process (also when no cache file can be written)


def _key(nbytes, prm=None):
    lists = " | lists" if prm is not None and prm.shell > 0.0 else ""
    return f"{_cpu_model()} | prefetch | 2^{size_class(nbytes)} B{lists}"


def _forced():
    v = os.environ.get("EVMD_PREFETCH", "")
    if v == "":
        return None
    if v not in ("0", "1", "2"):
        raise ValueError(f"EVMD_PREFETCH = {v!r} must be 0, 1 or 2 (or unset)")
    return int(v)


def copy_world(world):
    """A deep, cache-line aligned copy of a World (derived views rebuilt on the copy)."""
    arrays = {}
    for name, a in world._asdict().items():
        if name in L.DERIVED_ARRAYS:
            continue
        if a.size == 0 or a.ndim == 0:
            arrays[name] = np.array(a, copy=True)
        else:
            arrays[name] = L.rows(len(a), a.size // len(a), a.dtype,
                                  fill=a.reshape(len(a), -1)).reshape(a.shape)
    for name, make in L.DERIVED_ARRAYS.items():
        arrays[name] = make(arrays)
    return type(world)(**arrays)


def measure_engine_levels(world, prm, started, rounds=ROUNDS, events=None):
    """Median events per CPU-second of the engine's advance (cells or lists: nlist.loop_kernels)
    at each prefetch level, on a copy of ``world`` (``started``: its calendar is built; else
    the engine's start runs on the copy first).
    Levels are interleaved and their order rotates each round."""
    from . import engine, nlist

    _, advance = nlist.loop_kernels(prm)
    w = copy_world(world)
    n = len(w.pf)
    shell = [prm.shell]  # the copy's, made smaller after a full list (as EventLoop does)
    if not started:
        shell[0] = nlist.begin(w, prm._replace(prefetch=0)).shell
    rng = np.random.Generator(np.random.PCG64(12345))
    events = int(events or max(MIN_EVENTS, n // 4))
    watch = np.iinfo(np.int64).max

    # with friction, stay in epochs as Simulation.run does (decay(s) -> 0 near s = 1/gamma)
    s_end = 0.5 / prm.gamma if prm.gamma > 0 else np.inf

    def chunk(level):
        p = prm._replace(prefetch=level, shell=shell[0])
        left = events
        t0 = time.process_time()
        idle = 0
        while left > 0 and idle < 2:
            status, s, done = advance(w, p, rng, s_end, left, watch, np.inf)
            left -= done
            idle = idle + 1 if done == 0 else 0
            if status == L.ST_DONE and s_end < np.inf:
                engine.rebase(w, p, s_end)  # a new epoch, as Simulation.run starts one
            elif status == nlist.ST_LIST_FULL and p.shell > 0.0:
                p = nlist.restart_smaller(w, p, s)
                shell[0] = p.shell
            elif status != L.ST_BUDGET:
                break
        dt = time.process_time() - t0
        return (events - left) / dt if dt > 0 and left < events else 0.0

    chunk(0)  # compile or load advance, and leave the start state
    rates = {lev: [] for lev in LEVELS}
    for r in range(rounds):
        for k in range(len(LEVELS)):
            lev = LEVELS[(k + r) % len(LEVELS)]
            rates[lev].append(chunk(lev))
    return {lev: statistics.median(v) for lev, v in rates.items()}, rates


def prefetch_level(world, prm, started=False):
    """The prefetch level for an engine World on this machine: EVMD_PREFETCH if set, the
    cached measurement for its size class if there is one, else measured now (a second or
    two: ``measure_engine_levels``) and cached. Small Worlds (below L2/8) get 0 unmeasured."""
    forced = _forced()
    if forced is not None:
        return forced
    nbytes = world_bytes(world)
    if 8 * nbytes < L.cache_bytes(2):
        return 0
    key = _key(nbytes, prm)
    if key in _MEMO:
        return _MEMO[key]
    path = cache_file()
    entry = _load(path).get(key)
    if isinstance(entry, dict) and entry.get("level") in LEVELS:
        _MEMO[key] = int(entry["level"])
        return _MEMO[key]
    med, rates = measure_engine_levels(world, prm, started)
    level = max(LEVELS, key=lambda lev: (med[lev], -lev))
    _MEMO[key] = level
    _store(path, key, {"level": level, "n": int(len(world.pf)), "bytes": int(nbytes),
                       "median_events_per_s": {str(k): v for k, v in med.items()},
                       "events_per_s": {str(k): v for k, v in rates.items()},
                       "measured": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
    return level
