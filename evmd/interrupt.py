"""Signals that cannot be lost during a run (Simulation.run), and a clean stop on them.

Ctrl-C (SIGINT) and, in a graceful run, what batch schedulers send before the kill (SIGTERM,
SIGUSR1, SIGUSR2, SIGXCPU) and a closed terminal (SIGHUP) are recorded by the handler and
acted on by the run between calls of the compiled event loop; ``Interrupted`` (a
KeyboardInterrupt) is raised with the signal, so the shell's status 128 + signal number can
be given on exit (130 for SIGINT, 143 for SIGTERM, 138 for SIGUSR1).
"""

from __future__ import annotations

import contextlib
import signal
import threading

# what batch schedulers send before the kill (Slurm: SIGTERM, --signal=USR1@t; PBS, LSF:
# SIGTERM, SIGUSR2, SIGXCPU at a CPU limit), Ctrl-C, and a closed terminal
STOP_SIGNALS = tuple(getattr(signal, name) for name in
                     ("SIGINT", "SIGTERM", "SIGHUP", "SIGUSR1", "SIGUSR2", "SIGXCPU")
                     if hasattr(signal, name))


class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal. ``signum``; ``status`` = 128 + signum (the shell's exit
    status of a process killed by it); ``at_stop``: raised at a stop of the event loop, where
    all particle clocks agree (a checkpoint can be taken there and adds no stop)."""

    def __init__(self, signum: int, at_stop: bool = False):
        self.signum = int(signum)
        self.at_stop = bool(at_stop)
        self.checkpoint_time = None  # [time] set by the writer that saved a checkpoint
        super().__init__(self.name)

    @property
    def name(self) -> str:
        try:
            return signal.Signals(self.signum).name
        except ValueError:
            return f"signal {self.signum}"

    @property
    def status(self) -> int:
        return 128 + self.signum


def _raise_handler(signum, frame):
    raise Interrupted(signum)


def _is_default(signum, handler) -> bool:
    if signum == signal.SIGINT:
        return handler is signal.default_int_handler or handler is _raise_handler
    return handler is signal.SIG_DFL or handler is _raise_handler


@contextlib.contextmanager
def raise_on_signals(signals=STOP_SIGNALS):
    """While active (main thread only), the stop signals that still have their default
    action raise ``Interrupted`` where the program is (as SIGINT raises KeyboardInterrupt),
    instead of killing the process silently: `evmd run` then ends with one line and the
    signal's status also in start-up (compilation, compression) and while writing files."""
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for s in signals:
            if _is_default(s, signal.getsignal(s)):
                previous[s] = signal.signal(s, _raise_handler)
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


class InterruptGuard:
    """Python raises KeyboardInterrupt wherever the main thread is when SIGINT arrives, and
    drops it if that is a weakref callback or a __del__ (seen on a loaded machine: a run
    printed the ignored KeyboardInterrupt and went on to its end). While the guard is active
    the signal is only recorded, and ``check`` raises it as ``Interrupted``; Simulation.run
    checks after every call of the compiled event loop (at most ``events_per_call`` = 2^21
    events, 1-2 s) and at its end.

    ``graceful`` (Simulation.run(graceful=True), used by `evmd run` / `evmd resume`): all of
    STOP_SIGNALS are recorded, and ``check`` raises only when called with ``at_stop=True``,
    i.e. at the next stop of the event loop (an operation time or 1/gamma, where the
    particles are synchronised and the uninterrupted run stops too): a checkpoint there makes
    the resumed run bitwise the uninterrupted one.

    A second signal raises at once where Python code runs (operations, writers); inside the
    compiled loop no Python handler runs, so it too waits for the call to return. Installed
    only in the main thread and only over the default action (or raise_on_signals'
    handler): a program with its own handler, or started with the signal ignored (e.g. with
    `&` from a script, SIGINT), keeps it."""

    def __init__(self, graceful: bool = False):
        self.graceful = graceful
        self.hit = False
        self.signum = None
        self._previous = {}

    def _handler(self, signum, frame):
        if self.hit:
            raise Interrupted(signum)
        self.hit = True
        self.signum = signum

    def check(self, at_stop: bool = False):
        """Raise Interrupted if a signal came since the guard was entered (graceful guards:
        only at a stop)."""
        if self.hit and (at_stop or not self.graceful):
            raise Interrupted(self.signum, at_stop=at_stop)

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in (STOP_SIGNALS if self.graceful else (signal.SIGINT,)):
                if _is_default(s, signal.getsignal(s)):
                    self._previous[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc):
        for s, h in self._previous.items():
            signal.signal(s, h)
        self._previous = {}
        return False
