"""Start states: random placement for dilute systems, a melted lattice for moderate densities.

``start_state`` picks the method from the packing fraction; denser states come from
compression (see ``evmd prepare``).
"""

from __future__ import annotations

import math

import numpy as np

from .config import Config, ConfigError
from .state import (RSA_LIMIT, Box, State, composition, intruder_position, make_box,
                    maxwell_velocities, random_placement)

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
        ncol = int(math.floor((box.lx - 2 * r_fluid * wall_x) / a)) + int(wall_x)
        nrow = int(math.floor((box.lz - 2 * r_fluid * wall_z) / (a * math.sqrt(3) / 2))) + int(wall_z)
        if box.periodic_z and nrow % 2:
            nrow -= 1  # keep the triangular stacking periodic
        if ncol > 0 and nrow > 0:
            dx = (box.lx - 2 * r_fluid * wall_x) / (ncol - wall_x) if ncol > wall_x else box.lx
            dz = (box.lz - 2 * r_fluid * wall_z) / (nrow - wall_z) if nrow > wall_z else box.lz
            x0 = r_fluid * wall_x + (0 if wall_x else 0.25 * dx)
            z0 = r_fluid * wall_z + (0 if wall_z else 0.5 * dz)
            jj, ii = np.meshgrid(np.arange(nrow), np.arange(ncol), indexing="ij")
            shift = 0.5 * dx * (jj % 2) * (0 if wall_x else 1)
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


def start_state(cfg: Config, rng) -> State:
    """The start state of a run without a given State: random placement up to RSA_LIMIT,
    a triangular lattice up to LATTICE_LIMIT (melts in a few collisions per disk), with
    Maxwellian velocities at driving.temperature."""
    eta = cfg.system.packing_fraction
    radii, masses, species = composition(cfg)
    box = make_box(cfg, radii)
    fixed = {}
    if cfg.intruder.enabled:
        fixed[len(radii) - 1] = intruder_position(cfg, box)
    if eta <= RSA_LIMIT:
        pos = random_placement(radii, box, rng, fixed)
        method = "random"
    elif eta <= LATTICE_LIMIT:
        pos = lattice_placement(radii, box, rng, fixed)
        method = "lattice"
    else:
        raise ConfigError(
            f"system.packing_fraction = {eta} needs a compressed start state (random placement "
            f"reaches {RSA_LIMIT}, a lattice start {LATTICE_LIMIT}); set [system] initial to a "
            f"file from `evmd prepare`")
    vel = maxwell_velocities(masses, cfg.driving.temperature, rng)
    return State(pos, vel, radii, masses, species, box, meta={"start": method})
