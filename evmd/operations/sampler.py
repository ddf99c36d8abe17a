"""Observables sampled during a run (an operation of the Simulation).

Per sample, all float64: time [time], kinetic_energy [m_s R_s^2/time^2], temperature
(T = sum m v^2/(2N), all particles) [m_s R_s^2/time^2], temperature_small, temperature_big
(same per species), momentum_x, momentum_z (sum m v) [m_s R_s/time], collisions (cumulative
pair collisions) and collisions_<a>_<b> per species pair, wall_collisions, kicks, virial
(cumulative sum sigma_ij |Delta p_ij| over pair collisions) [m_s R_s^2/time], min_gap
(smallest (r_ij - sigma_ij)/sigma_ij, dimensionless), and with an intruder: intruder_x
(unwrapped), intruder_z [R_s], intruder_vx, intruder_vz [R_s/time], force_impulse_x
(cumulative impulse of the force kicks) [m_s R_s/time].
"""

from __future__ import annotations

import numpy as np

from evmd.kernels.layout import C_COLLISIONS, C_KICKS, C_WALL, F_FORCE_IMPULSE_X, F_VIRIAL
from evmd.model.state import BIG, SMALL

BASE_FIELDS = ("time", "kinetic_energy", "temperature", "temperature_small", "temperature_big",
               "momentum_x", "momentum_z", "collisions", "wall_collisions", "kicks", "virial",
               "min_gap")
PAIR_FIELDS = ((0, 0, "collisions_small_small"), (0, 1, "collisions_small_big"),
               (1, 1, "collisions_big_big"), (0, 2, "collisions_small_intruder"),
               (1, 2, "collisions_big_intruder"))
INTRUDER_FIELDS = ("intruder_x", "intruder_z", "intruder_vx", "intruder_vz", "force_impulse_x")


def sample(sim) -> dict:
    """Observables of a synchronised simulation (velocities are true velocities)."""
    v = sim.velocities
    m = sim.masses
    species = sim.species
    c, a = sim.w.counters, sim.w.accum
    ke_i = 0.5 * m * (v[:, 0] ** 2 + v[:, 1] ** 2)
    n = len(m)
    out = {
        "time": sim.time,
        "kinetic_energy": float(ke_i.sum()),
        "temperature": float(ke_i.sum() / n),
        "momentum_x": float(np.sum(m * v[:, 0])),
        "momentum_z": float(np.sum(m * v[:, 1])),
        "collisions": float(c[C_COLLISIONS]),
        "wall_collisions": float(c[C_WALL]),
        "kicks": float(c[C_KICKS]),
        "virial": float(a[F_VIRIAL]),
        "min_gap": sim.min_gap()[0],
    }
    pairs = sim.w.pairs
    for a_, b_, name in PAIR_FIELDS:
        out[name] = float(pairs[a_, b_])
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
        out["force_impulse_x"] = float(a[F_FORCE_IMPULSE_X])
    return out


class ObservableRecorder:
    """Operation: sample the observables every ``interval`` [time] and keep them in memory.
    ``on_sample(record)`` callbacks (e.g. an HDF5 writer) receive each record."""

    def __init__(self, interval: float, on_sample=None):
        self.interval = float(interval)
        self.records: list[dict] = []
        self.on_sample = [] if on_sample is None else list(on_sample)

    def __call__(self, sim):
        rec = sample(sim)
        self.records.append(rec)
        for cb in self.on_sample:
            cb(rec)

    def arrays(self) -> dict:
        if not self.records:
            return {}
        keys = self.records[0].keys()
        return {k: np.array([r[k] for r in self.records], dtype=np.float64) for k in keys}
