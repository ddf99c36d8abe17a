"""The start state of a run: a prepared file, random placement, a lattice, or compression.

``start_state`` picks the method by packing fraction: the file ``[system] initial`` if set;
random sequential placement up to RSA_LIMIT, a triangular lattice up to LATTICE_LIMIT
(it melts in a few collisions per disk), and Lubachevsky-Stillinger compression plus
equilibration beyond (evmd.init.packing).
"""

from __future__ import annotations

import math

import numpy as np

from evmd.config import Config, ConfigError
from evmd.init.packing import equilibrate, prepare_state
from evmd.init.placement import (LATTICE_LIMIT, RSA_LIMIT, composition, intruder_position,
                                 lattice_placement, make_box, maxwell_velocities,
                                 random_placement, spatially_ordered)
from evmd.io.states import PREPARED_FORMAT, read_start_state
from evmd.model.state import State


def start_state(cfg: Config, rng) -> State:
    """The start state of a run without a given State: member ``system.member`` of the file
    ``system.initial`` if set; else random placement up to RSA_LIMIT, a triangular lattice up
    to LATTICE_LIMIT (melts in a few collisions per disk), and compression plus equilibration
    beyond; velocities Maxwellian at driving.temperature. Then, with an intruder and
    ``intruder.force_off_equilibration`` > 0, that long under the run's dynamics with the
    force off (``force_off``)."""
    state = _placed(cfg, rng)
    if cfg.intruder.enabled and cfg.intruder.force_off_equilibration > 0:
        state = force_off(state, cfg, int(rng.integers(0, 2**63 - 1)))
    return state


def force_off(state: State, cfg: Config, seed: int) -> State:
    """``state`` run for intruder.force_off_equilibration [time] under the configured dynamics
    and driving with the intruder force off (evmd.init.packing.equilibrate with
    equilibration_dynamics "run"; random stream of ``seed``); the result has time 0 (the
    switch-on) and carries the phase in its meta (``force_off_equilibration``,
    ``force_off_seed``, ``force_off_collisions``) beside the start's own."""
    meta = dict(state.meta)
    out = equilibrate(state, cfg.replace(packing={"equilibration_dynamics": "run"}), seed,
                      duration=cfg.intruder.force_off_equilibration)
    meta.update(force_off_equilibration=cfg.intruder.force_off_equilibration,
                force_off_seed=seed,
                force_off_collisions=int(out.meta.get("equilibration_collisions", 0)))
    out.meta = meta
    return out


def _placed(cfg: Config, rng) -> State:
    if cfg.system.initial:
        return load_start_state(cfg)
    eta = cfg.system.packing_fraction
    if eta > LATTICE_LIMIT:
        return prepare_state(cfg, rng)[0]
    radii, masses, species = composition(cfg)
    box = make_box(cfg, radii)
    fixed = {}
    if cfg.intruder.enabled:
        fixed[len(radii) - 1] = intruder_position(cfg, box)
    if eta <= RSA_LIMIT:
        pos = random_placement(radii, box, rng, fixed)
        method = "random"
    else:
        try:
            pos = lattice_placement(radii, box, rng, fixed)
        except ConfigError:  # box shape or walls leave too few sites: compress instead
            return prepare_state(cfg, rng)[0]
        method = "lattice"
    vel = maxwell_velocities(masses, cfg.driving.temperature, rng)
    return spatially_ordered(State(pos, vel, radii, masses, species, box,
                                   meta={"start": method}))


def load_start_state(cfg: Config) -> State:
    """Member ``system.member`` of the file ``system.initial`` (prepared ensemble, evmd-state
    file or finished run), checked against ``cfg``: composition (species, radii, masses in
    any order: the same number of disks of each species with the configured radius and mass),
    boundary and box (to 1e-12). Prepared states get their
    velocities rescaled to driving.temperature and their clocks and images reset (one ensemble
    serves runs at any temperature); other files are used as stored. Raises ConfigError
    naming the first mismatch."""
    state, info = read_start_state(cfg.system.initial, cfg.system.member)
    where = info["where"]
    radii, masses, species = composition(cfg)
    made = ""
    fc = info.get("file_config")
    if fc and "system" in fc:
        made = (f"; the file was made with system.n = {fc['system']['n']}, intruder.enabled = "
                f"{fc.get('intruder', {}).get('enabled')}")
    if state.n != len(radii):
        raise ConfigError(f"{where} holds {state.n} particles, the config {len(radii)} "
                          f"(system.n = {cfg.system.n}, intruder.enabled = "
                          f"{cfg.intruder.enabled}){made}")
    # order-free: generated states are renumbered spatially (state.spatially_ordered)
    ws = np.argsort(species, kind="stable")
    hs = np.argsort(state.species, kind="stable")
    for name, want, have in (("species", species, state.species), ("radii", radii, state.radii),
                             ("masses", masses, state.masses)):
        if not np.array_equal(want[ws], have[hs]):
            raise ConfigError(
                f"{where}: particle {name} differ from the config's composition (check "
                f"system.small_fraction, small/big radius and mass, intruder radius/mass)")
    if state.box.boundary != cfg.system.boundary:
        raise ConfigError(f"{where} has boundary {state.box.boundary!r}, the config "
                          f"system.boundary = {cfg.system.boundary!r}")
    box = make_box(cfg, radii)
    for name, want, have in (("Lx", box.lx, state.box.lx), ("Lz", box.lz, state.box.lz)):
        if not math.isclose(want, have, rel_tol=1e-12):
            raise ConfigError(
                f"{where} has box {name} = {have:.12g}, the config gives {want:.12g} (from "
                f"system.packing_fraction = {cfg.system.packing_fraction} and aspect_ratio = "
                f"{cfg.system.aspect_ratio})")
    if info["format"] == PREPARED_FORMAT:
        t_now = state.temperature()
        if t_now > 0:
            state.velocities *= math.sqrt(cfg.driving.temperature / t_now)
        state.image[:] = 0
        state.time = 0.0
    return state
