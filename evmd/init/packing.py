"""Start states: random placement, a melted lattice, or Lubachevsky-Stillinger compression.

``start_state`` picks the method: a prepared file (``[system] initial``), random placement up to
RSA_LIMIT, a triangular lattice up to LATTICE_LIMIT, and beyond that ``compress`` (event-driven
growth of all radii inside the final box, kernels/growth.py) followed by ``equilibrate`` under
the production engine. Ensembles of such states are written by evmd.jobs.prepare (`evmd prepare`).
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import asdict, dataclass

import numpy as np

from evmd.config import Config, ConfigError
from evmd.init.placement import (
    RSA_LIMIT,
    composition,
    intruder_position,
    make_box,
    maxwell_velocities,
    random_placement,
    spatially_ordered,
)
from evmd.kernels import calendar, growth
from evmd.kernels import layout as L
from evmd.model.state import INTRUDER, Box, State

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


def start_state(cfg: Config, rng) -> State:
    """The start state of a run without a given State: member ``system.member`` of the file
    ``system.initial`` if set; else random placement up to RSA_LIMIT, a triangular lattice up
    to LATTICE_LIMIT (melts in a few collisions per disk), and compression plus equilibration
    beyond; velocities Maxwellian at driving.temperature."""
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
    from evmd.io.runfile import PREPARED_FORMAT, read_start_state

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


def _cells_along(length, w_min):
    from evmd.simulation import _cells_along as along  # the engine's rule, one place
    return along(length, w_min)


def _growth_world(pos, vel, radii, masses, pinned, large, box, w_min):
    n = len(radii)
    ncx = _cells_along(box.lx, w_min)
    ncz = _cells_along(box.lz, w_min)
    from evmd.simulation import cell_windows  # the engine's rule, one place

    win = cell_windows(radii, large, box, ncx, ncz, w_min, "the compression, on a periodic axis,")
    pf = L.rows(n, L.NF, np.float64)
    pf[:, L.X:L.Z + 1] = pos
    pf[:, L.UX:L.UZ + 1] = vel
    pf[:, L.RADIUS] = radii
    pf[:, L.INV_MASS] = np.where(pinned, 0.0, 1.0 / masses)
    pe = L.rows(n, L.NE, np.float64)
    pe[:, L.COLL_S] = np.inf
    pe[:, L.MASS] = masses
    pe[:, L.CROSS_S] = np.inf
    pe[:, L.KICK_S] = np.inf
    pe[:, L.FORCE_S] = np.inf
    pi = L.rows(n, L.NI, L.WORLD_DTYPES["pi"])
    pi[:, L.LARGE] = large
    pi[:, L.PARTNER] = L.NO_PARTNER
    w = L.World(
        pf=pf, pe=pe, pi=pi, cal=calendar.new(n),
        head=np.full(ncx * ncz, -1, dtype=np.int64),
        link=L.new_link(pf),
        large_ids=np.flatnonzero(large).astype(np.int64), force=np.zeros((1, 2)),
        counters=np.zeros(L.N_COUNTERS, dtype=np.int64), accum=np.zeros(L.N_ACCUMULATORS),
        pairs=np.zeros((L.N_SPECIES, L.N_SPECIES), dtype=np.int64))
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
    """Run ``state`` under the production engine (evmd.Simulation) for ``duration`` [time]
    (default packing.equilibration) with ``equilibration_config(cfg)``; returns the final
    state with time 0 and image counters 0."""
    from evmd.simulation import Simulation  # the engine imports this module lazily too

    duration = cfg.packing.equilibration if duration is None else float(duration)
    meta = dict(state.meta)
    if duration > 0:
        sim = Simulation(equilibration_config(cfg), seed=seed, state=state)
        sim.run(duration=duration)
        state = sim.state
        meta["equilibration_collisions"] = sim.counters["collisions"]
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
