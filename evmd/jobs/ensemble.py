"""Ensembles and parameter sweeps: many independent runs, each a pure function of
(config, seed), reduced to summaries with ensemble error bars.

    from evmd.jobs.ensemble import sweep, table
    recs = sweep(base, {"system.packing_fraction": [0.3, 0.6],
                        "dynamics.restitution": [0.7, 0.9]}, members=8, root_seed=1)
    print(table(recs, ["system.packing_fraction", "dynamics.restitution"], "temperature_mean"))

``map_fn`` decides where members run: the builtin ``map`` (serial), a
``concurrent.futures`` executor's ``map``, or a ``dask.distributed.Client``'s ``map``
(``sweep(..., map_fn=client.map)``; sweep waits for the futures) -- ``run_member`` only takes
plain dicts and ints and returns a plain dict, so it ships to any worker.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from evmd import __version__
from evmd.analysis.statistics import ensemble_mean
from evmd.analysis.summary import summarize
from evmd.config import Config, ConfigError, as_config, check_run_plan
from evmd.operations.sampler import Sampler as ObservableRecorder
from evmd.simulation import Simulation


@dataclass
class _InMemoryRun:
    observables: dict
    config: Config
    counters: dict
    wall_seconds: float
    derived: dict


def member_seed(root_seed: int, member: int) -> np.random.SeedSequence:
    """The SeedSequence of ensemble member k: child k of SeedSequence(root_seed)."""
    return np.random.SeedSequence(int(root_seed), spawn_key=(int(member),))


def run_member(config: dict, root_seed: int, member: int) -> dict:
    """Run one ensemble member in memory; return its summary plus provenance."""
    cfg = as_config(config)
    check_run_plan(cfg)
    sim = Simulation(cfg, seed=member_seed(root_seed, member))
    rec = sim.add_operation(ObservableRecorder(cfg.run.sample_interval))
    sim.run(until=sim.time + cfg.run.equilibration + cfg.run.duration)
    out = summarize(_InMemoryRun(rec.arrays(), cfg, sim.counters, sim.wall_seconds,
                                 sim.derived.to_dict()))
    out.update(root_seed=int(root_seed), member=int(member), evmd_version=__version__,
               config=cfg.to_dict())
    return out


def _set(d: dict, dotted: str, value):
    sec, key = dotted.split(".")
    d.setdefault(sec, {})[key] = value


def grid_configs(base: dict, grid: dict) -> list[dict]:
    """All combinations of the grid ("section.key": [values]) applied to base."""
    keys = list(grid)
    for k in keys:
        if k.count(".") != 1:
            raise ConfigError(f"grid key {k!r} is not allowed; allowed: section.key")
    if "run.seed" in grid:  # members never read it: their seeds are children of root_seed
        raise ConfigError(f"grid key run.seed = {grid['run.seed']!r} is not allowed (member k "
                          f"runs with child k of SeedSequence(root_seed), run.seed is not "
                          f"used); allowed: any other key; for other seeds vary root_seed "
                          f"(evmd sweep --root-seed)")
    out = []
    for values in itertools.product(*(grid[k] for k in keys)):
        cfg = Config.from_dict(base).to_dict()
        for k, v in zip(keys, values):
            _set(cfg, k, v)
        point = Config.from_dict(cfg)  # validate every point up front
        check_run_plan(point)
        out.append(point.to_dict())
    return out


def sweep(base: dict, grid: dict, members: int, root_seed: int = 0, map_fn=map) -> list[dict]:
    """Run ``members`` members at every grid point; returns the member summaries.
    Member k of every grid point uses the same child seed (common random numbers), so
    ``run.seed`` cannot be a grid key (ConfigError): vary ``root_seed`` instead.

    ``map_fn(run_member, configs, root_seeds, members)`` may return the summaries or futures
    of them (anything with ``.result()``: concurrent.futures, dask); futures are waited for
    here, so with a Dask cluster ``sweep(base, grid, 8, map_fn=client.map)`` (``client =
    dask.distributed.Client(...)``) returns the summaries, not futures."""
    jobs = [(cfg, root_seed, k) for cfg in grid_configs(base, grid) for k in range(members)]
    results = list(map_fn(run_member, *zip(*jobs)))
    return [r.result() if callable(getattr(r, "result", None)) else r for r in results]


def _get(rec: dict, dotted: str):
    sec, key = dotted.split(".")
    return rec["config"][sec][key]


def _hashable(v):
    return tuple(_hashable(x) for x in v) if isinstance(v, list) else v


def table(records: list[dict], keys: list[str], observable: str) -> list[dict]:
    """Ensemble mean and sem of ``observable`` per combination of ``keys``, in the order the
    combinations first appear in ``records`` (the grid's order; values may be lists, or of
    mixed types such as "enskog" and 2.0)."""
    groups: dict = {}
    for r in records:
        # a key some members lack (no intruder at this grid point) counts as None: no value
        combo = tuple(_hashable(_get(r, k)) for k in keys)
        groups.setdefault(combo, ([_get(r, k) for k in keys], []))[1].append(r.get(observable))
    rows = []
    for combo, values in groups.values():
        e = ensemble_mean(values)
        rows.append({**dict(zip(keys, combo)), observable: e.mean, f"{observable}_sem": e.sem,
                     "members": e.n_blocks})
    return rows
