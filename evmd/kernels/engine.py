"""The engine's dynamics on the event loop of scheduler.py: free flight with friction in
rescaled time s (dynamics.py), pair and wall collisions, cell crossings, stochastic kicks, the
paper's force kicks, and epoch rebasing; all inside numba. The exact constant force on the
intruder (bent paths, pressed contacts) is forced.py's, called behind ``forced.exact(prm)``.

Scheme (the standard fast design for hard-disk EDMD; the loop, the calendar, lazy
invalidation and the strip scan after a crossing are scheduler.py's): one scheduled event per
particle, the earliest of pair/wall collision, cell crossing, stochastic kick, force kick;
delayed states (a particle is streamed only when it takes part in an event; predictions read
partners' positions extrapolated along their free flight); everything in the rescaled time s,
so the loop is free of exp/log.

Invariant: every future event of a pair whose trajectories are unchanged is stored in the slot
of the pair member that was predicted last, or an earlier event of that member is stored there.
Under the exact force a disk tests the intruder only up to the intruder's next event, so for
that pair the earlier event may be the intruder's (docs/engine.md, the exact force).
"""

import numpy as np

from . import addresses, blocks, forced, scheduler
from .boundaries import minimum_image, reflect
from .cells import build as build_cells
from .cells import move_to_neighbour, scan_neighbours
from .driving import apply_impulse, choose_partner
from .dynamics import (
    decay, event_s, event_time, pair_ds, s_of_t, stream, t_of_s, walls_ds,
)
from .interactions import collide, wall_restitution_for
from .layout import (
    C_COLLISIONS, C_CROSSINGS, C_FORCE_KICKS, C_GUARDED, C_KICK_FALLBACK, C_KICKS, C_WALL,
    COLL_S, COUNT, CROSS_DIR, CROSS_S, F_FORCE_IMPULSE_X, F_FORCE_IMPULSE_Z, F_KICK_ENERGY,
    F_VIRIAL, F_WALL_IMPULSE, FORCE_S, FORCE_T, KICK_S, KICK_T, LARGE, LAST_COLL, MASS,
    PRESSED, RADIUS, SCLOCK, SPECIES, UX, UZ, WALL_XHI, WALL_XLO, WALL_ZHI,
    WALL_ZLO, X, Z,
)
from ._jit import by_ref, kernel

INF = np.inf


# ----------------------------------------------------------------------------- prediction
@kernel(inline=True)
def _store_collision(pe, pi, link, prm, i, s, best, bestj):
    scheduler.store_collision(pe, pi, link, i, event_s(s, best, prm.gamma), bestj)


@kernel(inline=True)
def _store_crossing(pf, pe, pi, prm, i, s):
    scheduler.store_crossing(pf, pe, pi, prm, i, s, event_time)


@kernel(inline=True)
def predict(pf, pe, pi, cal, head, link, large_ids, prm, i, s):
    """All events of particle i (already streamed to s): walls, cells, large particles."""
    if forced.exact(prm):
        forced.predict_exact(pf, pe, pi, cal, head, link, large_ids, prm, i, s)
        return
    if prm.prefetch >= 1:
        blocks.prefetch(cal, i)  # filed at the end, by scheduler.set_key
    best, bestj = walls_ds(pf, prm, i)
    best, bestj = scan_neighbours(pf, pi, head, link, large_ids, prm, i, s, best, bestj, pair_ds)
    _store_collision(pe, pi, link, prm, i, s, best, bestj)
    _store_crossing(pf, pe, pi, prm, i, s)
    scheduler.set_key(pe, cal, i)


# ----------------------------------------------------------------------------- event handlers
@kernel(inline=True)
def _pair_collision(pf, pe, pi, link, counters, accum, pairs, prm, i, j, s):
    forced.move(pf, pi, prm, i, s)
    forced.move(pf, pi, prm, j, s)
    dx = minimum_image(pf[i, X] - pf[j, X], prm.lx, prm.periodic_x)
    dz = minimum_image(pf[i, Z] - pf[j, Z], prm.lz, prm.periodic_z)
    impulse, guarded = collide(pf, pe, i, j, s, dx, dz, prm)
    if forced.exact(prm) and prm.pressed_interval < INF and (pi[i, LARGE] != 0 or pi[j, LARGE] != 0):
        forced.pressed_after_pair(pf, pe, pi, counters, prm, i, j, s, dx, dz)
    counters[C_COLLISIONS] += 1
    if guarded:
        counters[C_GUARDED] += 1
    a = pi[i, SPECIES]
    b = pi[j, SPECIES]
    if a > b:
        a, b = b, a
    pairs[a, b] += 1
    accum[F_VIRIAL] += (pf[i, RADIUS] + pf[j, RADIUS]) * impulse
    pe[i, LAST_COLL] = s
    pe[j, LAST_COLL] = s
    link[i, COUNT] += 1
    link[j, COUNT] += 1


@kernel(inline=True)
def _wall_collision(pf, pe, pi, link, counters, accum, prm, i, code, s):
    forced.move(pf, pi, prm, i, s)
    axis = 0 if (code == WALL_XLO or code == WALL_XHI) else 1
    u = pf[i, UX + axis]
    outward = u > 0.0 if (code == WALL_XHI or code == WALL_ZHI) else u < 0.0
    if outward:
        f = decay(s, prm.gamma)
        eps, guarded = wall_restitution_for(pf, pe, i, s, u * f, prm)
        du = reflect(pf, i, axis, eps)
        accum[F_WALL_IMPULSE] += pe[i, MASS] * du * f
        if forced.exact(prm) and prm.pressed_interval < INF and pi[i, LARGE] != 0:
            forced.pressed_after_wall(pf, pe, pi, counters, prm, i, s, axis,
                                code == WALL_XLO or code == WALL_ZLO)
        counters[C_WALL] += 1
        if guarded:
            counters[C_GUARDED] += 1
        pe[i, LAST_COLL] = s
        link[i, COUNT] += 1


@kernel(inline=True)
def _crossing(pf, pe, pi, cal, head, link, large_ids, counters, prm, i, s):
    if forced.exact(prm):
        forced.crossing_exact(pf, pe, pi, cal, head, link, large_ids, counters, prm, i, s)
        return
    stream(pf, i, s)
    d = pi[i, CROSS_DIR]
    move_to_neighbour(pf, pi, head, link, prm, i, d)
    counters[C_CROSSINGS] += 1
    scheduler.predict_after_crossing(pf, pe, pi, cal, head, link, large_ids, prm, i, s, d,
                                     pair_ds, event_time)


@kernel(inline=True)
def _kick(pf, pe, pi, head, link, large_ids, counters, accum, prm, i, s, rng):
    """Stochastic kick started by i; returns the pair-kick partner (-1 for a single kick)."""
    j = -1
    forced.move(pf, pi, prm, i, s)
    dpx = prm.kick_amplitude * rng.standard_normal()
    dpz = prm.kick_amplitude * rng.standard_normal()
    accum[F_KICK_ENERGY] += apply_impulse(pf, pe, link, prm, i, s, dpx, dpz)
    counters[C_KICKS] += 1
    if prm.kick_mode == 2:
        if forced.exact(prm):
            for q in large_ids:  # the partner search reads positions along straight lines
                forced.move(pf, pi, prm, q, s)
        j, fallback = choose_partner(pf, pi, head, link, large_ids, prm, i, s, rng)
        if fallback:
            counters[C_KICK_FALLBACK] += 1
        forced.move(pf, pi, prm, j, s)
        accum[F_KICK_ENERGY] += apply_impulse(pf, pe, link, prm, j, s, -dpx, -dpz)
    pe[i, KICK_T] += prm.kick_mean_interval * rng.standard_exponential()
    pe[i, KICK_S] = s_of_t(pe[i, KICK_T], prm.gamma)
    return j


@kernel(inline=True)
def _force_kick(pf, pe, pi, link, force, counters, accum, prm, i, s):
    stream(pf, i, s)
    dpx = force[i, 0] * prm.force_interval
    dpz = force[i, 1] * prm.force_interval
    apply_impulse(pf, pe, link, prm, i, s, dpx, dpz)
    accum[F_FORCE_IMPULSE_X] += dpx
    accum[F_FORCE_IMPULSE_Z] += dpz
    counters[C_FORCE_KICKS] += 1
    pe[i, FORCE_T] += prm.force_interval
    pe[i, FORCE_S] = s_of_t(pe[i, FORCE_T], prm.gamma)


# ----------------------------------------------------------------------------- the loop
# The event loop is scheduler.advance; these adapt the handlers above to its Dynamics. Each
# handler is one compiled function taking the World by address (addresses.py) and, from
# advance, the Params by reference (_jit.by_ref): a call copies the 22 words of the
# Addresses and one pointer onto the stack, not every array's descriptor and the 25
# Params (~100 words for the prediction).
@kernel
def _predict_at(a, prm, i, s):
    w = addresses.world(a)
    predict(w.pf, w.pe, w.pi, w.cal, w.head, w.link, w.large_ids, prm, i, s)


@kernel
def _pair_collision_at(a, prm, i, j, s):
    w = addresses.world(a)
    _pair_collision(w.pf, w.pe, w.pi, w.link, w.counters, w.accum, w.pairs, prm, i, j, s)


@kernel
def _wall_collision_at(a, prm, i, code, s):
    w = addresses.world(a)
    _wall_collision(w.pf, w.pe, w.pi, w.link, w.counters, w.accum, prm, i, code, s)


@kernel
def _crossing_at(a, prm, i, s):
    w = addresses.world(a)
    _crossing(w.pf, w.pe, w.pi, w.cal, w.head, w.link, w.large_ids, w.counters, prm, i, s)


@kernel
def _kick_at(a, prm, i, s, rng):
    w = addresses.world(a)
    return _kick(w.pf, w.pe, w.pi, w.head, w.link, w.large_ids, w.counters, w.accum, prm, i,
                 s, rng)


@kernel
def _force_kick_at(a, prm, i, s):
    w = addresses.world(a)
    _force_kick(w.pf, w.pe, w.pi, w.link, w.force, w.counters, w.accum, prm, i, s)


@kernel(inline=True)
def _predict_w(w, prm, i, s):
    _predict_at(addresses.of(w), prm, i, s)


@kernel(inline=True)
def _move_w(w, prm, i, s):
    forced.move(w.pf, w.pi, prm, i, s)


@kernel(inline=True)
def _pair_collision_w(w, prm, i, j, s):
    _pair_collision_at(addresses.of(w), prm, i, j, s)


@kernel(inline=True)
def _wall_collision_w(w, prm, i, code, s):
    _wall_collision_at(addresses.of(w), prm, i, code, s)


@kernel(inline=True)
def _crossing_w(w, prm, i, s):
    _crossing_at(addresses.of(w), prm, i, s)


@kernel(inline=True)
def _system_event(w, prm, i, s, rng):
    """A stochastic kick (returns the pair-kick partner or -1), else the force's kick: the
    paper's force kick, or under the exact force a pressed contact's kick."""
    if s == w.pe[i, KICK_S]:
        return _kick_at(addresses.of(w), prm, i, s, rng)
    if forced.exact(prm):
        forced.pressed_kick(w.pf, w.pe, w.pi, w.link, w.counters, prm, i, s)
    else:
        _force_kick_at(addresses.of(w), prm, i, s)
    return -1


@kernel(inline=True)
def _real_time(prm, s):
    return t_of_s(s, prm.gamma)


@kernel(inline=True)
def _clear(w, prm, i):
    """No collision or crossing scheduled; the kick and force slots from their real times."""
    pe = w.pe
    pe[i, COLL_S] = INF
    pe[i, CROSS_S] = INF
    pe[i, KICK_S] = s_of_t(pe[i, KICK_T], prm.gamma)
    pe[i, FORCE_S] = s_of_t(pe[i, FORCE_T], prm.gamma)


@kernel(inline=True)
def _dynamics():
    """Free flight with friction in rescaled time s, kicks and the pulled intruder."""
    return scheduler.Dynamics(_predict_w, _move_w, _pair_collision_w, _wall_collision_w,
                              _crossing_w, _system_event, _real_time, scheduler.never_halt,
                              _clear)


@kernel
def advance(w, prm, rng, s_end, max_events, watch_events, max_event_rate):
    """Process events with rescaled time < s_end (scheduler.advance).

    Returns (status, s_reached, events_done). Stops early after ``max_events`` events
    (ST_BUDGET; call again) or when more than ``max_event_rate`` events per unit real time
    occur over a window of ``watch_events`` events (ST_WATCHDOG).
    """
    # the Params by reference: one word per handler call, not 25 (_jit.ParamsRef)
    return scheduler.advance(w, by_ref(prm), _dynamics(), rng, s_end, max_events,
                             watch_events, max_event_rate, 0.0)


# ----------------------------------------------------------------------------- epochs
@kernel(inline=True)
def _rescale_s(x, s_e, f):
    """Rescaled time x of the old epoch in the epoch starting at s_e (f = decay(s_e))."""
    if x == INF:
        return INF
    y = (x - s_e) / f
    return y if y > 0.0 else 0.0


@kernel
def rebase(w, prm, s_e):
    """Start a new epoch at rescaled time s_e: stream everyone to s_e, turn scaled velocities
    into true ones, shift every stored time. Event order is preserved; the calendar is rebuilt."""
    pf = w.pf
    pe = w.pe
    f = decay(s_e, prm.gamma)
    t_e = t_of_s(s_e, prm.gamma)
    n = pf.shape[0]
    cal = w.cal
    for i in range(n):
        forced.move(pf, w.pi, prm, i, s_e)  # a forced particle's u(s_e) includes the force
        pf[i, UX] *= f
        pf[i, UZ] *= f
        pf[i, SCLOCK] = 0.0
        last = pe[i, LAST_COLL]
        if last != -INF:
            # keep it only while the TC guard could still see it
            if prm.tc_s > 0.0 and s_e - last < (1.0 - prm.gamma * last) * prm.tc_s:
                pe[i, LAST_COLL] = (last - s_e) / f
            else:
                pe[i, LAST_COLL] = -INF
        pe[i, COLL_S] = _rescale_s(pe[i, COLL_S], s_e, f)
        pe[i, CROSS_S] = _rescale_s(pe[i, CROSS_S], s_e, f)
        pe[i, KICK_T] -= t_e
        pe[i, KICK_S] = s_of_t(pe[i, KICK_T], prm.gamma)
        pe[i, FORCE_T] -= t_e
        pe[i, FORCE_S] = s_of_t(pe[i, FORCE_T], prm.gamma)
        blocks.set_key_only(cal, i, scheduler.earliest(pe, i))
    blocks.rebuild(cal, blocks.PER_BLOCK, blocks.HORIZON)
    if forced.exact(prm):  # the impulse F t of the exact force over the epoch just ended
        for j in w.large_ids:
            w.accum[F_FORCE_IMPULSE_X] += prm.exact_force_x * t_e
            w.accum[F_FORCE_IMPULSE_Z] += prm.exact_force_z * t_e
            if w.pi[j, PRESSED] != 0:  # completed to F t_e, then on its exact path again
                forced.release(pf, pe, w.pi, w.link, prm, j, 0.0)
                _predict_w(w, prm, j, 0.0)


@kernel
def start(w, prm):
    """Build cells and predict every particle's events (scheduler.start; KICK_T and FORCE_T
    already set); all particles must be at clock 0 with true velocities."""
    build_cells(w.pf, w.pi, w.head, w.link, prm)
    scheduler.start(w, prm, _dynamics())
