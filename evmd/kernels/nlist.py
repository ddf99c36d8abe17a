"""Neighbour lists with a shell (Smallenburg's "Single" EDMD; the referee
../shared/anchors/harddisks): the engine's neighbour search at high packing fractions
(run.neighbour_search, model/setup.py), on scheduler.py's one event loop with the engine's
dynamics (free flight with friction, collisions, kicks, force kicks; engine.py). Not with
pair kicks or the exact force, which stay on the cells.

* each disk i has a centre c_i (its position when its list was built, rounded to float32
  and stored in pi's columns NB_CX, NB_CZ, read through the float32 view World.pif) and
  stays within delta = shell/2 of it; its list (``nb[i, :pi[i, NB_COUNT]]``) holds every j
  whose circle of radius R_j + delta around c_j overlaps the circle of radius R_i + delta
  around c_i, i.e. |c_i - c_j| < R_i + R_j + shell. Lists are symmetric. Two disks not in
  each other's lists cannot touch before one of them leaves its circle;
* leaving the circle is a list-expiry event, kept in the crossing slot CROSS_S (counted as
  ``list_expiries``): the disk drops out of its old neighbours' lists, its position is
  wrapped into the box, its centre set to it, and its new list found through a linked-cell
  grid of the centres (cells at least 2 R_max + shell wide; its links in pi: NB_NXT, PRV and
  CELL), then it is predicted;
* a prediction computes the expiry time first and scans the list (dynamics.pair_ds: the
  early-exit pair test) for a contact before it (the referee's order: the expiry predicts
  the disk anew, so a later contact is of no use, and the bound drops most pairs before
  any root); there are no cell-crossing events;
* large particles (the intruder) are in no disk's list and not in the centre grid: every
  prediction tests them (cells.scan_large). Each has a list of its own (World.nbl: the
  disks whose centres are within R_0 + R_j + shell of its centre), which its prediction
  scans: built from the centre cells within Params.winx/winz of its centre at its own
  expiry, and kept by the disks, which leave it and join it at their expiries. So the
  intruder's many events under force kicks test ~10-20 disks, not a window of centre cells;
* a full list (capacity nb.shape[1]) sets counters[C_LIST_FULL]; the loop halts before the
  next event (ST_LIST_FULL) and EventLoop synchronises, makes the shell 10% smaller and
  starts again (``restart_smaller``).

Invariant as in engine.py: a pair with unchanged paths has its first contact, or an earlier
event of one of its members, stored in the slot of the member predicted last. A pair outside
each other's lists cannot touch before the earlier of the two expiries, and each expiry scans
the new list (which holds the pair if they can touch before the next expiry). A contact of
a listed pair after the expiry of the disk predicted is not stored: that expiry, an earlier
event of a member, is.
"""

import math

import numpy as np

from . import addresses, blocks, engine, scheduler
from .boundaries import minimum_image
from .cells import block_of, coord_to_cell, insert, remove, scan_large, wrap
from .dynamics import event_s, pair_ds, stream, t_of_s, wall_contact_ds
from .layout import (
    C_LIST_EXPIRIES, C_LIST_FULL, C_LIST_SHRINKS, CELL, CROSS_S, IMAGE_X, IMAGE_Z, LARGE,
    NB_COUNT, NB_CX, NB_CZ, NB_NXT, NB_R, NO_PARTNER, RADIUS, ST_HALT, UX, UZ, WALL_XHI,
    WALL_XLO, WALL_ZHI, WALL_ZLO, X, Z,
)
from ._jit import by_ref, kernel

INF = np.inf

ST_LIST_FULL = ST_HALT  # a list is full: advance stops with this status (restart_smaller)
SLACK = 1e-6     # [R_s] added to the list distance: float32 radii and centres, round-off
SHRINK = 0.9     # the shell after a full list, relative to the one before


@kernel(inline=True)
def _expiry_ds(dx, dz, ux, uz, delta):
    """Rescaled time until a disk at (dx, dz) from its centre, scaled velocity (ux, uz),
    reaches distance delta (0 if it is already there; inf at rest). The stable root."""
    a = ux * ux + uz * uz
    if a == 0.0:
        return INF
    c = dx * dx + dz * dz - delta * delta
    if c >= 0.0:
        return 0.0
    b = dx * ux + dz * uz
    disc = b * b - a * c
    if b > 0.0:
        return c / (-b - math.sqrt(disc))
    return (math.sqrt(disc) - b) / a


@kernel(inline=True)
def _large_index(large_ids, j):
    """Row of large particle j in nbl (large_ids' order)."""
    for k in range(len(large_ids)):
        if large_ids[k] == j:
            return k
    return -1


@kernel(inline=True)
def _scan_own_list(pf, nbl, large_ids, prm, i, s, best, bestj):
    """Earliest contact of large particle i with the disks of its own list (nbl)."""
    x = pf[i, X]
    z = pf[i, Z]
    ux = pf[i, UX]
    uz = pf[i, UZ]
    r = pf[i, RADIUS]
    k = _large_index(large_ids, i)
    for q in range(1, nbl[k, 0] + 1):
        j = nbl[k, q]
        d = pair_ds(pf, prm, j, s, x, z, ux, uz, r, best)
        if d < best:
            best = d
            bestj = j
    return best, bestj


@kernel(inline=True)
def _in_reach(pif, prm, i, j):
    """Whether the circles of radius R + shell/2 around the centres of i and j overlap:
    |c_i - c_j| < R_i + R_j + shell (j is then in i's list and i in j's)."""
    dx = minimum_image(np.float64(pif[i, NB_CX]) - pif[j, NB_CX], prm.lx, prm.periodic_x)
    dz = minimum_image(np.float64(pif[i, NB_CZ]) - pif[j, NB_CZ], prm.lz, prm.periodic_z)
    rc = np.float64(pif[i, NB_R]) + prm.shell + SLACK + pif[j, NB_R]
    return dx * dx + dz * dz < rc * rc


@kernel(inline=True)
def _each_in_reach(pi, pif, head, prm, i, visit, ctx):
    """visit(ctx, i, j) for every disk j of the centre cells of i's block (block_of: the 3 x 3
    cells, a large particle's window) whose centre is in reach of i's (_in_reach), in the
    grid's order; stops with False as soon as a visit returns False (a full list)."""
    xlo, xhi, xw, zlo, zhi, zw = block_of(pi, prm, i)
    for kz in range(zlo, zhi + 1):
        cz = wrap(kz, prm.ncz) if zw else kz
        for kx in range(xlo, xhi + 1):
            cx = wrap(kx, prm.ncx) if xw else kx
            j = head[cx + prm.ncx * cz]
            while j >= 0:
                if j != i and _in_reach(pif, prm, i, j):
                    if not visit(ctx, i, j):
                        return False
                j = pi[j, NB_NXT]
    return True


@kernel(inline=True)
def _append_large(ctx, i, j):
    """Append disk j to large particle i's list (ctx: nbl and i's row k). False if full."""
    nbl, k = ctx
    c = nbl[k, 0]
    if c >= nbl.shape[1] - 1:
        return False
    nbl[k, c + 1] = j
    nbl[k, 0] = c + 1
    return True


@kernel(inline=True)
def _build_large(pi, pif, nbl, head, prm, k, j):
    """The list of large particle j (row k of nbl): every disk of the centre cells within
    prm.winx/winz of j's centre cell (R_j + R_max + shell) in reach. False if it is full."""
    nbl[k, 0] = 0
    return _each_in_reach(pi, pif, head, prm, j, _append_large, (nbl, k))


@kernel(inline=True)
def _leave_large(nbl, i):
    """Take disk i out of every large particle's list."""
    for k in range(nbl.shape[0]):
        c = nbl[k, 0]
        for q in range(1, c + 1):
            if nbl[k, q] == i:
                nbl[k, q] = nbl[k, c]
                nbl[k, 0] = c - 1
                break


@kernel(inline=True)
def _join_large(pif, nbl, large_ids, prm, i):
    """Put disk i (re-centred) into the list of every large particle in reach. False if one
    is full."""
    cap = nbl.shape[1] - 1
    for k in range(len(large_ids)):
        if _in_reach(pif, prm, i, large_ids[k]):
            c = nbl[k, 0]
            if c >= cap:
                return False
            nbl[k, c + 1] = i
            nbl[k, 0] = c + 1
    return True


@kernel(inline=True)
def predict(pf, pe, pi, pif, nb, nbl, cal, link, large_ids, prm, i, s):
    """All events of particle i (streamed to s): its list expiry, walls, and its earliest
    contact before both with the disks of its list (a large particle: of its own list in
    nbl) and with the large particles (none stored if none comes before the expiry).
    Inlined into _predict_at, which takes the World by address: every array argument of a
    call is copied onto the stack (docs/performance.md, "Call overhead")."""
    if prm.prefetch >= 1:
        blocks.prefetch(cal, i)  # filed at the end, by scheduler.set_key
    best = INF
    bestj = NO_PARTNER
    x = pf[i, X]
    z = pf[i, Z]
    ux = pf[i, UX]
    uz = pf[i, UZ]
    r = pf[i, RADIUS]
    if not prm.periodic_x:  # walls as engine.predict
        ds = wall_contact_ds(x, ux, r, prm.lx)
        if ds < best:
            best = ds
            bestj = WALL_XLO if ux < 0.0 else WALL_XHI
    if not prm.periodic_z:
        ds = wall_contact_ds(z, uz, r, prm.lz)
        if ds < best:
            best = ds
            bestj = WALL_ZLO if uz < 0.0 else WALL_ZHI
    # the expiry bounds every contact test (the referee's order): a contact after it is of no
    # use, since the expiry predicts i anew, and the early exit drops far more pairs
    ds_exp = _expiry_ds(x - pif[i, NB_CX], z - pif[i, NB_CZ], ux, uz, 0.5 * prm.shell)
    if ds_exp <= best:
        best = ds_exp
        bestj = NO_PARTNER
    if pi[i, LARGE] != 0:
        best, bestj = _scan_own_list(pf, nbl, large_ids, prm, i, s, best, bestj)
    else:
        for k in range(pi[i, NB_COUNT]):
            j = nb[i, k]
            d = pair_ds(pf, prm, j, s, x, z, ux, uz, r, best)
            if d < best:
                best = d
                bestj = j
    # large particles are in no list: every prediction tests them
    best, bestj = scan_large(pf, large_ids, prm, i, s, best, bestj, pair_ds)
    sc = event_s(s, best, prm.gamma) if bestj != NO_PARTNER else INF
    scheduler.store_collision(pe, pi, link, i, sc, bestj)
    pe[i, CROSS_S] = event_s(s, ds_exp, prm.gamma)
    scheduler.set_key(pe, cal, i)


@kernel(inline=True)
def _centre_cell(pif, prm, i):
    cx = coord_to_cell(pif[i, NB_CX], prm.wx, prm.ncx)
    cz = coord_to_cell(pif[i, NB_CZ], prm.wz, prm.ncz)
    return cx + prm.ncx * cz


@kernel(inline=True)
def _wrap_axis(pf, pi, i, col, image, length):
    if pf[i, col] >= length:
        pf[i, col] -= length
        pi[i, image] += 1
    elif pf[i, col] < 0.0:
        pf[i, col] += length
        pi[i, image] -= 1


@kernel(inline=True)
def _set_centre(pf, pi, pif, prm, i):
    """Wrap disk i's position into the box (periodic axes, image counters kept) and make it
    the centre of its list (rounded to float32: the stored value is the centre)."""
    if prm.periodic_x:
        _wrap_axis(pf, pi, i, X, IMAGE_X, prm.lx)
    if prm.periodic_z:
        _wrap_axis(pf, pi, i, Z, IMAGE_Z, prm.lz)
    pif[i, NB_CX] = pf[i, X]
    pif[i, NB_CZ] = pf[i, Z]


@kernel(inline=True)
def _append_pair(ctx, i, j):
    """Append j to i's list and i to j's (ctx: pi, nb, only_higher: then only j > i, the
    start, where every pair is met from its lower member). False if a list is full."""
    pi, nb, only_higher = ctx
    if only_higher and j < i:
        return True
    ni = pi[i, NB_COUNT]
    nj = pi[j, NB_COUNT]
    if ni >= nb.shape[1] or nj >= nb.shape[1]:
        return False
    nb[i, ni] = j
    pi[i, NB_COUNT] = ni + 1
    nb[j, nj] = i
    pi[j, NB_COUNT] = nj + 1
    return True


@kernel(inline=True)
def _add_pairs(pi, pif, nb, head, prm, i, only_higher):
    """Append to i's list (and i to theirs) every disk of the 3 x 3 centre cells around i's
    whose centre lies within R_i + R_j + shell of c_i. False if a list would overflow."""
    return _each_in_reach(pi, pif, head, prm, i, _append_pair, (pi, nb, only_higher))


@kernel
def rebuild(pf, pi, pif, nb, nbl, head, large_ids, prm, i):
    """Disk i (streamed) has reached the edge of its circle: drop it from its neighbours'
    lists (the large particles' too), re-centre it, move it in the centre grid, and find its
    new list (and the large particles' lists it joins). False on overflow."""
    _leave_large(nbl, i)
    for k in range(pi[i, NB_COUNT]):
        j = nb[i, k]
        m = pi[j, NB_COUNT] - 1
        for q in range(m + 1):
            if nb[j, q] == i:
                nb[j, q] = nb[j, m]
                break
        pi[j, NB_COUNT] = m
    pi[i, NB_COUNT] = 0
    _set_centre(pf, pi, pif, prm, i)
    c = _centre_cell(pif, prm, i)
    if c != pi[i, CELL]:
        remove(pi, head, pi, NB_NXT, i)
        insert(pi, head, pi, NB_NXT, i, c)
    if not _add_pairs(pi, pif, nb, head, prm, i, False):
        return False
    return _join_large(pif, nbl, large_ids, prm, i)


# ----------------------------------------------------------------------------- on the scheduler
# The engine's handlers (engine.py) with the lists' prediction and the expiry in place of the
# cell crossing.
@kernel
def _predict_at(a, prm, i, s):
    """predict with the World by address (addresses.py) and, from advance, the Params by
    reference (_jit.by_ref): a call copies ~23 words, not ~100."""
    w = addresses.world(a)
    predict(w.pf, w.pe, w.pi, w.pif, w.nb, w.nbl, w.cal, w.link, w.large_ids, prm, i, s)


@kernel(inline=True)
def _predict_w(w, prm, i, s):
    _predict_at(addresses.of(w), prm, i, s)


@kernel(inline=True)
def _expiry(w, prm, i, s):
    """The list expiry (CROSS_S): rebuild i's list and predict it; a full list sets
    counters[C_LIST_FULL], on which the loop halts before the next event."""
    stream(w.pf, i, s)
    w.counters[C_LIST_EXPIRIES] += 1
    if w.pi[i, LARGE] != 0:  # in no disk's list: a new centre and its own list
        _set_centre(w.pf, w.pi, w.pif, prm, i)
        w.pi[i, CELL] = _centre_cell(w.pif, prm, i)
        if not _build_large(w.pi, w.pif, w.nbl, w.head, prm, _large_index(w.large_ids, i), i):
            w.counters[C_LIST_FULL] = 1
    elif not rebuild(w.pf, w.pi, w.pif, w.nb, w.nbl, w.head, w.large_ids, prm, i):
        w.counters[C_LIST_FULL] = 1
    _predict_w(w, prm, i, s)


@kernel(inline=True)
def _move_w(w, prm, i, s):
    stream(w.pf, i, s)  # straight paths: no exact force on the lists


@kernel(inline=True)
def _list_full(w, limit):
    return w.counters[C_LIST_FULL] != 0


@kernel(inline=True)
def _build_lists(w, prm):
    """Centres at the positions (wrapped), the centre grid and every list built; a full list
    sets counters[C_LIST_FULL]."""
    pf, pi, pif, head = w.pf, w.pi, w.pif, w.head
    n = pf.shape[0]
    head[:] = -1
    w.counters[C_LIST_FULL] = 0
    for i in range(n):
        _set_centre(pf, pi, pif, prm, i)
        pif[i, NB_R] = pf[i, RADIUS]
        pi[i, NB_COUNT] = 0
        if pi[i, LARGE] == 0:
            insert(pi, head, pi, NB_NXT, i, _centre_cell(pif, prm, i))
        else:  # large particles: in no list and not in the grid; CELL for their window
            pi[i, CELL] = _centre_cell(pif, prm, i)
    for i in range(n):
        if pi[i, LARGE] == 0 and not _add_pairs(pi, pif, w.nb, head, prm, i, True):
            w.counters[C_LIST_FULL] = 1
            return
    for k in range(len(w.large_ids)):
        if not _build_large(pi, pif, w.nbl, head, prm, k, w.large_ids[k]):
            w.counters[C_LIST_FULL] = 1
            return


@kernel(inline=True)
def _real_time(prm, s):
    return t_of_s(s, prm.gamma)


@kernel(inline=True)
def _dynamics():
    return scheduler.Dynamics(_predict_w, _move_w, engine._pair_collision_w,
                              engine._wall_collision_w, _expiry, engine._system_event,
                              _real_time, _list_full, engine._clear)


@kernel
def advance(w, prm, rng, s_end, max_events, watch_events, max_event_rate):
    """engine.advance on the lists. Returns (status, s_reached, events_done); ST_LIST_FULL
    when a list is full: nothing at s_reached is processed yet (restart_smaller)."""
    # the Params by reference: one word per handler call, not 25 (_jit.ParamsRef)
    return scheduler.advance(w, by_ref(prm), _dynamics(), rng, s_end, max_events,
                             watch_events, max_event_rate, 0.0)


@kernel
def start(w, prm):
    """Lists built and every event predicted (scheduler.start); if a list is full,
    counters[C_LIST_FULL] is 1 and nothing is predicted (restart_smaller)."""
    _build_lists(w, prm)
    if w.counters[C_LIST_FULL] == 0:
        scheduler.start(w, prm, _dynamics())


def restart_smaller(w, prm, s=None):
    """After a full list: synchronise at s (if given; engine.rebase), then start with a
    shell SHRINK times smaller until every list fits. Returns the new Params."""
    if s is not None:
        engine.rebase(w, prm, s)
    while True:
        prm = prm._replace(shell=SHRINK * prm.shell)
        w.counters[C_LIST_SHRINKS] += 1
        start(w, prm)
        if w.counters[C_LIST_FULL] == 0:
            return prm


def begin(w, prm):
    """Build the neighbour structure and predict every event (the cells' or the lists' start);
    a full list makes the shell smaller until every list fits (restart_smaller). Returns the
    Params the World now runs with."""
    build_and_predict, _ = loop_kernels(prm)
    build_and_predict(w, prm)
    if prm.shell > 0.0 and w.counters[C_LIST_FULL]:
        return restart_smaller(w, prm)
    return prm


def loop_kernels(prm):
    """(start, advance) of the engine for prm's neighbour search: the cell lists'
    (engine.py) or the neighbour lists' (this module), by Params.shell."""
    return (start, advance) if prm.shell > 0.0 else (engine.start, engine.advance)
