"""Linked cell lists and cell-boundary crossings.

Cells are at least as wide as the largest fluid-fluid contact distance, so a fluid disk only
meets disks in its own and the 8 surrounding cells. Large particles (the intruder) are kept out
of the lists: fluid disks test them directly, and a large particle scans a wider window of
cells (``winx``, ``winz`` cells either side). Crossing times come from dynamics.py.
"""

import numpy as np

from . import blocks
from .dynamics import boundary_crossing_ds
from .layout import CELL, IMAGE_X, IMAGE_Z, LARGE, NXT, PARTNER, PRV, RADIUS, UX, UZ, X, Z
from ._jit import kernel, prefetch_row

INF = np.inf


@kernel(inline=True)
def insert(pi, head, link, nxt, i, c):
    """Put disk i at the head of cell c's list; its forward link is link[i, nxt] (the cells'
    link[:, NXT], or the neighbour lists' centre grid pi[:, NB_NXT], nlist.py)."""
    h = head[c]
    link[i, nxt] = h
    pi[i, PRV] = -1
    if h >= 0:
        pi[h, PRV] = i
    head[c] = i
    pi[i, CELL] = c


@kernel(inline=True)
def remove(pi, head, link, nxt, i):
    """Take disk i out of its cell's list (forward links link[:, nxt], as insert)."""
    p = pi[i, PRV]
    n = link[i, nxt]
    if p >= 0:
        link[p, nxt] = n
    else:
        head[pi[i, CELL]] = n
    if n >= 0:
        pi[n, PRV] = p


@kernel(inline=True)
def coord_to_cell(x, w, nc):
    c = int(np.floor(x / w))
    if c < 0:
        c = 0
    elif c >= nc:
        c = nc - 1
    return c


@kernel(inline=True)
def cell_range(c, w, nc, periodic):
    """Cells c-w..c+w along one axis as (lo, hi, wrap): iterate k in lo..hi, use k mod nc if
    wrap. A periodic window as wide as the box visits every cell once; walls clip it."""
    if periodic:
        if 2 * w + 1 >= nc:
            return 0, nc - 1, False
        return c - w, c + w, True
    lo = c - w
    hi = c + w
    if lo < 0:
        lo = 0
    if hi > nc - 1:
        hi = nc - 1
    return lo, hi, False


@kernel(inline=True)
def new_strip(c_new, step, w, nc, periodic):
    """After moving one cell (step = +-1) the window gains the strip at c_new + step*w.
    Returns (lo, hi, wrap) like cell_range; lo > hi means nothing new."""
    if periodic:
        if 2 * w + 1 >= nc:
            return 0, -1, False
        k = c_new + step * w
        return k, k, True
    k = c_new + step * w
    if k < 0 or k > nc - 1:
        return 0, -1, False
    return k, k, False


@kernel(inline=True)
def block_of(pi, prm, i):
    """Cell ranges (xlo, xhi, xwrap, zlo, zhi, zwrap; see cell_range) of the block disk i
    scans: its own and the 8 surrounding cells, or a large particle's wider window."""
    c = pi[i, CELL]
    large = pi[i, LARGE] != 0
    wx = prm.winx if large else 1
    wz = prm.winz if large else 1
    xlo, xhi, xw = cell_range(c % prm.ncx, wx, prm.ncx, prm.periodic_x)
    zlo, zhi, zw = cell_range(c // prm.ncx, wz, prm.ncz, prm.periodic_z)
    return xlo, xhi, xw, zlo, zhi, zw


@kernel(inline=True)
def outside_window(pi, prm, i, j):
    """True if disk i's cell lies outside the window of cells large particle j scans
    (block_of: j's cell +- winx, winz; minimum image along periodic axes): until one of the
    two crosses a cell they cannot touch."""
    ci = pi[i, CELL]
    cj = pi[j, CELL]
    dx = abs(ci % prm.ncx - cj % prm.ncx)
    if prm.periodic_x:
        dx = min(dx, prm.ncx - dx)
    if dx > prm.winx:
        return True
    dz = abs(ci // prm.ncx - cj // prm.ncx)
    if prm.periodic_z:
        dz = min(dz, prm.ncz - dz)
    return dz > prm.winz


@kernel(inline=True)
def strip_of(pi, prm, i, d):
    """Cell ranges (as block_of) of the strip that became adjacent to disk i when it moved one
    cell in direction d (0:-x 1:+x 2:-z 3:+z); empty (lo > hi) if none."""
    c = pi[i, CELL]
    cx = c % prm.ncx
    cz = c // prm.ncx
    large = pi[i, LARGE] != 0
    wx = prm.winx if large else 1
    wz = prm.winz if large else 1
    if d < 2:
        xlo, xhi, xw = new_strip(cx, 1 if d == 1 else -1, wx, prm.ncx, prm.periodic_x)
        zlo, zhi, zw = cell_range(cz, wz, prm.ncz, prm.periodic_z)
    else:
        xlo, xhi, xw = cell_range(cx, wx, prm.ncx, prm.periodic_x)
        zlo, zhi, zw = new_strip(cz, 1 if d == 3 else -1, wz, prm.ncz, prm.periodic_z)
    return xlo, xhi, xw, zlo, zhi, zw


@kernel(inline=True)
def wrap(k, nc):
    """k mod nc for k in [-nc, 2 nc)."""
    if k < 0:
        return k + nc
    if k >= nc:
        return k - nc
    return k


@kernel(inline=True)
def _prefetch_cells(pf, head, prm, xlo, xhi, xw, zlo, zhi, zw):
    for kz in range(zlo, zhi + 1):
        cz = wrap(kz, prm.ncz) if zw else kz
        for kx in range(xlo, xhi + 1):
            j = head[(wrap(kx, prm.ncx) if xw else kx) + prm.ncx * cz]
            if j >= 0:
                prefetch_row(pf, j)  # its link too: link is a view of pf


@kernel(inline=True)
def prefetch_disk(pf, pe, pi, i):
    """Start loading the three rows of disk i: an event handler reads them one after the
    other (pe to see the event, pi for the partner, then pf, which holds its link)."""
    prefetch_row(pe, i)
    prefetch_row(pi, i)
    prefetch_row(pf, i)


@kernel
def prefetch_next_disk(pf, pe, pi, cal, i):
    """Start loading the rows of the disk with the next event, while the event of i (the
    calendar's earliest) is handled: the runner-up other than i's partner within the current
    block (blocks.runner_up; none if the block holds no other), unless i's event schedules
    an earlier one. Returns that disk (-1: none), whose partner the loop prefetches once
    i's event is handled (its row has come by then)."""
    nxt = blocks.runner_up(cal, i, pi[i, PARTNER])
    if nxt >= 0:
        prefetch_disk(pf, pe, pi, nxt)
    return nxt


@kernel(inline=True)
def prefetch_block(pf, pi, head, prm, i):
    """Start loading the first disk of every cell of i's block (block_of), so that a scan of
    it later finds them in cache."""
    xlo, xhi, xw, zlo, zhi, zw = block_of(pi, prm, i)
    _prefetch_cells(pf, head, prm, xlo, xhi, xw, zlo, zhi, zw)


@kernel(inline=True)
def scan_block(pf, pi, head, link, nxt, prm, i, s, xlo, xhi, xw, zlo, zhi, zw, best, bestj,
               pair_delay):
    """Earliest contact of disk i (streamed to s) with the disks of a block of cells (ranges
    from cell_range / new_strip), walking the forward links link[:, nxt] (as insert). ``pair_delay(pf, prm, j, s, xi, zi, uxi, uzi, ri, best)``
    is the dynamics' contact-delay primitive (engine: rescaled free flight, growth: growing disks);
    numba specialises and inlines it per caller. It is also given ``best``, the earliest
    contact so far, and may return inf for a pair that cannot come before it (the result
    only has to compare with ``best`` as the exact delay does)."""
    xi = pf[i, X]
    zi = pf[i, Z]
    uxi = pf[i, UX]
    uzi = pf[i, UZ]
    ri = pf[i, RADIUS]
    if prm.prefetch >= 2:
        # start the first disk of every cell loading before the scan walks the lists
        _prefetch_cells(pf, head, prm, xlo, xhi, xw, zlo, zhi, zw)
    for kz in range(zlo, zhi + 1):
        cz = wrap(kz, prm.ncz) if zw else kz
        for kx in range(xlo, xhi + 1):
            cx = wrap(kx, prm.ncx) if xw else kx
            j = head[cx + prm.ncx * cz]
            while j >= 0:
                if j != i:
                    d = pair_delay(pf, prm, j, s, xi, zi, uxi, uzi, ri, best)
                    if d < best:
                        best = d
                        bestj = j
                j = link[j, nxt]
    return best, bestj


@kernel(inline=True)
def scan_strip(pf, pi, head, link, prm, i, s, d, best, bestj, pair_delay):
    """scan_block over the strip that became adjacent to disk i when it moved one cell in
    direction d (strip_of; nothing if the strip is empty)."""
    xlo, xhi, xw, zlo, zhi, zw = strip_of(pi, prm, i, d)
    if xlo <= xhi and zlo <= zhi:
        best, bestj = scan_block(pf, pi, head, link, NXT, prm, i, s, xlo, xhi, xw, zlo, zhi,
                                 zw, best, bestj, pair_delay)
    return best, bestj


@kernel(inline=True)
def scan_neighbours(pf, pi, head, link, large_ids, prm, i, s, best, bestj, pair_delay):
    """Earliest contact of disk i (streamed to s) with every disk that can reach it: the disks
    of its cell block (block_of) and the large particles, which are not in the cell lists.
    Merged into (best, bestj); ``pair_delay`` as in scan_block."""
    xlo, xhi, xw, zlo, zhi, zw = block_of(pi, prm, i)
    best, bestj = scan_block(pf, pi, head, link, NXT, prm, i, s, xlo, xhi, xw, zlo, zhi, zw, best,
                             bestj, pair_delay)
    return scan_large(pf, large_ids, prm, i, s, best, bestj, pair_delay)


@kernel(inline=True)
def scan_large(pf, large_ids, prm, i, s, best, bestj, pair_delay):
    """Earliest contact of disk i with the large particles (not in the cell lists, so every
    disk tests them directly), merged into (best, bestj); ``pair_delay`` as in scan_block.

    Also called after every crossing: a large particle scans its window of cells only at
    its own events and crossings, so a disk that enters that window by its own crossing
    must test the large particle itself, or their contact is missed; and two large
    particles, which never meet through the cells, may come nearer through a periodic edge
    than in the minimum image of their last test."""
    for j in large_ids:
        if j != i:
            d = pair_delay(pf, prm, j, s, pf[i, X], pf[i, Z], pf[i, UX], pf[i, UZ], pf[i, RADIUS],
                           best)
            if d < best:
                best = d
                bestj = j
    return best, bestj


@kernel
def build(pf, pi, head, link, prm):
    """Fill the lists from positions (all particles at the same time)."""
    head[:] = -1
    for i in range(pf.shape[0]):
        cx = coord_to_cell(pf[i, X], prm.wx, prm.ncx)
        cz = coord_to_cell(pf[i, Z], prm.wz, prm.ncz)
        if pi[i, LARGE]:
            pi[i, CELL] = cx + prm.ncx * cz
            link[i, NXT] = -1
            pi[i, PRV] = -1
        else:
            insert(pi, head, link, NXT, i, cx + prm.ncx * cz)


@kernel(inline=True)
def crossing_ds(x, z, ux, uz, c, prm):
    """Rescaled time to the next crossing out of cell c and its direction (0:-x 1:+x 2:-z 3:+z).
    Against a wall there is no crossing: the wall collision comes first."""
    cx = c % prm.ncx
    cz = c // prm.ncx
    best = INF
    d = -1
    if prm.periodic_x or (ux > 0.0 and cx < prm.ncx - 1) or (ux < 0.0 and cx > 0):
        ds = boundary_crossing_ds(x, ux, cx * prm.wx, (cx + 1) * prm.wx)
        if ds < best:
            best = ds
            d = 1 if ux > 0.0 else 0
    if prm.periodic_z or (uz > 0.0 and cz < prm.ncz - 1) or (uz < 0.0 and cz > 0):
        ds = boundary_crossing_ds(z, uz, cz * prm.wz, (cz + 1) * prm.wz)
        if ds < best:
            best = ds
            d = 3 if uz > 0.0 else 2
    return best, d


@kernel(inline=True)
def move_to_neighbour(pf, pi, head, link, prm, i, d):
    """Move particle i (streamed to its crossing) into the neighbouring cell in direction d
    (0:-x 1:+x 2:-z 3:+z), wrapping position and image counter across a periodic edge.
    Large particles only update their cell index (they are not in the lists)."""
    c = pi[i, CELL]
    cx = c % prm.ncx
    cz = c // prm.ncx
    if d == 0:
        cx -= 1
        if cx < 0:
            cx += prm.ncx
            pf[i, X] += prm.lx
            pi[i, IMAGE_X] -= 1
    elif d == 1:
        cx += 1
        if cx == prm.ncx:
            cx = 0
            pf[i, X] -= prm.lx
            pi[i, IMAGE_X] += 1
    elif d == 2:
        cz -= 1
        if cz < 0:
            cz += prm.ncz
            pf[i, Z] += prm.lz
            pi[i, IMAGE_Z] -= 1
    else:
        cz += 1
        if cz == prm.ncz:
            cz = 0
            pf[i, Z] -= prm.lz
            pi[i, IMAGE_Z] += 1
    nc = cx + prm.ncx * cz
    if pi[i, LARGE]:
        pi[i, CELL] = nc
    else:
        remove(pi, head, link, NXT, i)
        insert(pi, head, link, NXT, i, nc)
