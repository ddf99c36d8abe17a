"""Start configurations: composition and box of a config, random sequential placement,
Maxwellian velocities, and the spatial (Morton) numbering of the particles.

``composition`` lists fluid disks first (small then big) and the intruder last; start states
are then renumbered by ``spatially_ordered`` so that disks close in space are close in
memory, which makes the event loop faster.
"""

from __future__ import annotations

import math

import numpy as np

from evmd.config import Config, ConfigError
from evmd.model.memory import cell_cap
from evmd.kernels.placement import random_sequential_placement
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
    close together in memory: random order runs at 0.98 / 0.90 of it at N = 20000 / 200000
    (docs/performance.md). Stable, so it is deterministic."""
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
    radii = np.asarray(radii, dtype=float)
    w, cap = 2.0 * float(np.max(radii)), cell_cap(n)
    while max(1, int(box.lx / w)) * max(1, int(box.lz / w)) > cap:
        w = max(1.01 * w, math.sqrt(box.area / cap))
    ncx = max(1, int(box.lx / w))
    ncz = max(1, int(box.lz / w))
    head = np.full(ncx * ncz, -1, dtype=np.int64)
    nxt = np.full(n, -1, dtype=np.int64)
    placed = random_sequential_placement(pos, radii, order, fixed, head, nxt, ncx, ncz, box.lx,
                                         box.lz, box.periodic_x, box.periodic_z, rng,
                                         max_attempts_per_disk * n)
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


# ----------------------------------------------------------------------------- lattice
LATTICE_LIMIT = 0.70  # triangular lattice with spacing >= 2 R_big, with room to spare


def lattice_placement(radii, box: Box, rng, fixed_positions=None):
    """Disks on a triangular lattice (random species order), spacing as large as the box
    allows; sites overlapping a fixed particle (the intruder) are dropped. Raises ConfigError
    if the lattice cannot hold every disk with gaps."""
    radii = np.asarray(radii, dtype=float)
    fixed_positions = fixed_positions or {}
    free = np.array([i for i in range(len(radii)) if i not in fixed_positions])
    n_free = len(free)
    wall_x = 0.0 if box.periodic_x else 1.0
    wall_z = 0.0 if box.periodic_z else 1.0
    r_fluid = radii[free].max()
    # try decreasing spacings until enough sites exist
    area = box.area
    a = math.sqrt(2.0 * area / (math.sqrt(3.0) * n_free))
    for _ in range(200):
        # rows are staggered by half a spacing (triangular lattice); between x walls the
        # spacing leaves room for the shifted rows: r + (ncol - 1/2) dx = lx - r
        ncol = int(math.floor((box.lx - 2 * r_fluid * wall_x) / a + 0.5 * wall_x))
        nrow = int(math.floor((box.lz - 2 * r_fluid * wall_z) / (a * math.sqrt(3) / 2))) + int(wall_z)
        if box.periodic_z and nrow % 2:
            nrow -= 1  # keep the triangular stacking periodic
        if ncol > 0 and nrow > 0:
            dx = (box.lx - 2 * r_fluid) / (ncol - 0.5) if wall_x else box.lx / ncol
            dz = (box.lz - 2 * r_fluid * wall_z) / (nrow - wall_z) if nrow > wall_z else box.lz
            x0 = r_fluid if wall_x else 0.25 * dx
            z0 = r_fluid * wall_z + (0 if wall_z else 0.5 * dz)
            jj, ii = np.meshgrid(np.arange(nrow), np.arange(ncol), indexing="ij")
            shift = 0.5 * dx * (jj % 2)
            sites = np.column_stack([(x0 + ii * dx + shift).ravel(), (z0 + jj * dz).ravel()])
            keep = np.ones(len(sites), dtype=bool)
            for i, (x, z) in fixed_positions.items():
                d = sites - np.array([x, z])
                if box.periodic_x:
                    d[:, 0] -= box.lx * np.round(d[:, 0] / box.lx)
                if box.periodic_z:
                    d[:, 1] -= box.lz * np.round(d[:, 1] / box.lz)
                keep &= np.hypot(d[:, 0], d[:, 1]) > radii[i] + r_fluid
            sites = sites[keep]
            nearest = min(dx, math.hypot(0.5 * dx, dz))
            if len(sites) >= n_free and nearest > 2 * r_fluid * (1 + 1e-9):
                pos = np.zeros((len(radii), 2))
                chosen = rng.choice(len(sites), size=n_free, replace=False)
                pos[rng.permutation(free)] = sites[chosen]
                for i, (x, z) in fixed_positions.items():
                    pos[i] = (x, z)
                return pos
        a *= 0.995
    raise ConfigError(
        f"system.packing_fraction = {np.pi * np.sum(radii**2) / area:.4g} is too dense for a "
        f"lattice start (up to about {LATTICE_LIMIT}); use compression (evmd prepare)")
