"""Progress reporting for long runs: a rich progress bar on a terminal, plain status lines
(one per ``interval`` seconds, plus a last one) otherwise, nothing when quiet.

The reporter is the ``progress`` callable of ``Simulation.run``, which calls it after every
return of the event loop: at each stop and at least every 2^21 events inside an epoch. Inside
an epoch ``sim.time`` is still the epoch's start, so the reporter shows
``sim.reached_time`` (the time of the next pending event) instead.

Rate and ETA are measured from the first call on: the kernels are compiled (up to a minute on
an empty numba cache) before the event loop first returns, and that time says nothing about
the pace of the run. Until a second call has measured it, the line shows "ETA - s".
"""

from __future__ import annotations

import math
import sys
import time


class ProgressReporter:
    """Callable ``(sim, events_in_call)`` for ``Simulation.run(progress=...)``; use as a
    context manager around the run. ``t_start``, ``t_end``: start and end of the whole run
    (the percentage shown is of the whole run); ``t_now``: where this part of it begins
    (a resumed run: the checkpoint's time; default t_start)."""

    def __init__(self, t_start: float, t_end: float, quiet: bool = False, interval: float = 30.0,
                 stream=None, t_now: float | None = None):
        self.t_start = t_start
        self.t_end = t_end
        self.t_now = t_start if t_now is None else t_now
        self.quiet = quiet
        self.interval = interval
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._bar = None
        self._task = None
        self._last = -math.inf
        self._t0 = time.monotonic()
        self._ev0 = None  # (events, wall clock, simulated time) at the first call
        self._seen = None

    def __enter__(self):
        if not self.quiet and self.tty:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
            self._bar = Progress(TextColumn("t = {task.fields[t]:.4g}"), BarColumn(),
                                 TextColumn("{task.percentage:>5.1f}%"),
                                 TextColumn("{task.fields[rate]} events/s"),
                                 TimeRemainingColumn(), console=Console(file=self.stream))
            self._bar.__enter__()
            self._task = self._bar.add_task("run", total=max(self.t_end - self.t_start, 1e-300),
                                            completed=self.t_now - self.t_start, t=self.t_now,
                                            rate="-")
        return self

    def __exit__(self, *exc):
        if self._bar is not None:
            if self._seen is not None:  # updates are throttled: show where the run ended
                t, _, rate, _ = self._seen
                self._bar.update(self._task, completed=t - self.t_start, t=t, rate=_fmt(rate))
            self._bar.__exit__(*exc)
        elif not self.quiet and self._seen is not None and exc[0] is None:
            self._line(*self._seen, final=True)
        return False

    def _rate(self, events, now, t):
        """Events per wall second since the first call (None before a second one)."""
        if self._ev0 is None:
            self._ev0 = (events, now, t)
        return (events - self._ev0[0]) / (now - self._ev0[1]) if now > self._ev0[1] else None

    def _eta(self, t, now):
        """Wall seconds to t_end at the pace since the first call (None: not measured yet)."""
        _, now0, t0 = self._ev0
        if t <= t0 or now <= now0:
            return None
        return (now - now0) * (self.t_end - t) / (t - t0)

    def __call__(self, sim, n_done=0):
        if self.quiet:
            return
        now = time.monotonic()
        events = sim.events
        t = min(sim.reached_time, self.t_end)
        rate = self._rate(events, now, t)
        self._seen = (t, events, rate, now)
        if self._bar is not None:
            if now - self._last > 0.2:
                self._bar.update(self._task, completed=t - self.t_start, t=t, rate=_fmt(rate))
                self._last = now
        elif now - self._last >= self.interval:
            self._line(t, events, rate, now)
            self._last = now

    def _line(self, t, events, rate, now, final=False):
        span = max(self.t_end - self.t_start, 1e-300)
        frac = min(max((t - self.t_start) / span, 0.0), 1.0) if self.t_end > self.t_start else 1.0
        if final:
            tail = f"done in {now - self._t0:.1f} s"  # compilation included: the wall time
        else:
            tail = f"ETA {_fmt(self._eta(t, now), '.0f')} s"
        print(f"evmd: t = {t:.6g} / {self.t_end:.6g} ({100 * frac:.1f}%), {events} events, "
              f"{_fmt(rate)} events/s, {tail}", file=self.stream, flush=True)


def _fmt(x, spec=".3g") -> str:
    return "-" if x is None else format(x, spec)
