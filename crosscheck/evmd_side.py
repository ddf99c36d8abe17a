"""The evmd half of a comparison: run evmd from the common start state, record the same
observables and frames as the LAMMPS half."""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import evmd
from evmd.model.state import State


class _Frames:
    """Operation: keep (time, positions, velocities, masses, species) every interval."""

    def __init__(self, interval):
        self.interval = float(interval)
        self.frames = []

    def __call__(self, sim):
        self.frames.append((sim.time, sim.positions.copy(), sim.velocities.copy(),
                            sim.masses.copy(), sim.species.copy()))


@dataclass
class EvmdResult:
    observables: dict
    frames: list
    wall_seconds: float
    """event-loop wall time (excludes numba compilation)"""
    counters: dict
    derived: dict = field(default_factory=dict)


def run_evmd(cfg, state: State, seed: int, duration: float, sample_interval: float,
             frame_interval: float = 0.0, stop=None, check_interval: float = 0.5) -> EvmdResult:
    """Run evmd under ``cfg`` from ``state`` for ``duration`` [time]; with ``stop`` (a
    callable(frames) -> bool) the run ends early at the first multiple of check_interval
    where it returns True."""
    sim = evmd.Simulation(cfg, seed=seed, state=state)
    sim._warm_up()  # compile outside the timing
    rec = sim.add_operation(evmd.ObservableRecorder(sample_interval))
    frames = sim.add_operation(_Frames(frame_interval)) if frame_interval > 0 else None
    t0 = _time.perf_counter()
    if stop is None:
        sim.run(duration=duration)
    else:
        end = sim.time + duration
        while sim.time < end - 1e-12:
            sim.run(until=min(end, sim.time + check_interval))
            if stop(frames.frames if frames else []):
                break
    wall = _time.perf_counter() - t0
    return EvmdResult(rec.arrays(), frames.frames if frames else [], wall, sim.counters,
                      sim.derived.to_dict())
