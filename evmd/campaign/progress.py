"""Progress of a campaign: one rich bar on a terminal (done / running / failed / pending,
ETA), a status line every ``interval`` seconds otherwise (batch jobs, log files)."""

from __future__ import annotations

import sys
import time as _time


def counts_text(c: dict) -> str:
    return (f"{c['done']} done, {c['running']} running, {c['failed']} failed, "
            f"{c['pending']} pending")


class CampaignProgress:
    """``update(counts)`` with integer counts done, running, failed, pending; ``close()``.
    ``quiet``: nothing is shown."""

    def __init__(self, total: int, done_before: int, stream=None, interval: float = 30.0,
                 quiet: bool = False):
        self.total = int(total)
        self.done_before = int(done_before)
        self.stream = stream or sys.stderr
        self.interval = float(interval)
        self.quiet = quiet
        self.t0 = _time.monotonic()
        self.last = -float("inf")
        self.counts = None
        self._bar = None
        if not quiet and getattr(self.stream, "isatty", lambda: False)():
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )
            self._bar = Progress(TextColumn("campaign"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("{task.fields[text]}"), TimeElapsedColumn(),
                                 TextColumn("ETA"), TimeRemainingColumn(),
                                 console=Console(file=self.stream), transient=False)
            self._task = self._bar.add_task("campaign", total=self.total,
                                            completed=self.done_before, text="")
            self._bar.start()

    def eta(self, c: dict) -> float | None:
        """[s] to finish the members left at the rate of this session (None before one is
        done)."""
        new = c["done"] + c["failed"] - self.done_before
        left = c["running"] + c["pending"]
        if new <= 0:
            return None
        return left * (_time.monotonic() - self.t0) / new

    def update(self, c: dict, force: bool = False) -> None:
        self.counts = dict(c)
        if self.quiet:
            return
        if self._bar is not None:
            self._bar.update(self._task, completed=c["done"] + c["failed"],
                             text=counts_text(c))
            return
        now = _time.monotonic()
        if force or now - self.last >= self.interval:
            self.last = now
            eta = self.eta(c)
            tail = f", ETA {eta:.0f} s" if eta is not None else ""
            print(f"evmd campaign: {c['done'] + c['failed']}/{self.total}: {counts_text(c)}"
                  f"{tail}", file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
        elif self.counts is not None and not self.quiet:
            self.update(self.counts, force=True)
