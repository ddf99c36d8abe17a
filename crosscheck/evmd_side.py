"""The evmd half of a comparison: run evmd from the common start state, record the same
observables and frames as the LAMMPS half."""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import evmd
from evmd.model.state import State
from evmd.operations.sampler import Sampler, frame


def _as_tuples(sampler) -> list:
    """Frames recorded by a frame Sampler as (time, positions, velocities, masses, species),
    the layout crosscheck.readback gives LAMMPS frames."""
    if sampler is None:
        return []
    a = sampler.arrays()
    return [(float(a["time"][k]), a["positions"][k], a["velocities"][k], a["masses"][k],
             a["species"][k]) for k in range(sampler.n)]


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
    sim.compile()  # outside the timing
    rec = sim.add_operation(Sampler(sample_interval))
    frames = sim.add_operation(Sampler(frame_interval, frame)) if frame_interval > 0 else None
    t0 = _time.perf_counter()
    if stop is None:
        sim.run(duration=duration)
    else:
        end = sim.time + duration
        while sim.time < end - 1e-12:
            sim.run(until=min(end, sim.time + check_interval))
            if stop(_as_tuples(frames)):
                break
    wall = _time.perf_counter() - t0
    return EvmdResult(rec.arrays(), _as_tuples(frames), wall, sim.counters,
                      sim.derived.to_dict())
