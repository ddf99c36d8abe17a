"""Event calendar: a complete binary tournament tree over one key per particle.

Each particle owns exactly one scheduled event (the earliest of its collision, cell crossing,
kick and force kick). The tree is one float64 array ``cal`` of 2P (time, winner) pairs (P the
smallest power of two >= N): node k is cal[2k] (time), cal[2k+1] (winner); leaf P+i is particle
i; internal node k holds the earlier of its two children. Winners are stored as
floats (exact below 2^53) so that a node's two children, time and winner, share one 32-byte
block of one cache line: a climb touches one line per level. Next event: O(1) (node 1).
Changing a key is O(log N) in the worst case, but the climb stops at the first node whose
winner is unchanged, so a typical update touches a few levels.
"""

import numpy as np

from .layout import rows
from ._jit import kernel, prefetch_row

# The next-event hint (prefetch level >= 1) reads the top 10 levels only: they stay in cache and
# hold nearly all particles (bench: skipping the lower levels gains 3-5% at N = 200000;
# walking 4 to 10 levels instead of 18 makes no difference).
HINT_LEVELS = 10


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
def prefetch_path(cal, i, levels):
    """Start loading the lowest ``levels`` nodes above leaf i, which an update of i climbs
    through (the upper levels are shared by all climbs and stay in cache)."""
    k = (cal.shape[0] // 4 + i) >> 1
    for _ in range(levels):
        if k < 1:
            break
        prefetch_row(cal, 4 * k)
        k >>= 1


@kernel(inline=True)
def runner_up(cal, i, skip, exclude):
    """The particle of the earliest event outside the subtree of height ``skip`` that holds
    leaf i, i holding the root (-1 if none): the earliest of the siblings on i's path above
    that height (one node per level, read independently), passing over a sibling won by
    ``exclude``. With skip = 0 and exclude = -1 the second earliest event; ``hint_skip`` leaves
    the top levels only, which stay in cache. The engine excludes i's partner, which often
    holds the mirror of i's collision and is predicted anew by it."""
    k = (cal.shape[0] // 4 + i) >> skip
    best = np.inf
    who = -1.0
    while k > 1:
        t = cal[2 * (k ^ 1)]
        w = cal[2 * (k ^ 1) + 1]
        better = (t < best) & (w != exclude)
        best = t if better else best
        who = w if better else who
        k >>= 1
    return int(who)


@kernel
def hint_skip(cal):
    """The skip for runner_up that walks only the top HINT_LEVELS levels of the tree: the
    subtree left out holds 2^skip = 2^-HINT_LEVELS P of the P >= N leaves (the hint's
    measured hit rates: docs/performance.md)."""
    levels = HINT_LEVELS
    p = cal.shape[0] // 4
    depth = 0
    while (1 << depth) < p:
        depth += 1
    return max(depth - levels, 0)


@kernel(inline=True)
def top(cal):
    """(index, time) of the earliest event."""
    return int(cal[3]), cal[2]


def root_time(cal) -> float:
    """Time of the earliest pending event (the root, node 1) [rescaled time of the epoch]."""
    return float(cal[2])
