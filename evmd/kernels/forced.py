"""The pulled intruder under the exact constant force (force_model = "exact"): bent paths and
pressed contacts, as the engine's dynamics sees them (docs/engine.md, "The exact force").

Large particles under the exact force (Params.exact_force_x/z) fly on bent paths, so every
prediction that involves one goes through dynamics.py's forced_* primitives; fluid disks stay
straight in s and keep the engine's scans. engine.py calls this module from its prediction,
crossing, collision and rebase code, behind ``exact(prm)``; force_model = "kicks" never
reaches it (the paper's scheme bit for bit).
"""

import math

import numpy as np

from . import blocks, scheduler
from .boundaries import minimum_image
from .cells import block_of, move_to_neighbour, outside_window, scan_block, scan_strip, wrap
from .driving import apply_impulse
from .dynamics import (
    decay, ds_to_tau, event_s, event_time, flight_E, forced_interval_exit_tau, forced_pair_tau,
    forced_position_at, forced_stream, pair_ds, s_of_t, stream, t_of_s, tau_to_ds, walls_ds,
)
from .layout import (
    C_CROSSINGS, C_PRESSED_CONTACTS, C_PRESSED_KICKS, CELL, COLL_S, CROSS_DIR, CROSS_S,
    FORCE_S, FORCE_T, INV_MASS, KICK_S, LARGE, NO_PARTNER, NXT, PRESSED, PRESSED_HIT, RADIUS,
    SCLOCK, UX, UZ, WALL_XHI, WALL_XLO, WALL_ZHI, WALL_ZLO, X, Z,
)
from ._jit import kernel

INF = np.inf


# ----------------------------------------------------------------------------- bent paths
@kernel(inline=True)
def exact(prm):
    """True if large particles fly under the exact constant force (force_model = "exact")."""
    return prm.exact_force_x != 0.0 or prm.exact_force_z != 0.0


@kernel(inline=True)
def force_accel(pf, pi, prm, j):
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
    return force_accel(pf, pi, prm, j)


@kernel(inline=True)
def move(pf, pi, prm, i, s):
    """Stream particle i to s: on its straight line in s, or, a large particle under the exact
    force, on its exact path (the force included in its scaled velocity)."""
    if exact(prm) and pi[i, LARGE] != 0:
        ax, az = _accel(pf, pi, prm, i)
        forced_stream(pf, i, s, ax, az, prm.gamma)
    else:
        stream(pf, i, s)


@kernel(inline=True)
def scan_large_exact(pf, pe, pi, large_ids, prm, i, s, xi, zi, uxi, uzi, axi, azi, ri, cap_s):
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
    sl, jl = scan_large_exact(pf, pe, pi, large_ids, prm, i, s, x, z, pf[i, UX], pf[i, UZ],
                               ax, az, r, min(sb, s + tau_to_ds(cap, s, g)))
    if sl < sb:
        sb = sl
        bj = jl
    scheduler.store_collision(pe, pi, link, i, sb, bj)
    pe[i, CROSS_S] = s + tau_to_ds(tc, s, g)
    pi[i, CROSS_DIR] = d
    scheduler.set_key(pe, cal, i)


@kernel(inline=True)
def predict_exact(pf, pe, pi, cal, head, link, large_ids, prm, i, s):
    """predict() when large particles fly under the exact force: a fluid disk scans its cell
    block as usual and tests the large particles along their exact paths, up to its next event
    of another kind (which tests them again); a forced particle: _predict_forced."""
    if prm.prefetch >= 1:
        blocks.prefetch(cal, i)
    if pi[i, LARGE] != 0:
        _predict_forced(pf, pe, pi, cal, head, link, large_ids, prm, i, s)
        return
    best, bestj = walls_ds(pf, prm, i)
    x = pf[i, X]
    z = pf[i, Z]
    r = pf[i, RADIUS]
    xlo, xhi, xw, zlo, zhi, zw = block_of(pi, prm, i)
    best, bestj = scan_block(pf, pi, head, link, NXT, prm, i, s, xlo, xhi, xw, zlo, zhi, zw,
                             best, bestj, pair_ds)
    scheduler.store_crossing(pf, pe, pi, prm, i, s, event_time)
    sb = event_s(s, best, prm.gamma)
    if sb == INF:
        bestj = NO_PARTNER
    sl, jl = scan_large_exact(pf, pe, pi, large_ids, prm, i, s, x, z, pf[i, UX], pf[i, UZ],
                               0.0, 0.0, r, min(sb, pe[i, CROSS_S], pe[i, KICK_S]))
    if sl < sb:
        sb = sl
        bestj = jl
    scheduler.store_collision(pe, pi, link, i, sb, bestj)
    scheduler.set_key(pe, cal, i)


@kernel(inline=True)
def crossing_exact(pf, pe, pi, cal, head, link, large_ids, counters, prm, i, s):
    """Cell crossing (or, direction -1, a re-prediction) under the exact force. A forced
    particle predicts all its events anew; a fluid disk scans the new strip and the large
    particles (up to its next event of another kind)."""
    d = pi[i, CROSS_DIR]
    if pi[i, LARGE] != 0:
        move(pf, pi, prm, i, s)
        if d >= 0:
            move_to_neighbour(pf, pi, head, link, prm, i, d)
            counters[C_CROSSINGS] += 1
        _predict_forced(pf, pe, pi, cal, head, link, large_ids, prm, i, s)
        return
    stream(pf, i, s)
    move_to_neighbour(pf, pi, head, link, prm, i, d)
    counters[C_CROSSINGS] += 1
    best, bestj = scan_strip(pf, pi, head, link, prm, i, s, d, INF, NO_PARTNER, pair_ds)
    scheduler.store_crossing(pf, pe, pi, prm, i, s, event_time)
    sb = event_s(s, best, prm.gamma)
    sl, jl = scan_large_exact(pf, pe, pi, large_ids, prm, i, s, pf[i, X], pf[i, Z], pf[i, UX],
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
def pressed_after_pair(pf, pe, pi, counters, prm, i, j, s, dx, dz):
    """Pressed-contact bookkeeping after the collision of i and j (one of them large; dx, dz =
    r_i - r_j at contact, velocities already changed)."""
    r = math.sqrt(dx * dx + dz * dz)
    nx = dx / r
    nz = dz / r
    f = decay(s, prm.gamma)
    gn = ((pf[i, UX] - pf[j, UX]) * nx + (pf[i, UZ] - pf[j, UZ]) * nz) * f
    aix, aiz = force_accel(pf, pi, prm, i)
    ajx, ajz = force_accel(pf, pi, prm, j)
    pressed = _meets_again(prm, gn, (aix - ajx) * nx + (aiz - ajz) * nz)
    if pi[i, LARGE] != 0:
        _pressed_collided(pe, pi, counters, prm, i, s, pressed)
    if pi[j, LARGE] != 0:
        _pressed_collided(pe, pi, counters, prm, j, s, pressed)


@kernel
def pressed_after_wall(pf, pe, pi, counters, prm, i, s, axis, low):
    """Pressed-contact bookkeeping after large particle i bounced off a wall (``low``: the wall
    at 0 of ``axis``; velocity already reflected)."""
    inward = 1.0 if low else -1.0
    ax, az = force_accel(pf, pi, prm, i)
    a = ax if axis == 0 else az
    gn = pf[i, UX + axis] * inward * decay(s, prm.gamma)
    _pressed_collided(pe, pi, counters, prm, i, s, _meets_again(prm, gn, a * inward))


@kernel(inline=True)
def release(pf, pe, pi, link, prm, i, s):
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
def pressed_kick(pf, pe, pi, link, counters, prm, i, s):
    """The force's impulse F Delta t to particle i in a pressed contact, or, if i has not
    collided since the last one, the end of the contact (_release: then the half kick)."""
    stream(pf, i, s)  # straight: no continuous force in a pressed contact
    if pi[i, PRESSED_HIT] == 0:
        release(pf, pe, pi, link, prm, i, s)
        return
    pi[i, PRESSED_HIT] = 0
    dt = prm.pressed_interval
    apply_impulse(pf, pe, link, prm, i, s, prm.exact_force_x * dt, prm.exact_force_z * dt)
    counters[C_PRESSED_KICKS] += 1
    pe[i, FORCE_T] += dt
    pe[i, FORCE_S] = s_of_t(pe[i, FORCE_T], prm.gamma)
