"""The event loop, generic over the dynamics: one scheduler for every motion evmd integrates.

A dynamics (engine.py with forced.py: free flight with friction in rescaled time s, kicks
and the pulled intruder; growth.py: Lubachevsky-Stillinger disks growing in real time t)
hands the loop a ``Dynamics`` namedtuple of its handlers, built inside its own jitted entry
point, so numba compiles one loop per dynamics with direct calls and caches it like any
kernel. The loop and the start are inlined into the dynamics' entry points (numba's
inline="always"): passed on to a function compiled on its own, the namedtuple would carry the
handlers' addresses as values, and numba does not cache machine code with such addresses (nor
can a namedtuple made in Python be cached: its type holds them). The loop owns what every
dynamics shares (DynamO's scheduler):

* one scheduled event per particle, ordered by the block calendar (blocks.py), whose
  key a dynamics' ``predict`` sets to the earliest of the particle's event slots
  (pe[COLL_S], pe[CROSS_S], pe[KICK_S], pe[FORCE_S], in the dynamics' own event time: s for
  the engine, t for the growth);
* lazy invalidation: a pair event stores the partner's COUNT; if it changed, the event is
  stale and only the owner is predicted anew;
* the dispatch (pair, wall, cell crossing, then the dynamics' system events: kicks, force
  kicks), the prediction of the (at most two) particles an event changed, the stop
  conditions (end time, event budget, the dynamics' own halt, the event-rate watchdog) and
  the cache prefetches (Params.prefetch, kernels/tuning.py);
* the start: cell lists built, every slot cleared, large particles predicted first.

The handlers' signatures (w: layout.World, prm: the dynamics' Params namedtuple, which has
a ``prefetch`` level and the cell-grid fields cells.py reads, or a _jit.ParamsRef to it, which
reads the same and passes as one word):

=================  ====================================  ===========================================
field              call                                  does
=================  ====================================  ===========================================
``predict``        (w, prm, i, s)                        all events of i (streamed to s), its key set
``move``           (w, prm, i, s)                        stream i to s (owner of a stale event)
``pair_collision`` (w, prm, i, j, s)                     collision of i and j at s (both COUNTs +1)
``wall_collision`` (w, prm, i, code, s)                  collision of i with wall ``code`` at s
``crossing``       (w, prm, i, s)                        i moves one cell, re-predicted (its own key)
``system_event``   (w, prm, i, s, rng) -> j              any other event of i; j >= 0: predict j too
``real_time``      (prm, s) -> t                         real time of event time s (the watchdog)
``halt``           (w, limit) -> bool                    the dynamics' own stop (ST_HALT)
``clear``          (w, prm, i)                           slots of i before the first prediction
=================  ====================================  ===========================================
"""

import math
from collections import namedtuple

import numpy as np

from . import blocks
from .cells import (
    crossing_ds, prefetch_block, prefetch_disk, prefetch_next_disk, scan_large, scan_strip,
)
from .layout import (
    C_EVENTS, C_STALE, CELL, COLL_S, COUNT, CROSS_DIR, CROSS_S, FORCE_S, KICK_S, LARGE,
    NB_COUNT, NO_PARTNER, PARTNER, PCOUNT, ST_BUDGET, ST_DONE, ST_HALT, ST_NAN, ST_WATCHDOG,
    UX, UZ, X, Z,
)
from ._jit import kernel, prefetch_row

INF = np.inf

Dynamics = namedtuple(
    "Dynamics",
    ["predict", "move", "pair_collision", "wall_collision", "crossing", "system_event",
     "real_time", "halt", "clear"],
)


# ----------------------------------------------------------------------------- event slots
@kernel(inline=True)
def earliest(pe, i):
    """The calendar key of particle i: the earliest of its event slots."""
    k = pe[i, COLL_S]
    if pe[i, CROSS_S] < k:
        k = pe[i, CROSS_S]
    if pe[i, KICK_S] < k:
        k = pe[i, KICK_S]
    if pe[i, FORCE_S] < k:
        k = pe[i, FORCE_S]
    return k


@kernel(inline=True)
def set_key(pe, cal, i):
    """Re-sort particle i in the calendar after its slots changed."""
    blocks.update(cal, i, earliest(pe, i))


@kernel(inline=True)
def store_collision(pe, pi, link, i, sc, j):
    """Store i's next collision at event time sc (inf: none) with partner j (a particle, whose
    COUNT is recorded for the lazy invalidation, or a wall code < 0)."""
    pe[i, COLL_S] = sc
    if sc == INF:
        j = NO_PARTNER
    pi[i, PARTNER] = j
    pi[i, PCOUNT] = link[j, COUNT] if j >= 0 else 0


@kernel(inline=True)
def store_crossing(pf, pe, pi, prm, i, s, event_time):
    """Store i's next cell crossing (i streamed to s; straight flight in the event time, as
    cells.crossing_ds assumes); ``event_time(prm, s, ds)`` turns the delay into an event time."""
    ds, d = crossing_ds(pf[i, X], pf[i, Z], pf[i, UX], pf[i, UZ], pi[i, CELL], prm)
    pe[i, CROSS_S] = event_time(prm, s, ds)
    pi[i, CROSS_DIR] = d


@kernel(inline=True)
def predict_after_crossing(pf, pe, pi, cal, head, link, large_ids, prm, i, s, d, pair_delay,
                           event_time):
    """After i (streamed to s) moved one cell in direction d: scan only the strip of cells
    that became adjacent, and the large particles (cells.scan_large: i may have entered one's
    window, or, itself large, come nearer to another through a periodic edge); the stored
    collision (valid or stale) stays unless a new one comes earlier. ``pair_delay`` and
    ``event_time`` are the dynamics' primitives (cells.scan_block, store_crossing)."""
    best, bestj = scan_strip(pf, pi, head, link, prm, i, s, d, INF, NO_PARTNER, pair_delay)
    best, bestj = scan_large(pf, large_ids, prm, i, s, best, bestj, pair_delay)
    sc = event_time(prm, s, best)
    if sc < pe[i, COLL_S]:
        store_collision(pe, pi, link, i, sc, bestj)
    store_crossing(pf, pe, pi, prm, i, s, event_time)
    set_key(pe, cal, i)


# ----------------------------------------------------------------------------- the loop
@kernel(inline=True)
def prefetch_list(pf, pi, nb, i):
    """Start loading the rows of the disks in i's neighbour list (nlist.py; its prediction
    reads them)."""
    for k in range(pi[i, NB_COUNT]):
        prefetch_row(pf, nb[i, k])


@kernel(inline=True)
def never_halt(w, limit):
    """``halt`` of a dynamics without a stop of its own."""
    return False


@kernel(inline=True)
def no_system_event(w, prm, i, s, rng):
    """``system_event`` of a dynamics whose only events are collisions and crossings (its
    keys never come from another slot, so this is not reached)."""
    return -1


@kernel(inline=True)
def advance(w, prm, dyn, rng, s_end, max_events, watch_events, max_event_rate, halt_limit):
    """Process events with event time < s_end.

    Returns (status, s_reached, events_done): ST_DONE at s_end; ST_BUDGET after max_events
    (call again); ST_HALT when dyn.halt(w, halt_limit) holds before an event; ST_WATCHDOG
    when more than ``max_event_rate`` events per unit real time occur over a window of
    ``watch_events`` events; ST_NAN on a non-finite event time. Nothing at s_reached has been
    processed yet, so all particles may be streamed to it.
    """
    pf, pe, pi, cal = w.pf, w.pe, w.pi, w.cal
    link = w.link
    counters = w.counters
    n_done = 0
    s_watch = -1.0
    n_watch = 0
    nxt = -1
    while True:
        i, s = blocks.top(cal)
        if prm.prefetch >= 1 and i >= 0:
            prefetch_disk(pf, pe, pi, i)
            if w.nb.shape[1]:
                prefetch_row(w.nb, i)
            nxt = prefetch_next_disk(pf, pe, pi, cal, i)
        if not (s < s_end):
            if math.isnan(s):
                return ST_NAN, s, n_done
            return ST_DONE, s_end, n_done
        if n_done >= max_events:
            return ST_BUDGET, s, n_done
        if dyn.halt(w, halt_limit):
            return ST_HALT, s, n_done
        n_done += 1
        counters[C_EVENTS] += 1
        n_watch += 1
        if n_watch >= watch_events:
            if s_watch >= 0.0:
                dt = dyn.real_time(prm, s) - dyn.real_time(prm, s_watch)
                if n_watch > max_event_rate * dt:
                    return ST_WATCHDOG, s, n_done
            n_watch = 0
            s_watch = s
        # every handler leaves at most two particles (a, b) that need a full prediction
        a = i
        b = -1
        if s == pe[i, COLL_S]:
            j = pi[i, PARTNER]
            if j >= 0:
                if prm.prefetch >= 1:
                    prefetch_row(pf, j)
                    prefetch_row(pe, j)
                    prefetch_row(pi, j)
                    if w.nb.shape[1]:
                        prefetch_row(w.nb, j)
                if link[j, COUNT] != pi[i, PCOUNT]:
                    counters[C_STALE] += 1
                    dyn.move(w, prm, i, s)
                else:
                    dyn.pair_collision(w, prm, i, j, s)
                    b = j
            else:
                dyn.wall_collision(w, prm, i, j, s)
        elif s == pe[i, CROSS_S]:
            dyn.crossing(w, prm, i, s)
            a = -1
        else:
            b = dyn.system_event(w, prm, i, s, rng)
        if prm.prefetch >= 2 and a >= 0 and b >= 0:  # what b's prediction scans after a's
            if w.nb.shape[1]:
                prefetch_list(pf, pi, w.nb, b)
            else:
                prefetch_block(pf, pi, w.head, prm, b)
        for k in range(2):
            q = a if k == 0 else b
            if q >= 0:
                dyn.predict(w, prm, q, s)
        if prm.prefetch >= 1 and i >= 0 and nxt >= 0:  # the next event's partner, whose
            jn = pi[nxt, PARTNER]  # row the pop reads at once (nxt's row has come by now)
            if jn >= 0:
                prefetch_disk(pf, pe, pi, jn)


@kernel(inline=True)
def start(w, prm, dyn):
    """Predict every particle's events at event time 0 (all particles at clock 0; the
    neighbour search's structure, cells or lists, built by the dynamics' own start).

    The run depends on nothing the slots held before: dyn.clear resets each particle's
    slots, and the large particles are predicted first, since under the exact force a disk's
    test of its contact with one reads that particle's next event (forced.scan_large_exact;
    docs/engine.md, "Horizons")."""
    pi = w.pi
    n = w.pf.shape[0]
    cal = w.cal
    blocks.clear(cal)
    for i in range(n):
        dyn.clear(w, prm, i)
    for j in w.large_ids:
        dyn.predict(w, prm, j, 0.0)
    for i in range(n):
        if pi[i, LARGE] == 0:
            dyn.predict(w, prm, i, 0.0)
    blocks.rebuild(cal, blocks.PER_BLOCK, blocks.HORIZON)
