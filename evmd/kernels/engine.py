"""The engine's dynamics on the event loop of scheduler.py: prediction, the event handlers
and epoch rebasing, all inside numba.

Scheme (the standard fast design for hard-disk EDMD; the loop, the calendar, lazy
invalidation and the strip scan after a crossing are scheduler.py's):
* one scheduled event per particle, the earliest of: pair/wall collision, cell crossing,
  stochastic kick, force kick; a tournament tree orders them (calendar.py);
* lazy invalidation: a pair event stores the partner's COUNT; if the partner's velocity
  changed since, the event is stale and only triggers a new prediction for its owner;
* delayed states: a particle is streamed only when it takes part in an event; predictions read
  partners' positions extrapolated along their free flight;
* after a cell crossing only the newly adjacent strip of cells is scanned;
* everything runs in the rescaled time s of dynamics.py, so the loop is free of exp/log.

Invariant: every future event of a pair whose trajectories are unchanged is stored in the slot
of the pair member that was predicted last, or an earlier event of that member is stored there.
Under the exact force a disk tests the intruder only up to the intruder's next event, so for
that pair the earlier event may be the intruder's (docs/engine.md, the exact force).
"""

import math

import numpy as np

from . import calendar, scheduler
from .boundaries import minimum_image, reflect
from .cells import (
    block_of, move_to_neighbour, outside_window, wrap, scan_block, scan_neighbours, scan_strip,
)
from .driving import apply_impulse, choose_partner
from .dynamics import (
    decay, ds_to_tau, event_s, flight_E, forced_interval_exit_tau, forced_pair_tau,
    forced_position_at, forced_stream, pair_contact_ds_before, s_of_t, stream, t_of_s,
    tau_to_ds, wall_contact_ds,
)
from .interactions import collide, wall_restitution_for
from .layout import (
    C_COLLISIONS, C_CROSSINGS, C_FORCE_KICKS, C_GUARDED, C_KICK_FALLBACK, C_KICKS,
    C_PRESSED_CONTACTS, C_PRESSED_KICKS, C_WALL, CELL, COLL_S, COUNT, CROSS_DIR, CROSS_S,
    F_FORCE_IMPULSE_X, F_FORCE_IMPULSE_Z, F_KICK_ENERGY, F_VIRIAL, F_WALL_IMPULSE, FORCE_S,
    FORCE_T, INV_MASS, KICK_S, KICK_T, LARGE, LAST_COLL, MASS, NO_PARTNER, NXT, PRESSED,
    PRESSED_HIT, RADIUS, SCLOCK, SPECIES, UX, UZ, WALL_XHI, WALL_XLO, WALL_ZHI, WALL_ZLO, X, Z,
)
from ._jit import kernel

INF = np.inf


# ----------------------------------------------------------------------------- prediction
@kernel(inline=True)
def _pair_ds(pf, prm, j, s, xi, zi, uxi, uzi, ri, best):
    """Contact delay (rescaled) of a disk at (xi, zi) with scaled velocity (uxi, uzi) and
    radius ri at time s with disk j (extrapolated to s); inf if it cannot be < best
    (dynamics.pair_contact_ds_before)."""
    dsj = s - pf[j, SCLOCK]
    dx = minimum_image(xi - (pf[j, X] + pf[j, UX] * dsj), prm.lx, prm.periodic_x)
    dz = minimum_image(zi - (pf[j, Z] + pf[j, UZ] * dsj), prm.lz, prm.periodic_z)
    return pair_contact_ds_before(dx, dz, uxi - pf[j, UX], uzi - pf[j, UZ], ri + pf[j, RADIUS],
                                  best)


@kernel(inline=True)
def _event_time(prm, s, ds):
    """Event time (rescaled s) of an event ds (rescaled) after s: dynamics.event_s."""
    return event_s(s, ds, prm.gamma)


@kernel(inline=True)
def _store_collision(pe, pi, link, prm, i, s, best, bestj):
    scheduler.store_collision(pe, pi, link, i, event_s(s, best, prm.gamma), bestj)


@kernel(inline=True)
def _store_crossing(pf, pe, pi, prm, i, s):
    scheduler.store_crossing(pf, pe, pi, prm, i, s, _event_time)


@kernel
def predict(pf, pe, pi, cal, head, link, large_ids, prm, i, s):
    """All events of particle i (already streamed to s): walls, cells, large particles."""
    if _exact(prm):
        _predict_exact(pf, pe, pi, cal, head, link, large_ids, prm, i, s)
        return
    if prm.prefetch >= 1:
        calendar.prefetch_path(cal, i, 6)  # climbed at the end, by scheduler.set_key
    best = INF
    bestj = NO_PARTNER
    x = pf[i, X]
    z = pf[i, Z]
    r = pf[i, RADIUS]
    if not prm.periodic_x:
        ds = wall_contact_ds(x, pf[i, UX], r, prm.lx)
        if ds < best:
            best = ds
            bestj = WALL_XLO if pf[i, UX] < 0.0 else WALL_XHI
    if not prm.periodic_z:
        ds = wall_contact_ds(z, pf[i, UZ], r, prm.lz)
        if ds < best:
            best = ds
            bestj = WALL_ZLO if pf[i, UZ] < 0.0 else WALL_ZHI
    best, bestj = scan_neighbours(pf, pi, head, link, large_ids, prm, i, s, best, bestj, _pair_ds)
    _store_collision(pe, pi, link, prm, i, s, best, bestj)
    _store_crossing(pf, pe, pi, prm, i, s)
    scheduler.set_key(pe, cal, i)


# ----------------------------------------------------------------------------- exact force
# Large particles under the exact constant force (Params.exact_force_x/z; docs/engine.md):
# their paths bend, so every prediction that involves one goes through dynamics' forced_*
# primitives. Fluid disks stay straight in s and keep the scans above; only these functions and
# the branches calling them (predict, _crossing, _move) know about the force.
@kernel(inline=True)
def _exact(prm):
    """True if large particles fly under the exact constant force (force_model = "exact")."""
    return prm.exact_force_x != 0.0 or prm.exact_force_z != 0.0


@kernel(inline=True)
def _force_accel(pf, pi, prm, j):
    """Acceleration F/m [R_s/time^2] the exact force gives particle j (0 for a fluid disk),
    whether it acts continuously or, in a pressed contact, in impulses."""
    if pi[j, LARGE] == 0:
        return 0.0, 0.0
    return prm.exact_force_x * pf[j, INV_MASS], prm.exact_force_z * pf[j, INV_MASS]


@kernel(inline=True)
def _accel(pf, pi, prm, j):
    """Acceleration of large particle j along its path between events [R_s/time^2]: F/m, or
    0 in a pressed contact (the force then arrives in impulses, _pressed_kick)."""
    if pi[j, PRESSED] != 0:
        return 0.0, 0.0
    return _force_accel(pf, pi, prm, j)


@kernel(inline=True)
def _move(pf, pi, prm, i, s):
    """Stream particle i to s: on its straight line in s, or, a large particle under the exact
    force, on its exact path (the force included in its scaled velocity)."""
    if _exact(prm) and pi[i, LARGE] != 0:
        ax, az = _accel(pf, pi, prm, i)
        forced_stream(pf, i, s, ax, az, prm.gamma)
    else:
        stream(pf, i, s)


@kernel(inline=True)
def _scan_large_exact(pf, pe, pi, large_ids, prm, i, s, xi, zi, uxi, uzi, axi, azi, ri, cap_s):
    """Earliest contact (absolute s, partner) of particle i, at (xi, zi) with scaled velocity
    (uxi, uzi) and acceleration (axi, azi) at s, with the (forced) large particles.

    Searched up to cap_s, an event of i that re-predicts its large-particle contacts, and up to
    the partner's own next event: every event of a forced particle predicts it anew against
    the disks of its window and all large particles, so a contact beyond it is found then
    (a disk outside that window cannot touch it before one of them crosses a cell).

    A fluid disk outside j's window is therefore skipped: cap_s is at most its own next
    crossing and j's next event at most j's, so the search would return none (bitwise the
    same run, without the bent-path test that most disk predictions would otherwise pay)."""
    best = INF
    bestj = NO_PARTNER
    disk = pi[i, LARGE] == 0
    for j in large_ids:
        if j == i:
            continue
        if disk and outside_window(pi, prm, i, j):
            continue
        cap = min(cap_s, best, scheduler.earliest(pe, j))
        if cap <= s:
            continue
        sc = _large_contact_s(pf, pi, prm, j, s, xi, zi, uxi, uzi, axi, azi, ri, cap)
        if sc < best:
            best = sc
            bestj = j
    return best, bestj


@kernel
def _large_contact_s(pf, pi, prm, j, s, xi, zi, uxi, uzi, axi, azi, ri, cap):
    """First contact (absolute s, inf: none before cap) of a particle at (xi, zi), scaled
    velocity (uxi, uzi), acceleration (axi, azi) and radius ri at s with large particle j
    along its path. Out of line: the disk's prediction that inlines _scan_large_exact reaches
    it only inside j's window."""
    g = prm.gamma
    f = 1.0 - g * s
    ajx, ajz = _accel(pf, pi, prm, j)
    xj, zj, uxj, uzj = forced_position_at(pf, j, s, ajx, ajz, g)
    dx = minimum_image(xi - xj, prm.lx, prm.periodic_x)
    dz = minimum_image(zi - zj, prm.lz, prm.periodic_z)
    tau = forced_pair_tau(dx, dz, (uxi - uxj) * f, (uzi - uzj) * f, axi - ajx, azi - ajz,
                          ri + pf[j, RADIUS], g, (cap - s) / f)
    return s + tau_to_ds(tau, s, g) if tau < INF else INF


@kernel
def _predict_forced(pf, pe, pi, cal, head, link, large_ids, prm, i, s):
    """All events of forced large particle i (streamed to s), all in real time tau from s: its
    cell crossing and walls (first exit of an interval by the 1-D forced flight), contacts with
    the disks of its window and with the other large particles. With friction the crossing slot
    holds a re-prediction (direction -1) at most 1/gamma ahead, so that no stored time comes
    near s = 1/gamma, where rescaled time loses its resolution."""
    g = prm.gamma
    f = 1.0 - g * s
    ax, az = _accel(pf, pi, prm, i)
    x = pf[i, X]
    z = pf[i, Z]
    vx = pf[i, UX] * f
    vz = pf[i, UZ] * f
    r = pf[i, RADIUS]
    c = pi[i, CELL]
    cx = c % prm.ncx
    cz = c // prm.ncx
    tx, sx = forced_interval_exit_tau(x, vx, ax, cx * prm.wx, (cx + 1) * prm.wx,
                                      prm.periodic_x or cx > 0,
                                      prm.periodic_x or cx < prm.ncx - 1, g)
    tz, sz = forced_interval_exit_tau(z, vz, az, cz * prm.wz, (cz + 1) * prm.wz,
                                      prm.periodic_z or cz > 0,
                                      prm.periodic_z or cz < prm.ncz - 1, g)
    tc = tx
    d = sx
    if tz < tc:
        tc = tz
        d = 2 + sz
    if tc == INF:
        d = -1
    if g > 0.0 and tc > 1.0 / g:
        tc = 1.0 / g
        d = -1
    bt = INF
    bj = NO_PARTNER
    if not prm.periodic_x:
        t, side = forced_interval_exit_tau(x, vx, ax, r, prm.lx - r, True, True, g)
        if t < bt:
            bt = t
            bj = WALL_XLO if side == 0 else WALL_XHI
    if not prm.periodic_z:
        t, side = forced_interval_exit_tau(z, vz, az, r, prm.lz - r, True, True, g)
        if t < bt:
            bt = t
            bj = WALL_ZLO if side == 0 else WALL_ZHI
    cap = min(tc, ds_to_tau(min(pe[i, KICK_S], pe[i, FORCE_S]) - s, s, g))
    lam = flight_E(min(bt, cap), g)  # the horizon as E(tau), as forced_pair_tau takes it
    xlo, xhi, xw, zlo, zhi, zw = block_of(pi, prm, i)
    for kz in range(zlo, zhi + 1):
        ccz = wrap(kz, prm.ncz) if zw else kz
        for kx in range(xlo, xhi + 1):
            ccx = wrap(kx, prm.ncx) if xw else kx
            j = head[ccx + prm.ncx * ccz]
            while j >= 0:
                dsj = s - pf[j, SCLOCK]
                dx = minimum_image(x - (pf[j, X] + pf[j, UX] * dsj), prm.lx, prm.periodic_x)
                dz = minimum_image(z - (pf[j, Z] + pf[j, UZ] * dsj), prm.lz, prm.periodic_z)
                t = forced_pair_tau(dx, dz, vx - pf[j, UX] * f, vz - pf[j, UZ] * f, ax, az,
                                    r + pf[j, RADIUS], g, lam)
                if t < bt:
                    bt = t
                    bj = j
                    lam = flight_E(min(bt, cap), g)
                j = link[j, NXT]
    sb = s + tau_to_ds(bt, s, g)
    sl, jl = _scan_large_exact(pf, pe, pi, large_ids, prm, i, s, x, z, pf[i, UX], pf[i, UZ],
                               ax, az, r, min(sb, s + tau_to_ds(cap, s, g)))
    if sl < sb:
        sb = sl
        bj = jl
    scheduler.store_collision(pe, pi, link, i, sb, bj)
    pe[i, CROSS_S] = s + tau_to_ds(tc, s, g)
    pi[i, CROSS_DIR] = d
    scheduler.set_key(pe, cal, i)


@kernel(inline=True)
def _predict_exact(pf, pe, pi, cal, head, link, large_ids, prm, i, s):
    """predict() when large particles fly under the exact force: a fluid disk scans its cell
    block as usual and tests the large particles along their exact paths, up to its next event
    of another kind (which tests them again); a forced particle: _predict_forced."""
    if prm.prefetch >= 1:
        calendar.prefetch_path(cal, i, 6)
    if pi[i, LARGE] != 0:
        _predict_forced(pf, pe, pi, cal, head, link, large_ids, prm, i, s)
        return
    best = INF
    bestj = NO_PARTNER
    x = pf[i, X]
    z = pf[i, Z]
    r = pf[i, RADIUS]
    if not prm.periodic_x:
        ds = wall_contact_ds(x, pf[i, UX], r, prm.lx)
        if ds < best:
            best = ds
            bestj = WALL_XLO if pf[i, UX] < 0.0 else WALL_XHI
    if not prm.periodic_z:
        ds = wall_contact_ds(z, pf[i, UZ], r, prm.lz)
        if ds < best:
            best = ds
            bestj = WALL_ZLO if pf[i, UZ] < 0.0 else WALL_ZHI
    xlo, xhi, xw, zlo, zhi, zw = block_of(pi, prm, i)
    best, bestj = scan_block(pf, pi, head, link, prm, i, s, xlo, xhi, xw, zlo, zhi, zw, best,
                             bestj, _pair_ds)
    _store_crossing(pf, pe, pi, prm, i, s)
    sb = event_s(s, best, prm.gamma)
    if sb == INF:
        bestj = NO_PARTNER
    sl, jl = _scan_large_exact(pf, pe, pi, large_ids, prm, i, s, x, z, pf[i, UX], pf[i, UZ],
                               0.0, 0.0, r, min(sb, pe[i, CROSS_S], pe[i, KICK_S]))
    if sl < sb:
        sb = sl
        bestj = jl
    scheduler.store_collision(pe, pi, link, i, sb, bestj)
    scheduler.set_key(pe, cal, i)


@kernel(inline=True)
def _crossing_exact(pf, pe, pi, cal, head, link, large_ids, counters, prm, i, s):
    """Cell crossing (or, direction -1, a re-prediction) under the exact force. A forced
    particle predicts all its events anew; a fluid disk scans the new strip and the large
    particles (up to its next event of another kind)."""
    d = pi[i, CROSS_DIR]
    if pi[i, LARGE] != 0:
        _move(pf, pi, prm, i, s)
        if d >= 0:
            move_to_neighbour(pf, pi, head, link, prm, i, d)
            counters[C_CROSSINGS] += 1
        _predict_forced(pf, pe, pi, cal, head, link, large_ids, prm, i, s)
        return
    stream(pf, i, s)
    move_to_neighbour(pf, pi, head, link, prm, i, d)
    counters[C_CROSSINGS] += 1
    best, bestj = scan_strip(pf, pi, head, link, prm, i, s, d, INF, NO_PARTNER, _pair_ds)
    _store_crossing(pf, pe, pi, prm, i, s)
    sb = event_s(s, best, prm.gamma)
    sl, jl = _scan_large_exact(pf, pe, pi, large_ids, prm, i, s, pf[i, X], pf[i, Z], pf[i, UX],
                               pf[i, UZ], 0.0, 0.0, pf[i, RADIUS],
                               min(sb, pe[i, COLL_S], pe[i, CROSS_S], pe[i, KICK_S]))
    if sl < sb:
        sb = sl
        bestj = jl
    if sb < pe[i, COLL_S]:
        scheduler.store_collision(pe, pi, link, i, sb, bestj)
    scheduler.set_key(pe, cal, i)


# ----------------------------------------------------------------------------- pressed contacts
# Under the exact force an intruder pressing a disk (or a wall) ahead of it would re-collide
# ever faster, like a ball bouncing under gravity (docs/driving.md). A collision after which
# the force would bring the pair together again within pressed_interval (free flight: after
# 2 g_n/|a_n|, g_n the separating normal speed, a_n < 0 the force's relative normal
# acceleration) starts a pressed contact: the forced particle flies straight and takes the
# force as impulses F Delta t at t_in + (k - 1/2) Delta t (the paper's kicks, midpoint rule),
# until it has flown one interval without a collision; then, and at every epoch end, the
# impulse F (t - t_in - k Delta t) completes the force's impulse to F (t - t_in) exactly and
# the exact path resumes. A mode change happens only at an event of the particle, after which
# it is predicted anew (its COUNT changed), as after a collision.
@kernel(inline=True)
def _meets_again(prm, gn, an):
    """True if a pair separating at true normal speed gn [R_s/time] under relative normal
    acceleration an [R_s/time^2] (< 0: pressed together) meets again within pressed_interval
    (without friction, which only brings it back sooner)."""
    return an < 0.0 and 2.0 * gn < -an * prm.pressed_interval


@kernel(inline=True)
def _enter_pressed(pe, pi, counters, prm, q, s):
    """Particle q (streamed to s, at its exact path's velocity) starts a pressed contact."""
    pi[q, PRESSED] = 1
    pi[q, PRESSED_HIT] = 1
    pe[q, FORCE_T] = t_of_s(s, prm.gamma) + 0.5 * prm.pressed_interval
    pe[q, FORCE_S] = s_of_t(pe[q, FORCE_T], prm.gamma)
    counters[C_PRESSED_CONTACTS] += 1


@kernel(inline=True)
def _pressed_collided(pe, pi, counters, prm, q, s, pressed):
    """After a collision of large particle q: a pressed contact goes on, or starts."""
    if pi[q, PRESSED] != 0:
        pi[q, PRESSED_HIT] = 1
    elif pressed:
        _enter_pressed(pe, pi, counters, prm, q, s)


@kernel
def _pressed_after_pair(pf, pe, pi, counters, prm, i, j, s, dx, dz):
    """Pressed-contact bookkeeping after the collision of i and j (one of them large; dx, dz =
    r_i - r_j at contact, velocities already changed)."""
    r = math.sqrt(dx * dx + dz * dz)
    nx = dx / r
    nz = dz / r
    f = decay(s, prm.gamma)
    gn = ((pf[i, UX] - pf[j, UX]) * nx + (pf[i, UZ] - pf[j, UZ]) * nz) * f
    aix, aiz = _force_accel(pf, pi, prm, i)
    ajx, ajz = _force_accel(pf, pi, prm, j)
    pressed = _meets_again(prm, gn, (aix - ajx) * nx + (aiz - ajz) * nz)
    if pi[i, LARGE] != 0:
        _pressed_collided(pe, pi, counters, prm, i, s, pressed)
    if pi[j, LARGE] != 0:
        _pressed_collided(pe, pi, counters, prm, j, s, pressed)


@kernel
def _pressed_after_wall(pf, pe, pi, counters, prm, i, s, axis, low):
    """Pressed-contact bookkeeping after large particle i bounced off a wall (``low``: the wall
    at 0 of ``axis``; velocity already reflected)."""
    inward = 1.0 if low else -1.0
    ax, az = _force_accel(pf, pi, prm, i)
    a = ax if axis == 0 else az
    gn = pf[i, UX + axis] * inward * decay(s, prm.gamma)
    _pressed_collided(pe, pi, counters, prm, i, s, _meets_again(prm, gn, a * inward))


@kernel(inline=True)
def _release(pf, pe, pi, link, prm, i, s):
    """End the pressed contact of i (streamed to s): the impulse F (t - FORCE_T + Delta t/2)
    = F (t - t_in - k Delta t) after k kicks makes the force's impulse since t_in F (t - t_in)
    exactly (it is in [-F Delta t/2, F Delta t/2)); i is back on its exact path."""
    c = t_of_s(s, prm.gamma) - pe[i, FORCE_T] + 0.5 * prm.pressed_interval
    apply_impulse(pf, pe, link, prm, i, s, prm.exact_force_x * c, prm.exact_force_z * c)
    pe[i, FORCE_T] = INF
    pe[i, FORCE_S] = INF
    pi[i, PRESSED] = 0
    pi[i, PRESSED_HIT] = 0


@kernel
def _pressed_kick(pf, pe, pi, link, counters, prm, i, s):
    """The force's impulse F Delta t to particle i in a pressed contact, or, if i has not
    collided since the last one, the end of the contact (_release: then the half kick)."""
    stream(pf, i, s)  # straight: no continuous force in a pressed contact
    if pi[i, PRESSED_HIT] == 0:
        _release(pf, pe, pi, link, prm, i, s)
        return
    pi[i, PRESSED_HIT] = 0
    dt = prm.pressed_interval
    apply_impulse(pf, pe, link, prm, i, s, prm.exact_force_x * dt, prm.exact_force_z * dt)
    counters[C_PRESSED_KICKS] += 1
    pe[i, FORCE_T] += dt
    pe[i, FORCE_S] = s_of_t(pe[i, FORCE_T], prm.gamma)


# ----------------------------------------------------------------------------- event handlers
@kernel
def _pair_collision(pf, pe, pi, link, counters, accum, pairs, prm, i, j, s):
    _move(pf, pi, prm, i, s)
    _move(pf, pi, prm, j, s)
    dx = minimum_image(pf[i, X] - pf[j, X], prm.lx, prm.periodic_x)
    dz = minimum_image(pf[i, Z] - pf[j, Z], prm.lz, prm.periodic_z)
    impulse, guarded = collide(pf, pe, i, j, s, dx, dz, prm)
    if _exact(prm) and prm.pressed_interval < INF and (pi[i, LARGE] != 0 or pi[j, LARGE] != 0):
        _pressed_after_pair(pf, pe, pi, counters, prm, i, j, s, dx, dz)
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


@kernel
def _wall_collision(pf, pe, pi, link, counters, accum, prm, i, code, s):
    _move(pf, pi, prm, i, s)
    axis = 0 if (code == WALL_XLO or code == WALL_XHI) else 1
    u = pf[i, UX + axis]
    outward = u > 0.0 if (code == WALL_XHI or code == WALL_ZHI) else u < 0.0
    if outward:
        f = decay(s, prm.gamma)
        eps, guarded = wall_restitution_for(pf, pe, i, s, u * f, prm)
        du = reflect(pf, i, axis, eps)
        accum[F_WALL_IMPULSE] += pe[i, MASS] * du * f
        if _exact(prm) and prm.pressed_interval < INF and pi[i, LARGE] != 0:
            _pressed_after_wall(pf, pe, pi, counters, prm, i, s, axis,
                                code == WALL_XLO or code == WALL_ZLO)
        counters[C_WALL] += 1
        if guarded:
            counters[C_GUARDED] += 1
        pe[i, LAST_COLL] = s
        link[i, COUNT] += 1


@kernel
def _crossing(pf, pe, pi, cal, head, link, large_ids, counters, prm, i, s):
    if _exact(prm):
        _crossing_exact(pf, pe, pi, cal, head, link, large_ids, counters, prm, i, s)
        return
    stream(pf, i, s)
    d = pi[i, CROSS_DIR]
    move_to_neighbour(pf, pi, head, link, prm, i, d)
    counters[C_CROSSINGS] += 1
    scheduler.predict_after_crossing(pf, pe, pi, cal, head, link, large_ids, prm, i, s, d,
                                     _pair_ds, _event_time)


@kernel
def _kick(pf, pe, pi, head, link, large_ids, counters, accum, prm, i, s, rng):
    """Stochastic kick started by i; returns the pair-kick partner (-1 for a single kick)."""
    j = -1
    _move(pf, pi, prm, i, s)
    dpx = prm.kick_amplitude * rng.standard_normal()
    dpz = prm.kick_amplitude * rng.standard_normal()
    accum[F_KICK_ENERGY] += apply_impulse(pf, pe, link, prm, i, s, dpx, dpz)
    counters[C_KICKS] += 1
    if prm.kick_mode == 2:
        if _exact(prm):
            for q in large_ids:  # the partner search reads positions along straight lines
                _move(pf, pi, prm, q, s)
        j, fallback = choose_partner(pf, pi, head, link, large_ids, prm, i, s, rng)
        if fallback:
            counters[C_KICK_FALLBACK] += 1
        _move(pf, pi, prm, j, s)
        accum[F_KICK_ENERGY] += apply_impulse(pf, pe, link, prm, j, s, -dpx, -dpz)
    pe[i, KICK_T] += prm.kick_mean_interval * rng.standard_exponential()
    pe[i, KICK_S] = s_of_t(pe[i, KICK_T], prm.gamma)
    return j


@kernel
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
# The event loop is scheduler.advance; these adapt the handlers above to its Dynamics.
@kernel(inline=True)
def _predict_w(w, prm, i, s):
    predict(w.pf, w.pe, w.pi, w.cal, w.head, w.link, w.large_ids, prm, i, s)


@kernel(inline=True)
def _move_w(w, prm, i, s):
    _move(w.pf, w.pi, prm, i, s)


@kernel(inline=True)
def _pair_collision_w(w, prm, i, j, s):
    _pair_collision(w.pf, w.pe, w.pi, w.link, w.counters, w.accum, w.pairs, prm, i, j, s)


@kernel(inline=True)
def _wall_collision_w(w, prm, i, code, s):
    _wall_collision(w.pf, w.pe, w.pi, w.link, w.counters, w.accum, prm, i, code, s)


@kernel(inline=True)
def _crossing_w(w, prm, i, s):
    _crossing(w.pf, w.pe, w.pi, w.cal, w.head, w.link, w.large_ids, w.counters, prm, i, s)


@kernel(inline=True)
def _system_event(w, prm, i, s, rng):
    """A stochastic kick (returns the pair-kick partner or -1), else the force's kick: the
    paper's force kick, or under the exact force a pressed contact's kick."""
    if s == w.pe[i, KICK_S]:
        return _kick(w.pf, w.pe, w.pi, w.head, w.link, w.large_ids, w.counters, w.accum, prm,
                     i, s, rng)
    if _exact(prm):
        _pressed_kick(w.pf, w.pe, w.pi, w.link, w.counters, prm, i, s)
    else:
        _force_kick(w.pf, w.pe, w.pi, w.link, w.force, w.counters, w.accum, prm, i, s)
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
    return scheduler.advance(w, prm, _dynamics(), rng, s_end, max_events, watch_events,
                             max_event_rate, 0.0)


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
    into true ones, shift every stored time. Event order is preserved; the tree is rebuilt."""
    pf = w.pf
    pe = w.pe
    f = decay(s_e, prm.gamma)
    t_e = t_of_s(s_e, prm.gamma)
    n = pf.shape[0]
    for i in range(n):
        _move(pf, w.pi, prm, i, s_e)  # a forced particle's u(s_e) includes the force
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
        calendar.set_leaf(w.cal, i, scheduler.earliest(pe, i))
    calendar.build(w.cal, n)
    if _exact(prm):  # the impulse F t of the exact force over the epoch just ended
        for j in w.large_ids:
            w.accum[F_FORCE_IMPULSE_X] += prm.exact_force_x * t_e
            w.accum[F_FORCE_IMPULSE_Z] += prm.exact_force_z * t_e
            if w.pi[j, PRESSED] != 0:  # completed to F t_e, then on its exact path again
                _release(pf, pe, w.pi, w.link, prm, j, 0.0)
                predict(pf, pe, w.pi, w.cal, w.head, w.link, w.large_ids, prm, j, 0.0)


@kernel
def start(w, prm):
    """Build cells and predict every particle's events (scheduler.start; KICK_T and FORCE_T
    already set); all particles must be at clock 0 with true velocities."""
    scheduler.start(w, prm, _dynamics())
