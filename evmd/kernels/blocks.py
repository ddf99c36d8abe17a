"""Event calendar, prototype (issue 15): a small search tree over the current time block,
unsorted lists for the later blocks and an overflow list (the referee's scheme, written anew).

One event per particle, key ``key[i]`` (+inf: nothing scheduled). Time is cut into blocks
of width w from an origin t0 fixed at the last ``rebuild``: the block of a key k is
floor((k - t0) / w), computed as ``(k - t0) * inv_w``, a function of k alone that never
decreases with k (so the order of blocks never contradicts the order of keys, whatever the
block was when a key was filed). With ``cur`` the current block:

* keys in blocks <= cur sit in an (unbalanced) binary search tree ordered by (key, index)
  lexicographically, so that ties go to the lower index as in the tournament tree
  (calendar.py): the two calendars pop the same particles in the same order;
* keys in blocks cur+1 .. cur+nb-1 sit in doubly linked, unsorted lists, one per block, in a
  ring of nb heads (block b at heads[b % nb]);
* later keys sit in one overflow list (heads[nb]), filed again each time the ring turns
  (cur % nb == 0).

``top`` returns the tree's leftmost node; when the tree is empty it moves on to the next
block (its list goes into the tree). An update is a removal and an insertion, O(1) for the
lists and O(depth) in the tree, which holds about one block's events.

Arrays (all flat numpy, no jitclass): ``node`` (N+1, 4) int32 rows [LEFT, RIGHT, PARENT,
WHERE] (a list uses LEFT/RIGHT as previous/next; row N is the tree's sentinel, whose RIGHT
is the root), ``key`` (N+1,) float64, ``heads`` (capacity+1,) int32, ``meta`` int64
[CUR, NB, NFIN] and ``fmeta`` float64 [T0, INV_W]. WHERE is TREE, NONE, a ring slot
0..nb-1 or nb (the overflow).

Block width (``rebuild``): the event rate is estimated from the keys themselves, n_finite
over the mean of (key - earliest key) (for one event per particle with memoryless delays the
mean residual time is the mean delay), and w = per_block / rate, so a block holds about
``per_block`` events; the ring covers ``horizon`` mean delays (nb = horizon n / per_block,
at most the heads' capacity).
"""

import math

import numpy as np

from ._jit import kernel

LEFT, RIGHT, PARENT, WHERE = 0, 1, 2, 3
TREE, NONE = -1, -2
CUR, NB, NFIN = 0, 1, 2
T0, INV_W = 0, 1
PER_BLOCK = 8.0   # mean events per block (bench_blocks.py: 4-16 within 10%)
HORIZON = 4.0     # ring span, in mean delays


def new(n, capacity=None):
    """Empty calendar arrays (node, key, heads, meta, fmeta) for n particles; ``capacity``
    ring slots at most (default n // 2 + 1, 2 bytes per particle)."""
    if capacity is None:
        capacity = n // 2 + 1
    node = np.full((n + 1, 4), -1, np.int32)
    node[:, WHERE] = NONE
    key = np.full(n + 1, np.inf)
    key[n] = -np.inf
    heads = np.full(capacity + 1, -1, np.int32)
    meta = np.zeros(3, np.int64)
    meta[NB] = 1
    fmeta = np.array([0.0, 1.0])
    return node, key, heads, meta, fmeta


def nbytes(arrays):
    return sum(a.nbytes for a in arrays)


@kernel(inline=True)
def _less(key, a, b):
    ka = key[a]
    kb = key[b]
    return (ka < kb) | ((ka == kb) & (a < b))


@kernel(inline=True)
def _tree_insert(node, key, i):
    s = node.shape[0] - 1
    loc = s
    node[i, LEFT] = -1
    node[i, RIGHT] = -1
    node[i, WHERE] = TREE
    side = RIGHT  # the sentinel's only child is its right one
    nxt = node[s, RIGHT]
    while nxt >= 0:
        loc = nxt
        side = LEFT if _less(key, i, loc) else RIGHT
        nxt = node[loc, side]
    node[loc, side] = i
    node[i, PARENT] = loc


@kernel(inline=True)
def _tree_remove(node, i):
    parent = node[i, PARENT]
    left = node[i, LEFT]
    right = node[i, RIGHT]
    if left < 0:
        m = right
        if m >= 0:
            node[m, PARENT] = parent
    elif right < 0:
        m = left
        node[m, PARENT] = parent
    else:  # two children: the successor (leftmost of the right subtree) takes i's place
        m = right
        while node[m, LEFT] >= 0:
            m = node[m, LEFT]
        pm = node[m, PARENT]
        if pm != i:
            r = node[m, RIGHT]
            node[pm, LEFT] = r
            if r >= 0:
                node[r, PARENT] = pm
            node[m, RIGHT] = right
            node[right, PARENT] = m
        node[m, LEFT] = left
        node[left, PARENT] = m
        node[m, PARENT] = parent
    if node[parent, LEFT] == i:
        node[parent, LEFT] = m
    else:
        node[parent, RIGHT] = m


@kernel(inline=True)
def _link(node, heads, i, slot):
    h = heads[slot]
    node[i, LEFT] = -1
    node[i, RIGHT] = h
    node[i, WHERE] = slot
    if h >= 0:
        node[h, LEFT] = i
    heads[slot] = i


@kernel(inline=True)
def _unlink(node, heads, i, slot):
    p = node[i, LEFT]
    q = node[i, RIGHT]
    if p >= 0:
        node[p, RIGHT] = q
    else:
        heads[slot] = q
    if q >= 0:
        node[q, LEFT] = p


@kernel(inline=True)
def _file(node, key, heads, meta, fmeta, i):
    """Put i (finite key, in no structure) where its block says."""
    k = key[i]
    x = (k - fmeta[T0]) * fmeta[INV_W]
    cur = meta[CUR]
    nb = meta[NB]
    if not (x >= cur + 1):  # block <= cur (or NaN): the tree
        _tree_insert(node, key, i)
    elif x < cur + nb:
        _link(node, heads, i, int(x) % nb)
    else:
        _link(node, heads, i, nb)


@kernel(inline=True)
def remove(node, key, heads, meta, i):
    """Take i out of the calendar (its key stays in ``key``)."""
    w = node[i, WHERE]
    if w == NONE:
        return
    meta[NFIN] -= 1
    if w == TREE:
        _tree_remove(node, i)
    else:
        _unlink(node, heads, i, w)
    node[i, WHERE] = NONE


@kernel(inline=True)
def update(node, key, heads, meta, fmeta, i, k):
    """Give particle i the key k (+inf: nothing scheduled)."""
    remove(node, key, heads, meta, i)
    key[i] = k
    if k != np.inf:
        meta[NFIN] += 1
        _file(node, key, heads, meta, fmeta, i)


@kernel
def _next_block(node, key, heads, meta, fmeta):
    """Move on to the next block: file the overflow again when the ring turns, then put the
    block's list into the tree."""
    cur = meta[CUR] + 1
    meta[CUR] = cur
    nb = meta[NB]
    if cur % nb == 0:
        i = heads[nb]
        heads[nb] = -1
        while i >= 0:
            nxt = node[i, RIGHT]
            _file(node, key, heads, meta, fmeta, i)
            i = nxt
    slot = cur % nb
    i = heads[slot]
    heads[slot] = -1
    while i >= 0:
        nxt = node[i, RIGHT]
        _tree_insert(node, key, i)
        i = nxt


@kernel(inline=True)
def top(node, key, heads, meta, fmeta):
    """(index, key) of the earliest event; (-1, inf) if nothing is scheduled."""
    s = node.shape[0] - 1
    r = node[s, RIGHT]
    while r < 0:
        if meta[NFIN] == 0:
            return -1, np.inf
        _next_block(node, key, heads, meta, fmeta)
        r = node[s, RIGHT]
    nxt = node[r, LEFT]
    while nxt >= 0:
        r = nxt
        nxt = node[r, LEFT]
    return r, key[r]


@kernel(inline=True)
def _successor(node, x):
    """The tree node after x, or -1."""
    r = node[x, RIGHT]
    if r >= 0:
        nxt = node[r, LEFT]
        while nxt >= 0:
            r = nxt
            nxt = node[r, LEFT]
        return r
    s = node.shape[0] - 1
    p = node[x, PARENT]
    while p != s and node[p, RIGHT] == x:
        x = p
        p = node[x, PARENT]
    return -1 if p == s else p


@kernel(inline=True)
def runner_up(node, key, heads, meta, i, exclude, lists):
    """The particle of the earliest event other than i (the earliest, just returned by
    ``top``) and ``exclude``; -1 if none. In the tree first; if the tree has no other node
    and ``lists`` > 0, the earliest of the next non-empty block among the next ``lists``
    (with lists >= nb also the overflow, which may hold keys of the ring's later blocks:
    then exact)."""
    x = _successor(node, i)
    if x == exclude and x >= 0:
        x = _successor(node, x)
    if x >= 0 or lists <= 0:
        return x
    nb = meta[NB]
    cur = meta[CUR]
    best = -1
    for d in range(1, min(lists, nb - 1) + 1):
        j = heads[(cur + d) % nb]
        while j >= 0:
            if j != exclude and (best < 0 or _less(key, j, best)):
                best = j
            j = node[j, RIGHT]
        if best >= 0:
            break
    if lists >= nb:  # the overflow may hold keys of the ring's later blocks
        j = heads[nb]
        while j >= 0:
            if j != exclude and (best < 0 or _less(key, j, best)):
                best = j
            j = node[j, RIGHT]
    return best


@kernel
def rebuild(node, key, heads, meta, fmeta, n, per_block, horizon):
    """File every particle anew from key[0:n] (after all keys changed, e.g. an epoch rebase):
    origin at the earliest key, block width and ring length from the keys (module doc)."""
    tmin = np.inf
    nfin = 0
    for i in range(n):
        k = key[i]
        if k != np.inf:
            nfin += 1
            if k < tmin:
                tmin = k
    acc = 0.0
    for i in range(n):
        k = key[i]
        if k != np.inf:
            acc += k - tmin
    cap = heads.shape[0] - 1
    if nfin > 1 and acc > 0.0 and math.isfinite(acc):
        mean = acc / nfin
        width = per_block * mean / nfin
        nb = int(min(max(math.ceil(horizon * nfin / per_block), 1), cap))
    else:
        width = 1.0
        nb = 1
    if not math.isfinite(tmin):
        tmin = 0.0
    fmeta[T0] = tmin
    fmeta[INV_W] = 1.0 / width
    meta[CUR] = 0
    meta[NB] = nb
    meta[NFIN] = nfin
    for b in range(heads.shape[0]):
        heads[b] = -1
    s = node.shape[0] - 1
    node[s, LEFT] = -1
    node[s, RIGHT] = -1
    node[s, PARENT] = -1
    node[s, WHERE] = NONE
    for i in range(n):
        if key[i] != np.inf:
            _file(node, key, heads, meta, fmeta, i)
        else:
            node[i, WHERE] = NONE
