"""Pair collisions of smooth inelastic disks (Eq. 1) with the inelastic-collapse guard.

Rule: with g = v_i - v_j and n = (r_i - r_j)/|r_i - r_j| at contact, (g.n)' = -eps (g.n);
tangential velocities are unchanged and momentum is conserved for any masses:
    v_i' = v_i - (1 + eps) m_j/(m_i + m_j) (g.n) n,   v_j' = v_j + (1 + eps) m_i/(m_i + m_j) (g.n) n.
The rule is linear and homogeneous in the velocities, so it acts on the scaled velocities u of
dynamics.py unchanged; the true impulse is the scaled one times decay(s).

Collapse guard (optional, see Params and the config docs):
* TC model (Luding & McNamara, Granular Matter 1, 113 (1998)): a collision is elastic when
  either disk collided less than t_c ago. Cascades of ever faster collisions (inelastic collapse,
  e.g. three collinear disks for eps < 7 - 4 sqrt 3) are then cut off after a time ~ t_c.
* velocity threshold: eps -> 1 when the relative normal speed is below guard_velocity.
"""

import math


from .dynamics import decay
from .layout import INV_MASS, LAST_COLL, MASS, UX, UZ
from ._jit import kernel


@kernel(inline=True)
def recently_collided(last, s, gamma, tc_s):
    """True if the real time since rescaled time ``last`` is below t_c:
    t - t_last < t_c  <=>  s - s_last < (1 - gamma s_last) s(t_c)."""
    if tc_s <= 0.0 or last == -math.inf:
        return False
    return s - last < (1.0 - gamma * last) * tc_s


@kernel(inline=True)
def _guarded(pf, pe, i, j, s, un_true, prm):
    if recently_collided(pe[i, LAST_COLL], s, prm.gamma, prm.tc_s):
        return True
    if j >= 0 and recently_collided(pe[j, LAST_COLL], s, prm.gamma, prm.tc_s):
        return True
    return abs(un_true) < prm.guard_velocity


@kernel(inline=True)
def collide(pf, pe, i, j, s, dx, dz, prm):
    """Apply Eq. (1) to disks i, j (both streamed to s; dx, dz = minimum-image r_i - r_j).
    Returns (|Delta p| true impulse, guarded); impulse 0 if they are not approaching."""
    r = math.sqrt(dx * dx + dz * dz)
    nx = dx / r
    nz = dz / r
    gn = (pf[i, UX] - pf[j, UX]) * nx + (pf[i, UZ] - pf[j, UZ]) * nz
    if gn >= 0.0:
        return 0.0, False
    f = decay(s, prm.gamma)
    eps = prm.restitution
    guarded = False
    if eps < 1.0 and _guarded(pf, pe, i, j, s, gn * f, prm):
        eps = 1.0
        guarded = True
    mi = pe[i, MASS]
    mj = pe[j, MASS]
    jn = (1.0 + eps) * mi * mj / (mi + mj) * gn  # scaled impulse along n (negative)
    ai = jn * pf[i, INV_MASS]
    aj = jn * pf[j, INV_MASS]
    pf[i, UX] -= ai * nx
    pf[i, UZ] -= ai * nz
    pf[j, UX] += aj * nx
    pf[j, UZ] += aj * nz
    return -jn * f, guarded


@kernel(inline=True)
def wall_restitution_for(pf, pe, i, s, un_true, prm):
    """Restitution of a wall collision after the same guards as pair collisions."""
    eps = prm.wall_restitution
    if eps < 1.0 and _guarded(pf, pe, i, -1, s, un_true, prm):
        return 1.0, True
    return eps, False
