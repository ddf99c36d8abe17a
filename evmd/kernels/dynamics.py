"""Free flight with viscous friction, in rescaled time (owns every streaming and contact-time primitive).

Between events every particle obeys  m dv/dt = -gamma m v  (Eqs. 8-9 of the paper), so

    v(t) = v0 exp(-gamma t),      r(t) = r0 + v0 s(t),     s(t) = (1 - exp(-gamma t)) / gamma.

All particles share gamma, so in the variable s (not t) every particle moves on a straight
line with the constant "scaled velocity" u = v exp(gamma t) fixed at the start of the current
epoch. The event loop therefore keeps positions, scaled velocities and event times in s:
the contact condition is the ballistic quadratic in s, and no exp/log is needed per event.
Friction enters only at three places, all here:

* ``s_of_t`` / ``t_of_s``: the map between time and rescaled time (expm1/log1p, exact as
  gamma -> 0 and free of NaN for gamma t up to 1e3);
* ``decay(s)`` = exp(-gamma t) = 1 - gamma s: the factor between u and the true velocity v;
* ``reachable(s)``: a particle travels at most v0/gamma, so an event at s >= 1/gamma never
  happens (Eq. 9 has no solution).

Epochs: the Python driver restarts s at 0 every so often (``rebase`` in engine.py), so s stays
in [0, 1/gamma) with full precision, and u stays within a factor e of v.

The exact constant force on the large particles (the intruder, force_model = "exact") has its
primitives here too (the forced_* section below): streaming, position extrapolation, wall and
cell-crossing times, pair contact times; forced.py's predictions only call them.
"""

import math

import numpy as np

from .boundaries import minimum_image
from .layout import NO_PARTNER, RADIUS, SCLOCK, UX, UZ, WALL_XHI, WALL_XLO, WALL_ZHI, WALL_ZLO, X, Z
from ._jit import kernel

INF = np.inf


@kernel(inline=True)
def s_of_t(t, gamma):
    """Rescaled time s(t) = (1 - exp(-gamma t))/gamma [time]; s = t for gamma = 0."""
    if gamma == 0.0:
        return t
    if t == INF:
        return 1.0 / gamma
    return -math.expm1(-gamma * t) / gamma


@kernel(inline=True)
def t_of_s(s, gamma):
    """Inverse of s_of_t: t = -log(1 - gamma s)/gamma (Eq. 9); inf when s >= 1/gamma."""
    if gamma == 0.0:
        return s
    gs = gamma * s
    if gs >= 1.0:
        return INF
    return -math.log1p(-gs) / gamma


@kernel(inline=True)
def decay(s, gamma):
    """exp(-gamma t(s)) = 1 - gamma s: true velocity = scaled velocity * decay."""
    return 1.0 - gamma * s


@kernel(inline=True)
def reachable(s_event, gamma):
    """An event at rescaled time s_event happens only if gamma * s_event < 1."""
    return gamma * s_event < 1.0


@kernel(inline=True)
def event_s(s_now, ds, gamma):
    """Absolute rescaled time of an event ds after s_now, or inf if it is out of reach."""
    if ds == INF:
        return INF
    s = s_now + ds
    if gamma * s >= 1.0:
        return INF
    return s


@kernel(inline=True)
def stream(pf, i, s):
    """Advance particle i along its free-flight line to rescaled time s (delayed-state update)."""
    ds = s - pf[i, SCLOCK]
    pf[i, X] += pf[i, UX] * ds
    pf[i, Z] += pf[i, UZ] * ds
    pf[i, SCLOCK] = s


@kernel(inline=True)
def position_at(pf, j, s):
    """Position of particle j extrapolated to rescaled time s (no state change)."""
    ds = s - pf[j, SCLOCK]
    return pf[j, X] + pf[j, UX] * ds, pf[j, Z] + pf[j, UZ] * ds


@kernel(inline=True)
def pair_contact_ds(dx, dz, dux, duz, sigma):
    """Rescaled time until |dr + du ds| = sigma (first root), or inf.

    dr = r_i - r_j and du = u_i - u_j at the same s. Uses the stable root
    ds = c / (-b + sqrt(b^2 - a c)), c = dr^2 - sigma^2, b = dr.du < 0: no cancellation for
    near-contact pairs. Overlapping (c <= 0) and approaching: 0 (collide at once).
    Receding (b >= 0): inf, whether overlapping or not.

    Written without branches: about half the neighbours recede, at random, so a branch on b
    is mispredicted about every other test; computing the root anyway and selecting is
    cheaper. Valid results are bitwise those of the branching form.
    """
    b = dx * dux + dz * duz
    c = dx * dx + dz * dz - sigma * sigma
    a = dux * dux + duz * duz
    disc = b * b - a * c
    q = max(math.sqrt(max(disc, 0.0)) - b, 1e-300)  # >= -b > 0 whenever the result is used
    ds = max(c / q, 0.0)
    return ds if (b < 0.0) & (disc > 0.0) else INF


# Relative slack of the division-free bound in pair_contact_ds_before: covers the two
# roundings of the bound's products, so a pair it drops could not have come first.
_BOUND_SLACK = 1.0 + 2.0 ** -40


@kernel(inline=True)
def pair_contact_ds_before(dx, dz, dux, duz, sigma, best):
    """pair_contact_ds(dx, dz, dux, duz, sigma) if that can be < best, else inf [time, rescaled].

    The prediction keeps the earliest contact of a disk with its neighbours, so a pair that
    cannot beat the earliest so far (``best``) needs no root: it returns inf before any sqrt
    or division when the pair recedes (b = dr.du >= 0) or when the cheap bound
    ds >= c / (-2 b) >= best holds (for c >= 0 the root's denominator q = sqrt(b^2 - a c) - b
    is at most -2 b, also in floating point). Whatever it returns, ``result < best`` is
    exactly ``pair_contact_ds(...) < best``, and a result < best is bitwise pair_contact_ds's:
    a scan that keeps the first strictly earlier neighbour picks the same partner at the
    same time. Floors of 1e-280 on |b| and on the bound keep the rounding argument valid
    near underflow.

    Most neighbours are dropped (they recede, or lie farther out than the best so far), so
    the one branch is mostly taken and well predicted, unlike a branch on b alone.
    """
    b = dx * dux + dz * duz
    c = dx * dx + dz * dz - sigma * sigma
    # q <= 2 max(-b, 1e-280) (also with q's floor 1e-300), so c > 2 max(-b, 1e-280) best
    # implies ds >= best; the floor 1e-280 on the product keeps its rounding relative
    bound = max(-2.0 * min(b, -1e-280) * best * _BOUND_SLACK, 1e-280)
    bound = -INF if b >= 0.0 else bound  # a select: one branch below, mostly taken
    if c > bound:
        return INF
    a = dux * dux + duz * duz
    disc = b * b - a * c
    q = max(math.sqrt(max(disc, 0.0)) - b, 1e-300)  # >= -b > 0 whenever the result is used
    ds = max(c / q, 0.0)
    return ds if disc > 0.0 else INF


@kernel(inline=True)
def pair_ds(pf, prm, j, s, xi, zi, uxi, uzi, ri, best):
    """Contact delay (rescaled) of a disk at (xi, zi) with scaled velocity (uxi, uzi) and
    radius ri at time s with disk j (extrapolated to s along its line); inf if it cannot be
    < best (pair_contact_ds_before). The engine's ``pair_delay`` for cells.scan_block."""
    dsj = s - pf[j, SCLOCK]
    dx = minimum_image(xi - (pf[j, X] + pf[j, UX] * dsj), prm.lx, prm.periodic_x)
    dz = minimum_image(zi - (pf[j, Z] + pf[j, UZ] * dsj), prm.lz, prm.periodic_z)
    return pair_contact_ds_before(dx, dz, uxi - pf[j, UX], uzi - pf[j, UZ], ri + pf[j, RADIUS],
                                  best)


@kernel(inline=True)
def event_time(prm, s, ds):
    """Event time (rescaled s) of an event ds (rescaled) after s (event_s with prm.gamma):
    the engine's ``event_time`` for the scheduler's slot writes."""
    return event_s(s, ds, prm.gamma)


@kernel(inline=True)
def wall_contact_ds(x, u, radius, length):
    """Rescaled time until a disk at coordinate x with scaled velocity u touches the wall at
    0 (u < 0) or at ``length`` (u > 0); 0 if it is already past it and moving outward."""
    if u > 0.0:
        ds = (length - radius - x) / u
    elif u < 0.0:
        ds = (radius - x) / u
    else:
        return INF
    if ds < 0.0:
        return 0.0
    return ds


@kernel(inline=True)
def walls_ds(pf, prm, i):
    """Delay (rescaled) of disk i's next wall contact on its line from its clock, and the
    wall's code (WALL_*); (inf, NO_PARTNER) in a fully periodic box."""
    best = INF
    code = NO_PARTNER
    r = pf[i, RADIUS]
    if not prm.periodic_x:
        ds = wall_contact_ds(pf[i, X], pf[i, UX], r, prm.lx)
        if ds < best:
            best = ds
            code = WALL_XLO if pf[i, UX] < 0.0 else WALL_XHI
    if not prm.periodic_z:
        ds = wall_contact_ds(pf[i, Z], pf[i, UZ], r, prm.lz)
        if ds < best:
            best = ds
            code = WALL_ZLO if pf[i, UZ] < 0.0 else WALL_ZHI
    return best, code


@kernel(inline=True)
def boundary_crossing_ds(x, u, lo, hi):
    """Rescaled time until coordinate x leaves [lo, hi) moving with u (0 if already outside)."""
    if u > 0.0:
        ds = (hi - x) / u
    elif u < 0.0:
        ds = (lo - x) / u
    else:
        return INF
    if ds < 0.0:
        return 0.0
    return ds


def s_of_t_np(t, gamma):
    """Vectorised s_of_t for Python callers."""
    t = np.asarray(t, dtype=float)
    if gamma == 0.0:
        return t.copy()
    return -np.expm1(-gamma * t) / gamma


def t_of_s_np(s, gamma):
    """Vectorised t_of_s for Python callers."""
    s = np.asarray(s, dtype=float)
    if gamma == 0.0:
        return s.copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(gamma * s < 1.0, -np.log1p(-gamma * s) / gamma, np.inf)


# ============================================================================ exact constant force
# A large particle (the intruder) pulled by a constant force F obeys m dv/dt = F - gamma m v
# between events. In real time tau since a reference time where it has velocity v0:
#     v(tau) = v0 e^(-gamma tau) + a E(tau),       r(tau) = r0 + v0 E(tau) + a B(tau),
#     a = F/m,  E(tau) = (1 - e^(-gamma tau))/gamma,  B(tau) = (tau - E(tau))/gamma = tau^2 psi(gamma tau)
# (gamma = 0: E = tau, B = tau^2/2). In the rescaled time of the epoch the particle keeps its
# position at its clock s_c and its scaled velocity u = v e^(gamma t) there; from s_c to s
#     lam = (s - s_c)/(1 - gamma s_c)  (= E of the real time elapsed),
#     r(s) = r_c + u_c (s - s_c) + a B,   u(s) = u_c + a (s - s_c)/((1 - gamma s_c)(1 - gamma s)),
# with B = lam^2 phi(gamma lam), phi(q) = (-log(1-q) - q)/q^2. The fluid stays on straight
# lines in s. Contact times involving a forced particle are found in real time tau (where the
# motion is smooth and its bounds simple: d'' = e^(-gamma tau)(A - gamma d'(0))) and mapped back
# to s by ds = (1 - gamma s) E(tau). docs/engine.md derives this and explains why no root
# (grazing and double roots included) can be skipped.

@kernel(inline=True)
def flight_E(tau, gamma):
    """E(tau) = (1 - exp(-gamma tau))/gamma [time] (tau for gamma = 0); same as s_of_t."""
    if gamma == 0.0:
        return tau
    return -math.expm1(-gamma * tau) / gamma


# Taylor coefficients: psi(x) = sum_k (-1)^k x^k/(k+2)!, phi(q) = sum_k q^k/(k+2)
_PSI_C = np.array([(-1.0) ** k / math.factorial(k + 2) for k in range(16)])
_PHI_C = np.array([1.0 / (k + 2) for k in range(32)])


@kernel(inline=True)
def _horner(c, x, n):
    tot = c[n - 1]
    for k in range(n - 2, -1, -1):
        tot = tot * x + c[k]
    return tot


@kernel(inline=True)
def psi(x):
    """psi(x) = (x - 1 + e^(-x))/x^2 for x >= 0 (1/2 at 0), free of cancellation: the Taylor
    series (terms until below 1e-17 of the sum) up to x = 0.5, beyond the closed form."""
    if x < 0.5:
        if x < 0.01:
            return _horner(_PSI_C, x, 7)
        return _horner(_PSI_C, x, 15)
    return (x + math.expm1(-x)) / (x * x)


@kernel(inline=True)
def flight_B(tau, gamma):
    """B(tau) = (tau - E(tau))/gamma [time^2]: displacement per unit acceleration from rest."""
    return tau * tau * psi(gamma * tau)


@kernel(inline=True)
def bend_of_lam(lam, gamma):
    """B as a function of lam = E(tau) (the rescaled time elapsed in a local epoch):
    lam^2 phi(gamma lam), phi(q) = (-log(1-q) - q)/q^2 = sum_k q^k/(k+2) (1/2 at 0)."""
    q = gamma * lam
    if q < 0.25:  # series: terms until below 1e-17 of the sum; beyond, rounding < 1e-15
        if q < 0.001:
            return lam * lam * _horner(_PHI_C, q, 6)
        if q < 0.03:
            return lam * lam * _horner(_PHI_C, q, 12)
        return lam * lam * _horner(_PHI_C, q, 28)
    if q >= 1.0:
        return INF
    return (-math.log1p(-q) - q) / (gamma * gamma)


@kernel(inline=True)
def forced_position_at(pf, j, s, ax, az, gamma):
    """(x, z, ux, uz) of a particle with constant acceleration (ax, az) [R_s/time^2] extrapolated
    from its clock to rescaled time s (no state change); see the section comment."""
    sc = pf[j, SCLOCK]
    ds = s - sc
    fc = 1.0 - gamma * sc
    b = bend_of_lam(ds / fc, gamma)
    du = ds / (fc * (1.0 - gamma * s))
    return (pf[j, X] + pf[j, UX] * ds + ax * b, pf[j, Z] + pf[j, UZ] * ds + az * b,
            pf[j, UX] + ax * du, pf[j, UZ] + az * du)


@kernel(inline=True)
def forced_stream(pf, i, s, ax, az, gamma):
    """Advance a particle with constant acceleration (ax, az) to rescaled time s exactly."""
    x, z, ux, uz = forced_position_at(pf, i, s, ax, az, gamma)
    pf[i, X] = x
    pf[i, Z] = z
    pf[i, UX] = ux
    pf[i, UZ] = uz
    pf[i, SCLOCK] = s


@kernel(inline=True)
def tau_to_ds(tau, s, gamma):
    """Rescaled delay, from rescaled time s, of an event tau [time] later (inf stays inf)."""
    if tau == INF:
        return INF
    return (1.0 - gamma * s) * flight_E(tau, gamma)


@kernel(inline=True)
def ds_to_tau(ds, s, gamma):
    """Real time [time] from rescaled time s to s + ds (inf if out of reach, 0 if ds <= 0)."""
    if ds <= 0.0:
        return 0.0
    if ds == INF:
        return INF
    return t_of_s(ds / (1.0 - gamma * s), gamma)


@kernel(inline=True)
def _reach_y(v, a, gamma, tau):
    """y(tau) = v E + a B and y' = v e^(-gamma tau) + a E (1-D forced flight)."""
    e = flight_E(tau, gamma)
    return v * e + a * flight_B(tau, gamma), v * math.exp(-gamma * tau) + a * e


@kernel
def first_reach_tau(dist, v, a, gamma):
    """First real time tau >= 0 [time] at which a 1-D forced flight y(tau) = v E + a B (velocity v,
    acceleration a, friction gamma) reaches ``dist`` >= 0, or inf.

    y' = w(tau) is monotonic (w' = e^(-gamma tau)(a - gamma v) has one sign), so y has at most one
    extremum, at tau* where w = 0: the pieces [0, tau*] and [tau*, inf) are monotonic, the first
    one on which y reaches dist is bracketed (at tau* or by doubling) and the root found by a
    safeguarded Newton iteration to full precision. A boundary already reached (dist <= 0): 0 if
    moving outward (v > 0, or v = 0 and a > 0), else the first return to it."""
    if dist <= 0.0:
        if v > 0.0 or (v == 0.0 and a > 0.0):
            return 0.0
        dist = 0.0
    if a == 0.0:  # straight in s
        if v <= 0.0 or gamma * dist >= v:
            return INF
        return t_of_s(dist / v, gamma)
    tstar = INF  # w(tau*) = 0: e^(-gamma tau*) = a/(a - gamma v)
    if v * a < 0.0:
        tstar = math.log1p(-gamma * v / a) / gamma if gamma > 0.0 else -v / a
    lo = 0.0
    if a - gamma * v >= 0.0:  # y convex: decreasing up to tau* (if v < 0), then increasing
        if a <= 0.0:
            return INF
        if v < 0.0:
            lo = tstar
        hi = INF
    else:  # y concave: increasing up to tau*, then decreasing
        if v <= 0.0:
            return INF
        hi = tstar
        if hi < INF:
            yh, _ = _reach_y(v, a, gamma, hi)
            if yh < dist:
                return INF
    ylo, wlo = _reach_y(v, a, gamma, lo)
    if ylo >= dist:
        return lo
    if hi == INF:  # y increases without bound on [lo, inf): bracket by doubling
        need = dist - ylo
        step = need / (abs(wlo) + math.sqrt(abs(a) * need)) + 1e-300
        hi = lo + step
        for _ in range(2100):
            yh, _w = _reach_y(v, a, gamma, hi)
            if yh >= dist:
                break
            lo = hi
            step *= 2.0
            hi = lo + step
    # safeguarded Newton on [lo, hi], y(lo) < dist <= y(hi), y increasing
    t = 0.5 * (lo + hi)
    for _ in range(200):
        y, w = _reach_y(v, a, gamma, t)
        g = y - dist
        if g > 0.0:
            hi = t
        elif g < 0.0:
            lo = t
        else:
            return t
        tn = t - g / w if w > 0.0 else 0.5 * (lo + hi)
        if not (lo < tn < hi):
            tn = 0.5 * (lo + hi)
        if tn == t or hi - lo <= 2.2e-16 * hi:
            return hi
        t = tn
    return hi


@kernel
def forced_interval_exit_tau(x, v, a, lo, hi, lo_open, hi_open, gamma):
    """First tau [time] at which a 1-D forced flight from x (velocity v, acceleration a) leaves
    [lo, hi] through an open side, and the side (0: lo, 1: hi; -1: never)."""
    best = INF
    side = -1
    if hi_open:
        t = first_reach_tau(hi - x, v, a, gamma)
        if t < best:
            best = t
            side = 1
    if lo_open:
        t = first_reach_tau(x - lo, -v, -a, gamma)
        if t < best:
            best = t
            side = 0
    return best, side


@kernel(inline=True)
def _pair_state(dx, dz, vx, vz, ax, az, gamma, tau):
    """Relative position and velocity at tau of d(tau) = D + V E + A B."""
    e = flight_E(tau, gamma)
    b = flight_B(tau, gamma)
    ex = math.exp(-gamma * tau)
    return (dx + vx * e + ax * b, dz + vz * e + az * b, vx * ex + ax * e, vz * ex + az * e)


@kernel(inline=True)
def _seg_dist2(ax, az, dx, dz):
    """Squared distance from the origin to the segment [a, a + d]."""
    dd = dx * dx + dz * dz
    t = 0.0
    if dd > 0.0:
        t = min(max(-(ax * dx + az * dz) / dd, 0.0), 1.0)
    px = ax + t * dx
    pz = az + t * dz
    return px * px + pz * pz


@kernel(inline=True)
def _clear_of(px, pz, ux, uz, wx, wz, sigma):
    """True if the parallelogram p + e u + b w (e, b in [0, 1]) keeps a distance > sigma from
    the origin. The relative path D + V E(tau) + A B(tau) of a pair lies in it for tau up to a
    horizon (u = V E, w = A B there: E and B grow monotonically from 0)."""
    det = ux * wz - uz * wx
    if det != 0.0:
        e = (wx * pz - wz * px) / det
        b = (uz * px - ux * pz) / det
        if 0.0 <= e <= 1.0 and 0.0 <= b <= 1.0:
            return False
    s2 = sigma * sigma
    return (_seg_dist2(px, pz, ux, uz) > s2 and _seg_dist2(px + wx, pz + wz, ux, uz) > s2
            and _seg_dist2(px, pz, wx, wz) > s2 and _seg_dist2(px + ux, pz + uz, wx, wz) > s2)


@kernel(inline=True)
def forced_pair_tau(dx, dz, vx, vz, ax, az, sigma, gamma, lam_max):
    """First real time tau [time] before the horizon at which two disks, relative position (dx, dz),
    true relative velocity (vx, vz) and relative acceleration (ax, az) (constant forces, common
    friction gamma), come into contact |d| = sigma while approaching; inf if not before tau_max.

    Conservative advancement: with f = |d|^2 - sigma^2 and a bound M >= |f''| on [tau, tau + D]
    (from |d''| <= K = |A - gamma d'(tau)| there), f(tau + x) >= f + f' x - M x^2/2, so stepping
    to the first root of that parabola (or by D when it has none in [0, D]) never passes a root
    of f; near a simple root the steps converge quadratically, from below (not yet in contact).
    Overlapping and approaching: 0; overlapping and receding: the overlap is left first
    (treated as contact), so a pair that just collided finds its next contact, which a force
    can bring about. The horizon is given as lam_max = E(tau_max) (inf: none); pairs whose
    path cannot come within sigma before it (_clear_of) are rejected without iteration."""
    if lam_max <= 0.0:
        return INF
    tau_max = INF
    if lam_max < INF and gamma * lam_max < 1.0:
        bm = bend_of_lam(lam_max, gamma)
        if _clear_of(dx, dz, vx * lam_max, vz * lam_max, ax * bm, az * bm, sigma):
            return INF
        tau_max = t_of_s(lam_max, gamma)
    return _forced_pair_search(dx, dz, vx, vz, ax, az, sigma, gamma, tau_max)


@kernel
def _forced_pair_search(dx, dz, vx, vz, ax, az, sigma, gamma, tau_max):
    """The conservative advancement of forced_pair_tau (not inlined: most calls are rejected
    before it)."""
    sig2 = sigma * sigma
    d2 = dx * dx + dz * dz
    vn = math.sqrt(vx * vx + vz * vz)
    an = math.sqrt(ax * ax + az * az)
    gap = math.sqrt(d2) - sigma
    f = d2 - sig2
    fp = 2.0 * (dx * vx + dz * vz)
    if f <= 0.0:
        if fp < 0.0:
            return 0.0
        f = 0.0
    scale = max(gap, 1e-3 * sigma)
    trial = scale / (vn + math.sqrt(an * scale) + 1e-300)
    tau = 0.0
    xa, za, vxa, vza = dx, dz, vx, vz
    for _ in range(5000):
        kx = ax - gamma * vxa
        kz = az - gamma * vza
        k = math.sqrt(kx * kx + kz * kz)
        dn = math.sqrt(xa * xa + za * za)
        va = math.sqrt(vxa * vxa + vza * vza)
        dmax = min(trial, tau_max - tau)
        vb = va + k * dmax
        m = 2.0 * (vb * vb + (dn + va * dmax + 0.5 * k * dmax * dmax) * k)
        if m > 0.0:
            disc = math.sqrt(fp * fp + 2.0 * m * f)
            x = 2.0 * f / (disc - fp) if fp < 0.0 else (fp + disc) / m
        else:
            x = f / -fp if fp < 0.0 else INF
        if x >= dmax:
            tau += dmax
            if tau >= tau_max:
                return INF
            trial = 2.0 * dmax
        else:
            if x <= 2.2e-16 * tau:
                return tau  # converged: the step no longer moves tau
            tau += x
            trial = 2.0 * x
        xa, za, vxa, vza = _pair_state(dx, dz, vx, vz, ax, az, gamma, tau)
        f = xa * xa + za * za - sig2
        fp = 2.0 * (xa * vxa + za * vza)
        if fp < 0.0 and f <= 4.4e-16 * sig2:
            return tau  # in contact to round-off, approaching
        if f < 0.0:
            f = 0.0  # overlap of round-off size while receding (a graze): not a contact
    return tau  # not reached in practice (a grazing contact approached geometrically)
