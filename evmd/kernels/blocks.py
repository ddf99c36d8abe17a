"""Event calendar (issue 15): the current time block scanned for its earliest key, unsorted
lists for the later blocks and an overflow list (the referee's scheme, written anew, with the
referee's search tree of the current block replaced by a scan of its few keys).

One event per particle, key ``key[i]`` (+inf: nothing scheduled). Time is cut into blocks
of width w from an origin t0 fixed at the last ``rebuild``: the block of a key k is
floor((k - t0) / w), computed as ``(k - t0) * inv_w``, a function of k alone that never
decreases with k (so the order of blocks never contradicts the order of keys, whatever the
block was when a key was filed). With ``cur`` the current block:

* keys in blocks <= cur sit in the current block's unsorted list (WHERE = TREE), which
  ``top`` scans for the least (key, index) lexicographically, so that ties go to the lower
  index as in the tournament tree (calendar.py): the two calendars pop the same particles in
  the same order. (A binary search tree of the current block, as the referee has, was
  measured first: 4-5% slower in the engine than this scan of ~PER_BLOCK keys, its inserts
  a chain of unpredictable branches; its code is in commit 9ae121d.)
* keys in blocks cur+1 .. cur+nb-1 sit in doubly linked, unsorted lists, one per block, in a
  ring of nb heads (block b at heads[b % nb]);
* later keys sit in one overflow list (heads[nb]), filed again each time the ring turns
  (cur % nb == 0).

``top`` scans the current list; when it is empty it moves on to the next block (whose list
becomes the current one). An update is a removal and an insertion, O(1); a pop costs a scan
of the current block (about PER_BLOCK keys).

The calendar is one flat float64 array ``cal`` (World.cal; no jitclass, and one array to
pass to a kernel, as the tournament tree was: a tuple of arrays passed to a kernel that is
not inlined goes on the stack member by member, measured as a loss): a header
[N, T0, INV_W, CUR, NB, NFIN, CAP, LO, NOVF] (counters as exact floats; NOVF the keys in
the overflow), the keys at cal[KEYS + i] (row N unused, -inf), and from cal[LO] on an int32
view ``lk`` (``_links``) with a 16-byte row [LEFT, RIGHT, PARENT (unused), WHERE] per
particle at lk[4 i] (LEFT/RIGHT: previous and next in the particle's list), then the CAP + 1
heads of the ring and the overflow (lk[4 (N + 1) + b]) and the current block's head. WHERE
is TREE (the current block), NONE, a ring slot 0..nb-1 or nb (the overflow). 26 bytes per
particle (the tournament tree: 33-64).

Block width (``rebuild``): the pop rate right after the rebuild is the density of keys
just above the earliest one, estimated from the lower quartile q of (key - earliest key)
(found by bisection, no allocation): rate = (n_finite / 4) / q, and w = per_block / rate,
so a block holds about ``per_block`` events. (The mean of the keys would do for memoryless
delays but is dominated by the few disks with far crossings: in the engine at N = 2000,
eta 0.8 the mean residual is 4x the median.) The ring covers ``horizon`` n / rate
(nb = horizon n / per_block, at most CAP = N/2 + 1 heads); later keys wait in the overflow.
"""

import math

import numpy as np

from ._jit import kernel, prefetch_row

LEFT, RIGHT, PARENT, WHERE = 0, 1, 2, 3
TREE, NONE = -1, -2
N_, T0, INV_W, CUR, NB, NFIN, CAP, LO, NOVF = 0, 1, 2, 3, 4, 5, 6, 7, 8  # header of cal
KEYS = 10
DEFER = -float(1 << 62)  # CUR before the first rebuild: every key goes to the overflow, O(1)
PER_BLOCK = 4.0   # mean events per block (bench_blocks.py: 4-8 within 5%; engine A/B: 4 >= 8)
HORIZON = 4.0     # ring span, in mean delays


def size(n, capacity=None):
    """(length of cal, capacity, LO) for n particles."""
    if capacity is None:
        capacity = n // 2 + 1
    lo = KEYS + n + 1
    lo += lo & 1  # 16-byte link rows: none straddles a cache line
    return lo + (4 * (n + 1) + capacity + 2 + 1) // 2, capacity, lo  # links, heads, current


def new(n, capacity=None):
    """An empty calendar for n particles, with ``capacity`` ring slots at most (default
    n // 2 + 1: 2 bytes per particle), cache-line aligned."""
    from .layout import rows

    length, capacity, lo = size(n, capacity)
    cal = rows(length, 1, np.float64).reshape(-1)
    cal[:KEYS] = 0.0
    cal[N_] = n
    cal[CAP] = capacity
    cal[LO] = lo
    clear(cal)
    return cal


@kernel(inline=True)
def _links(cal):
    return cal[int(cal[LO]):].view(np.int32)


@kernel(inline=True)
def _less(cal, a, b):
    ka = cal[KEYS + a]
    kb = cal[KEYS + b]
    return (ka < kb) | ((ka == kb) & (a < b))


@kernel(inline=True)
def _cur_insert(lk, cal, i):
    """Put i into the current block's list (unsorted; ``top`` scans it)."""
    hb = 4 * (int(cal[N_]) + 1) + int(cal[CAP]) + 1  # the current block's head
    h = lk[hb]
    lk[4 * i + LEFT] = -1
    lk[4 * i + RIGHT] = h
    lk[4 * i + WHERE] = TREE
    if h >= 0:
        lk[4 * h + LEFT] = i
    lk[hb] = i


@kernel(inline=True)
def _link(lk, hb, i, slot):
    h = lk[hb + slot]
    lk[4 * i + LEFT] = -1
    lk[4 * i + RIGHT] = h
    lk[4 * i + WHERE] = slot
    if h >= 0:
        lk[4 * h + LEFT] = i
    lk[hb + slot] = i


@kernel(inline=True)
def _unlink(lk, hb, i, slot):
    p = lk[4 * i + LEFT]
    q = lk[4 * i + RIGHT]
    if p >= 0:
        lk[4 * p + RIGHT] = q
    else:
        lk[hb + slot] = q
    if q >= 0:
        lk[4 * q + LEFT] = p


@kernel(inline=True)
def _file(lk, cal, i):
    """Put i (finite key, in no structure) where its block says."""
    x = (cal[KEYS + i] - cal[T0]) * cal[INV_W]
    cur = cal[CUR]
    nbf = cal[NB]
    if not (x >= cur + 1.0):  # block <= cur (or NaN): the tree
        _cur_insert(lk, cal, i)
    else:
        nb = int(nbf)
        hb = 4 * (int(cal[N_]) + 1)
        if x < cur + nbf:
            _link(lk, hb, i, int(x) % nb)
        else:
            _link(lk, hb, i, nb)
            cal[NOVF] += 1.0


@kernel(inline=True)
def _remove(lk, cal, i):
    w = lk[4 * i + WHERE]
    if w == NONE:
        return
    cal[NFIN] -= 1.0
    if w == TREE:
        _unlink(lk, 4 * (int(cal[N_]) + 1) + int(cal[CAP]) + 1, i, 0)
    else:
        _unlink(lk, 4 * (int(cal[N_]) + 1), i, w)
        if w == int(cal[NB]):
            cal[NOVF] -= 1.0
    lk[4 * i + WHERE] = NONE


@kernel(inline=True)
def update(cal, i, k):
    """Give particle i the key k (+inf: nothing scheduled)."""
    lk = _links(cal)
    _remove(lk, cal, i)
    cal[KEYS + i] = k
    if k != np.inf:
        cal[NFIN] += 1.0
        _file(lk, cal, i)


@kernel
def _next_block(cal):
    """Move on to the next block: file the overflow again when the ring turns, then put the
    block's list into the tree."""
    lk = _links(cal)
    cur = cal[CUR] + 1.0
    cal[CUR] = cur
    nb = int(cal[NB])
    hb = 4 * (int(cal[N_]) + 1)
    c = int(cur)
    if c % nb == 0:
        i = lk[hb + nb]
        lk[hb + nb] = -1
        cal[NOVF] = 0.0
        while i >= 0:
            nxt = lk[4 * i + RIGHT]
            _file(lk, cal, i)
            i = nxt
    slot = c % nb
    i = lk[hb + slot]
    lk[hb + slot] = -1
    while i >= 0:
        nxt = lk[4 * i + RIGHT]
        _cur_insert(lk, cal, i)
        i = nxt


@kernel
def _skip_to_overflow(cal):
    """With the tree and the ring empty, set CUR to just before the turn of the ring that
    brings the earliest overflow key in (so that top does not walk empty blocks one by one);
    if that block is beyond exact float counting, rebuild."""
    lk = _links(cal)
    nb = int(cal[NB])
    hb = 4 * (int(cal[N_]) + 1)
    xmin = np.inf
    i = lk[hb + nb]
    while i >= 0:
        xmin = min(xmin, (cal[KEYS + i] - cal[T0]) * cal[INV_W])
        i = lk[4 * i + RIGHT]
    if not (xmin < 2.0 ** 52):
        rebuild(cal, PER_BLOCK, HORIZON)
        cal[CUR] = -1.0  # _next_block moves to block 0, the earliest key's
        return
    c = math.floor(xmin / nb) * nb - 1.0
    if c > cal[CUR]:
        cal[CUR] = c


@kernel(inline=True)
def top(cal):
    """(index, key) of the earliest event; (-1, inf) if nothing is scheduled."""
    lk = _links(cal)
    hc = 4 * (int(cal[N_]) + 1) + int(cal[CAP]) + 1
    r = lk[hc]
    while r < 0:
        if cal[NFIN] == 0.0:
            return -1, np.inf
        if cal[NFIN] == cal[NOVF]:
            _skip_to_overflow(cal)
        _next_block(cal)
        r = lk[hc]
    best = r
    j = lk[4 * r + RIGHT]
    while j >= 0:
        best = j if _less(cal, j, best) else best
        j = lk[4 * j + RIGHT]
    return best, cal[KEYS + best]


@kernel(inline=True)
def _list_min(lk, cal, j, exclude, best):
    while j >= 0:
        if j != exclude and (best < 0 or _less(cal, j, best)):
            best = j
        j = lk[4 * j + RIGHT]
    return best


@kernel(inline=True)
def runner_up(cal, i, exclude, lists):
    """The particle of the earliest event other than i (the earliest, just returned by
    ``top``) and ``exclude``; -1 if none. In the current block first; if it has no other key
    and ``lists`` > 0, the earliest of the next non-empty block among the next ``lists``
    (with lists >= nb also the overflow, which may hold keys of the ring's later blocks:
    then exact)."""
    if i < 0:
        return -1
    lk = _links(cal)
    s = int(cal[N_])
    x = -1
    j = lk[4 * (s + 1) + int(cal[CAP]) + 1]
    while j >= 0:
        if j != i and j != exclude and (x < 0 or _less(cal, j, x)):
            x = j
        j = lk[4 * j + RIGHT]
    if x >= 0 or lists <= 0:
        return x
    nb = int(cal[NB])
    cur = int(cal[CUR])
    hb = 4 * (s + 1)
    best = -1
    for d in range(1, min(lists, nb - 1) + 1):
        best = _list_min(lk, cal, lk[hb + (cur + d) % nb], exclude, best)
        if best >= 0:
            break
    if lists >= nb:  # the overflow may hold keys of the ring's later blocks
        best = _list_min(lk, cal, lk[hb + nb], exclude, best)
    return best


@kernel
def rebuild(cal, per_block, horizon):
    """File every particle anew from its key (its place in the structure ignored: after all
    keys changed, e.g. an epoch rebase): origin at the earliest key, block width and ring
    length from the keys (module doc)."""
    lk = _links(cal)
    n = int(cal[N_])
    tmin = np.inf
    tmax = -np.inf
    nfin = 0
    for i in range(n):
        k = cal[KEYS + i]
        if k != np.inf:
            nfin += 1
            tmin = min(tmin, k)
            tmax = max(tmax, k)
    width = 1.0
    nb = 1
    if nfin > 1 and tmax > tmin and math.isfinite(tmax - tmin):
        # lower quartile q of the positive key - tmin (ties with the earliest would give 0)
        npos = 0
        for i in range(n):
            npos += (cal[KEYS + i] > tmin) & (cal[KEYS + i] != np.inf)
        lo = 0.0
        hi = tmax - tmin
        want = max(npos // 4, 1)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if not (lo < mid < hi):
                break
            cnt = 0
            for i in range(n):
                r = cal[KEYS + i] - tmin
                cnt += (r > 0.0) & (r <= mid)
            if cnt >= want:
                hi = mid
            else:
                lo = mid
        if hi > 0.0:
            width = per_block * hi / want
            nb = int(min(max(math.ceil(horizon * nfin / per_block), 1), cal[CAP]))
    if not math.isfinite(tmin):
        tmin = 0.0
    cal[T0] = tmin
    cal[INV_W] = 1.0 / width
    cal[CUR] = 0.0
    cal[NB] = nb
    cal[NFIN] = nfin
    cal[NOVF] = 0.0
    hb = 4 * (n + 1)
    for b in range(int(cal[CAP]) + 2):
        lk[hb + b] = -1
    for f in range(4):
        lk[4 * n + f] = -1
    lk[4 * n + WHERE] = NONE
    for i in range(n):
        if cal[KEYS + i] != np.inf:
            _file(lk, cal, i)
        else:
            lk[4 * i + WHERE] = NONE


@kernel
def clear(cal):
    """Nothing scheduled; until the next ``rebuild`` every key goes to the overflow list
    (O(1) per update, so that the start's predictions, one per particle, do not build a
    search tree of all keys; the start ends with a rebuild)."""
    lk = _links(cal)
    n = int(cal[N_])
    for i in range(n + 1):
        for f in range(4):
            lk[4 * i + f] = -1
        lk[4 * i + WHERE] = NONE
        cal[KEYS + i] = np.inf
    cal[KEYS + n] = -np.inf
    hb = 4 * (n + 1)
    for b in range(int(cal[CAP]) + 2):
        lk[hb + b] = -1
    cal[T0] = 0.0
    cal[INV_W] = 1.0
    cal[CUR] = DEFER
    cal[NB] = 1.0
    cal[NFIN] = 0.0
    cal[NOVF] = 0.0


@kernel(inline=True)
def set_key_only(cal, i, k):
    """Set particle i's key without filing it (call rebuild afterwards)."""
    cal[KEYS + i] = k


@kernel
def peek(cal):
    """(index, key) of the earliest event (``top`` as a kernel of its own, for Python)."""
    return top(cal)


@kernel
def runner_up_exact(cal, i, exclude):
    """runner_up over every list (tests)."""
    return runner_up(cal, i, exclude, 1 << 40)


@kernel(inline=True)
def prefetch(cal, i):
    """Start loading particle i's row of links, which the next update of i reads first,
    and the rows of its list neighbours, which its removal rewrites."""
    lo = int(cal[LO])
    prefetch_row(cal, lo + 2 * i)
    lk = cal[lo:].view(np.int32)
    p = lk[4 * i + LEFT]
    q = lk[4 * i + RIGHT]
    if p >= 0:
        prefetch_row(cal, lo + 2 * p)
    if q >= 0:
        prefetch_row(cal, lo + 2 * q)


def keys(cal):
    """View of the n keys (Python)."""
    n = int(cal[N_])
    return cal[KEYS:KEYS + n]


def root_time(cal) -> float:
    """Time of the earliest pending event [event time of the epoch]."""
    return float(peek(cal)[1])
