"""Event calendar: a complete binary tournament tree over one key per particle.

Each particle owns exactly one scheduled event (the earliest of its collision, cell crossing,
kick and force kick). ``tkey`` and ``tree`` have 2P entries (P the smallest power of two >= N):
leaf P+i holds particle i's event time and index; internal node k holds the earlier of its
two children (winner key in tkey[k], winner index in tree[k]). Next event: O(1) (node 1).
Changing a key is O(log N) in the worst case, but the climb stops at the first node whose
winner is unchanged, so a typical update touches a few levels. Keys sit in the nodes, so the
climb reads contiguous pairs without indirection.
"""

import numpy as np
from ._jit import kernel


def tree_size(n):
    """Length of the tree arrays for n particles."""
    p = 1
    while p < max(n, 1):
        p *= 2
    return 2 * p


@kernel
def build(tkey, tree, n):
    """Rebuild all internal nodes from the leaf keys (padding leaves get +inf)."""
    p = tree.shape[0] // 2
    for leaf in range(p):
        tree[p + leaf] = leaf
        if leaf >= n:
            tkey[p + leaf] = np.inf
    for k in range(p - 1, 0, -1):
        a = 2 * k
        b = a + 1
        if tkey[a] <= tkey[b]:
            tkey[k] = tkey[a]
            tree[k] = tree[a]
        else:
            tkey[k] = tkey[b]
            tree[k] = tree[b]


@kernel(inline=True)
def update(tkey, tree, i, key):
    """Set particle i's key and restore the tournament above it."""
    p = tree.shape[0] // 2
    k = p + i
    tkey[k] = key
    k >>= 1
    while k >= 1:
        a = 2 * k
        b = a + 1
        if tkey[a] <= tkey[b]:
            kk = tkey[a]
            ww = tree[a]
        else:
            kk = tkey[b]
            ww = tree[b]
        if tree[k] == ww and tkey[k] == kk:
            break
        tkey[k] = kk
        tree[k] = ww
        k >>= 1


@kernel(inline=True)
def key_of(tkey, tree, i):
    """Scheduled time of particle i."""
    return tkey[tree.shape[0] // 2 + i]


@kernel(inline=True)
def top(tkey, tree):
    """(index, time) of the earliest event."""
    return tree[1], tkey[1]
