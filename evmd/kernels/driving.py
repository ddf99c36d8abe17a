"""System events that change velocities without contact: stochastic kicks (Eq. 2) and the
force kicks on the intruder (Eq. 3). Velocity changes are applied to the scaled velocities
(dynamics.py): Delta u = Delta p / (m decay(s)).

Kick convention (it makes Eq. 6 hold exactly): every kickable particle takes part in kicks at
rate f_dr. Single kicks: each particle is kicked at the times of its own Poisson process of rate
f_dr. Pair kicks (momentum conserving, for gamma = 0): each particle starts pair kicks at rate
f_dr/2, giving +p_dr xi to itself and -p_dr xi to a neighbour chosen uniformly among kickable
disks whose gap r - sigma is below kick_range, so pair events occur at rate N f_dr/2 and each
disk takes part at rate f_dr on average. xi is Gaussian, zero mean, unit variance per component.
"""


from .boundaries import minimum_image
from .cells import block_of
from .dynamics import decay, position_at
from .layout import COUNT, INV_MASS, KICKABLE, MASS, NXT, RADIUS, UX, UZ
from ._jit import kernel


@kernel(inline=True)
def _gap(pf, prm, i, j, s):
    xi, zi = position_at(pf, i, s)
    xj, zj = position_at(pf, j, s)
    dx = minimum_image(xi - xj, prm.lx, prm.periodic_x)
    dz = minimum_image(zi - zj, prm.lz, prm.periodic_z)
    return (dx * dx + dz * dz) ** 0.5 - pf[i, RADIUS] - pf[j, RADIUS]


@kernel
def _neighbours(pf, pi, head, link, large_ids, prm, i, s, gap_max, pick):
    """Kickable disks near i with gap < gap_max: their number if pick < 0, else the pick-th."""
    xlo, xhi, xw, zlo, zhi, zw = block_of(pi, prm, i)
    n = 0
    for kz in range(zlo, zhi + 1):
        ccz = kz % prm.ncz if zw else kz
        for kx in range(xlo, xhi + 1):
            ccx = kx % prm.ncx if xw else kx
            j = head[ccx + prm.ncx * ccz]
            while j >= 0:
                if j != i and pi[j, KICKABLE] and _gap(pf, prm, i, j, s) < gap_max:
                    if n == pick:
                        return j
                    n += 1
                j = link[j, NXT]
    for j in large_ids:
        if j != i and pi[j, KICKABLE] and _gap(pf, prm, i, j, s) < gap_max:
            if n == pick:
                return j
            n += 1
    return n if pick < 0 else -1


@kernel
def choose_partner(pf, pi, head, link, large_ids, prm, i, s, rng):
    """Partner of a pair kick started by i; second value: True if the fallback was used.
    (Uniform integers from rng.random(): numba's Generator.integers allocates per call.)"""
    n = _neighbours(pf, pi, head, link, large_ids, prm, i, s, prm.kick_range, -1)
    if n > 0:
        return _neighbours(pf, pi, head, link, large_ids, prm, i, s, prm.kick_range, min(int(rng.random() * n), n - 1)), False
    # No disk within kick_range (dilute): any kickable disk of the scanned cells, else anyone.
    n = _neighbours(pf, pi, head, link, large_ids, prm, i, s, 1e300, -1)
    if n > 0:
        return _neighbours(pf, pi, head, link, large_ids, prm, i, s, 1e300, min(int(rng.random() * n), n - 1)), True
    nt = pf.shape[0]
    while True:
        j = min(int(rng.random() * nt), nt - 1)
        if j != i and pi[j, KICKABLE]:
            return j, True


@kernel(inline=True)
def apply_impulse(pf, pe, link, prm, i, s, dpx, dpz):
    """Add a true momentum change (dpx, dpz) to particle i (streamed to s).
    Returns the kinetic energy injected (true velocities)."""
    f = decay(s, prm.gamma)
    ux = pf[i, UX]
    uz = pf[i, UZ]
    dux = dpx * pf[i, INV_MASS] / f
    duz = dpz * pf[i, INV_MASS] / f
    pf[i, UX] = ux + dux
    pf[i, UZ] = uz + duz
    link[i, COUNT] += 1
    return 0.5 * pe[i, MASS] * f * f * (dux * (2.0 * ux + dux) + duz * (2.0 * uz + duz))
