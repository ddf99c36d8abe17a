"""Dense start states: Lubachevsky-Stillinger compression and equilibration.

``compress`` grows all radii inside the final box in an event-driven loop
(kernels/growth.py) until the target packing fraction; ``equilibrate`` then runs the state
under the production engine (evmd.model.eventloop) with elastic or the run's own dynamics;
``prepare_state`` does both (`evmd prepare` writes ensembles of them, evmd.jobs.prepare).
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import asdict, dataclass

import numpy as np

from evmd.config import Config, ConfigError
from evmd.init.placement import (composition, intruder_position, make_box, maxwell_velocities,
                                 random_placement, spatially_ordered)
from evmd.kernels import growth
from evmd.kernels import layout as L
from evmd.model.setup import (build_loop, cell_windows, cells_along, new_world, seed_sequence,
                              validate_state)
from evmd.model.state import INTRUDER, State


# ----------------------------------------------------------------------------- compression
OVERSHOOT = 1e-9
"""The growth runs to lambda = 1 + OVERSHOOT and the radii are then set to exactly their final
values: every contact of the compressed state becomes a gap >= 1e-9 sigma, far above round-off
(~1e-14 sigma), so the state is strictly overlap-free."""

_CELL_MARGIN = 1e-7  # cells wider than the contact distance at 1 + OVERSHOOT


@dataclass
class CompressionResult:
    """What a compression did (stored as provenance with every prepared state)."""

    protocol: str
    packing_fraction: float
    """packing fraction of the returned state (exactly the target)"""
    start_fraction: float
    growth_rate: float
    """[1/time] d lambda/dt at T = 1"""
    epochs: int
    """number of velocity rescalings + 1"""
    events: int
    collisions: int
    final_pressure: float
    """reduced pressure Z = PA/(NT) of the growing system over its last stretch (LS
    non-equilibrium value; it diverges at jamming)"""
    wall_seconds: float
    """[s] wall time of the compression (placement and event loop)"""

    def to_dict(self):
        return asdict(self)


def _growth_world(pos, vel, radii, masses, pinned, large, box, w_min):
    """The growth loop's World (the engine's factory, pinned particles with inverse mass 0)
    and its cell parameters (the engine's cell-grid rule)."""
    ncx = cells_along(box.lx, w_min)
    ncz = cells_along(box.lz, w_min)
    win = cell_windows(radii, large, box, ncx, ncz, w_min, "the compression, on a periodic axis,")
    w = new_world(pos, vel, radii, masses, ncx * ncz, large,
                  inv_masses=np.where(pinned, 0.0, 1.0 / masses))
    for col in (L.COLL_S, L.CROSS_S, L.KICK_S, L.FORCE_S):  # none scheduled in the growth
        w.pe[:, col] = np.inf
    cells = dict(lx=float(box.lx), lz=float(box.lz), periodic_x=bool(box.periodic_x),
                 periodic_z=bool(box.periodic_z), ncx=int(ncx), ncz=int(ncz),
                 wx=float(box.lx / ncx), wz=float(box.lz / ncz), winx=win[0], winz=win[1],
                 prefetch=int(L.prefetch_level(w)))
    return w, cells


def _wrap_into_box(pos, box):
    """Fold periodic coordinates into [0, L) (np.mod can round up to L itself)."""
    pos = pos.copy()
    for axis, length, periodic in ((0, box.lx, box.periodic_x), (1, box.lz, box.periodic_z)):
        if periodic:
            x = np.mod(pos[:, axis], length)
            pos[:, axis] = np.where(x >= length, x - length, x)
    return pos


def compress(cfg: Config, rng) -> tuple[State, CompressionResult]:
    """Lubachevsky-Stillinger compression to system.packing_fraction ([packing] settings).

    Disks are placed at random at packing fraction packing.start_fraction with radii
    lambda0 R_i (R_i the final radii, lambda0 = sqrt(start/target)) inside the final box
    (state.make_box), the intruder at its configured position and pinned there; all radii then
    grow as R_i lambda(t), d lambda/dt = packing.growth_rate, in an event-driven loop
    (kernels/growth.py) whose velocities are rescaled to T = 1 (zero drift) whenever the kinetic
    energy has risen by packing.rescale_tolerance. At lambda = 1 the radii are exactly R_i and
    the packing fraction is exactly the target. Velocities of the returned state are fresh
    Maxwellian ones at driving.temperature.

    Raises ConfigError if the growth jams (reduced pressure above packing.max_pressure) or
    uses up packing.max_events before reaching the target; the message names the packing
    fraction reached and the estimated jamming point.
    """
    wall0 = _time.perf_counter()
    p = cfg.packing
    target = cfg.system.packing_fraction
    radii, masses, species = composition(cfg)
    box = make_box(cfg, radii)
    n = len(radii)
    large = species == INTRUDER
    pinned = large.copy()
    mobile = ~pinned
    n_mobile = int(mobile.sum())
    start = min(p.start_fraction, target)
    lam = math.sqrt(start / target)
    fixed = {}
    if cfg.intruder.enabled:
        fixed[n - 1] = intruder_position(cfg, box)
    try:
        pos = random_placement(radii * lam, box, rng, fixed)
    except ConfigError as exc:
        raise ConfigError(f"packing.start_fraction = {p.start_fraction}: {exc}") from None
    vel = np.zeros((n, 2))
    vel[mobile] = maxwell_velocities(masses[mobile], 1.0, rng)
    r_fluid = float(radii[~large].max()) if (~large).any() else float(radii.max())
    w, cells = _growth_world(pos, vel, radii, masses, pinned, large, box,
                             2.0 * r_fluid * (1.0 + _CELL_MARGIN))
    lam_end = 1.0 + OVERSHOOT
    max_events = p.max_events or 20000 * n
    kinetic0 = float(n_mobile)  # KE = N T at T = 1 (2D)
    budget = max(10 * n, 100_000)  # events per kernel call
    epochs = 0
    # jamming watch: pressure over stretches of >= n collisions
    win_virial = win_kt = 0.0
    win_coll0 = 0
    z_last = float("nan")
    rate = float(p.growth_rate)
    while True:
        gp = growth.GrowthParams(lam0=lam, rate=rate, **cells)
        w.accum[growth.G_KINETIC] = 0.5 * float(np.sum(masses[:, None] * w.pf[:, L.UX:L.UZ + 1] ** 2))
        w.accum[growth.G_VIRIAL] = 0.0
        growth.start(w, gp)
        epochs += 1
        t_end = (lam_end - lam) / rate
        ke_start = w.accum[growth.G_KINETIC]
        status, t, _ = growth.advance(w, gp, t_end, budget, kinetic0 * (1.0 + p.rescale_tolerance))
        if status == L.ST_NAN:
            raise RuntimeError(f"compression: non-finite event time at lambda = {lam}")
        growth.synchronise(w, t)
        ke_end = 0.5 * float(np.sum(masses[:, None] * w.pf[:, L.UX:L.UZ + 1] ** 2))
        win_virial += w.accum[growth.G_VIRIAL]
        win_kt += 0.5 * (ke_start + ke_end) / n_mobile * t
        lam = lam_end if status == L.ST_DONE else growth.scale_at(gp, t)
        if status == L.ST_DONE:
            break
        ncoll = int(w.counters[L.C_COLLISIONS])
        if ncoll - win_coll0 >= n and win_kt > 0:
            # P A = N T + sum sigma |dp| / (2 dt)  =>  Z = 1 + virial / (2 N <T dt>)
            z_last = 1.0 + win_virial / (2.0 * n_mobile * win_kt)
            win_virial = win_kt = 0.0
            win_coll0 = ncoll
            if z_last > p.max_pressure:
                _jammed(cfg, lam, z_last, "the reduced pressure Z = "
                        f"{z_last:.3g} exceeds packing.max_pressure = {p.max_pressure:g}")
        if w.counters[L.C_EVENTS] > max_events:
            _jammed(cfg, lam, z_last, f"the event budget packing.max_events = {max_events} "
                    f"is used up")
        # new epoch: T = 1 and no drift for the mobile disks
        v = w.pf[:, L.UX:L.UZ + 1]
        v[mobile] -= (masses[mobile, None] * v[mobile]).sum(axis=0) / masses[mobile].sum()
        ke = 0.5 * float(np.sum(masses[:, None] * v**2))
        v[mobile] *= math.sqrt(kinetic0 / ke)
    pos = _wrap_into_box(w.pf[:, L.X:L.Z + 1], box)
    vel = maxwell_velocities(masses, cfg.driving.temperature, rng)
    state = spatially_ordered(State(pos, vel, radii, masses, species, box,
                                    meta={"start": "compressed"}))
    res = CompressionResult(
        protocol=p.protocol, packing_fraction=state.packing_fraction, start_fraction=start,
        growth_rate=float(p.growth_rate), epochs=epochs, events=int(w.counters[L.C_EVENTS]),
        collisions=int(w.counters[L.C_COLLISIONS]), final_pressure=float(z_last),
        wall_seconds=_time.perf_counter() - wall0)
    return state, res


def _jammed(cfg, lam, z, why):
    eta = cfg.system.packing_fraction * lam * lam
    est = ""
    if math.isfinite(z) and z > 2.0:
        # free-volume form near jamming in 2D: Z ~ 2 / (1 - eta/eta_J)
        est = f", estimated jamming point eta_J ~ {eta / (1.0 - 2.0 / z):.4f}"
    raise ConfigError(
        f"system.packing_fraction = {cfg.system.packing_fraction} cannot be reached: the "
        f"compression jammed at packing fraction {eta:.4f}{est} ({why}); the reachable packing "
        f"fraction for this mixture, box and packing.growth_rate = {cfg.packing.growth_rate:g} "
        f"is about {eta:.3f}: lower system.packing_fraction or packing.growth_rate")



# ----------------------------------------------------------------------------- equilibration
def equilibration_config(cfg: Config) -> Config:
    """The config the production engine equilibrates a compressed state with: elastic
    (eps = 1, no friction, no driving) or the run's own dynamics ([packing]
    equilibration_dynamics); the intruder force is off in both (the paper switches it on only
    after equilibration)."""
    changes = {"intruder": {"force": 0.0}, "system": {"initial": "", "member": 0}}
    if cfg.packing.equilibration_dynamics == "elastic":
        changes["dynamics"] = {"restitution": 1.0, "friction": 0.0, "wall_restitution": 1.0}
        changes["driving"] = {"kind": "none"}
    return cfg.replace(**changes)


def equilibrate(state: State, cfg: Config, seed: int, duration: float | None = None) -> State:
    """Run ``state`` under the production engine for ``duration`` [time] (default
    packing.equilibration) with ``equilibration_config(cfg)`` and the event loop's random
    stream of seed ``seed`` (that of ``evmd.Simulation(..., seed=seed, state=state)``);
    returns the final state with time 0 and image counters 0."""
    duration = cfg.packing.equilibration if duration is None else float(duration)
    meta = dict(state.meta)
    if duration > 0:
        validate_state(state)
        _, loop_seq = seed_sequence(seed).spawn(2)
        loop, _ = build_loop(equilibration_config(cfg), state, loop_seq)
        loop.advance(loop.time + duration)
        state = loop.state()
        meta["equilibration_collisions"] = loop.counters()["collisions"]
    state = State(state.positions, state.velocities, state.radii, state.masses, state.species,
                  state.box, np.zeros_like(state.image), 0.0, meta)
    state.meta["equilibration"] = duration
    state.meta["equilibration_dynamics"] = cfg.packing.equilibration_dynamics
    return state


def prepare_state(cfg: Config, rng) -> tuple[State, dict]:
    """Compress (``compress``) and equilibrate (``equilibrate``) one start state; the seed of
    the equilibration run is drawn from ``rng``. Returns the state and its provenance dict."""
    state, res = compress(cfg, rng)
    eq_seed = int(rng.integers(0, 2**63 - 1))
    t0 = _time.perf_counter()
    state = equilibrate(state, cfg, eq_seed)
    info = {"compression": res.to_dict(), "equilibration": {
        "duration": cfg.packing.equilibration, "dynamics": cfg.packing.equilibration_dynamics,
        "seed": eq_seed, "collisions": int(state.meta.get("equilibration_collisions", 0)),
        "wall_seconds": _time.perf_counter() - t0}}
    state.meta["start"] = "compressed"
    return state, info
