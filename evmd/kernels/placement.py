"""Random sequential placement of disks (start states at low packing fraction)."""

import numpy as np

from ._jit import kernel


@kernel
def random_sequential_placement(pos, radii, order, fixed, head, nxt, ncx, ncz, lx, lz, px, pz,
                                rng, max_attempts):
    """Random sequential placement of disks in ``order`` avoiding overlaps, on an ncx x ncz
    cell list (``head`` (ncx ncz,) and ``nxt`` (N,), all -1; cells at least one largest
    diameter wide). Particles with fixed[i] keep their given position. Returns the number of
    placed particles."""
    n = radii.shape[0]
    wx = lx / ncx
    wz = lz / ncz
    placed = 0
    attempts = 0
    for k in range(n):
        i = order[k]
        r = radii[i]
        while True:
            if fixed[i]:
                x = pos[i, 0]
                z = pos[i, 1]
            else:
                attempts += 1
                if attempts > max_attempts:
                    return placed
                x = rng.random() * lx if px else r + rng.random() * (lx - 2 * r)
                z = rng.random() * lz if pz else r + rng.random() * (lz - 2 * r)
            cx = min(int(x / wx), ncx - 1)
            cz = min(int(z / wz), ncz - 1)
            ok = True
            for dz in range(-1, 2):
                ccz = cz + dz
                if pz:
                    ccz %= ncz
                elif ccz < 0 or ccz >= ncz:
                    continue
                for dx in range(-1, 2):
                    ccx = cx + dx
                    if px:
                        ccx %= ncx
                    elif ccx < 0 or ccx >= ncx:
                        continue
                    j = head[ccx + ncx * ccz]
                    while j >= 0:
                        ddx = x - pos[j, 0]
                        ddz = z - pos[j, 1]
                        if px:
                            ddx -= lx * np.round(ddx / lx)
                        if pz:
                            ddz -= lz * np.round(ddz / lz)
                        s = r + radii[j]
                        if ddx * ddx + ddz * ddz < s * s * (1.0 + 1e-9):
                            ok = False
                            break
                        j = nxt[j]
                    if not ok:
                        break
                if not ok:
                    break
            if ok or fixed[i]:
                break
        pos[i, 0] = x
        pos[i, 1] = z
        c = cx + ncx * cz
        nxt[i] = head[c]
        head[c] = i
        placed += 1
    return placed
