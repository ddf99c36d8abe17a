"""Event calendars compared in the engine's pattern: evmd's tournament tree against a calendar
queue (time buckets with a small heap for the current one; Paul, J. Comput. Phys. 221, 615
(2007)), a prototype for the "match hand-written C" work.

    python benchmarks/bench_calendar.py                   # N = 2000, 20000, 200000
    python benchmarks/bench_calendar.py --n 20000 --per-bucket 1 2 4

Pattern (as ``bench_engine.py --calendar``): pop the earliest event, give its particle a new
key (an exponential delay with the keys' own mean) and, 7 times in 10, also a particle 1-8
labels away (the partner of a collision). Delays are drawn beforehand, so only the calendar
is timed. Both calendars must pop the same particles at the same times (checked, bit for
bit, on the first 200000 events): the queue orders ties by particle index like the tree.

The queue: buckets of width ``delta`` (about ``--per-bucket`` events each) cover a horizon
of ``nb`` buckets; events before the current bucket's end sit in a binary heap, later ones
in doubly linked bucket lists (O(1) insert and removal), beyond the horizon in an overflow
list that is redistributed once per turn of the buckets. An update is a removal and an
insertion; the heap holds one bucket's events, so it stays small and in cache.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_blocks import _run_tree  # noqa: E402  (the pattern on the tree)
from bench_engine import fmt_row  # noqa: E402
from _host import cpu_model  # noqa: E402

from evmd.kernels import calendar  # noqa: E402
from evmd.kernels._jit import kernel  # noqa: E402  (njit without refcounting, as the engine)

HEAP, OVERFLOW, NONE = -1, -2, -3  # ``where`` codes besides a bucket index


# ----------------------------------------------------------------------------- the queue
@kernel(inline=True)
def _less(key, a, b):
    return key[a] < key[b] or (key[a] == key[b] and a < b)


@kernel(inline=True)
def _sift_up(q, key, k):
    heap, hpos = q.heap, q.hpos
    x = heap[k]
    while k > 0:
        p = (k - 1) >> 1
        y = heap[p]
        if not _less(key, x, y):
            break
        heap[k] = y
        hpos[y] = k
        k = p
    heap[k] = x
    hpos[x] = k


@kernel(inline=True)
def _sift_down(q, key, k):
    heap, hpos = q.heap, q.hpos
    size = q.meta[0]
    x = heap[k]
    while True:
        c = 2 * k + 1
        if c >= size:
            break
        if c + 1 < size and _less(key, heap[c + 1], heap[c]):
            c += 1
        if not _less(key, heap[c], x):
            break
        heap[k] = heap[c]
        hpos[heap[c]] = k
        k = c
    heap[k] = x
    hpos[x] = k


@kernel(inline=True)
def _link(q, i, b):
    h = q.heads[b]
    q.nxt[i] = h
    q.prv[i] = -1
    if h >= 0:
        q.prv[h] = i
    q.heads[b] = i
    q.where[i] = b


@kernel(inline=True)
def _unlink(q, i, b):
    p = q.prv[i]
    n = q.nxt[i]
    if p >= 0:
        q.nxt[p] = n
    else:
        q.heads[b] = n
    if n >= 0:
        q.prv[n] = p


@kernel(inline=True)
def _insert(q, key, i):
    k = key[i]
    if k == np.inf:
        q.where[i] = NONE
        return
    cur = q.meta[1]
    b = int(np.floor(k * q.inv_delta[0]))
    if b <= cur:
        size = q.meta[0]
        q.heap[size] = i
        q.meta[0] = size + 1
        q.where[i] = HEAP
        _sift_up(q, key, size)
    elif b < cur + q.nb:
        _link(q, i, b % q.nb)
    else:
        _link(q, i, q.nb)  # overflow list: heads[nb]
        q.where[i] = OVERFLOW


@kernel(inline=True)
def _remove(q, key, i):
    w = q.where[i]
    if w == HEAP:
        k = q.hpos[i]
        size = q.meta[0] - 1
        q.meta[0] = size
        if k != size:
            last = q.heap[size]
            q.heap[k] = last
            q.hpos[last] = k
            _sift_up(q, key, k)
            _sift_down(q, key, q.hpos[last])
    elif w == OVERFLOW:
        _unlink(q, i, q.nb)
    elif w >= 0:
        _unlink(q, i, w)
    q.where[i] = NONE


@kernel
def q_update(q, key, i, k):
    """Give particle i the key k (inf: nothing scheduled)."""
    _remove(q, key, i)
    q.meta[2] += (k != np.inf) - (key[i] != np.inf)  # finite keys
    key[i] = k
    _insert(q, key, i)


@kernel
def q_top(q, key):
    """(particle, key) of the earliest event; (-1, inf) if none."""
    while q.meta[0] == 0:
        if q.meta[2] == 0:  # nothing finite scheduled
            return -1, np.inf
        cur = q.meta[1] + 1
        q.meta[1] = cur
        if cur % q.nb == 0:  # a turn of the buckets: bring in the overflow now in reach
            i = q.heads[q.nb]
            q.heads[q.nb] = -1
            while i >= 0:
                n = q.nxt[i]
                _insert(q, key, i)
                i = n
        b = cur % q.nb
        i = q.heads[b]
        q.heads[b] = -1
        while i >= 0:
            n = q.nxt[i]
            size = q.meta[0]
            q.heap[size] = i
            q.meta[0] = size + 1
            q.where[i] = HEAP
            _sift_up(q, key, size)
            i = n
    i = q.heap[0]
    return i, key[i]


def new_queue(keys, delta, nb_buckets, rows=False):
    """A calendar queue over ``keys`` (particle i's key at keys[i]): (queue, key array the
    queue orders). meta holds (heap size, current bucket, number of finite keys). With
    ``rows`` every particle's key, links, place and heap position share one 64-byte row
    (strided views of one array), so an update touches one line per particle."""
    from collections import namedtuple

    from evmd.kernels.layout import rows as aligned_rows

    n = len(keys)
    if rows:
        node = aligned_rows(n, 8, np.int64)
        key = node.view(np.float64)[:, 0]
        key[:] = keys
        nxt, prv, where, hpos = node[:, 1], node[:, 2], node[:, 3], node[:, 4]
        nxt[:] = -1
        prv[:] = -1
        where[:] = NONE
    else:
        key = np.array(keys, dtype=np.float64)
        nxt, prv, where, hpos = (np.full(n, -1), np.full(n, -1), np.full(n, NONE),
                                 np.zeros(n, np.int64))
    finite = np.isfinite(key)
    Q = namedtuple("Q", "heap hpos nxt prv where heads meta inv_delta nb")
    q = Q(heap=np.zeros(n, np.int64), hpos=hpos, nxt=nxt, prv=prv, where=where,
          heads=np.full(nb_buckets + 1, -1),
          meta=np.array([0, int(np.floor(key[finite].min() / delta)) if finite.any() else 0,
                         int(finite.sum())]),
          inv_delta=np.array([1.0 / delta]), nb=int(nb_buckets))
    _fill(q, key)
    return q, key


@kernel
def _fill(q, key):
    for i in range(key.shape[0]):
        _insert(q, key, i)


# ----------------------------------------------------------------------------- the pattern
@kernel
def _run_queue(q, key, n, delay, partner, out):
    acc = 0.0
    for k in range(delay.shape[0]):
        i, t = q_top(q, key)
        if k < out.shape[0]:
            out[k, 0] = i
            out[k, 1] = t
        q_update(q, key, i, t + delay[k, 0])
        if partner[k] >= 0:
            q_update(q, key, (i + partner[k]) % n, t + delay[k, 1])
        acc += t
    return acc


def compare(n, events, per_bucket, repeat=3):
    """ns per event of the tree and of the queue; raises if they pop differently."""
    rng = np.random.default_rng(0)
    keys0 = rng.exponential(1.0, n)
    delay = rng.exponential(1.0, (events, 2))
    partner = np.where(rng.random(events) < 0.7, rng.integers(1, 9, events), -1)
    # events per unit time ~ n (each particle's next event ~1 away): delta for per_bucket
    delta = per_bucket / n
    nb_buckets = int(np.ceil(4.0 / delta))  # a horizon of 4 mean delays (2% overflow)
    res = {}
    check = {}
    for name in ("tree", "queue", "queue, rows"):
        best = np.inf
        for r in range(repeat + 1):  # the first run compiles
            out = np.zeros((min(events, 200_000), 2))
            if name == "tree":
                cal = calendar.from_keys(keys0)
                t0 = time.process_time()
                _run_tree(cal, n, delay, partner, out)
            else:
                q, key = new_queue(keys0, delta, nb_buckets, rows=name == "queue, rows")
                t0 = time.process_time()
                _run_queue(q, key, n, delay, partner, out)
            dt = time.process_time() - t0
            if r:
                best = min(best, dt)
        res[name] = best / events * 1e9
        check[name] = out
    for name in ("queue", "queue, rows"):
        if not np.array_equal(check["tree"], check[name]):
            k = int(np.argmax(np.any(check["tree"] != check[name], axis=1)))
            raise AssertionError(f"N = {n}: {name} and the tree differ at event {k}: "
                                 f"{check[name][k]} against {check['tree'][k]}")
    return res


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[2000, 20000, 200000])
    ap.add_argument("--per-bucket", type=float, nargs="+", default=[2.0],
                    help="mean events per bucket (sets the bucket width)")
    ap.add_argument("--events", type=float, default=2e6)
    args = ap.parse_args()
    print(f"# {time.strftime('%Y-%m-%d %H:%M')}, load average {os.getloadavg()[0]:.2f}; "
          f"ns per event (pop + 1.7 updates), "
          f"best of 3, CPU time; same pops checked on the first 200000 events; CPU {cpu_model()}")
    widths = [7, 10, 8, 8, 11, 12, 16]
    print(fmt_row(["N", "per bucket", "tree", "queue", "queue/tree", "queue, rows",
                   "queue, rows/tree"], widths))
    for n in args.n:
        for pb in args.per_bucket:
            r = compare(n, int(args.events), pb)
            print(fmt_row([n, pb, f"{r['tree']:.0f}", f"{r['queue']:.0f}",
                           f"{r['queue'] / r['tree']:.2f}", f"{r['queue, rows']:.0f}",
                           f"{r['queue, rows'] / r['tree']:.2f}"], widths), flush=True)


if __name__ == "__main__":
    main()
