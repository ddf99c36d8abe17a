"""The model setup: config + start state -> derived quantities -> the engine's arrays.

``derive`` resolves the "auto" settings, the driving amplitude of Eq. (7) and the cell grid;
``engine_params`` turns a config and its ``Derived`` into the kernels' scalar ``Params``;
``new_world`` is the one factory of the kernels' ``World`` arrays (the production engine and
the Lubachevsky-Stillinger growth loop both use it), and ``build_engine`` fills in what the
production engine schedules at the start (kicks, force kicks). The cell-grid rule
(``cells_along``, ``cell_windows``) lives here, once, for both loops.

``build_loop`` puts it together: an ``EventLoop`` (evmd.model.eventloop) ready to run.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from evmd.config import Config, ConfigError
from evmd.kernels import blocks, tuning
from evmd.kernels import layout as L
from evmd.kernels.dynamics import s_of_t
from evmd.kernels.layout import Params, World
from evmd.model.memory import cell_cap
from evmd.model import theory
from evmd.model.eventloop import EventLoop
from evmd.model.state import INTRUDER, State


@dataclass
class Derived:
    """Quantities computed from the config and the start state (stored with every run)."""

    lx: float
    """[R_s] box length along x"""
    lz: float
    """[R_s] box length along z"""
    n_particles: int
    packing_fraction: float
    enskog_frequency: float
    """omega_E of the fluid at the target temperature [1/time]"""
    m_eff: float
    """1/(2 <1/m>) over the fluid; = m_s m_b/(m_s+m_b) for 50:50 (Eq. 6) [m_s]"""
    kick_kind: str
    """"single", "pair" or "none" ("auto" resolved)"""
    kick_frequency: float
    """f_dr: rate at which each particle takes part in kicks [1/time]"""
    kick_amplitude: float
    """p_dr (Eq. 7) [m_s R_s/time]"""
    force_interval: float
    """Delta t of Eq. 3 [time] (inf without a force)"""
    ncx: int
    """cells along x"""
    ncz: int
    """cells along z"""
    cell_width_x: float
    """[R_s]"""
    cell_width_z: float
    """[R_s]"""
    window_x: int
    """cells a large particle scans either side of its own"""
    window_z: int
    expected_event_rate: float
    """rough events per unit time, for the watchdog [1/time]"""
    kick_amplitude_source: str = "enskog"
    """where kick_amplitude comes from: "enskog" (Eq. 7 with omega_E), "given" (a number),
    "measured" (Eq. 7 with the measured collision frequency, evmd.model.calibration)"""
    calibration: list = field(default_factory=list)
    """the calibration runs of amplitude = "measured" (p_dr, T and collision frequency each)"""
    pressed_interval: float = math.inf
    """force_model = "exact" with pressed_contacts = "impulses": Delta t of the impulses
    F Delta t in a pressed contact [time] (inf: none)"""
    neighbour_shell: float = 0.0
    """[R_s] shell of the neighbour lists (run.neighbour_search resolved; the grid above is
    then the grid of the lists' centres, the window in its cells); 0: cell lists"""

    def to_dict(self):
        return asdict(self)


def fluid_composition(cfg: Config):
    """(radii [R_s], masses [m_s], number fractions) of the two fluid species."""
    s = cfg.system
    radii = np.array([s.small_radius, s.big_radius])
    masses = np.array([s.small_mass, s.big_mass])
    x = np.array([s.small_fraction, 1.0 - s.small_fraction])
    return radii, masses, x


def derive(cfg: Config, state: State) -> Derived:
    """Resolve "auto" settings, Eq. (7) and the cell grid for this config and state."""
    radii, masses, x = fluid_composition(cfg)
    eta = state.packing_fraction
    omega = theory.enskog_frequency(min(eta, 0.95), radii, masses, x,
                                    cfg.driving.temperature, cfg.driving.contact_model)
    m_eff = 1.0 / (2.0 * np.sum(x / masses))
    d = cfg.dynamics
    kind = cfg.driving.kind
    if kind == "auto":
        if d.friction > 0:
            kind = "single"
        elif d.restitution < 1.0 or d.wall_restitution < 1.0:
            kind = "pair"
        else:
            kind = "none"
    f_dr = omega if cfg.driving.frequency == "enskog" else float(cfg.driving.frequency)
    amplitude = cfg.driving.amplitude
    if kind == "none":
        p_dr = 0.0
    elif isinstance(amplitude, str):  # "enskog"; "measured" starts from it (calibration.py)
        p_dr = theory.driving_amplitude(cfg.driving.temperature, d.friction, d.restitution,
                                        omega, m_eff, f_dr)
    else:
        p_dr = float(amplitude)
    if kind != "none" and p_dr == 0.0:
        kind = "none"
    it = cfg.intruder
    force_dt = pressed_dt = math.inf
    if it.enabled and it.force != 0.0:
        dt = 1e-4 / omega if it.kick_interval == "auto" else float(it.kick_interval)
        if it.force_model == "kicks":
            force_dt = dt
        elif it.pressed_contacts == "impulses":
            pressed_dt = dt
    # cell grid: cells at least as wide as the largest fluid contact distance
    fluid = state.species != INTRUDER
    r_fluid = float(state.radii[fluid].max()) if fluid.any() else float(state.radii.max())
    box = state.box
    shell = neighbour_shell(cfg, state, kind, eta, r_fluid, math.isfinite(force_dt))
    if shell:
        ncx, ncz, w_min, winx, winz = list_grid(state, r_fluid, shell)
    else:
        w_min = cell_width(box, max(2.0 * r_fluid, cfg.system.cell_size), state.n)
        ncx = cells_along(box.lx, w_min)
        ncz = cells_along(box.lz, w_min)
        winx, winz = cell_windows(state.radii, ~fluid, box, ncx, ncz, w_min, "a periodic axis")
    n = state.n
    v_th = math.sqrt(cfg.driving.temperature / masses.min())
    # crossings (or list expiries: a disk moves shell/2) per disk and unit time, roughly
    rate = n * (omega / 2 + f_dr * (kind != "none") + 4.0 * v_th / (shell or w_min))
    if math.isfinite(force_dt):
        rate += 1.0 / force_dt
    source = amplitude if isinstance(amplitude, str) else "given"
    return Derived(box.lx, box.lz, n, eta, omega, m_eff, kind, f_dr if kind != "none" else 0.0,
                   p_dr, force_dt, ncx, ncz, box.lx / ncx, box.lz / ncz, winx, winz, rate,
                   source, pressed_interval=pressed_dt, neighbour_shell=shell)


# ----------------------------------------------------------------------------- neighbour lists
LIST_CAPACITY = 12   # entries per neighbour list (int32): 48 bytes per disk
LIST_MIN_ETA = 0.6   # "auto": lists from this packing fraction on (docs/performance.md)
LIST_MIN_ETA_FORCE_KICKS = 0.75  # the same with the intruder's force kicks


def large_list_capacity(state: State, shell: float) -> int:
    """Entries of a large particle's neighbour list (0 without lists or large particles):
    1.5 x the fluid disks whose centres fit within R_large + R_max + shell at the mean
    density, plus 16 (a full list makes the shell smaller, EventLoop)."""
    large = state.species == INTRUDER
    if not shell or not large.any():
        return 0
    r = state.radii
    reach = float(r[large].max() + r[~large].max()) + shell
    density = float((~large).sum()) / state.box.area
    return int(math.ceil(1.5 * density * math.pi * reach * reach)) + 16


def auto_shell(eta: float) -> float:
    """The lists' shell [R_s] of run.neighbour_shell = "auto": the fastest measured, 1.2 at
    eta = 0.8 and 1.6 at 0.7 (docs/performance.md), continued linearly and kept in [1.2,
    2.0]."""
    return round(min(2.0, max(1.2, 1.2 + 4.0 * (0.8 - eta))), 3)


def neighbour_shell(cfg: Config, state: State, kind: str, eta: float, r_fluid: float,
                    force_kicks: bool = False) -> float:
    """run.neighbour_search resolved: the lists' shell [R_s], or 0 for the cell lists.
    "lists" where they cannot be used is a ConfigError naming why; "auto" then takes cells,
    and also below LIST_MIN_ETA, or LIST_MIN_ETA_FORCE_KICKS with force kicks on the
    intruder (``force_kicks``: most events are then the intruder's kicks, and the lists gain
    on them only in the densest fluids, docs/performance.md)."""
    want = cfg.run.neighbour_search
    if want == "cells":
        return 0.0
    sh = cfg.run.neighbour_shell
    shell = auto_shell(eta) if sh == "auto" else float(sh)
    why = ""
    if kind == "pair":
        why = "pair kicks (driving.kind = \"pair\") find their partner through the cells"
    elif cfg.intruder.enabled and cfg.intruder.force_model == "exact":
        why = 'the exact force (intruder.force_model = "exact") predicts on the cells'
    else:
        why = _list_grid_problem(state, r_fluid, shell)
    if why:
        if want == "lists":
            raise ConfigError(f'run.neighbour_search = "lists" is not possible here: {why}; '
                              f'use "cells" or "auto"')
        return 0.0
    if want == "auto" and eta < (LIST_MIN_ETA_FORCE_KICKS if force_kicks else LIST_MIN_ETA):
        return 0.0
    return shell


def list_grid(state: State, r_fluid: float, shell: float):
    """(ncx, ncz, width, winx, winz) of the grid of the lists' centres: cells at least
    2 R_max + shell wide (R_max of the fluid: large particles are in no list), widened in a
    dilute box as cell_width does; the window (in cells) holds every centre within
    R_large + R_max + shell of a large particle's centre."""
    from evmd.kernels.nlist import SLACK
    box = state.box
    w_min = cell_width(box, (2.0 * r_fluid + shell + 2 * SLACK) * (1.0 + 1e-6), state.n)
    ncx = cells_along(box.lx, w_min)
    ncz = cells_along(box.lz, w_min)
    large = state.species == INTRUDER
    reach = float(state.radii[large].max()) + r_fluid + shell if large.any() else 0.0
    winx = max(1, math.ceil(reach / (box.lx / ncx)))
    winz = max(1, math.ceil(reach / (box.lz / ncz)))
    return ncx, ncz, w_min, winx, winz


def _list_grid_problem(state: State, r_fluid: float, shell: float) -> str:
    """Why the lists cannot run in this box ("" if they can): on a periodic axis every pair
    within reach must be nearer than half the box (minimum image) and the 3 centre cells
    (a large particle's window) must be distinct."""
    box = state.box
    ncx, ncz, _, winx, winz = list_grid(state, r_fluid, shell)
    large = state.species == INTRUDER
    r_max = float(state.radii.max())
    reach = (r_max + r_fluid if large.any() else 2.0 * r_fluid) + shell
    for axis, length, nc, win, periodic in (("x", box.lx, ncx, winx, box.periodic_x),
                                            ("z", box.lz, ncz, winz, box.periodic_z)):
        if not periodic:
            continue
        if reach >= 0.5 * length or nc < 3 or (large.any() and 2 * win + 1 > nc):
            return (f"the periodic box length L{axis} = {length:.4g} is too short for lists "
                    f"of reach {reach:.4g} (shell {shell:g}); it needs L{axis} > 2 x reach")
    return ""


# ----------------------------------------------------------------------------- cell grid
def cell_width(box, w_min, n):
    """The cell width [R_s]: ``w_min`` (the contact distance, or system.cell_size), widened
    only where that grid would hold more than memory.cell_cap(n) cells (a dilute box): cells
    are a means of finding neighbours, and their number must follow the disks, not the area."""
    cap = cell_cap(n)
    if cells_along(box.lx, w_min) * cells_along(box.lz, w_min) <= cap:
        return w_min
    w = max(w_min, math.sqrt(box.area / cap))
    while cells_along(box.lx, w) * cells_along(box.lz, w) > cap:
        w *= 1.01
    return w


def cells_along(length, w_min):
    """Cells along an axis of ``length`` [R_s], each at least ``w_min`` [R_s] wide."""
    nc = int(math.floor(length / w_min))
    # keep a margin so that cell width > contact distance even after rounding
    while nc > 1 and length / nc < w_min * (1.0 + 1e-12):
        nc -= 1
    return max(nc, 1)


def cell_windows(radii, large, box, ncx, ncz, w_min, who):
    """(winx, winz): the window of a large particle along each axis of an ncx x ncz grid;
    ConfigError if a periodic axis has fewer cells than window_and_cells_needed asks. ``who``
    names what needs them in the message ("a periodic axis", "the compression")."""
    windows = []
    for axis, nc, length, periodic in (("x", ncx, box.lx, box.periodic_x),
                                       ("z", ncz, box.lz, box.periodic_z)):
        win, need, what = window_and_cells_needed(radii, large, length / nc)
        windows.append(win)
        if periodic and nc < need:
            eta = np.pi * float(np.sum(np.asarray(radii) ** 2)) / box.area
            raise ConfigError(
                f"box length L{axis} = {length:.4g} holds {nc} cell(s) of width >= {w_min:.4g}; "
                f"{who} needs at least {need} for {what} ({need} = 2 x {(need - 2) // 2} + 2 "
                f"cells, so that the minimum image of every pair that can touch is "
                f"unambiguous); increase system.n (now {len(radii) - int(np.sum(large))}, at "
                f"packing fraction {eta:.4g}) or change system.aspect_ratio/cell_size")
    return windows[0], windows[1]


def window_and_cells_needed(radii, large, width):
    """For one axis of cells ``width`` [R_s] wide: (the window, in cells either side, that a
    large particle scans; the cells a periodic axis needs; what sets that number).

    A periodic axis needs 2 w + 2 cells: then every pair that can touch before one of them
    leaves its cell is nearer than L/2 in its touching image, so the minimum image at
    prediction time is the colliding one and a crossing only brings in new cells. w is 1 for
    disks, the window for a large particle (the intruder), and for two large particles,
    which test each other directly at their events and crossings, their contact distance in
    cells. The engine and the LS growth loop share this rule."""
    if not large.any():
        return 1, 4, "disks"
    r_fluid = float(radii[~large].max()) if (~large).any() else float(radii.max())
    win = max(1, math.ceil((float(radii.max()) + r_fluid) / width))
    w, what = win, ("the intruder's window" if win > 1 else "disks")
    if large.sum() >= 2:
        w_pair = math.ceil(2 * float(radii[large].max()) / width)
        if w_pair > w:
            w, what = w_pair, "two large particles"
    return win, 2 * w + 2, what


# ----------------------------------------------------------------------------- engine arrays
def guard_settings(cfg: Config) -> tuple[float, float]:
    """(t_c [time], guard velocity [R_s/time]) of the collapse guard; 0 = off. The guard is
    only armed when some collision dissipates (eps < 1 or inelastic walls)."""
    d = cfg.dynamics
    guarded = d.restitution < 1.0 or d.wall_restitution < 1.0
    tc = d.tc_time if (guarded and d.collapse_guard in ("tc", "both")) else 0.0
    vg = d.guard_velocity if (guarded and d.collapse_guard in ("velocity", "both")) else 0.0
    return tc, vg


KICK_MODES = {"none": 0, "single": 1, "pair": 2}


def kick_mean_interval(der: Derived) -> float:
    """Mean time [time] between the kicks a particle starts: 1/f_dr for single kicks, 2/f_dr
    for pair kicks (each pair kick moves two particles)."""
    mode = KICK_MODES[der.kick_kind]
    return (1.0 if mode == 1 else 2.0) / der.kick_frequency if mode else math.inf


def engine_params(cfg: Config, der: Derived, box, n_large: int) -> Params:
    """The kernels' scalar parameters for ``cfg`` and its ``Derived`` with ``n_large`` large
    particles (prefetch 0; the level is chosen per machine by ``with_prefetch``)."""
    d = cfg.dynamics
    tc, vg = guard_settings(cfg)
    # force_model "exact": the force on the large particles (the intruder) is integrated
    # exactly between events (no force kicks: der.force_interval is inf)
    exact_fx = 0.0
    if (cfg.intruder.enabled and cfg.intruder.force_model == "exact" and n_large
            and not math.isfinite(der.force_interval)):
        exact_fx = float(cfg.intruder.force)
    return Params(
        gamma=float(d.friction), restitution=float(d.restitution),
        wall_restitution=float(d.wall_restitution), lx=float(box.lx),
        lz=float(box.lz), periodic_x=bool(box.periodic_x),
        periodic_z=bool(box.periodic_z), ncx=int(der.ncx), ncz=int(der.ncz),
        wx=float(der.cell_width_x), wz=float(der.cell_width_z),
        winx=int(der.window_x), winz=int(der.window_z),
        tc_s=float(s_of_t(tc, d.friction)), guard_velocity=float(vg),
        kick_mode=KICK_MODES[der.kick_kind], kick_amplitude=float(der.kick_amplitude),
        kick_mean_interval=float(kick_mean_interval(der)),
        kick_range=float(cfg.driving.kick_range), force_interval=float(der.force_interval),
        exact_force_x=exact_fx, exact_force_z=0.0,
        pressed_interval=float(der.pressed_interval) if exact_fx != 0.0 else math.inf,
        shell=float(der.neighbour_shell), prefetch=0)


def with_prefetch(params, world: World, started: bool = False):
    """``params`` with the prefetch level for this machine and system size (speed only: the
    results are the same at every level): measured at first use and cached with the kernels
    (kernels/tuning.py); ``started``: the world's events are already predicted."""
    return params._replace(prefetch=int(tuning.prefetch_level(world, params, started)))


def new_world(positions, velocities, radii, masses, ncells: int, large, inv_masses=None,
              species=None, image=None, kickable=None, force=None,
              list_capacity: int = 0, large_list_capacity: int = 0) -> World:
    """The kernels' arrays for N particles, cache-line aligned, with no event scheduled yet.

    positions [R_s] and velocities [R_s/time] (N, 2) at clock 0; radii [R_s]; masses [m_s];
    ``ncells`` cells in the grid; every event time inf (none scheduled) until predicted
    (kernels.engine.start); ``large`` (N,) bool: kept out of the cell lists (the intruder);
    ``inv_masses`` [1/m_s] default 1/masses (0 pins a particle); ``species``, ``image``
    default 0; ``kickable`` default False; ``force`` (N, 2) [m_s R_s/time^2] default none
    (a (1, 2) zero array); ``list_capacity``, ``large_list_capacity``: entries per
    neighbour list of a disk and of a large particle (0: cell lists)."""
    n = len(radii)
    large = np.asarray(large, dtype=bool)
    pf = L.rows(n, L.NF, np.float64)
    pf[:, L.X:L.Z + 1] = positions
    pf[:, L.UX:L.UZ + 1] = velocities
    pf[:, L.RADIUS] = radii
    pf[:, L.INV_MASS] = 1.0 / np.asarray(masses) if inv_masses is None else inv_masses
    pe = L.rows(n, L.NE, np.float64, fill=np.inf)  # no event until predicted (engine.start)
    pe[:, L.LAST_COLL] = -np.inf
    pe[:, L.MASS] = masses
    pi = L.rows(n, L.NI, L.WORLD_DTYPES["pi"])
    if species is not None:
        pi[:, L.SPECIES] = species
    if image is not None:
        pi[:, L.IMAGE_X:L.IMAGE_Z + 1] = image
    pi[:, L.LARGE] = large
    if kickable is not None:
        pi[:, L.KICKABLE] = kickable
    pi[:, L.PARTNER] = L.NO_PARTNER
    return World(
        pf=pf, pe=pe, pi=pi, cal=blocks.new(n),
        head=np.full(ncells, -1, dtype=np.int64),
        link=L.new_link(pf),
        large_ids=np.flatnonzero(large).astype(np.int64),
        force=np.zeros((1, 2)) if force is None else force,
        counters=np.zeros(L.N_COUNTERS, dtype=np.int64), accum=np.zeros(L.N_ACCUMULATORS),
        pairs=np.zeros((L.N_SPECIES, L.N_SPECIES), dtype=np.int64),
        nb=L.rows(n, list_capacity, L.WORLD_DTYPES["nb"], fill=-1),
        nbl=L.rows(int(large.sum()), large_list_capacity + 1 if large_list_capacity else 0,
                   L.WORLD_DTYPES["nbl"], fill=-1),
        pif=pi.view(np.float32))


def build_engine(cfg: Config, der: Derived, state: State, rng) -> tuple[World, Params]:
    """(World, Params) of the production engine for ``state`` under ``cfg``: the arrays of
    ``new_world`` plus the first stochastic kick of every kickable particle (exponential
    waiting times drawn from ``rng``) and the force kicks of the pulled intruder. Events are
    predicted by kernels.engine.start (evmd.model.eventloop.EventLoop does it)."""
    n = state.n
    large = state.species == INTRUDER
    kickable = np.full(n, der.kick_kind != "none")
    force = np.zeros((n, 2))
    if cfg.intruder.enabled:
        force[large, 0] = cfg.intruder.force
        if not cfg.driving.kick_intruder:
            kickable[large] = False
    prm = engine_params(cfg, der, state.box, int(large.sum()))
    # the force array only where something is pulled by force kicks (16 bytes per disk)
    w = new_world(state.positions, state.velocities, state.radii, state.masses,
                  der.ncx * der.ncz, large, species=state.species, image=state.image,
                  kickable=kickable, force=force if np.any(force) else None,
                  list_capacity=LIST_CAPACITY if prm.shell else 0,
                  large_list_capacity=large_list_capacity(state, prm.shell))
    if prm.kick_mode:
        k = np.flatnonzero(kickable)
        w.pe[k, L.KICK_T] = prm.kick_mean_interval * rng.standard_exponential(len(k))
    # force kicks at (k - 1/2) Delta t: the midpoint rule, exact impulse F t at t = k Delta t
    w.pe[np.any(force != 0.0, axis=1), L.FORCE_T] = 0.5 * der.force_interval
    return w, with_prefetch(prm, w)


def watchdog_hint(cfg: Config) -> str:
    """What the watchdog's error says after "near t = ...": the limit and what to change,
    given the guard already in use."""
    return (f" (run.watchdog_factor = {cfg.run.watchdog_factor} x the Enskog estimate); this "
            f"is inelastic collapse or a jammed state; {_watchdog_advice(cfg)}")


def _watchdog_advice(cfg) -> str:
    d = cfg.dynamics
    if d.restitution == 1.0 and d.wall_restitution == 1.0:
        return (f"elastic collisions need no guard: lower system.packing_fraction (now "
                f"{cfg.system.packing_fraction:g}) or raise run.watchdog_factor")
    if d.collapse_guard == "none":
        return 'use dynamics.collapse_guard = "tc"'
    if d.collapse_guard == "velocity":
        return (f'use dynamics.collapse_guard = "both" or a larger dynamics.guard_velocity '
                f"(now {d.guard_velocity:g})")
    return (f'dynamics.collapse_guard = "{d.collapse_guard}" is on: use a larger '
            f"dynamics.tc_time (now {d.tc_time:g}) or raise run.watchdog_factor")


def build_loop(cfg: Config, state: State, seq: np.random.SeedSequence,
               der: Derived | None = None) -> tuple[EventLoop, Derived]:
    """(EventLoop, Derived) for ``state`` under ``cfg``, every event predicted. The loop's
    random stream is PCG64(``seq``): the stream of a run of seed S is that of child 1 of
    SeedSequence(S) (child 0 makes the start state; evmd.Simulation)."""
    der = derive(cfg, state) if der is None else der
    rng = np.random.Generator(np.random.PCG64(seq))
    world, params = build_engine(cfg, der, state, rng)
    loop = EventLoop(world, params, rng, state.time, state.box,
                     cfg.run.watchdog_factor * der.expected_event_rate, watchdog_hint(cfg),
                     rate_temperature=cfg.driving.temperature)
    loop.start()
    return loop, der


def restore_world(arrays: dict) -> World:
    """A World from stored arrays (a checkpoint's ``world``): fresh cache-line aligned
    copies with the stored dtypes, and the views (layout.DERIVED_ARRAYS) rebuilt on them."""
    out = {}
    for name in World._fields:
        if name in L.DERIVED_ARRAYS:
            continue
        a = np.asarray(arrays[name], dtype=L.WORLD_DTYPES[name])
        if a.size == 0:
            out[name] = np.array(a, copy=True)
        else:
            out[name] = L.rows(len(a), a.size // len(a), a.dtype,
                               fill=a.reshape(len(a), -1)).reshape(a.shape)
    for name, make in L.DERIVED_ARRAYS.items():
        out[name] = make(out)
    return World(**out)


# ----------------------------------------------------------------------------- checks
def seed_sequence(seed) -> np.random.SeedSequence:
    """SeedSequence from an int >= 0 or a SeedSequence (ensemble member)."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if (isinstance(seed, (bool, float)) or not isinstance(seed, (int, np.integer)) or seed < 0
            or seed >= 2**63):
        raise ConfigError(f"seed = {seed!r} is not allowed; allowed: an integer 0 <= seed < 2**63")
    return np.random.SeedSequence(int(seed))


def validate_state(state: State, what: str = "start state"):
    """Refuse a start state with overlaps, particles outside the box or non-finite values;
    the message (beginning with ``what``) names the offending particles."""
    from scipy.spatial import cKDTree

    box = state.box
    for name, arr in (("positions", state.positions), ("velocities", state.velocities),
                      ("radii", state.radii), ("masses", state.masses)):
        bad = ~np.isfinite(arr)
        if bad.any():
            i = int(np.argwhere(bad)[0][0])
            raise ConfigError(f"{what}: particle {i} has non-finite {name} {arr[i]}")
    if np.any(state.radii <= 0) or np.any(state.masses <= 0):
        raise ConfigError(f"{what}: radii and masses must be > 0")
    for axis, length, periodic in ((0, box.lx, box.periodic_x), (1, box.lz, box.periodic_z)):
        x = state.positions[:, axis]
        if periodic:
            out = (x < 0) | (x >= length)
        else:
            out = (x < state.radii - 1e-12 * length) | (x > length - state.radii + 1e-12 * length)
        if out.any():
            i = int(np.flatnonzero(out)[0])
            raise ConfigError(
                f"{what}: particle {i} at {'xz'[axis]} = {x[i]:.12g} is outside the box "
                f"[0, {length:.12g}]" + ("" if periodic else f" (radius {state.radii[i]:.6g}, walls)"))
    boxsize = None
    pos = state.positions.copy()
    if box.periodic_x or box.periodic_z:
        # cKDTree periodic wants all axes periodic; emulate a wall axis with a huge period
        boxsize = np.array([box.lx if box.periodic_x else 1e6 * (box.lx + box.lz),
                            box.lz if box.periodic_z else 1e6 * (box.lx + box.lz)])
        pos = np.mod(pos, boxsize)
    tree = cKDTree(pos, boxsize=boxsize)
    pairs = tree.query_pairs(2.0 * float(state.radii.max()), output_type="ndarray")
    if len(pairs):
        d = pos[pairs[:, 0]] - pos[pairs[:, 1]]
        if boxsize is not None:
            d -= boxsize * np.round(d / boxsize)
        r = np.hypot(d[:, 0], d[:, 1])
        sig = state.radii[pairs[:, 0]] + state.radii[pairs[:, 1]]
        over = (sig - r) > 1e-10 * sig
        if over.any():
            k = int(np.argmax(np.where(over, sig - r, -np.inf)))
            i, j = pairs[k]
            raise ConfigError(
                f"{what}: particles {i} and {j} overlap: distance {r[k]:.12g} < "
                f"sigma {sig[k]:.12g}")
