"""Checkpointing as an operation: write the run file with a checkpoint when one is due.

The ``Checkpointer`` acts at every sample time (it is attached after the sampler, so a
checkpoint holds that sample) and writes when the simulated time has passed the next
multiple of ``every`` [time] (0: never by simulated time) or ``wall_seconds`` [s] of wall
time have passed since the last write (0: never by wall time). Checkpoints are taken only at
sample times, which are stops of the event loop in any case: taking one adds no epoch
boundary, so a run with checkpoints is bitwise the run without them, and resuming replays the
same stops.
"""

from __future__ import annotations

import math
import sys
import time as _time


class Checkpointer:
    """Operation: ``runfile.write(sim, sampler, trajectory)`` when due (module docstring).

    interval [time]: the sampler's interval; every [time], wall_seconds [s]: see above;
    t_now [time]: where the run (or its resumed part) starts."""

    def __init__(self, runfile, sampler, interval: float, every: float, wall_seconds: float,
                 t_now: float, trajectory=None):
        self.runfile = runfile
        self.sampler = sampler
        self.trajectory = trajectory
        self.interval = float(interval)
        self.every = float(every)
        self.wall = float(wall_seconds)
        self._schedule(t_now)
        self._last_sample = None
        self._warned = False

    def _schedule(self, t):
        self.next_time = ((math.floor(t / self.every + 1e-9) + 1) * self.every
                          if self.every > 0 else math.inf)
        self.last_wall = _time.monotonic()

    def write(self, sim, complete: bool = False, running=None):
        """Write the run file now (between runs, or from an operation: ``running``)."""
        self.runfile.write(sim, self.sampler, self.trajectory, running=running,
                           complete=complete)

    def __call__(self, sim):
        now = _time.monotonic()
        if self._last_sample is not None and self.wall > 0 and not self._warned \
                and now - self._last_sample > 2 * self.wall:
            self._warned = True
            print(f"evmd: note: one sample interval took {now - self._last_sample:.0f} s of "
                  f"wall time, more than output.checkpoint_wall_seconds = {self.wall:g}; "
                  f"checkpoints are taken at samples only: lower run.sample_interval",
                  file=sys.stderr)
        self._last_sample = now
        due = sim.time >= self.next_time * (1 - 1e-12)
        due = due or (self.wall > 0 and now - self.last_wall >= self.wall)
        if due:
            self.write(sim, running=self)
            self._schedule(sim.time)
