"""Particle state: the Box and a synchronised State (positions, velocities, species).

Species codes: 0 small fluid disk, 1 big fluid disk, 2 intruder. Start states made by evmd
(evmd.init) list the fluid first and are then renumbered in a spatial (Morton) order, so
find species by ``species`` (or ``intruder_index``), not by position in the arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SMALL, BIG, INTRUDER = 0, 1, 2
SPECIES_NAMES = ("small", "big", "intruder")


@dataclass
class Box:
    """Rectangular box [0, lx) x [0, lz) [R_s]; ``boundary`` as in the config."""

    lx: float
    lz: float
    boundary: str

    @property
    def periodic_x(self) -> bool:
        return self.boundary in ("periodic", "periodic-x")

    @property
    def periodic_z(self) -> bool:
        return self.boundary == "periodic"

    @property
    def area(self) -> float:
        return self.lx * self.lz


@dataclass
class State:
    """A synchronised state: all particles at the same time ``time``.

    positions [R_s] (N, 2) in the box (wrapped on periodic axes); image (N, 2) periodic image
    counters so that unwrapped = positions + image * (lx, lz); velocities [R_s/time] (N, 2);
    radii [R_s]; masses [m_s]; species (0 small, 1 big, 2 intruder).
    """

    positions: np.ndarray
    velocities: np.ndarray
    radii: np.ndarray
    masses: np.ndarray
    species: np.ndarray
    box: Box
    image: np.ndarray = None
    time: float = 0.0
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        n = len(self.radii)
        self.positions = np.ascontiguousarray(self.positions, dtype=np.float64).reshape(n, 2)
        self.velocities = np.ascontiguousarray(self.velocities, dtype=np.float64).reshape(n, 2)
        self.radii = np.ascontiguousarray(self.radii, dtype=np.float64)
        self.masses = np.ascontiguousarray(self.masses, dtype=np.float64)
        self.species = np.ascontiguousarray(self.species, dtype=np.int64)
        if self.image is None:
            self.image = np.zeros((n, 2), dtype=np.int64)
        self.image = np.ascontiguousarray(self.image, dtype=np.int64).reshape(n, 2)

    @property
    def n(self) -> int:
        return len(self.radii)

    @property
    def intruder_index(self) -> int:
        idx = np.flatnonzero(self.species == INTRUDER)
        return int(idx[0]) if len(idx) else -1

    @property
    def packing_fraction(self) -> float:
        return float(np.pi * np.sum(self.radii**2) / self.box.area)

    def unwrapped_positions(self) -> np.ndarray:
        return self.positions + self.image * np.array([self.box.lx, self.box.lz])

    def kinetic_energy(self) -> float:
        return float(0.5 * np.sum(self.masses[:, None] * self.velocities**2))

    def temperature(self) -> float:
        """T = sum m v^2 / (2N) (2D, k_B = 1)."""
        return self.kinetic_energy() / self.n

    def reordered(self, order) -> "State":
        """The same state with particle k of the result = particle order[k] of this one."""
        o = np.asarray(order)
        return State(self.positions[o], self.velocities[o], self.radii[o], self.masses[o],
                     self.species[o], self.box, self.image[o], self.time, dict(self.meta))

    def copy(self) -> "State":
        return State(self.positions.copy(), self.velocities.copy(), self.radii.copy(),
                     self.masses.copy(), self.species.copy(), Box(self.box.lx, self.box.lz,
                     self.box.boundary), self.image.copy(), self.time, dict(self.meta))
