"""Ensembles over a parameter grid: a thin front of evmd.campaign (the one way to run an
ensemble), returning the member summaries as a list.

    from evmd.jobs.ensemble import sweep, table
    recs = sweep(base, {"system.packing_fraction": [0.3, 0.6],
                        "dynamics.restitution": [0.7, 0.9]}, members=8, root_seed=1,
                 out="camp/")                       # a campaign directory: rerun to continue
    print(table(recs, ["system.packing_fraction", "dynamics.restitution"], "temperature_mean"))

``client``: any dask.distributed Client (default: an embedded LocalCluster, one
single-threaded worker per core). ``run_member`` runs one member in memory (no files), with
the seed a campaign member gets: for tests and notebooks.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass

from evmd import __version__
from evmd.analysis.statistics import ensemble_mean
from evmd.analysis.summary import summarize
from evmd.campaign.core import check_grid, grid_points, member_seed, point_config
from evmd.config import Config, as_config, check_run_plan
from evmd.operations.sampler import Sampler
from evmd.simulation import Simulation

__all__ = ["grid_configs", "member_seed", "run_member", "sweep", "table"]


@dataclass
class _InMemoryRun:
    observables: dict
    config: Config
    counters: dict
    wall_seconds: float
    derived: dict


def run_member(config: dict, root_seed: int, member: int) -> dict:
    """Run one ensemble member in memory (seed: member_seed(root_seed, member), as in a
    campaign); return its summary plus provenance."""
    cfg = as_config(config)
    check_run_plan(cfg)
    sim = Simulation(cfg, seed=member_seed(root_seed, member))
    rec = sim.add_operation(Sampler(cfg.run.sample_interval))
    sim.run(until=sim.time + cfg.run.equilibration + cfg.run.duration)
    out = summarize(_InMemoryRun(rec.arrays(), cfg, sim.counters, sim.wall_seconds,
                                 sim.derived.to_dict()))
    out.update(root_seed=int(root_seed), member=int(member), evmd_version=__version__,
               config=cfg.to_dict())
    return out


def grid_configs(base: dict, grid: dict) -> list[dict]:
    """All combinations of the grid ("section.key": [values]) applied to base, each
    validated (evmd.campaign.core.check_grid, point_config)."""
    grid = check_grid(grid)
    return [point_config(as_config(base).to_dict(), p).to_dict()
            for p in (grid_points(grid) if grid else [{}])]


def sweep(base, grid: dict, members: int, root_seed: int = 0, out=None, client=None,
          workers: int | None = None) -> list[dict]:
    """Run ``members`` members at every grid point as a campaign in ``out`` (default: a
    temporary directory, removed afterwards) and return the member summaries (each with
    ``config``, ``member``, ``root_seed``, ``id``), grid point by grid point. Member k of every
    grid point uses the same child seed (common random numbers), so ``run.seed`` cannot be a
    grid key (ConfigError): vary ``root_seed`` instead. Failed members raise ConfigError
    naming them (their error.json stays in ``out``)."""
    from evmd.campaign import Campaign, CampaignError
    from evmd.campaign.core import member_dir
    from evmd.campaign.results import member_summaries

    if out is None:
        with tempfile.TemporaryDirectory(prefix="evmd-sweep-") as tmp:
            return sweep(base, grid, members, root_seed, tmp + "/c", client, workers)
    camp = Campaign(out, base, grid=grid, members=members, root_seed=root_seed)
    report = camp.run(client=client, workers=workers, progress=False)
    if report.failures:
        f = report.failures[0]
        raise CampaignError(f"{len(report.failures)} member(s) failed, first {f['point']} member "
                            f"{f['member']}: {f['error']} (see "
                            f"{member_dir(camp.dir, f['id'])}/error.json)")
    recs = []
    for m, s in member_summaries(camp):
        recs.append({**s, "id": m.id, "root_seed": int(root_seed), "member": m.member,
                     "evmd_version": __version__, "config": m.config})
    return recs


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
