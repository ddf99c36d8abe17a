"""Start configurations: composition and box of a config, random sequential placement,
Maxwellian velocities, and the spatial (Morton) numbering of the particles.

``composition`` lists fluid disks first (small then big) and the intruder last; start states
are then renumbered by ``spatially_ordered`` so that disks close in space are close in
memory, which makes the event loop faster.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from evmd.config import Config, ConfigError
from evmd.model.state import BIG, INTRUDER, SMALL, Box, State


# ----------------------------------------------------------------------------- composition
def _spread_bits(v):
    """Put the low 21 bits of v at the even bit positions (for Morton keys)."""
    v = v & np.uint64(0x1FFFFF)
    for shift, mask in ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF),
                        (8, 0x100F00F00F00F00F), (4, 0x10C30C30C30C30C3),
                        (2, 0x1249249249249249)):
        v = (v | (v << np.uint64(shift))) & np.uint64(mask)
    return v


def spatial_order(positions, width) -> np.ndarray:
    """Permutation that sorts particles along a Morton (Z-order) curve over square bins of
    side ``width`` [R_s] (about one cell of the event loop). Neighbouring disks then sit
    close together in memory: at N = 20000-200000 the event loop runs ~8% faster than with
    random order (docs/performance.md). Stable, so it is deterministic."""
    p = np.asarray(positions, dtype=float)
    ix = np.floor(p[:, 0] / width).astype(np.int64).clip(0, 0x1FFFFF).astype(np.uint64)
    iz = np.floor(p[:, 1] / width).astype(np.int64).clip(0, 0x1FFFFF).astype(np.uint64)
    return np.argsort(_spread_bits(ix) | (_spread_bits(iz) << np.uint64(1)), kind="stable")


def spatially_ordered(state: "State") -> "State":
    """``state`` renumbered by ``spatial_order`` with bins one fluid diameter wide."""
    fluid = state.species != INTRUDER
    width = 2.0 * float(state.radii[fluid].max() if fluid.any() else state.radii.max())
    return state.reordered(spatial_order(state.positions, width))


def composition(cfg: Config):
    """Radii, masses and species of the configured particles (fluid first, intruder last)."""
    s = cfg.system
    n_small = int(round(s.small_fraction * s.n))
    n_big = s.n - n_small
    radii = [s.small_radius] * n_small + [s.big_radius] * n_big
    masses = [s.small_mass] * n_small + [s.big_mass] * n_big
    species = [SMALL] * n_small + [BIG] * n_big
    if cfg.intruder.enabled:
        radii.append(cfg.intruder.radius)
        masses.append(cfg.intruder.mass)
        species.append(INTRUDER)
    return np.array(radii), np.array(masses), np.array(species, dtype=np.int64)


def make_box(cfg: Config, radii) -> Box:
    """Box whose area gives the configured packing fraction exactly (intruder included)."""
    s = cfg.system
    area = np.pi * np.sum(np.asarray(radii) ** 2) / s.packing_fraction
    lz = math.sqrt(area / s.aspect_ratio)
    lx = area / lz
    return Box(lx, lz, s.boundary)


def intruder_position(cfg: Config, box: Box):
    pos = cfg.intruder.position
    r = cfg.intruder.radius
    if isinstance(pos, str):
        if pos == "center":
            return 0.5 * box.lx, 0.5 * box.lz
        # "left": one intruder diameter from the left end
        return (2.0 * r if not box.periodic_x else 2.0 * r), 0.5 * box.lz
    x, z = float(pos[0]), float(pos[1])
    if not box.periodic_x and not (r <= x <= box.lx - r):
        raise ConfigError(f"intruder.position x = {x} is outside [{r}, {box.lx - r}] "
                          f"(box lx = {box.lx:.6g}, walls)")
    if not box.periodic_z and not (r <= z <= box.lz - r):
        raise ConfigError(f"intruder.position z = {z} is outside [{r}, {box.lz - r}] "
                          f"(box lz = {box.lz:.6g}, walls)")
    return x % box.lx, z % box.lz


# ----------------------------------------------------------------------------- placement
@nb.njit(cache=True)
def _rsa(pos, radii, order, fixed, lx, lz, px, pz, rng, max_attempts, w):
    """Random sequential placement of disks in ``order`` avoiding overlaps, with a cell grid
    of cells at least ``w`` >= the largest contact distance wide. Particles with fixed[i]
    keep their given position. Returns the number of placed particles."""
    n = radii.shape[0]
    ncx = max(1, int(lx / w))
    ncz = max(1, int(lz / w))
    wx = lx / ncx
    wz = lz / ncz
    head = -np.ones(ncx * ncz, dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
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


RSA_LIMIT = 0.45  # random sequential placement stalls near 0.547 (disks); stay well below


def random_placement(radii, box: Box, rng, fixed_positions=None, max_attempts_per_disk=2000):
    """Overlap-free random positions (random sequential addition, largest disks first)."""
    n = len(radii)
    pos = np.zeros((n, 2))
    fixed = np.zeros(n, dtype=np.bool_)
    if fixed_positions:
        for i, (x, z) in fixed_positions.items():
            pos[i] = (x, z)
            fixed[i] = True
    order = np.argsort(-np.asarray(radii), kind="stable").astype(np.int64)
    # cells one contact distance wide, but no more of them than the disks need (a dilute box
    # must not allocate GBs of empty cells); the cells only filter the exact overlap test, so
    # their width does not change the placement
    from evmd.memory import cell_cap

    w, cap = 2.0 * float(np.max(radii)), cell_cap(n)
    while max(1, int(box.lx / w)) * max(1, int(box.lz / w)) > cap:
        w = max(1.01 * w, math.sqrt(box.area / cap))
    placed = _rsa(pos, np.asarray(radii, dtype=float), order, fixed, box.lx, box.lz,
                  box.periodic_x, box.periodic_z, rng, max_attempts_per_disk * n, w)
    if placed < n:
        raise ConfigError(
            f"system.packing_fraction = {np.pi * np.sum(np.asarray(radii) ** 2) / box.area:.4g} "
            f"could not be reached by random placement ({placed} of {n} disks placed); "
            f"random placement works up to about {RSA_LIMIT}; denser start states need "
            f"compression (evmd prepare)")
    return pos


def maxwell_velocities(masses, temperature, rng, remove_drift=True):
    """Maxwell-Boltzmann velocities at exactly ``temperature`` (T = sum m v^2/(2N)),
    with zero total momentum if ``remove_drift``."""
    masses = np.asarray(masses, dtype=float)
    n = len(masses)
    v = rng.standard_normal((n, 2)) * np.sqrt(temperature / masses)[:, None]
    if remove_drift and n > 1:
        v -= (masses[:, None] * v).sum(axis=0) / masses.sum()
    t_now = 0.5 * np.sum(masses[:, None] * v**2) / n
    if t_now > 0:
        v *= math.sqrt(temperature / t_now)
    return v
