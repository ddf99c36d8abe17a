"""Lubachevsky-Stillinger growth: hard disks whose radii grow linearly in time (own dynamics).

Every radius is R_i(t) = R_i^f lambda(t), lambda(t) = lam0 + rate t, with R_i^f the final radius
(pf[:, RADIUS]), lam0 the scale at the start of the current epoch and rate = d lambda/dt
[1/time]. Disks fly ballistically (no friction), so the contact condition of a pair is

    |dr + du t| = sigma_ij (lam0 + rate t),   sigma_ij = R_i^f + R_j^f,

a quadratic a t^2 + 2 b' t + c = 0 with a = du^2 - (sigma rate)^2, b' = dr.du - sigma lam0 sigma
rate, c = dr^2 - (sigma lam0)^2 (``growth_contact_dt``). Unlike the ballistic one it has a root
for every pair whose surfaces grow faster than they recede. Walls are met at x = R_i(t) and
x = L - R_i(t).

Collisions are elastic relative to the moving contact surface, whose normal speed is
sigma_ij rate: (g.n - sigma rate)' = -(g.n - sigma rate). So each collision adds the growth speed
twice and the disks separate (Lubachevsky & Stillinger, J. Stat. Phys. 60, 561 (1990)); the
kinetic energy grows and the Python driver rescales velocities at intervals.

Particles with INV_MASS = 0 are pinned (infinite mass, zero velocity): the intruder grows in
place. The event loop is scheduler.py's, with the handlers below (``_dynamics``); cells.py's
lists are sized for the final radii, so lambda <= 1 keeps them valid. Event time is the real
time t since the epoch start: the clocks SCLOCK and the slots COLL_S / CROSS_S hold t.
"""

import math
from collections import namedtuple

import numpy as np

from . import scheduler
from .boundaries import minimum_image
from .cells import build as build_cells
from .cells import move_to_neighbour, scan_large, scan_neighbours, scan_strip
from .dynamics import position_at, stream
from .layout import (
    C_COLLISIONS, C_CROSSINGS, C_WALL, COLL_S, COUNT, CROSS_DIR, CROSS_S, INV_MASS, MASS,
    NO_PARTNER, PARTNER, PCOUNT, RADIUS, SCLOCK, ST_HALT, UX, UZ, WALL_XHI, WALL_XLO,
    WALL_ZHI, WALL_ZLO, X, Z,
)
from ._jit import kernel

INF = np.inf

GrowthParams = namedtuple(
    "GrowthParams",
    [
        "lx", "lz",                  # box lengths [R_s] (the final box)
        "periodic_x", "periodic_z",  # bool
        "ncx", "ncz", "wx", "wz",    # cell grid for the final radii
        "winx", "winz",              # cells a large particle scans either side
        "lam0",                      # radius scale lambda at t = 0 of this epoch
        "rate",                      # d lambda / dt [1/time], > 0
        "prefetch",                  # cache prefetches 0/1/2 (layout.prefetch_level)
    ],
)

# accum slots used by the growth loop
G_KINETIC = 0   # running kinetic energy [m_s R_s^2/time^2] (set by the driver at each epoch)
G_VIRIAL = 1    # sum over pair collisions of sigma_ij(t) |Delta p_ij| [m_s R_s^2/time]

ST_HOT = ST_HALT  # kinetic energy exceeded the limit: rescale velocities and call again
_NO_WATCH = 1 << 62  # no event-rate watchdog (the driver watches the pressure for jamming)

# Extra separation speed per collision, relative to the growth speed: keeps a pair that meets
# at g.n == sigma rate to round-off from colliding again at the same instant.
_SEPARATION_BIAS = 1e-12


# ----------------------------------------------------------------------------- primitives
@kernel(inline=True)
def growth_contact_dt(dx, dz, dux, duz, s0, sd):
    """Time until |dr + du t| = s0 + sd t (first root), or inf.

    dr = r_i - r_j, du = u_i - u_j at the same time; s0 the current contact distance, sd > 0
    its growth speed. Overlapping pairs (round-off) collide at once if their surfaces approach
    (g.n < sd) and never otherwise (then du^2 >= sd^2, the quadratic is convex and the gap
    opens for good). Roots are taken in the cancellation-free form for each sign of b'.
    """
    b = dx * dux + dz * duz
    r2 = dx * dx + dz * dz
    c = r2 - s0 * s0
    if c <= 0.0:
        if b < sd * math.sqrt(r2):
            return 0.0
        return INF
    bp = b - s0 * sd
    a = dux * dux + duz * duz - sd * sd
    if a >= 0.0 and bp >= 0.0:
        return INF
    disc = bp * bp - a * c
    if disc < 0.0:
        return INF
    q = math.sqrt(disc)
    if bp < 0.0:
        return c / (q - bp)
    return (bp + q) / (-a)  # a < 0: the surfaces catch up with a receding pair


@kernel(inline=True)
def growth_wall_dt(x, u, r0, rd, length):
    """Time until a disk at x (velocity u, radius r0 growing at rd) touches the wall at 0 or
    at ``length``, and which one (0: low, 1: high); (inf, -1) if neither."""
    best = INF
    side = -1
    if u + rd > 0.0:
        dt = (length - r0 - x) / (u + rd)
        best = dt if dt > 0.0 else 0.0
        side = 1
    if rd - u > 0.0:
        dt = (x - r0) / (rd - u)
        if dt < 0.0:
            dt = 0.0
        if dt < best:
            best = dt
            side = 0
    return best, side


@kernel(inline=True)
def scale_at(gp, t):
    """lambda(t) of the current epoch."""
    return gp.lam0 + gp.rate * t


# ----------------------------------------------------------------------------- prediction
@kernel(inline=True)
def _pair_dt(pf, gp, j, t, xi, zi, uxi, uzi, ri, best):
    """Contact delay of a growing disk with disk j (``best``, the earliest so far, unused)."""
    xj, zj = position_at(pf, j, t)
    dx = minimum_image(xi - xj, gp.lx, gp.periodic_x)
    dz = minimum_image(zi - zj, gp.lz, gp.periodic_z)
    sig = ri + pf[j, RADIUS]
    return growth_contact_dt(dx, dz, uxi - pf[j, UX], uzi - pf[j, UZ], sig * scale_at(gp, t),
                             sig * gp.rate)


@kernel(inline=True)
def _event_time(gp, t, dt):
    """Event time of an event dt after t (the growth's event time is the real time)."""
    return t + dt


@kernel(inline=True)
def _store(pf, pe, pi, link, cal, gp, i, t, best, bestj):
    scheduler.store_collision(pe, pi, link, i, t + best, bestj)
    scheduler.store_crossing(pf, pe, pi, gp, i, t, _event_time)
    scheduler.set_key(pe, cal, i)


@kernel
def predict(pf, pe, pi, cal, head, link, large_ids, gp, i, t):
    """All events of particle i (streamed to t): walls, neighbour cells, large particles."""
    best = INF
    bestj = NO_PARTNER
    x = pf[i, X]
    z = pf[i, Z]
    r = pf[i, RADIUS]
    pinned = pf[i, INV_MASS] == 0.0
    lam = scale_at(gp, t)
    if not gp.periodic_x and not pinned:
        dt, side = growth_wall_dt(x, pf[i, UX], r * lam, r * gp.rate, gp.lx)
        if dt < best:
            best = dt
            bestj = WALL_XHI if side == 1 else WALL_XLO
    if not gp.periodic_z and not pinned:
        dt, side = growth_wall_dt(z, pf[i, UZ], r * lam, r * gp.rate, gp.lz)
        if dt < best:
            best = dt
            bestj = WALL_ZHI if side == 1 else WALL_ZLO
    best, bestj = scan_neighbours(pf, pi, head, link, large_ids, gp, i, t, best, bestj, _pair_dt)
    _store(pf, pe, pi, link, cal, gp, i, t, best, bestj)


@kernel
def _predict_after_crossing(pf, pe, pi, cal, head, link, large_ids, gp, i, t, d):
    """scheduler.predict_after_crossing in the delay form the growth has always used: the
    strip and the large particles are compared with the stored collision as delays from t,
    and a kept collision is stored again as t + (t_c - t). That re-rounds t_c in its last bit
    whenever t_c > 2 t (Sterbenz), so the shared form, which keeps t_c as it is, gives other
    compressed states (N = 1000, eta 0.8: 831460 events against 829972); kept so that
    dense start states stay bit for bit those of earlier versions (tests/test_bitwise.py)."""
    best = pe[i, COLL_S] - t
    bestj = pi[i, PARTNER]
    pcount = pi[i, PCOUNT]
    best2, bestj2 = scan_strip(pf, pi, head, link, gp, i, t, d, INF, NO_PARTNER, _pair_dt)
    best2, bestj2 = scan_large(pf, large_ids, gp, i, t, best2, bestj2, _pair_dt)
    if best2 < best:
        best = best2
        bestj = bestj2
        pcount = link[bestj, COUNT]
    pe[i, COLL_S] = t + best
    pi[i, PARTNER] = bestj
    pi[i, PCOUNT] = pcount
    scheduler.store_crossing(pf, pe, pi, gp, i, t, _event_time)
    scheduler.set_key(pe, cal, i)


# ----------------------------------------------------------------------------- collisions
@kernel(inline=True)
def _kinetic(pf, pe, i):
    return 0.5 * pe[i, MASS] * (pf[i, UX] * pf[i, UX] + pf[i, UZ] * pf[i, UZ])


@kernel
def _pair_collision(pf, pe, pi, link, counters, accum, gp, i, j, t):
    """Elastic collision relative to the growing contact surface (separation speed
    sigma rate); momentum conserved, pinned disks (INV_MASS 0) keep u = 0."""
    stream(pf, i, t)
    stream(pf, j, t)
    dx = minimum_image(pf[i, X] - pf[j, X], gp.lx, gp.periodic_x)
    dz = minimum_image(pf[i, Z] - pf[j, Z], gp.lz, gp.periodic_z)
    r = math.sqrt(dx * dx + dz * dz)
    nx = dx / r
    nz = dz / r
    sig = pf[i, RADIUS] + pf[j, RADIUS]
    sd = sig * gp.rate
    gn = (pf[i, UX] - pf[j, UX]) * nx + (pf[i, UZ] - pf[j, UZ]) * nz
    counters[C_COLLISIONS] += 1
    if gn >= sd:
        return  # surfaces already separating (round-off): nothing to do
    ke0 = _kinetic(pf, pe, i) + _kinetic(pf, pe, j)
    dgn = 2.0 * (sd - gn) + _SEPARATION_BIAS * sd
    mu = 1.0 / (pf[i, INV_MASS] + pf[j, INV_MASS])
    ai = mu * pf[i, INV_MASS] * dgn
    aj = mu * pf[j, INV_MASS] * dgn
    pf[i, UX] += ai * nx
    pf[i, UZ] += ai * nz
    pf[j, UX] -= aj * nx
    pf[j, UZ] -= aj * nz
    accum[G_KINETIC] += _kinetic(pf, pe, i) + _kinetic(pf, pe, j) - ke0
    accum[G_VIRIAL] += sig * scale_at(gp, t) * mu * dgn
    link[i, COUNT] += 1
    link[j, COUNT] += 1


@kernel
def _wall_collision(pf, pe, pi, link, counters, accum, gp, i, code, t):
    """Elastic reflection relative to the growing disk surface: at the high wall
    (u + rd)' = -(u + rd), at the low wall (u - rd)' = -(u - rd)."""
    stream(pf, i, t)
    axis = 0 if (code == WALL_XLO or code == WALL_XHI) else 1
    rd = pf[i, RADIUS] * gp.rate
    u = pf[i, UX + axis]
    ke0 = _kinetic(pf, pe, i)
    if code == WALL_XHI or code == WALL_ZHI:
        if u + rd <= 0.0:
            return
        pf[i, UX + axis] = -u - (2.0 + _SEPARATION_BIAS) * rd
    else:
        if u - rd >= 0.0:
            return
        pf[i, UX + axis] = -u + (2.0 + _SEPARATION_BIAS) * rd
    accum[G_KINETIC] += _kinetic(pf, pe, i) - ke0
    counters[C_WALL] += 1
    link[i, COUNT] += 1


# ----------------------------------------------------------------------------- the loop
# The event loop is scheduler.advance; these adapt the handlers above to its Dynamics.
@kernel(inline=True)
def _predict_w(w, gp, i, t):
    predict(w.pf, w.pe, w.pi, w.cal, w.head, w.link, w.large_ids, gp, i, t)


@kernel(inline=True)
def _move_w(w, gp, i, t):
    stream(w.pf, i, t)


@kernel(inline=True)
def _pair_collision_w(w, gp, i, j, t):
    _pair_collision(w.pf, w.pe, w.pi, w.link, w.counters, w.accum, gp, i, j, t)


@kernel(inline=True)
def _wall_collision_w(w, gp, i, code, t):
    _wall_collision(w.pf, w.pe, w.pi, w.link, w.counters, w.accum, gp, i, code, t)


@kernel(inline=True)
def _crossing(w, gp, i, t):
    stream(w.pf, i, t)
    d = w.pi[i, CROSS_DIR]
    move_to_neighbour(w.pf, w.pi, w.head, w.link, gp, i, d)
    w.counters[C_CROSSINGS] += 1
    _predict_after_crossing(w.pf, w.pe, w.pi, w.cal, w.head, w.link, w.large_ids, gp, i, t, d)


@kernel(inline=True)
def _real_time(gp, t):
    return t


@kernel(inline=True)
def _hot(w, kinetic_max):
    return w.accum[G_KINETIC] > kinetic_max


@kernel(inline=True)
def _clear(w, gp, i):
    w.pe[i, COLL_S] = INF
    w.pe[i, CROSS_S] = INF


@kernel(inline=True)
def _dynamics():
    """Growing disks in real time t; a stop when the kinetic energy is too high (ST_HOT)."""
    return scheduler.Dynamics(_predict_w, _move_w, _pair_collision_w, _wall_collision_w,
                              _crossing, scheduler.no_system_event, _real_time, _hot, _clear)


@kernel
def advance(w, gp, t_end, max_events, kinetic_max):
    """Process events with time < t_end [time since the epoch start] (scheduler.advance).

    Returns (status, t_reached, events_done): ST_DONE at t_end, ST_BUDGET after max_events,
    ST_HOT when the kinetic energy exceeds kinetic_max (rescale and start a new epoch),
    ST_NAN on a non-finite event time. Nothing at t_reached has been processed yet, so all
    particles may be streamed to it.
    """
    return scheduler.advance(w, gp, _dynamics(), None, t_end, max_events, _NO_WATCH, INF,
                             kinetic_max)


@kernel
def synchronise(w, t):
    """Stream every particle to t and restart the clocks at 0 (the driver then starts a new
    epoch with lam0 = lambda(t))."""
    pf = w.pf
    for i in range(pf.shape[0]):
        stream(pf, i, t)
        pf[i, SCLOCK] = 0.0


@kernel
def start(w, gp):
    """Build the cell lists and predict every particle's events (scheduler.start; all clocks
    at 0)."""
    build_cells(w.pf, w.pi, w.head, w.link, gp)
    scheduler.start(w, gp, _dynamics())
