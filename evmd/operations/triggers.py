"""Triggers: when an operation acts. The event loop stops exactly at those times, and every
particle is brought to that time before the operation runs.

``Periodic(period)`` fires at the times k * period [time], k = 0, 1, 2, ... (an exact
multiple, not an accumulated sum, so long runs do not drift off the grid). Its ``index`` (the
next k) is the trigger's whole state; checkpoints store it.
"""

from __future__ import annotations

import math

from evmd.config import ConfigError


class Periodic:
    """Fires at k * ``period`` [time]; ``index``: the next k."""

    def __init__(self, period: float, index: int = 0):
        period = float(period)
        if not (period > 0 and math.isfinite(period)):
            raise ConfigError(f"operation interval = {period} must be finite and > 0 [time]")
        self.period = period
        self.index = int(index)

    def start_at(self, t: float) -> None:
        """Set ``index`` to the first k with k * period >= t (within round-off: an operation
        attached at t = 0.3 with period 0.1 acts at 0.30000000000000004 = 3 * 0.1)."""
        k = math.floor(t / self.period + 1e-9)
        if k * self.period < t - 1e-12 * max(1.0, t):
            k += 1
        self.index = k

    @property
    def next_time(self) -> float:
        """[time] of the next firing."""
        return self.index * self.period

    def __repr__(self):
        return f"Periodic({self.period!r}, index={self.index})"
