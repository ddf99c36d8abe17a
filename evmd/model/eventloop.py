"""The event loop of one system: its arrays, its random stream, its clock, its epochs.

``EventLoop.advance(t)`` runs the compiled kernel (kernels/engine.py on the cells,
kernels/nlist.py on neighbour lists: Params.shell) up to time ``t``
[time] in epochs of at most 1/gamma (the rescaled time s stays in [0, 1/gamma) with full
precision), rebasing every particle to the epoch's end. It knows nothing of operations,
files or configs: ``Simulation`` stops it at operation times, the packing module uses it
bare for equilibration.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from evmd.kernels import blocks, engine, nlist
from evmd.kernels import layout as L
from evmd.kernels.dynamics import s_of_t, t_of_s_np
from evmd.kernels.layout import ST_BUDGET, ST_DONE, ST_NAN, ST_WATCHDOG, Params, World
from evmd.kernels.measure import min_gap as _min_gap
from evmd.model.state import Box, State


class SimulationError(RuntimeError):
    """The event loop stopped because the dynamics went wrong (collapse, NaN)."""


SPECIES_LABELS = ("small", "big", "intruder")


class EventLoop:
    """A World (kernels/layout.py), its Params, the loop's random generator, the time
    [time] and the Box.

    max_event_rate [1/time]: the watchdog stops a run whose events per unit time exceed it
    (inelastic collapse); ``watchdog_hint``: what follows "near t = ..." in that error;
    ``rate_temperature`` [m_s R_s^2/time^2]: the temperature max_event_rate was estimated at
    (None: a fixed limit). Event rates grow as sqrt(T), so while the particles are hotter
    than that (a strong force heats the fluid) the limit is max_event_rate sqrt(T/T_ref),
    T the kinetic temperature when the kernel is called: a heated fluid is not a collapse.
    """

    def __init__(self, world: World, params: Params, rng: np.random.Generator, time: float,
                 box: Box, max_event_rate: float, watchdog_hint: str = "",
                 rate_temperature: float | None = None):
        self.world = world
        self.box = box
        self.params = params
        self.rng = rng
        self.time = float(time)
        self.max_event_rate = float(max_event_rate)
        self.watchdog_hint = watchdog_hint
        self.rate_temperature = rate_temperature
        self.wall_seconds = 0.0
        self.epoch_end = self.time
        self._compiled = False

    @property
    def n(self) -> int:
        return self.world.pf.shape[0]

    @property
    def lists(self) -> bool:
        """Whether the neighbour search is the neighbour lists (kernels/nlist.py)."""
        return self.params.shell > 0.0

    def start(self):
        """Build the cells (or lists) and predict every event; all clocks must be 0 (a
        synchronised state with true velocities)."""
        self.params = nlist.begin(self.world, self.params)

    def compile(self):
        """Compile (or load from the cache) the event loop now, not inside a timed run."""
        if not self._compiled:
            _, advance = nlist.loop_kernels(self.params)
            advance(self.world, self.params, self.rng, 0.0, 0, 1, 1.0)
            self._compiled = True

    @property
    def synchronised(self) -> bool:
        """All particles at the loop's time (between calls of advance)."""
        return not np.any(self.world.pf[:, L.SCLOCK] != 0.0)

    @property
    def events(self) -> int:
        """Events processed since the start [count]."""
        return int(self.world.counters[L.C_EVENTS])

    @property
    def reached_time(self) -> float:
        """Simulated time reached [time]: between calls the loop's time; inside an epoch
        (from a progress callback) the time of the next pending event, which the loop has
        not passed yet, capped at the epoch's end."""
        s_next = blocks.root_time(self.world.cal)
        if not math.isfinite(s_next) or s_next <= 0.0:
            return self.time
        dt = float(t_of_s_np(s_next, self.params.gamma))
        return min(self.time + dt, self.epoch_end) if math.isfinite(dt) else self.time

    def advance(self, t_stop: float, progress=None, interrupt=None,
                events_per_call: int = 1 << 21):
        """Run to time ``t_stop`` [time] >= self.time, in epochs of at most 1/gamma; at the
        end every particle is at t_stop with its true velocity.

        progress: optional callable(events_in_call) after every return of the kernel (at
        least every ``events_per_call`` events); interrupt: optional InterruptGuard whose
        ``check()`` is called there too, and ``check(at_stop=True)`` at every epoch end before
        t_stop (it may raise KeyboardInterrupt; evmd.interrupt).
        Raises SimulationError on a watchdog stop or a non-finite event time.
        """
        gamma = self.params.gamma
        max_epoch = 1.0 / gamma if gamma > 0 else math.inf
        watch = max(100_000, 20 * self.n)
        while self.time < t_stop:
            t_end = min(t_stop, self.time + max_epoch)
            self.epoch_end = t_end
            s_end = float(s_of_t(t_end - self.time, gamma))
            s_now = 0.0  # an epoch starts synchronised
            while True:
                limit, temp = self._event_limit(s_now)
                t0 = _time.perf_counter()
                _, advance = nlist.loop_kernels(self.params)
                status, s_now, n_done = advance(
                    self.world, self.params, self.rng, s_end, events_per_call, watch, limit)
                self.wall_seconds += _time.perf_counter() - t0
                full = status == nlist.ST_LIST_FULL and self.lists
                if full:
                    # a list is full: synchronise at s_now (nothing there is processed yet),
                    # a new epoch with a smaller shell
                    self.params = nlist.restart_smaller(self.world, self.params, s_now)
                    self.time += _t_of_s(s_now, gamma)
                    s_end = float(s_of_t(t_end - self.time, gamma))
                    s_now = 0.0
                if interrupt is not None:
                    interrupt.check()
                if progress is not None:
                    progress(n_done)
                if status == ST_DONE:
                    break
                if full:
                    continue
                if status == ST_WATCHDOG:
                    hot = (f" (the limit at the particles' temperature T = {temp:.3g}, "
                           f"{limit / self.max_event_rate:.3g} x that at "
                           f"T = {self.rate_temperature:g})" if limit > self.max_event_rate
                           else "")
                    raise SimulationError(
                        f"watchdog: more than {limit:.3g} events per unit time{hot} "
                        f"near t = {self.time + _t_of_s(s_now, gamma):.6g}{self.watchdog_hint}")
                if status == ST_NAN:
                    raise SimulationError(f"non-finite event time near t = {self.time}")
                assert status == ST_BUDGET
            engine.rebase(self.world, self.params, s_end)
            self.time = t_end
            if interrupt is not None and self.time < t_stop:  # a stop inside: synchronised
                interrupt.check(at_stop=True)

    def _event_limit(self, s_now: float) -> tuple[float, float]:
        """(the watchdog's limit [1/time], the kinetic temperature) at rescaled time s_now of
        the epoch: max_event_rate, raised by sqrt(T/rate_temperature) while T is above it."""
        if self.rate_temperature is None or not self.rate_temperature > 0:
            return self.max_event_rate, math.nan
        w = self.world
        f = 1.0 - self.params.gamma * s_now  # true velocity = scaled velocity x f
        u2 = w.pf[:, L.UX] ** 2 + w.pf[:, L.UZ] ** 2
        # not np.dot: for N >~ 10^4 OpenBLAS runs it on a second thread, which then spins
        # for ~0.1 s after each call, next to the event loop (CPU time, a core of a campaign)
        temp = 0.5 * f * f * float(np.sum(w.pe[:, L.MASS] * u2)) / self.n
        return self.max_event_rate * math.sqrt(max(1.0, temp / self.rate_temperature)), temp

    def state(self) -> State:
        """Copy of the current state (valid when synchronised)."""
        w = self.world
        pos, image = self.positions_in_box()
        return State(pos, w.pf[:, L.UX:L.UZ + 1].copy(),
                     w.pf[:, L.RADIUS].copy(), w.pe[:, L.MASS].copy(),
                     w.pi[:, L.SPECIES].copy(), self.box, image, self.time)

    def positions_in_box(self):
        """(positions [R_s], image counters), copies, with every position in the box: the
        lists wrap a disk only when it leaves its shell, so it can be up to shell/2 outside a
        periodic axis (the cells wrap it as it crosses)."""
        w = self.world
        pos = w.pf[:, L.X:L.Z + 1].copy()
        image = w.pi[:, L.IMAGE_X:L.IMAGE_Z + 1].copy()
        if self.lists:
            for axis, length, periodic in ((0, self.box.lx, self.box.periodic_x),
                                           (1, self.box.lz, self.box.periodic_z)):
                if periodic:
                    x = pos[:, axis]
                    shift = np.floor(x / length)
                    x -= shift * length
                    up = x >= length  # -tiny + length rounds to length
                    x[up] -= length
                    shift[up] += 1.0
                    image[:, axis] += shift.astype(image.dtype)
        return pos, image

    # ------------------------------------------------------------------ measurements
    def counters(self) -> dict:
        """Cumulative event counters and accumulators since the start (names: layout's
        COUNTER_NAMES; virial [m_s R_s^2/time], wall_impulse and force_impulse_x/z
        [m_s R_s/time], kick_energy [m_s R_s^2/time^2]; collisions_<a>_<b> per pair of
        species the system holds, zero counts included, so the keys never change)."""
        w = self.world
        c, a = w.counters, w.accum
        out = {name: int(c[k]) for k, name in L.COUNTER_NAMES.items()}
        out["virial"] = float(a[L.F_VIRIAL])
        out["wall_impulse"] = float(a[L.F_WALL_IMPULSE])
        out["force_impulse_x"] = float(a[L.F_FORCE_IMPULSE_X])
        out["force_impulse_z"] = float(a[L.F_FORCE_IMPULSE_Z])
        out["kick_energy"] = float(a[L.F_KICK_ENERGY])
        count = np.bincount(w.pi[:, L.SPECIES], minlength=L.N_SPECIES)
        for x in range(L.N_SPECIES):
            for y in range(x, L.N_SPECIES):
                if count[x] >= 1 + (x == y) and count[y] >= 1:
                    out[f"collisions_{SPECIES_LABELS[x]}_{SPECIES_LABELS[y]}"] = \
                        int(w.pairs[x, y])
        return out

    def min_gap(self):
        """(smallest (r_ij - sigma_ij)/sigma_ij, i, j) of the current state."""
        g, i, j = _min_gap(self.world, self.params)
        return float(g), int(i), int(j)


def _t_of_s(s, gamma):
    if gamma == 0:
        return s
    return -math.log1p(-gamma * s) / gamma if gamma * s < 1 else math.inf
