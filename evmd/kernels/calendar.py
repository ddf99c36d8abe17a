"""Tournament tree, the calendar up to layout 5: kept only as the reference for blocks.py.

(tests/test_calendar_blocks.py checks blocks.py's pops against it; benchmarks/bench_blocks.py
and bench_calendar.py time it as their baseline.) One key per particle. The tree is one
float64 array ``cal`` of 2P (time, winner) pairs (P the smallest power of two >= N): node k
is cal[2k] (time), cal[2k+1] (winner); leaf P+i is particle i; internal node k holds the
earlier of its two children, ties to the left one (the lower index). Winners are stored as
floats (exact below 2^53) so that a node's two children, time and winner, share one 32-byte
block of one cache line: a climb touches one line per level. Next event: O(1) (node 1).
Changing a key is O(log N) in the worst case, but the climb stops at the first node whose
winner is unchanged, so a typical update touches a few levels.
"""

import numpy as np

from .layout import rows
from ._jit import kernel


def tree_size(n):
    """Number of nodes for n particles (``cal`` has twice as many entries)."""
    p = 1
    while p < max(n, 1):
        p *= 2
    return 2 * p


def new(n):
    """An empty calendar for n particles (cache-line aligned; all times +inf)."""
    cal = rows(tree_size(n), 2, np.float64, fill=np.inf)
    cal[:, 1] = 0.0
    return cal.reshape(-1)


@kernel
def build(cal, n):
    """Rebuild all internal nodes from the leaf times (padding leaves get +inf)."""
    p = cal.shape[0] // 4
    for leaf in range(p):
        cal[2 * (p + leaf) + 1] = leaf
        if leaf >= n:
            cal[2 * (p + leaf)] = np.inf
    for k in range(p - 1, 0, -1):
        a = 4 * k
        if cal[a] <= cal[a + 2]:
            cal[2 * k] = cal[a]
            cal[2 * k + 1] = cal[a + 1]
        else:
            cal[2 * k] = cal[a + 2]
            cal[2 * k + 1] = cal[a + 3]


@kernel(inline=True)
def set_leaf(cal, i, key):
    """Set particle i's time without restoring the tree (call build afterwards)."""
    cal[cal.shape[0] // 2 + 2 * i] = key


@kernel
def fill(cal, keys):
    """Set every particle's time from ``keys`` and build the tree."""
    for i in range(len(keys)):
        set_leaf(cal, i, keys[i])
    build(cal, len(keys))


def from_keys(keys):
    """A new calendar holding ``keys`` (one per particle)."""
    cal = new(len(keys))
    fill(cal, np.asarray(keys, dtype=np.float64))
    return cal


@kernel(inline=True)
def update(cal, i, key):
    """Set particle i's time and restore the tournament above it.

    The climbing winner stays in registers: at each level it meets its sibling, read from the
    tree (a load independent of the stores below), not the two children read back after the
    store. Ties go to the left child as in ``build``; the branch is a select (k & 1 is random,
    a branch on it mispredicts)."""
    k = cal.shape[0] // 4 + i
    cal[2 * k] = key
    kk = key
    ww = cal[2 * k + 1]
    while k > 1:
        st = cal[2 * (k ^ 1)]
        sw = cal[2 * (k ^ 1) + 1]
        take = (st < kk) | ((st == kk) & ((k & 1) == 1))  # a right child loses ties
        kk = st if take else kk
        ww = sw if take else ww
        k >>= 1
        if cal[2 * k + 1] == ww and cal[2 * k] == kk:
            break
        cal[2 * k] = kk
        cal[2 * k + 1] = ww


@kernel(inline=True)
def top(cal):
    """(index, time) of the earliest event."""
    return int(cal[3]), cal[2]

