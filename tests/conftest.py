"""Shared helpers for the tests."""

from __future__ import annotations

import numpy as np
import pytest

from evmd import Box, Config, Simulation, State
from evmd.kernels import blocks, engine, nlist
from evmd.kernels import layout as L
from evmd.kernels.dynamics import s_of_t, t_of_s


def make_state(pos, vel, radii, masses, lx, lz, boundary="periodic", species=None):
    radii = np.asarray(radii, dtype=float)
    if species is None:
        species = np.where(radii > 1.0 + 1e-12, 1, 0)
        species[radii > 1.25 + 1e-12] = 2
    return State(np.asarray(pos, float), np.asarray(vel, float), radii, np.asarray(masses, float),
                 np.asarray(species), Box(lx, lz, boundary))


def make_sim(state, restitution=1.0, friction=0.0, wall_restitution=1.0, seed=0, **sections):
    """A Simulation of a given state; extra sections (e.g. driving={...}) go to the config."""
    cfg = {"system": {"boundary": state.box.boundary},
           "dynamics": {"restitution": restitution, "friction": friction,
                        "wall_restitution": wall_restitution},
           "driving": {"kind": "none"}}
    for k, v in sections.items():
        cfg.setdefault(k, {}).update(v)
    return Simulation(Config.from_dict(cfg), seed=seed, state=state)


class KernelStepper:
    """Drive a Simulation's kernel one event at a time and report each physical event
    (pair or wall collision) with the synchronised state right after it, in real time."""

    def __init__(self, sim, epoch=1.0):
        self.sim = sim
        self.gamma = sim.prm.gamma
        self.epoch = epoch if self.gamma == 0 else min(epoch, 0.5 / self.gamma)
        self.t_epoch = sim.time
        self.s_end = s_of_t(self.epoch, self.gamma)

    def synced(self, s):
        """Positions (wrapped) and true velocities of all particles at rescaled time s."""
        pf = self.sim.w.pf
        pos = pf[:, L.X:L.Z + 1] + pf[:, L.UX:L.UZ + 1] * (s - pf[:, L.SCLOCK])[:, None]
        box = np.array([self.sim.prm.lx, self.sim.prm.lz])
        per = np.array([self.sim.prm.periodic_x, self.sim.prm.periodic_z])
        pos[:, per] %= box[per]
        vel = pf[:, L.UX:L.UZ + 1] * (1.0 - self.gamma * s)
        return pos, vel

    def next_physical(self, max_steps=100_000):
        w, prm = self.sim.w, self.sim.prm
        for _ in range(max_steps):
            i, s = blocks.peek(w.cal)
            if not s < self.s_end:
                engine.rebase(w, prm, self.s_end)
                self.t_epoch += self.epoch
                continue
            partner = int(w.pi[i, L.PARTNER])
            c0 = int(w.counters[L.C_COLLISIONS] + w.counters[L.C_WALL])
            _, advance = nlist.loop_kernels(prm)  # the cells' or the neighbour lists'
            status, _, _ = advance(w, prm, self.sim.rng, self.s_end, 1, 1 << 62, 1e300)
            assert status in (L.ST_BUDGET, L.ST_DONE)
            if int(w.counters[L.C_COLLISIONS] + w.counters[L.C_WALL]) > c0:
                pos, vel = self.synced(s)
                return self.t_epoch + t_of_s(s, self.gamma), i, partner, pos, vel
        raise RuntimeError("no physical event")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
