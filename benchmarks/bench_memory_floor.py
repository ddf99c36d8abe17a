"""Memory floor: what the reads of one neighbour scan cost at random places, against N.

    python benchmarks/bench_memory_floor.py                   # N = 2000, 20000, 200000 at eta 0.7
    python benchmarks/bench_memory_floor.py --cases 2000:0.5 200000:0.5 --scans 4e5

Issue 2 asks for a cost per collision flat within 30% from N = 2000 to 200000. A time-ordered
event-driven code handles its events at random places in the box, and every collision must
read the neighbourhoods of both disks to predict their next events: at least two scans of a
3 x 3 cell block at an unpredictable place. This script times such scans alone, at uniformly
random disks of a relaxed state (numbered along the Morton curve, as evmd generates it),
with the contact computation and with the reads only:

* ``evmd scan``: ``cells.scan_block`` with the engine's contact delay (prefetch level 0);
* ``reads, cell lists``: the same walk over evmd's linked cells, reading three numbers of
  each disk's row and computing nothing;
* ``reads, cell-sorted``: the rows copied in cell order, so a block is three contiguous runs
  of memory (the best possible layout for one scan; evmd cannot keep it, as disks change
  cells);
* the same, with the rows of the scan two ahead prefetched (knowledge of the future, which
  no event-driven code has).

Plus the latency of one dependent load in a random cycle through an array of the size of
the engine's arrays (``load latency``; at N = 2000 it fits L2, above that the misses may go
to L3, DRAM or the TLB: this machine's counters are not readable), and the engine's own cost
per collision at each N (``engine``, elastic, best of 3 runs).

The last columns turn the growth of the reads into a floor: a collision needs two scans,
so its reads cost 2 x (reads(N) - reads(reference)) more than at the reference N, for the
way of reading that grows least (unless the core hides them behind computation). That
extra, as a share of the engine's cost per collision at the reference, is to be compared
with the 30% allowed.
CPU time of this process; best of 3 after a warm-up.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numba as nb
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_engine import _specs, best_of, case_config, fmt_row  # noqa: E402

from evmd import Simulation  # noqa: E402
from evmd.kernels._jit import prefetch_row  # noqa: E402
from evmd.kernels.cells import block_of, scan_block, wrap  # noqa: E402
from evmd.kernels.engine import _pair_ds  # noqa: E402
from evmd.kernels.layout import CELL, DERIVED_ARRAYS, NXT, SCLOCK, UX, X  # noqa: E402


@nb.njit(cache=True)
def _scans_engine(pf, pi, head, link, prm, disks):
    acc = 0.0
    for i in disks:
        xlo, xhi, xw, zlo, zhi, zw = block_of(pi, prm, i)
        best, _ = scan_block(pf, pi, head, link, prm, i, pf[i, SCLOCK], xlo, xhi, xw, zlo, zhi,
                             zw, np.inf, -1, _pair_ds)
        acc += best if best < 1e300 else 0.0
    return acc


@nb.njit(cache=True)
def _scans_lists(pf, pi, head, link, prm, disks):
    acc = 0.0
    for i in disks:
        xlo, xhi, xw, zlo, zhi, zw = block_of(pi, prm, i)
        for kz in range(zlo, zhi + 1):
            cz = wrap(kz, prm.ncz) if zw else kz
            for kx in range(xlo, xhi + 1):
                j = head[(wrap(kx, prm.ncx) if xw else kx) + prm.ncx * cz]
                while j >= 0:
                    acc += pf[j, X] + pf[j, UX] + pf[j, SCLOCK]
                    j = link[j, NXT]
    return acc


@nb.njit(cache=True)
def _read_run(rows, a, b):
    acc = 0.0
    for j in range(a, b):
        acc += rows[j, X] + rows[j, UX] + rows[j, SCLOCK]
    return acc


@nb.njit(cache=True)
def _prefetch_run(rows, a, b):
    for j in range(a, b):
        prefetch_row(rows, j)


@nb.njit(cache=True)
def _sorted_block(rows, start, ncx, ncz, c, prefetch):
    """Read (or prefetch) the block of cell c in the cell-sorted rows: three runs of three
    cells (one run per cell where the block wraps around a periodic x edge)."""
    cx = c % ncx
    cz = c // ncx
    acc = 0.0
    for dz in (-1, 0, 1):
        z = (cz + dz) % ncz
        if 0 < cx < ncx - 1:
            a, b = start[cx - 1 + ncx * z], start[cx + 2 + ncx * z]
            if prefetch:
                _prefetch_run(rows, a, b)
            else:
                acc += _read_run(rows, a, b)
        else:
            for dx in (-1, 0, 1):
                cc = (cx + dx) % ncx + ncx * z
                if prefetch:
                    _prefetch_run(rows, start[cc], start[cc + 1])
                else:
                    acc += _read_run(rows, start[cc], start[cc + 1])
    return acc


@nb.njit(cache=True)
def _scans_sorted(rows, start, ncx, ncz, cells, ahead):
    acc = 0.0
    m = cells.shape[0]
    for k in range(m):
        if ahead > 0 and k + ahead < m:
            _sorted_block(rows, start, ncx, ncz, cells[k + ahead], True)
        acc += _sorted_block(rows, start, ncx, ncz, cells[k], False)
    return acc


@nb.njit(cache=True)
def _chase(nxt, steps):
    j = 0
    for _ in range(steps):
        j = nxt[8 * j]
    return j


def load_latency(nbytes, steps=2_000_000):
    """ns per dependent load in a random cycle through ``nbytes`` of 64-byte lines."""
    lines = max(nbytes // 64, 2)
    order = np.random.default_rng(1).permutation(lines)
    nxt = np.zeros(8 * lines, np.int64)
    nxt[8 * order] = np.roll(order, -1)
    _chase(nxt, 1000)
    best = np.inf
    for _ in range(3):
        t0 = time.process_time()
        _chase(nxt, steps)
        best = min(best, time.process_time() - t0)
    return best / steps * 1e9


def _best_ns(f, args, count, repeat=3):
    f(*args)  # compile, warm
    best = np.inf
    for _ in range(repeat):
        t0 = time.process_time()
        f(*args)
        best = min(best, time.process_time() - t0)
    return best / count * 1e9


def measure(n, eta, scans):
    """ns per scan of each kind, load latency [ns] and engine ns/collision for one case."""
    sim = Simulation(case_config(n, eta, 1.0, 0.0))
    sim.run(duration=1.0)  # relaxed, still in Morton order
    w, prm = sim.w, sim.prm._replace(prefetch=0)
    rng = np.random.default_rng(0)
    disks = rng.integers(0, n, scans)
    cells = w.pi[:, CELL].astype(np.int64)
    order = np.argsort(cells, kind="stable")
    rows = np.ascontiguousarray(w.pf[order])
    ncell = prm.ncx * prm.ncz
    start = np.zeros(ncell + 1, np.int64)
    np.cumsum(np.bincount(cells, minlength=ncell), out=start[1:])
    at = cells[disks]
    out = {
        "evmd scan": _best_ns(_scans_engine, (w.pf, w.pi, w.head, w.link, prm, disks), scans),
        "reads, cell lists": _best_ns(_scans_lists, (w.pf, w.pi, w.head, w.link, prm, disks),
                                      scans),
        "reads, cell-sorted": _best_ns(_scans_sorted, (rows, start, prm.ncx, prm.ncz, at, 0),
                                       scans),
        "sorted + prefetch": _best_ns(_scans_sorted, (rows, start, prm.ncx, prm.ncz, at, 2),
                                      scans),
    }
    out["load latency"] = load_latency(sum(a.nbytes for name, a in w._asdict().items()
                                           if name not in DERIVED_ARRAYS))
    out["engine"] = 1e9 / best_of(n, eta, 3)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", metavar="N:ETA",
                    default=["2000:0.7", "20000:0.7", "200000:0.7"],
                    help="the first case is the reference of the floor columns")
    ap.add_argument("--scans", type=float, default=8e5, help="scans per timing")
    args = ap.parse_args()
    print(f"# {time.strftime('%Y-%m-%d %H:%M')}, load average {os.getloadavg()[0]:.2f}; "
          f"ns per scan of a 3 x 3 block at random "
          f"disks; CPU time, best of 3")
    kinds = ["evmd scan", "reads, cell lists", "reads, cell-sorted", "sorted + prefetch"]
    head = (["N", "eta"] + kinds + ["load latency", "engine ns/collision",
                                    "floor: 2 x extra reads", "floor / engine(ref)"])
    widths = [7, 4] + [max(len(h), 8) for h in head[2:]]
    print(fmt_row(head, widths))
    ref = None  # the first case's results
    for n, eta in _specs(args.cases):
        r = measure(n, eta, int(args.scans))
        if ref is None:
            ref = r
        extra = 2 * min(r[k] - ref[k] for k in kinds[1:])
        print(fmt_row([n, eta] + [f"{r[k]:.0f}" for k in kinds]
                      + [f"{r['load latency']:.0f}", f"{r['engine']:.0f}", f"{extra:.0f}",
                         f"{extra / ref['engine']:.2f}"], widths), flush=True)


if __name__ == "__main__":
    main()
