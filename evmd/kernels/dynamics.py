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

A different dynamics (e.g. an exact constant force) is a new module with these names.
"""

import math

import numpy as np

from .layout import SCLOCK, UX, UZ, X, Z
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
