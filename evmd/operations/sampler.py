"""The one place where a running simulation is measured: ``observables(sim)`` and
``frame(sim)``, and the ``Sampler`` operation that records either every interval.

Observables per sample, all float64: time [time], kinetic_energy [m_s R_s^2/time^2],
temperature (T = sum m v^2/(2N), all particles) [m_s R_s^2/time^2], temperature_small,
temperature_big (same per species), momentum_x, momentum_z (sum m v) [m_s R_s/time],
collisions (cumulative pair collisions) and collisions_<a>_<b> per species pair,
wall_collisions, kicks, virial (cumulative sum sigma_ij |Delta p_ij| over pair collisions)
[m_s R_s^2/time], min_gap (smallest (r_ij - sigma_ij)/sigma_ij, dimensionless), and with an
intruder: intruder_x (unwrapped), intruder_z [R_s], intruder_vx, intruder_vz [R_s/time],
force_impulse_x (cumulative impulse of the pulling force) [m_s R_s/time].
"""

from __future__ import annotations

import numpy as np

from evmd.model.state import BIG, SMALL

BASE_FIELDS = ("time", "kinetic_energy", "temperature", "temperature_small", "temperature_big",
               "momentum_x", "momentum_z", "collisions", "wall_collisions", "kicks", "virial",
               "min_gap")
PAIR_FIELDS = ("collisions_small_small", "collisions_small_big", "collisions_big_big",
               "collisions_small_intruder", "collisions_big_intruder")
INTRUDER_FIELDS = ("intruder_x", "intruder_z", "intruder_vx", "intruder_vz", "force_impulse_x")


def observables(sim) -> dict:
    """The observables (module docstring) of a synchronised simulation."""
    v = sim.velocities
    m = sim.masses
    species = sim.species
    c = sim.counters
    ke_i = 0.5 * m * (v[:, 0] ** 2 + v[:, 1] ** 2)
    n = len(m)
    out = {
        "time": sim.time,
        "kinetic_energy": float(ke_i.sum()),
        "temperature": float(ke_i.sum() / n),
        "momentum_x": float(np.sum(m * v[:, 0])),
        "momentum_z": float(np.sum(m * v[:, 1])),
        "collisions": float(c["collisions"]),
        "wall_collisions": float(c["wall_collisions"]),
        "kicks": float(c["kicks"]),
        "virial": float(c["virial"]),
        "min_gap": sim.min_gap()[0],
    }
    for name in PAIR_FIELDS:  # a pair the system cannot have counts 0
        out[name] = float(c.get(name, 0))
    for name, code in (("temperature_small", SMALL), ("temperature_big", BIG)):
        sel = species == code
        out[name] = float(ke_i[sel].sum() / sel.sum()) if sel.any() else float("nan")
    k = sim.intruder_index
    if k >= 0:
        pos = sim.positions
        img = sim.image
        out["intruder_x"] = float(pos[k, 0] + img[k, 0] * sim.box.lx)
        out["intruder_z"] = float(pos[k, 1] + img[k, 1] * sim.box.lz)
        out["intruder_vx"] = float(v[k, 0])
        out["intruder_vz"] = float(v[k, 1])
        out["force_impulse_x"] = float(c["force_impulse_x"])
    return out


def frame(sim) -> dict:
    """A snapshot: time [time], positions [R_s] (N, 2), velocities [R_s/time], image (N, 2),
    and the time-independent masses [m_s] and species (copies)."""
    return {"time": sim.time, "positions": sim.positions.copy(),
            "velocities": sim.velocities.copy(), "image": sim.image.copy(),
            "masses": sim.masses.copy(), "species": sim.species.copy()}


class Sampler:
    """Operation: every ``interval`` [time], record ``quantity(sim)`` (a dict of numbers or
    arrays; default: ``observables``) in growable columns.

    ``arrays()`` returns the columns recorded so far: 1-D float64 for numbers, (samples, ...)
    for arrays. ``arrays``: columns to continue from (a resumed run). ``n``: samples so far.

        sim = evmd.Simulation(cfg)
        rec = sim.add_operation(evmd.Sampler(0.1))
        sim.run(duration=10.0)
        rec.arrays()["temperature"]
    """

    def __init__(self, interval: float, quantity=observables, arrays: dict | None = None):
        self.interval = float(interval)
        self.quantity = quantity
        self._cols: dict = {}
        self._n = 0
        if arrays:
            lengths = {len(v) for v in arrays.values()}
            if len(lengths) != 1:
                raise ValueError(f"columns to continue from have different lengths "
                                 f"{sorted(lengths)}")
            self._n = lengths.pop()
            self._cols = {k: np.array(v, dtype=np.float64) for k, v in arrays.items()}

    @property
    def n(self) -> int:
        """Number of samples so far."""
        return self._n

    def __call__(self, sim):
        rec = self.quantity(sim)
        if self._n == 0 and not self._cols:
            self._cols = {k: np.empty((64,) + np.shape(v),
                                      dtype=np.float64 if np.ndim(v) == 0 else np.asarray(v).dtype)
                          for k, v in rec.items()}
        if rec.keys() != self._cols.keys():
            raise RuntimeError(f"sampled fields changed: {sorted(rec)} vs {sorted(self._cols)}")
        for k, v in rec.items():
            col = self._cols[k]
            if self._n == len(col):
                col = self._cols[k] = np.concatenate([col, np.empty_like(col[:max(64, len(col))])])
            col[self._n] = v
        self._n += 1

    def arrays(self) -> dict:
        """The recorded columns (views up to the current sample count)."""
        return {k: v[:self._n] for k, v in self._cols.items()}


# the name of the observable sampler in earlier evmd versions
ObservableRecorder = Sampler
