"""Event calendar (issue 15): the current time block scanned for its earliest key, unsorted
lists for the later blocks and an overflow list (the referee's scheme, written anew, with the
referee's search tree of the current block replaced by a scan of its few keys, which was
faster in the engine: docs/performance.md).

One event per particle, key ``key[i]`` (+inf: nothing scheduled). Time is cut into blocks
of width w from an origin t0 fixed at the last ``rebuild``: the block of a key k is
floor((k - t0) / w), computed as ``(k - t0) * inv_w``, a function of k alone that never
decreases with k (so the order of blocks never contradicts the order of keys, whatever the
block was when a key was filed). With ``cur`` the current block:

* keys in blocks <= cur sit in the current block's unsorted list (WHERE = CURRENT), which
  ``top`` scans for the least (key, index) lexicographically: the earliest event, ties to
  the lower index (the order of a tournament tree whose left child wins ties, calendar.py);
* keys in blocks cur+1 .. cur+nb-1 sit in doubly linked, unsorted lists, one per block, in a
  ring of nb heads (block b at heads[b % nb]);
* later keys sit in one overflow list (heads[nb]), filed again each time the ring turns
  (cur % nb == 0).

Every key in the current list precedes every key elsewhere, so the pop order depends on the
keys alone, not on when or where they were filed (a restored or a rebuilt calendar pops
alike). ``top`` scans the current list; when it is empty it moves on to the next block
(whose list becomes the current one). An update is a removal and an insertion, O(1); a pop
costs a scan of the current block (about PER_BLOCK keys).

The calendar is one flat float64 array ``cal`` (World.cal; one array to pass to a kernel: a
tuple of arrays passed to a kernel that is not inlined goes on the stack member by member,
measured as a loss): a header [N, T0, INV_W, CUR, NB, NFIN, CAP, LO, NOVF] (counters as
exact floats; NOVF the keys in the overflow), the keys at cal[KEYS + i], and from cal[LO] on
an int32 view ``lk`` (``_links``) with a 16-byte row [LEFT, RIGHT, (padding), WHERE] per
particle at lk[4 i] (LEFT/RIGHT: previous and next in the particle's list), then the CAP + 1
heads of the ring and the overflow (lk[4 N + b]) and the current block's head
(lk[4 N + CAP + 1]). WHERE is CURRENT, NONE (no finite key), a ring slot 0..nb-1 or nb (the
overflow). 26 bytes per particle.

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

LEFT, RIGHT, WHERE = 0, 1, 3  # fields of a particle's link row (2: padding to 16 bytes)
CURRENT, NONE = -1, -2  # WHERE besides a ring slot
N_, T0, INV_W, CUR, NB, NFIN, CAP, LO, NOVF = 0, 1, 2, 3, 4, 5, 6, 7, 8  # header of cal
KEYS = 10
DEFER = -float(1 << 62)  # CUR before the first rebuild: every key goes to the overflow
PER_BLOCK = 4.0   # mean events per block (bench_blocks.py: 4-8 within 5%; engine A/B: 4 >= 8)
HORIZON = 4.0     # ring span, in mean delays


def size(n, capacity=None):
    """(length of cal, capacity, LO) for n particles."""
    if capacity is None:
        capacity = n // 2 + 1
    lo = KEYS + n
    lo += lo & 1  # 16-byte link rows: none straddles a cache line
    return lo + (4 * n + capacity + 2 + 1) // 2, capacity, lo  # links, heads, current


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
def _heads(cal):
    """Index in lk of the ring's head 0 (the overflow's is at + NB)."""
    return 4 * int(cal[N_])


@kernel(inline=True)
def _current(cal):
    """Index in lk of the current block's head."""
    return 4 * int(cal[N_]) + int(cal[CAP]) + 1


@kernel(inline=True)
def _less(cal, a, b):
    ka = cal[KEYS + a]
    kb = cal[KEYS + b]
    return (ka < kb) | ((ka == kb) & (a < b))


@kernel(inline=True)
def _link(lk, h, i, where):
    """Put i at the front of the list whose head is lk[h]."""
    first = lk[h]
    lk[4 * i + LEFT] = -1
    lk[4 * i + RIGHT] = first
    lk[4 * i + WHERE] = where
    if first >= 0:
        lk[4 * first + LEFT] = i
    lk[h] = i


@kernel(inline=True)
def _unlink(lk, h, i):
    """Take i out of the list whose head is lk[h]."""
    p = lk[4 * i + LEFT]
    q = lk[4 * i + RIGHT]
    if p >= 0:
        lk[4 * p + RIGHT] = q
    else:
        lk[h] = q
    if q >= 0:
        lk[4 * q + LEFT] = p


@kernel(inline=True)
def _file(lk, cal, i):
    """Put i (finite key, in no list) where its block says."""
    x = (cal[KEYS + i] - cal[T0]) * cal[INV_W]
    cur = cal[CUR]
    nbf = cal[NB]
    if not (x >= cur + 1.0):  # block <= cur (or NaN): the current block
        _link(lk, _current(cal), i, CURRENT)
    else:
        nb = int(nbf)
        if x < cur + nbf:
            slot = int(x) % nb
            _link(lk, _heads(cal) + slot, i, slot)
        else:
            _link(lk, _heads(cal) + nb, i, nb)
            cal[NOVF] += 1.0


@kernel(inline=True)
def _remove(lk, cal, i):
    w = lk[4 * i + WHERE]
    if w == NONE:
        return
    cal[NFIN] -= 1.0
    if w == CURRENT:
        _unlink(lk, _current(cal), i)
    else:
        _unlink(lk, _heads(cal) + w, i)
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
    """Move on to the next block: file the overflow again when the ring turns, then make
    the block's list the current one."""
    lk = _links(cal)
    cur = cal[CUR] + 1.0
    cal[CUR] = cur
    nb = int(cal[NB])
    hb = _heads(cal)
    hc = _current(cal)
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
        _link(lk, hc, i, CURRENT)
        i = nxt


@kernel
def _skip_to_overflow(cal):
    """With the current block and the ring empty, set CUR to just before the turn of the
    ring that brings the earliest overflow key in (so that top does not walk empty blocks one
    by one); if that block is beyond exact float counting, rebuild."""
    lk = _links(cal)
    nb = int(cal[NB])
    xmin = np.inf
    i = lk[_heads(cal) + nb]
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
    hc = _current(cal)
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
def runner_up(cal, i, exclude):
    """The particle of the earliest event in the current block other than i (the earliest,
    just returned by ``top``) and ``exclude``; -1 if the block holds no other. Since the
    current block's keys precede all others, a particle returned is the second earliest
    event, passing over ``exclude`` (the engine's next-event hint: the partner of i, which
    i's event predicts anew)."""
    lk = _links(cal)
    x = -1
    j = lk[_current(cal)]
    while j >= 0:
        if j != i and j != exclude and (x < 0 or _less(cal, j, x)):
            x = j
        j = lk[4 * j + RIGHT]
    return x


@kernel
def rebuild(cal, per_block, horizon):
    """File every particle anew from its key (its place in the lists ignored: after all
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
    hb = _heads(cal)
    for b in range(int(cal[CAP]) + 2):  # the ring, the overflow and the current block
        lk[hb + b] = -1
    for i in range(n):
        if cal[KEYS + i] != np.inf:
            _file(lk, cal, i)
        else:
            lk[4 * i + WHERE] = NONE


@kernel
def clear(cal):
    """Nothing scheduled; until the next ``rebuild`` every key goes to the overflow list
    (block width and origin are not known yet; the start files its predictions so, then
    rebuilds)."""
    lk = _links(cal)
    n = int(cal[N_])
    for i in range(n):
        for f in range(4):
            lk[4 * i + f] = -1
        lk[4 * i + WHERE] = NONE
        cal[KEYS + i] = np.inf
    hb = _heads(cal)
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
    """(index, key) of the earliest event (``top`` as a kernel of its own, for Python). Like
    ``top`` it may move the calendar on to the earliest key's block, as the next pop would:
    the lists change, the order does not."""
    return top(cal)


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
