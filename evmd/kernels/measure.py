"""Measurements on a synchronised state (all particles at the same rescaled time)."""

import numpy as np

from .boundaries import minimum_image
from .cells import block_of, wrap
from .layout import LARGE, NB_NXT, NXT, RADIUS, X, Z
from ._jit import kernel


@kernel(inline=True)
def _rel_gap(pf, prm, i, j):
    dx = minimum_image(pf[i, X] - pf[j, X], prm.lx, prm.periodic_x)
    dz = minimum_image(pf[i, Z] - pf[j, Z], prm.lz, prm.periodic_z)
    sig = pf[i, RADIUS] + pf[j, RADIUS]
    return (np.sqrt(dx * dx + dz * dz) - sig) / sig


@kernel
def min_gap(w, prm):
    """Smallest relative gap (r_ij - sigma_ij)/sigma_ij over all pairs that could touch, and
    the pair (uses the cell lists, or with neighbour lists the grid of their centres, each
    disk within shell/2 of its centre: no touching pair is missed)."""
    pf = w.pf
    pi = w.pi
    lists = w.nb.shape[1] > 0
    best = np.inf
    bi = -1
    bj = -1
    for i in range(pf.shape[0]):
        large = pi[i, LARGE] != 0
        xlo, xhi, xw, zlo, zhi, zw = block_of(pi, prm, i)
        for kz in range(zlo, zhi + 1):
            cz = wrap(kz, prm.ncz) if zw else kz
            for kx in range(xlo, xhi + 1):
                cx = wrap(kx, prm.ncx) if xw else kx
                j = w.head[cx + prm.ncx * cz]
                while j >= 0:
                    if j > i or (large and j != i):
                        g = _rel_gap(pf, prm, i, j)
                        if g < best:
                            best = g
                            bi = i
                            bj = j
                    j = pi[j, NB_NXT] if lists else w.link[j, NXT]
        if large:
            for j in w.large_ids:
                if j > i:
                    g = _rel_gap(pf, prm, i, j)
                    if g < best:
                        best = g
                        bi = i
                        bj = j
    return best, bi, bj
