"""Start states for the comparisons: evmd's own, equilibrated by evmd, then given to both codes.

* ``evmd.Simulation(cfg, seed).state``: random placement, melted lattice up to 0.70, and
  Lubachevsky-Stillinger compression beyond (evmd.packing, issue 4); ``initial`` hands a
  prepared ensemble file (`evmd prepare`) to evmd as ``[system] initial`` (replica r takes
  ``member = r``).
* boundary "walls" below 0.70: evmd's triangular lattice overlaps there (its rectangular wall
  variant checks the wrong neighbour distance), so if evmd's own start fails we place evmd's
  periodic-x lattice (evmd.packing.lattice_placement) in a box shortened by one big-disk
  diameter and shift it by one radius: no disk touches a wall or another disk.
* if evmd cannot build a dense state (compression failed), NeedsDenseState: the cases report
  the point as skipped with the reason.
"""

from __future__ import annotations

import numpy as np

import evmd
from evmd.config import ConfigError
from evmd.packing import lattice_placement
from evmd.state import (INTRUDER, Box, State, composition, intruder_position, make_box,
                        maxwell_velocities)


class NeedsDenseState(RuntimeError):
    """The state point needs a compressed start state that is not available yet."""


def _walls_lattice(cfg, rng) -> State:
    radii, masses, species = composition(cfg)
    box = make_box(cfg, radii)
    r_fluid = float(radii[species != INTRUDER].max())
    short = Box(box.lx - 2.0 * r_fluid, box.lz, "periodic-x")
    fixed = {}
    if cfg.intruder.enabled:
        x, z = intruder_position(cfg, box)
        fixed[len(radii) - 1] = (x - r_fluid, z)
    pos = lattice_placement(radii, short, rng, fixed)
    pos[:, 0] += r_fluid
    vel = maxwell_velocities(masses, cfg.driving.temperature, rng)
    return State(pos, vel, radii, masses, species, box, meta={"start": "lattice-walls"})


def start_simulation(cfg, seed: int, initial=None, member: int = 0) -> "evmd.Simulation":
    """An evmd Simulation at t = 0 for ``cfg`` built from evmd's start state (see module doc);
    ``initial``/``member``: a prepared packing file and which of its states to take."""
    cfg = evmd.Config.from_dict(cfg) if isinstance(cfg, dict) else cfg
    if initial is not None:
        cfg = cfg.replace(system={"initial": str(initial), "member": int(member)})
    try:
        return evmd.Simulation(cfg, seed=seed)
    except ConfigError as exc:
        eta = cfg.system.packing_fraction
        if "compress" in str(exc) and eta > 0.69:
            raise NeedsDenseState(
                f"packing fraction {eta}: evmd could not build a compressed start state; "
                f"pass a prepared one (initial=FILE, CLI --initial) ({exc})") from None
        if cfg.system.boundary != "walls":
            raise
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[0])
    try:
        state = _walls_lattice(cfg, rng)
    except ConfigError as exc:
        raise NeedsDenseState(f"walls lattice start failed at eta = "
                              f"{cfg.system.packing_fraction} ({exc})") from None
    return evmd.Simulation(cfg, seed=seed, state=state)


def equilibrated_state(cfg, seed: int, duration: float, initial=None, member: int = 0) -> State:
    """evmd's start state run for ``duration`` [time] under ``cfg`` (force on the intruder
    off), returned with time reset to 0: the common start of both codes."""
    cfg = evmd.Config.from_dict(cfg) if isinstance(cfg, dict) else cfg
    quiet = cfg.replace(intruder={"force": 0.0})
    sim = start_simulation(quiet, seed, initial, member)
    if duration > 0:
        sim.run(duration=duration)
    st = sim.state
    st.time = 0.0
    st.image[:] = 0
    st.meta = dict(sim.start_meta, equilibrated=float(duration), seed=int(seed))
    return st
