"""Progress reporting for long runs: a rich progress bar on a terminal, plain status lines
(one per ``interval`` seconds) otherwise, nothing when quiet."""

from __future__ import annotations

import sys
import time


class ProgressReporter:
    """Callable ``(sim, events_in_call)`` for ``Simulation.run(progress=...)``."""

    def __init__(self, t_start: float, t_end: float, quiet: bool = False, interval: float = 30.0,
                 stream=None):
        self.t_start = t_start
        self.t_end = t_end
        self.quiet = quiet
        self.interval = interval
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._bar = None
        self._task = None
        self._last = 0.0
        self._t0 = time.monotonic()
        self._ev0 = None

    def __enter__(self):
        if not self.quiet and self.tty:
            from rich.progress import (BarColumn, Progress, TextColumn, TimeRemainingColumn)
            from rich.console import Console
            self._bar = Progress(TextColumn("t = {task.fields[t]:.4g}"), BarColumn(),
                                 TextColumn("{task.percentage:>5.1f}%"),
                                 TextColumn("{task.fields[rate]} events/s"),
                                 TimeRemainingColumn(), console=Console(file=self.stream))
            self._bar.__enter__()
            self._task = self._bar.add_task("run", total=self.t_end - self.t_start,
                                            t=self.t_start, rate="-")
        return self

    def __exit__(self, *exc):
        if self._bar is not None:
            self._bar.__exit__(*exc)
        return False

    def __call__(self, sim, n_done=0):
        if self.quiet:
            return
        now = time.monotonic()
        events = sim.w.counters[0]
        if self._ev0 is None:
            self._ev0 = (events, now)
        rate = (events - self._ev0[0]) / max(now - self._ev0[1], 1e-9)
        if self._bar is not None:
            if now - self._last > 0.2:
                self._bar.update(self._task, completed=sim.time - self.t_start, t=sim.time,
                                 rate=f"{rate:.3g}")
                self._last = now
        elif now - self._last > self.interval:
            frac = (sim.time - self.t_start) / max(self.t_end - self.t_start, 1e-300)
            eta = (now - self._t0) * (1 - frac) / frac if frac > 0 else float("nan")
            print(f"evmd: t = {sim.time:.6g} / {self.t_end:.6g} ({100 * frac:.1f}%), "
                  f"{events} events, {rate:.3g} events/s, ETA {eta:.0f} s",
                  file=self.stream, flush=True)
            self._last = now
