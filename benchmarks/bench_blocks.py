"""The event calendar (kernels/blocks.py: the current time block scanned, unsorted lists for
the later blocks, an overflow list) against the tournament tree it replaced
(kernels/calendar.py), in the pattern of ``bench_calendar.py``.

    python benchmarks/bench_blocks.py                      # N = 2000, 20000, 200000
    python benchmarks/bench_blocks.py --n 20000 --per-block 1 4 16 64 --repeat 5

Pattern: pop the earliest event, give its particle a new key (an exponential delay of mean 1,
the keys' own mean) and, 7 times in 10, also a particle 1-8 labels away (the partner of a
collision); delays drawn beforehand, so only the calendar is timed. The two calendars run
alternately, ``--repeat`` times each after a compiling run; the table gives the median and
the range of CPU time per event, and both must pop the same particles at the same times
(checked bit for bit on the first 200000 events of every run).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from _host import cpu_model
from evmd.kernels import blocks, calendar
from evmd.kernels._jit import kernel


@kernel(inline=True)
def _drive(cal, n, delay, partner, out, top, update):
    """The pattern on one calendar (``top`` / ``update`` of calendar.py or blocks.py)."""
    acc = 0.0
    for k in range(delay.shape[0]):
        i, t = top(cal)
        if k < out.shape[0]:
            out[k, 0] = i
            out[k, 1] = t
        j = (i + partner[k]) % n if partner[k] >= 0 else -1
        update(cal, i, t + delay[k, 0])
        if j >= 0:
            update(cal, j, t + delay[k, 1])
        acc += t
    return acc


@kernel
def _run_tree(cal, n, delay, partner, out):
    return _drive(cal, n, delay, partner, out, calendar.top, calendar.update)


@kernel
def _run_blocks(c, n, delay, partner, out):
    return _drive(c, n, delay, partner, out, blocks.top, blocks.update)


def pattern(n, events, seed=0):
    rng = np.random.default_rng(seed)
    keys0 = rng.exponential(1.0, n)
    delay = rng.exponential(1.0, (events, 2))
    partner = np.where(rng.random(events) < 0.7, rng.integers(1, 9, events), -1)
    return keys0, delay, partner


def run_tree(keys0, delay, partner, out):
    n = len(keys0)
    cal = calendar.from_keys(keys0)
    t0 = time.process_time()
    _run_tree(cal, n, delay, partner, out)
    return time.process_time() - t0, cal.nbytes


def run_blocks(keys0, delay, partner, out, per_block, horizon):
    n = len(keys0)
    c = blocks.new(n)
    blocks.keys(c)[:] = keys0
    blocks.rebuild(c, per_block, horizon)
    t0 = time.process_time()
    _run_blocks(c, n, delay, partner, out)
    return time.process_time() - t0, c.nbytes


def compare(n, events, per_block, horizon, repeat):
    keys0, delay, partner = pattern(n, events)
    ncheck = min(events, 200_000)
    times = {"tree": [], "blocks": []}
    size = {}
    for r in range(repeat + 1):  # the first round compiles
        out_t = np.zeros((ncheck, 2))
        out_b = np.zeros((ncheck, 2))
        order = ("tree", "blocks") if r % 2 == 0 else ("blocks", "tree")
        for name in order:
            if name == "tree":
                dt, size[name] = run_tree(keys0, delay, partner, out_t)
            else:
                dt, size[name] = run_blocks(keys0, delay, partner, out_b, per_block, horizon)
            if r:
                times[name].append(dt / events * 1e9)
        if not np.array_equal(out_t, out_b):
            k = int(np.argmax(np.any(out_t != out_b, axis=1)))
            raise AssertionError(f"N = {n}: blocks and tree differ at event {k}: "
                                 f"{out_b[k]} against {out_t[k]}")
    return times, size


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[2000, 20000, 200000])
    ap.add_argument("--per-block", type=float, nargs="+", default=[blocks.PER_BLOCK])
    ap.add_argument("--horizon", type=float, default=blocks.HORIZON)
    ap.add_argument("--events", type=float, default=2e6)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"# {time.strftime('%Y-%m-%d %H:%M')} UTC; CPU {cpu_model()}; loadavg "
          f"{open('/proc/loadavg').read().strip()}")
    print("# ns per event (pop + 1.7 updates), CPU time, "
          f"median (min-max) of {args.repeat} alternated runs; horizon {args.horizon}; "
          f"same pops checked")
    print("| N | per block | tree ns | blocks ns | tree/blocks | bytes/particle tree, blocks |")
    print("|---|---|---|---|---|---|")
    for n in args.n:
        for pb in args.per_block:
            t, size = compare(n, int(args.events), pb, args.horizon, args.repeat)
            a, b = np.array(t["tree"]), np.array(t["blocks"])
            print(f"| {n} | {pb:g} | {np.median(a):.0f} ({a.min():.0f}-{a.max():.0f}) | "
                  f"{np.median(b):.0f} ({b.min():.0f}-{b.max():.0f}) | "
                  f"{np.median(a / b):.2f} | {size['tree'] / n:.0f}, {size['blocks'] / n:.0f} |",
                  flush=True)
    print(f"# loadavg after: {open('/proc/loadavg').read().strip()}")


if __name__ == "__main__":
    main()
