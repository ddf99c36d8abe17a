"""The public simulation API: a ``Simulation`` holds a state and runs the event loop.

    import evmd
    sim = evmd.Simulation({"system": {"n": 500, "packing_fraction": 0.3}}, seed=1)
    sim.run(duration=10.0)              # [time]
    print(sim.state.temperature(), sim.counters["collisions"])

A run is a pure function of (config, seed): the seed feeds one numpy SeedSequence whose
children drive the start state and the event loop; nothing global is touched.

Operations (observable sampling, writers, checkpoints) are attached with ``add_operation`` and
triggered at multiples of their interval; the event loop stops exactly at those times and all
particles are brought to that time before an operation runs.
"""

from __future__ import annotations

import json
import math
import time as _time
from dataclasses import asdict, dataclass

import numpy as np

from evmd.config import Config, ConfigError, as_config
from evmd.interrupt import InterruptGuard
from evmd.io.checkpoint import check_layout
from evmd.kernels import calendar, engine, tuning
from evmd.kernels import layout as L
from evmd.kernels.dynamics import s_of_t
from evmd.kernels.layout import ST_BUDGET, ST_DONE, ST_NAN, ST_WATCHDOG, Params, World
from evmd.kernels.measure import min_gap as _min_gap
from evmd.model import theory
from evmd.model.state import INTRUDER, State


class SimulationError(RuntimeError):
    """The event loop stopped because the dynamics went wrong (collapse, NaN)."""


@dataclass
class Derived:
    """Quantities computed from the config and the start state (stored with every run)."""

    lx: float
    lz: float
    n_particles: int
    packing_fraction: float
    enskog_frequency: float
    """omega_E of the fluid at the target temperature [1/time]"""
    m_eff: float
    """1/(2 <1/m>) over the fluid; = m_s m_b/(m_s+m_b) for 50:50 (Eq. 6) [m_s]"""
    kick_kind: str
    kick_frequency: float
    """f_dr: rate at which each particle takes part in kicks [1/time]"""
    kick_amplitude: float
    """p_dr (Eq. 7) [m_s R_s/time]"""
    force_interval: float
    """Delta t of Eq. 3 [time] (inf without a force)"""
    ncx: int
    ncz: int
    cell_width_x: float
    cell_width_z: float
    window_x: int
    """cells a large particle scans either side of its own"""
    window_z: int
    expected_event_rate: float
    """rough events per unit time, for the watchdog [1/time]"""

    def to_dict(self):
        return asdict(self)


def _fluid_composition(cfg: Config):
    s = cfg.system
    radii = np.array([s.small_radius, s.big_radius])
    masses = np.array([s.small_mass, s.big_mass])
    x = np.array([s.small_fraction, 1.0 - s.small_fraction])
    return radii, masses, x


def derive(cfg: Config, state: State) -> Derived:
    """Resolve "auto" settings, Eq. (7) and the cell grid for this config and state."""
    radii, masses, x = _fluid_composition(cfg)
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
    p_dr = theory.driving_amplitude(cfg.driving.temperature, d.friction, d.restitution,
                                    omega, m_eff, f_dr) if kind != "none" else 0.0
    if kind != "none" and p_dr == 0.0:
        kind = "none"
    it = cfg.intruder
    if it.enabled and it.force != 0.0:
        force_dt = 1e-4 / omega if it.kick_interval == "auto" else float(it.kick_interval)
    else:
        force_dt = math.inf
    # cell grid: cells at least as wide as the largest fluid contact distance
    fluid = state.species != INTRUDER
    r_fluid = float(state.radii[fluid].max()) if fluid.any() else float(state.radii.max())
    w_min = max(2.0 * r_fluid, cfg.system.cell_size)
    box = state.box
    ncx = _cells_along(box.lx, w_min)
    ncz = _cells_along(box.lz, w_min)
    winx, winz = cell_windows(state.radii, ~fluid, box, ncx, ncz, w_min, "a periodic axis")
    n = state.n
    v_th = math.sqrt(cfg.driving.temperature / masses.min())
    rate = n * (omega / 2 + f_dr * (kind != "none") + 4.0 * v_th / w_min)
    if math.isfinite(force_dt):
        rate += 1.0 / force_dt
    return Derived(box.lx, box.lz, n, eta, omega, m_eff, kind, f_dr if kind != "none" else 0.0,
                   p_dr, force_dt, ncx, ncz, box.lx / ncx, box.lz / ncz, winx, winz, rate)


def cell_windows(radii, large, box, ncx, ncz, w_min, who):
    """(winx, winz): the window of a large particle along each axis of an ncx x ncz grid;
    ConfigError if a periodic axis has fewer cells than _window_and_cells_needed asks. ``who``
    names what needs them in the message ("a periodic axis", "the compression")."""
    windows = []
    for axis, nc, length, periodic in (("x", ncx, box.lx, box.periodic_x),
                                       ("z", ncz, box.lz, box.periodic_z)):
        win, need, what = _window_and_cells_needed(radii, large, length / nc)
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


def _window_and_cells_needed(radii, large, width):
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


def _cells_along(length, w_min):
    nc = int(math.floor(length / w_min))
    # keep a margin so that cell width > contact distance even after rounding
    while nc > 1 and length / nc < w_min * (1.0 + 1e-12):
        nc -= 1
    return max(nc, 1)


class Simulation:
    """Event-driven simulation of the driven granular disk fluid of the paper (Eq. 4).

    Parameters
    ----------
    config : Config | dict | path
        The run configuration (see evmd.config); dicts and TOML files are validated.
    seed : int or numpy.random.SeedSequence, optional
        Root seed; defaults to ``config.run.seed``. Ensemble members use children of one
        SeedSequence (``SeedSequence(root).spawn(K)[k]``); its entropy and spawn key are kept
        as provenance (``seed``, ``spawn_key``).
    state : State, optional
        Start state; default: ``evmd.init.packing.start_state`` (the file ``[system] initial``, or
        random placement, a lattice or Lubachevsky-Stillinger compression by packing
        fraction, with Maxwellian velocities at ``driving.temperature``).
    """

    def __init__(self, config=None, seed=None, state: State | None = None):
        self.config = as_config(config)
        cfg = self.config
        seq = seed_sequence(cfg.run.seed if seed is None else seed)
        self.seed = int(seq.entropy)
        self.spawn_key = tuple(int(k) for k in seq.spawn_key)
        init_seq, loop_seq = seq.spawn(2)
        if state is None:
            from evmd.init.packing import start_state  # dense states come from the packing module
            state = start_state(cfg, np.random.default_rng(init_seq))
        else:
            state = state.copy()
        validate_state(state)
        self.start_meta = dict(state.meta)
        self.derived = derive(cfg, state)
        self.rng = np.random.Generator(np.random.PCG64(loop_seq))
        self.time = float(state.time)
        self.box = state.box
        self._build_arrays(state)
        self._operations = []
        self.wall_seconds = 0.0
        self._warm = False

    # ------------------------------------------------------------------ setup
    def _build_arrays(self, state: State):
        cfg, der = self.config, self.derived
        n = state.n
        large = state.species == INTRUDER
        kickable = np.full(n, der.kick_kind != "none")
        force = np.zeros((n, 2))
        if cfg.intruder.enabled:
            force[large, 0] = cfg.intruder.force
            if not cfg.driving.kick_intruder:
                kickable[large] = False
        d = cfg.dynamics
        guarded = d.restitution < 1.0 or d.wall_restitution < 1.0
        tc = d.tc_time if (guarded and d.collapse_guard in ("tc", "both")) else 0.0
        vg = d.guard_velocity if (guarded and d.collapse_guard in ("velocity", "both")) else 0.0
        kick_mode = {"none": 0, "single": 1, "pair": 2}[der.kick_kind]
        mean_interval = math.inf
        if kick_mode:
            mean_interval = (1.0 if kick_mode == 1 else 2.0) / der.kick_frequency
        self.prm = Params(
            gamma=float(d.friction), restitution=float(d.restitution),
            wall_restitution=float(d.wall_restitution), lx=float(self.box.lx),
            lz=float(self.box.lz), periodic_x=bool(self.box.periodic_x),
            periodic_z=bool(self.box.periodic_z), ncx=int(der.ncx), ncz=int(der.ncz),
            wx=float(der.cell_width_x), wz=float(der.cell_width_z),
            winx=int(der.window_x), winz=int(der.window_z),
            tc_s=float(s_of_t(tc, d.friction)), guard_velocity=float(vg), kick_mode=kick_mode,
            kick_amplitude=float(der.kick_amplitude), kick_mean_interval=float(mean_interval),
            kick_range=float(cfg.driving.kick_range), force_interval=float(der.force_interval),
            prefetch=0)
        pf = L.rows(n, L.NF, np.float64)
        pf[:, L.X:L.Z + 1] = state.positions
        pf[:, L.UX:L.UZ + 1] = state.velocities
        pf[:, L.RADIUS] = state.radii
        pf[:, L.INV_MASS] = 1.0 / state.masses
        pe = L.rows(n, L.NE, np.float64)
        pe[:, L.LAST_COLL] = -np.inf
        pe[:, L.MASS] = state.masses
        pe[:, L.KICK_T] = np.inf
        if kick_mode:
            k = np.flatnonzero(kickable)
            pe[k, L.KICK_T] = mean_interval * self.rng.standard_exponential(len(k))
        pe[:, L.FORCE_T] = np.inf
        # force kicks at (k - 1/2) Delta t: the midpoint rule, exact impulse F t at t = k Delta t
        pe[np.any(force != 0.0, axis=1), L.FORCE_T] = 0.5 * der.force_interval
        pi = L.rows(n, L.NI, L.WORLD_DTYPES["pi"])
        pi[:, L.SPECIES] = state.species
        pi[:, L.IMAGE_X:L.IMAGE_Z + 1] = state.image
        pi[:, L.LARGE] = large
        pi[:, L.KICKABLE] = kickable
        pi[:, L.PARTNER] = L.NO_PARTNER
        self.w = World(
            pf=pf, pe=pe, pi=pi, cal=calendar.new(n),
            head=np.full(der.ncx * der.ncz, -1, dtype=np.int64),
            link=L.new_link(pf),
            large_ids=np.flatnonzero(large).astype(np.int64), force=force,
            counters=np.zeros(L.N_COUNTERS, dtype=np.int64), accum=np.zeros(L.N_ACCUMULATORS),
            pairs=np.zeros((L.N_SPECIES, L.N_SPECIES), dtype=np.int64))
        self.prm = self.prm._replace(prefetch=tuning.prefetch_level(self.w, self.prm))
        engine.start(self.w, self.prm)

    # ------------------------------------------------------------------ state access
    # Read-only views into the engine's arrays: writing into them would leave every scheduled
    # event predicted from the old values (a silently wrong run); set ``state`` instead.
    @property
    def positions(self) -> np.ndarray:
        """Read-only view of the positions [R_s] (valid between runs, when all clocks agree)."""
        return _read_only(self.w.pf[:, L.X:L.Z + 1])

    @property
    def velocities(self) -> np.ndarray:
        """Read-only view of the velocities [R_s/time] (valid between runs)."""
        return _read_only(self.w.pf[:, L.UX:L.UZ + 1])

    @property
    def radii(self) -> np.ndarray:
        """Read-only view of the radii [R_s]."""
        return _read_only(self.w.pf[:, L.RADIUS])

    @property
    def masses(self) -> np.ndarray:
        """Read-only view of the masses [m_s]."""
        return _read_only(self.w.pe[:, L.MASS])

    @property
    def species(self) -> np.ndarray:
        """Read-only view of the species (0 small, 1 big, 2 intruder)."""
        return _read_only(self.w.pi[:, L.SPECIES])

    @property
    def image(self) -> np.ndarray:
        """Read-only view of the periodic image counters (unwrapped = x + image * L)."""
        return _read_only(self.w.pi[:, L.IMAGE_X:L.IMAGE_Z + 1])

    @property
    def state(self) -> State:
        """Copy of the current (synchronised) state. Assign a modified copy to change
        positions, velocities or images between runs (or from an operation):
        ``st = sim.state; st.velocities += (0.8, -0.3); sim.state = st``."""
        return State(self.positions.copy(), self.velocities.copy(), self.radii.copy(),
                     self.masses.copy(), self.species.copy(), self.box, self.image.copy(),
                     self.time)

    @state.setter
    def state(self, new: State):
        """Take positions, velocities and images from ``new`` and predict every event again.
        The particles themselves (number, radii, masses, species) and the box must be the
        same; ``new`` is checked like a start state (overlaps, outside the box, non-finite).
        Everything else carries on: the time (``new.time`` is not used), the kick and force
        kick schedules, the random stream and the collapse guard's memory of recent
        collisions."""
        if np.any(self.w.pf[:, L.SCLOCK] != 0.0):
            raise RuntimeError("state can only be set between runs or from an operation (not, "
                               "e.g., from a progress callback: the particles' clocks differ)")
        if new.n != self.n:
            raise ValueError(f"state has n = {new.n} particles, this simulation {self.n}; "
                             f"make a new Simulation(config, state=...) instead")
        for name in ("radii", "masses", "species"):
            mine, theirs = getattr(self, name), getattr(new, name)
            if not np.array_equal(theirs, mine):
                k = int(np.flatnonzero(theirs != mine)[0])
                raise ValueError(f"state.{name}[{k}] = {theirs[k]} differs from this "
                                 f"simulation's {mine[k]}; only positions, velocities and "
                                 f"images can be set (make a new Simulation(config, state=...) "
                                 f"for other changes)")
        box = self.box
        if (new.box.lx, new.box.lz, new.box.boundary) != (box.lx, box.lz, box.boundary):
            raise ValueError(f"state.box = {float(new.box.lx):.12g} x {float(new.box.lz):.12g} "
                             f"({new.box.boundary}) differs from this simulation's "
                             f"{float(box.lx):.12g} x {float(box.lz):.12g} ({box.boundary})")
        validate_state(new, what="state")
        self.w.pf[:, L.X:L.Z + 1] = new.positions
        self.w.pf[:, L.UX:L.UZ + 1] = new.velocities
        self.w.pi[:, L.IMAGE_X:L.IMAGE_Z + 1] = new.image
        engine.start(self.w, self.prm)

    @property
    def n(self) -> int:
        return self.w.pf.shape[0]

    @property
    def intruder_index(self) -> int:
        """Index of the intruder, -1 without one."""
        idx = np.flatnonzero(self.species == INTRUDER)
        return int(idx[0]) if len(idx) else -1

    @property
    def counters(self) -> dict:
        """Cumulative event counters and accumulators since the start."""
        c, a = self.w.counters, self.w.accum
        out = {name: int(c[k]) for k, name in L.COUNTER_NAMES.items()}
        out["virial"] = float(a[L.F_VIRIAL])
        out["wall_impulse"] = float(a[L.F_WALL_IMPULSE])
        out["force_impulse_x"] = float(a[L.F_FORCE_IMPULSE_X])
        out["force_impulse_z"] = float(a[L.F_FORCE_IMPULSE_Z])
        out["kick_energy"] = float(a[L.F_KICK_ENERGY])
        # per species pair: every pair the system can have, zero counts included, so that the
        # keys do not change during a run
        pc = self.w.pairs
        count = np.bincount(self.w.pi[:, L.SPECIES], minlength=L.N_SPECIES)
        for x in range(L.N_SPECIES):
            for y in range(x, L.N_SPECIES):
                if count[x] >= 1 + (x == y) and count[y] >= 1:
                    out[f"collisions_{_SP[x]}_{_SP[y]}"] = int(pc[x, y])
        return out

    def min_gap(self):
        """(smallest (r_ij - sigma_ij)/sigma_ij, i, j) of the current state."""
        g, i, j = _min_gap(self.w, self.prm)
        return float(g), int(i), int(j)

    # ------------------------------------------------------------------ operations
    def add_operation(self, op):
        """Attach an operation: an object with ``interval`` [time] and ``__call__(sim)``
        (optional ``attach(sim)`` and ``finish(sim)``). Called at every multiple of interval,
        including t = 0 if the simulation has not advanced yet."""
        if not (op.interval > 0 and math.isfinite(op.interval)):
            raise ConfigError(f"operation interval = {op.interval} must be finite and > 0")
        k = math.floor(self.time / op.interval + 1e-9)
        if k * op.interval < self.time - 1e-12 * max(1.0, self.time):
            k += 1
        self._operations.append([op, k])
        if hasattr(op, "attach"):
            op.attach(self)
        return op

    def _trigger(self, at_time):
        for entry in self._operations:
            op, k = entry
            if k * op.interval == at_time:
                op(self)
                entry[1] = k + 1

    def _next_operation_time(self):
        times = [k * op.interval for op, k in self._operations]
        return min(times) if times else math.inf

    # ------------------------------------------------------------------ running
    def _warm_up(self):
        """Compile (or load from cache) the event loop outside the timed region."""
        if not self._warm:
            engine.advance(self.w, self.prm, self.rng, 0.0, 0, 1, 1.0)
            self._warm = True

    def run(self, until: float | None = None, duration: float | None = None,
            progress=None, events_per_call: int = 1 << 21):
        """Advance to time ``until`` (or by ``duration``) [time].

        progress: optional callable(sim, events_in_call) called at least every
        ``events_per_call`` events (for progress bars and wall-time checkpoints).
        """
        if (until is None) == (duration is None):
            raise ValueError("give exactly one of until= or duration=")
        if duration is not None:
            if not (math.isfinite(float(duration)) and float(duration) >= 0):
                raise ValueError(f"duration = {duration} must be a finite number >= 0 [time]")
            target = self.time + float(duration)
        else:
            target = float(until)
            if not math.isfinite(target):
                raise ValueError(f"until = {until} must be a finite time [time]")
            if target < self.time:
                raise ValueError(f"until = {target} is before the current time {self.time}")
        self._warm_up()
        gamma = self.prm.gamma
        max_epoch = 1.0 / gamma if gamma > 0 else math.inf
        watch = max(100_000, 20 * self.n)
        max_rate = self.config.run.watchdog_factor * self.derived.expected_event_rate
        with InterruptGuard() as interrupt:  # Ctrl-C: KeyboardInterrupt between calls
            self._trigger(self.time)
            while self.time < target:
                t_stop = min(target, self._next_operation_time(), self.time + max_epoch)
                s_end = float(s_of_t(t_stop - self.time, gamma))
                while True:
                    t0 = _time.perf_counter()
                    status, s_now, n_done = engine.advance(
                        self.w, self.prm, self.rng, s_end, events_per_call, watch, max_rate)
                    self.wall_seconds += _time.perf_counter() - t0
                    interrupt.check()
                    if progress is not None:
                        progress(self, n_done)
                    if status == ST_DONE:
                        break
                    if status == ST_WATCHDOG:
                        raise SimulationError(
                            f"watchdog: more than {max_rate:.3g} events per unit time near "
                            f"t = {self.time + _t_of_s(s_now, gamma):.6g} "
                            f"(run.watchdog_factor = {self.config.run.watchdog_factor} x the "
                            f"Enskog estimate); this is inelastic collapse or a jammed state; "
                            f"use dynamics.collapse_guard = \"tc\" or a larger "
                            f"dynamics.tc_time")
                    if status == ST_NAN:
                        raise SimulationError(f"non-finite event time near t = {self.time}")
                    assert status == ST_BUDGET
                engine.rebase(self.w, self.prm, s_end)
                self.time = t_stop
                self._trigger(self.time)
            interrupt.check()
        return self

    def finish(self):
        """Tell operations that the run is over (writers close their files)."""
        for op, _ in self._operations:
            if hasattr(op, "finish"):
                op.finish(self)

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self, running=None) -> dict:
        """Everything needed to continue this simulation bitwise, as a dict of plain values and
        array copies (written to HDF5 by evmd.io.checkpoint).

        Valid only where all particle clocks are 0: between runs, or inside an operation (run()
        has just rebased). ``running``: the operation calling this from its ``__call__``; it has
        already acted at this time, so its next trigger index is stored one ahead.
        """
        from evmd import __version__

        if np.any(self.w.pf[:, L.SCLOCK] != 0.0):
            raise RuntimeError("checkpoint() needs a synchronised state (call it between runs or "
                               "from an operation)")
        ops = [{"type": type(op).__name__, "interval": float(op.interval),
                "next": int(k) + (op is running)} for op, k in self._operations]
        return {
            "version": __version__, "layout": L.LAYOUT_VERSION,
            "config": self.config.to_json(), "seed": int(self.seed),
            "spawn_key": list(self.spawn_key), "time": float(self.time),
            "wall_seconds": float(self.wall_seconds),
            "rng_state": self.rng.bit_generator.state,
            "params": self.prm._asdict(), "derived": self.derived.to_dict(),
            "box": {"lx": self.box.lx, "lz": self.box.lz, "boundary": self.box.boundary},
            "start_meta": dict(self.start_meta), "operations": ops,
            "world": {name: np.array(a, copy=True) for name, a in self.w._asdict().items()
                      if name not in L.DERIVED_ARRAYS},
        }

    @classmethod
    def from_checkpoint(cls, ckpt: dict, operations=(), config=None) -> "Simulation":
        """Rebuild a Simulation from ``checkpoint()``: arrays, parameters and rng state are
        restored as stored (nothing is recomputed, so the continuation is bitwise that of the
        original). ``operations`` must be the same kinds with the same intervals, in the same
        order, as when the checkpoint was taken; they get their stored next trigger index.
        ``config`` replaces the stored one (only [run]/[output] may differ, e.g. a longer run)."""
        from evmd.model.state import Box

        check_layout(ckpt)
        sim = cls.__new__(cls)
        sim.config = as_config(config) if config is not None else Config.from_dict(
            json.loads(ckpt["config"]))
        sim.seed = int(ckpt["seed"])
        sim.spawn_key = tuple(int(k) for k in ckpt.get("spawn_key", ()))
        sim.start_meta = dict(ckpt["start_meta"])
        sim.derived = Derived(**ckpt["derived"])
        sim.rng = np.random.Generator(np.random.PCG64())
        sim.rng.bit_generator.state = ckpt["rng_state"]
        sim.time = float(ckpt["time"])
        sim.box = Box(**ckpt["box"])
        # prefetching depends on the machine resumed on, not on the run (results are the same)
        sim.prm = Params(**{**ckpt["params"], "prefetch": 0})
        arrays = {}
        for name in World._fields:
            if name in L.DERIVED_ARRAYS:
                continue
            a = np.asarray(ckpt["world"][name], dtype=L.WORLD_DTYPES[name])
            # fresh, cache-line aligned copies, as __init__ makes them
            if a.size == 0:
                arrays[name] = np.array(a, copy=True)
            else:
                arrays[name] = L.rows(len(a), a.size // len(a), a.dtype,
                                      fill=a.reshape(len(a), -1)).reshape(a.shape)
        for name, make in L.DERIVED_ARRAYS.items():
            arrays[name] = make(arrays)
        sim.w = World(**arrays)
        sim.prm = sim.prm._replace(prefetch=tuning.prefetch_level(sim.w, sim.prm, started=True))
        sim._operations = []
        sim.wall_seconds = float(ckpt["wall_seconds"])
        sim._warm = False
        stored = ckpt["operations"]
        if len(stored) != len(operations):
            raise ValueError(f"checkpoint has {len(stored)} operations "
                             f"({[s['type'] for s in stored]}), {len(operations)} given")
        for op, rec in zip(operations, stored):
            if type(op).__name__ != rec["type"] or float(op.interval) != rec["interval"]:
                raise ValueError(f"operation {type(op).__name__} (interval {op.interval}) does not "
                                 f"match the checkpoint's {rec['type']} (interval {rec['interval']})")
            sim.add_operation(op)
            sim._operations[-1][1] = int(rec["next"])
        return sim


_SP = ("small", "big", "intruder")


def _read_only(view: np.ndarray) -> np.ndarray:
    view.flags.writeable = False
    return view


def _t_of_s(s, gamma):
    if gamma == 0:
        return s
    return -math.log1p(-gamma * s) / gamma if gamma * s < 1 else math.inf


def seed_sequence(seed) -> np.random.SeedSequence:
    """SeedSequence from an int >= 0 or a SeedSequence (ensemble member)."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, (bool, float)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed = {seed!r} is not allowed; allowed: an integer >= 0")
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
