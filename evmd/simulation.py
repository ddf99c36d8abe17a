"""The public simulation API: a ``Simulation`` holds a state and runs the event loop with
operations on triggers.

    import evmd
    sim = evmd.Simulation({"system": {"n": 500, "packing_fraction": 0.3}}, seed=1)
    rec = sim.add_operation(evmd.Sampler(0.1))   # observables every 0.1 [time]
    sim.run(duration=10.0)                        # [time]
    print(sim.state.temperature(), sim.counters["collisions"])

A run is a pure function of (config, seed): the seed feeds one numpy SeedSequence whose
children drive the start state (child 0), the event loop (child 1) and the calibration of
the driving amplitude (child 2, evmd.model.calibration); nothing global is touched.

Operations (samplers, writers, checkpointing) are attached with ``add_operation`` on a
trigger (evmd.operations.triggers.Periodic: every multiple of the operation's ``interval``);
the event loop stops exactly at those times and all particles are brought to that time
before an operation acts. The model setup (config -> derived quantities -> engine arrays) is
evmd.model.setup; the loop itself evmd.model.eventloop.
"""

from __future__ import annotations

import json
import math

import numpy as np

from evmd import __version__
from evmd.config import Config, ConfigError, as_config
from evmd.init.start import start_state
from evmd.interrupt import InterruptGuard
from evmd.io.checkpoint import check_layout
from evmd.model.memory import check_memory
from evmd.kernels import layout as L
from evmd.model.calibration import driving_amplitude
from evmd.model.eventloop import EventLoop, SimulationError
from evmd.model.setup import (Derived, build_loop, derive, engine_params, restore_world,
                              seed_sequence, validate_state, watchdog_hint, with_prefetch)
from evmd.model.state import INTRUDER, Box, State
from evmd.operations.triggers import Periodic

__all__ = ["Simulation", "SimulationError"]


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
        Start state; default: ``evmd.init.start.start_state`` (the file ``[system] initial``,
        or random placement, a lattice or Lubachevsky-Stillinger compression by packing
        fraction, with Maxwellian velocities at ``driving.temperature``).
    """

    def __init__(self, config=None, seed=None, state: State | None = None):
        cfg = as_config(config)
        seq = seed_sequence(cfg.run.seed if seed is None else seed)
        init_seq, loop_seq, calibration_seq = seq.spawn(3)
        if state is None:
            check_memory(cfg)  # a run that cannot fit is refused before anything is allocated
            state = start_state(cfg, np.random.default_rng(init_seq))
        else:
            state = state.copy()
        validate_state(state)
        derived = driving_amplitude(cfg, state, derive(cfg, state), calibration_seq)
        loop, _ = build_loop(cfg, state, loop_seq, der=derived)
        self._assemble(cfg, int(seq.entropy), tuple(int(k) for k in seq.spawn_key),
                       dict(state.meta), derived, loop)

    def _assemble(self, config: Config, seed: int, spawn_key: tuple, start_meta: dict,
                  derived: Derived, loop: EventLoop):
        """The one place that sets a Simulation's attributes (__init__, from_checkpoint)."""
        self.config = config
        self.seed = seed
        self.spawn_key = spawn_key
        self.start_meta = start_meta
        self.derived = derived
        self.loop = loop
        self._operations = []  # [operation, trigger] in the order they act at a common time

    # ------------------------------------------------------------------ engine access
    @property
    def time(self) -> float:
        """Simulated time [time] (between runs; inside a run: the start of the epoch)."""
        return self.loop.time

    @property
    def box(self) -> Box:
        return self.loop.box

    @property
    def wall_seconds(self) -> float:
        """[s] spent inside the event loop (compilation, sampling and output excluded)."""
        return self.loop.wall_seconds

    @property
    def events(self) -> int:
        """Events processed since the start."""
        return self.loop.events

    @property
    def reached_time(self) -> float:
        """Simulated time reached [time]; inside a run (from a progress callback) the time of
        the next pending event, capped at the end of the current epoch."""
        return self.loop.reached_time

    @property
    def w(self):
        """The kernels' arrays (kernels/layout.py World); for tests and benchmarks."""
        return self.loop.world

    @property
    def prm(self):
        """The kernels' scalar Params (kernels/layout.py); for tests and benchmarks, which
        may switch the prefetch level (speed only)."""
        return self.loop.params

    @prm.setter
    def prm(self, params):
        self.loop.params = params

    @property
    def rng(self) -> np.random.Generator:
        """The event loop's random generator (stochastic kicks)."""
        return self.loop.rng

    # ------------------------------------------------------------------ state access
    # Read-only views into the engine's arrays: writing into them would leave every scheduled
    # event predicted from the old values (a silently wrong run); set ``state`` instead.
    @property
    def positions(self) -> np.ndarray:
        """Read-only view of the positions [R_s] in the box (valid between runs, when all
        clocks agree); with neighbour lists (run.neighbour_search) a read-only copy, wrapped
        into the box (the lists wrap a disk only when it leaves its shell)."""
        if self.loop.lists:
            return _read_only(self.loop.positions_in_box()[0])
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
        """Read-only view of the periodic image counters (unwrapped = positions + image * L;
        a copy with neighbour lists, as ``positions``)."""
        if self.loop.lists:
            return _read_only(self.loop.positions_in_box()[1])
        return _read_only(self.w.pi[:, L.IMAGE_X:L.IMAGE_Z + 1])

    @property
    def state(self) -> State:
        """Copy of the current (synchronised) state. Assign a modified copy to change
        positions, velocities or images between runs (or from an operation):
        ``st = sim.state; st.velocities += (0.8, -0.3); sim.state = st``."""
        return self.loop.state()

    @state.setter
    def state(self, new: State):
        """Take positions, velocities and images from ``new`` and predict every event again.
        The particles themselves (number, radii, masses, species) and the box must be the
        same; ``new`` is checked like a start state (overlaps, outside the box, non-finite).
        Everything else carries on: the time (``new.time`` is not used), the kick and force
        kick schedules, the random stream and the collapse guard's memory of recent
        collisions."""
        if not self.loop.synchronised:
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
        self.loop.start()

    @property
    def n(self) -> int:
        return self.loop.n

    @property
    def intruder_index(self) -> int:
        """Index of the intruder, -1 without one."""
        idx = np.flatnonzero(self.species == INTRUDER)
        return int(idx[0]) if len(idx) else -1

    @property
    def counters(self) -> dict:
        """Cumulative event counters and accumulators since the start (EventLoop.counters)."""
        return self.loop.counters()

    def min_gap(self):
        """(smallest (r_ij - sigma_ij)/sigma_ij, i, j) of the current state."""
        return self.loop.min_gap()

    # ------------------------------------------------------------------ operations
    def add_operation(self, op, trigger=None):
        """Attach an operation: a callable ``op(sim)`` with an ``interval`` [time] (or give
        ``trigger``, e.g. ``Periodic(0.5)``), optional ``attach(sim)`` and ``finish(sim)``.
        It acts at every multiple of the interval, including the current time if that is one
        and the simulation has not advanced past it. Operations due at the same time act in
        the order they were added. Returns ``op``."""
        if trigger is None:
            interval = getattr(op, "interval", None)
            if interval is None:
                raise ConfigError(f"operation {type(op).__name__} has no interval; give "
                                  f"add_operation(op, trigger=Periodic(period))")
            trigger = Periodic(interval)
        trigger.start_at(self.time)
        self._operations.append([op, trigger])
        if hasattr(op, "attach"):
            op.attach(self)
        return op

    @property
    def operations(self) -> list:
        """The attached operations, in the order they act."""
        return [op for op, _ in self._operations]

    def _trigger(self, at_time):
        for op, trig in self._operations:
            if trig.next_time == at_time:
                op(self)
                trig.index += 1

    @property
    def next_operation_time(self) -> float:
        """[time] of the next operation (inf without one)."""
        times = [trig.next_time for _, trig in self._operations]
        return min(times) if times else math.inf

    # ------------------------------------------------------------------ running
    def compile(self):
        """Compile the event loop now (or load it from numba's cache), so that a timed run
        does not include the compilation (up to a minute on first use)."""
        self.loop.compile()

    def run(self, until: float | None = None, duration: float | None = None,
            progress=None, events_per_call: int = 1 << 21, graceful: bool = False):
        """Advance to time ``until`` (or by ``duration``) [time].

        progress: optional callable(sim, events_in_call) called at least every
        ``events_per_call`` events (for progress bars and wall-time checkpoints).
        Ctrl-C raises evmd.interrupt.Interrupted (a KeyboardInterrupt) when the compiled loop
        returns. graceful: also on SIGTERM, SIGHUP, SIGUSR1/2, SIGXCPU, and only at the next
        stop (operation time or 1/gamma, all clocks agreed: ``checkpoint()`` works and adds no
        stop); a run that reaches ``until`` returns normally. A second signal raises at once.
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
        self.compile()
        # the watchdog's limit, from the config and derived values as they are now
        self.loop.max_event_rate = self.config.run.watchdog_factor * \
            self.derived.expected_event_rate
        report = None if progress is None else (lambda n_done: progress(self, n_done))
        with InterruptGuard(graceful) as interrupt:  # signals act between calls, or at stops
            self._trigger(self.time)
            while self.time < target:
                self.loop.advance(min(target, self.next_operation_time), report, interrupt,
                                  events_per_call)
                self._trigger(self.time)
                if self.time < target:
                    interrupt.check(at_stop=True)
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
        if not self.loop.synchronised:
            raise RuntimeError("checkpoint() needs a synchronised state (call it between runs or "
                               "from an operation)")
        ops = [{"type": type(op).__name__, "interval": float(trig.period),
                "next": int(trig.index) + (op is running)} for op, trig in self._operations]
        box = self.box
        return {
            "version": __version__, "layout": L.LAYOUT_VERSION,
            "config": self.config.to_json(), "seed": int(self.seed),
            "spawn_key": list(self.spawn_key), "time": float(self.time),
            "wall_seconds": float(self.wall_seconds),
            "rng_state": self.rng.bit_generator.state,
            "derived": self.derived.to_dict(),
            "box": {"lx": box.lx, "lz": box.lz, "boundary": box.boundary},
            "start_meta": dict(self.start_meta), "operations": ops,
            "neighbour_shell": float(self.prm.shell),  # made smaller after a full list
            "world": {name: np.array(a, copy=True) for name, a in self.w._asdict().items()
                      if name not in L.DERIVED_ARRAYS},
        }

    @classmethod
    def from_checkpoint(cls, ckpt: dict, operations=(), config=None) -> "Simulation":
        """Rebuild a Simulation from ``checkpoint()``: arrays and rng state are restored as
        stored and the kernels' parameters rebuilt from the stored config and derived values
        (nothing is recomputed from the state, so the continuation is bitwise that of the
        original). ``operations`` must be the same kinds with the same intervals, in the same
        order, as when the checkpoint was taken; they get their stored next trigger index.
        ``config`` replaces the stored one (only [run]/[output] may differ, e.g. a longer
        run)."""
        check_layout(ckpt)
        stored_cfg = Config.from_dict(json.loads(ckpt["config"]), stored=True)
        cfg = as_config(config) if config is not None else stored_cfg
        derived = Derived(**ckpt["derived"])
        box = Box(**ckpt["box"])
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = ckpt["rng_state"]
        world = restore_world(ckpt["world"])
        # prefetching depends on the machine resumed on, not on the run (results are the same)
        params = engine_params(stored_cfg, derived, box, len(world.large_ids))
        params = with_prefetch(params._replace(shell=float(ckpt.get("neighbour_shell", 0.0))),
                               world, started=True)
        loop = EventLoop(world, params, rng, float(ckpt["time"]), box,
                         cfg.run.watchdog_factor * derived.expected_event_rate,
                         watchdog_hint(cfg), rate_temperature=cfg.driving.temperature)
        loop.wall_seconds = float(ckpt["wall_seconds"])
        sim = cls.__new__(cls)
        sim._assemble(cfg, int(ckpt["seed"]), tuple(int(k) for k in ckpt.get("spawn_key", ())),
                      dict(ckpt["start_meta"]), derived, loop)
        stored = ckpt["operations"]
        if len(stored) != len(operations):
            raise ValueError(f"checkpoint has {len(stored)} operations "
                             f"({[s['type'] for s in stored]}), {len(operations)} given")
        for op, rec in zip(operations, stored):
            if type(op).__name__ != rec["type"] or float(op.interval) != rec["interval"]:
                raise ValueError(f"operation {type(op).__name__} (interval {op.interval}) does not "
                                 f"match the checkpoint's {rec['type']} (interval {rec['interval']})")
            sim.add_operation(op)
            sim._operations[-1][1].index = int(rec["next"])
        return sim


def _read_only(view: np.ndarray) -> np.ndarray:
    view.flags.writeable = False
    return view
