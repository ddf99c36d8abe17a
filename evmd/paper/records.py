"""Records of a campaign: one dict per grid point, the layout of `evmd campaign collect
--json` (issue 16): the grid keys as given ("system.packing_fraction": 0.6), ``members``
(how many are done) and, for every summary key K (evmd.analysis.summary.KEYS), ``K_mean``
(the ensemble mean over the members of the member's K) and ``K_sem`` (its standard error).

The figures read the intruder velocity as K = ``intruder_velocity_mean`` (so
``intruder_velocity_mean_mean`` and ``intruder_velocity_mean_sem``) and p_dr as K =
``kick_amplitude``. ``value`` is the one place that knows this naming.

``from_members`` builds the same records from member run directories directly, with the
stationarity check of evmd.analysis.intruder applied to each member (the summary's velocity
uses run.equilibration as the start, without a check); it adds ``stationary_fraction``,
``t_start_mean`` and ``member_velocities``: [(member index, velocity), ...], so that a fit
can follow each member across forces (the members of a campaign share seeds across grid
points: evmd.analysis.response.member_mobility).
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from evmd.analysis.statistics import ensemble_mean

VELOCITY = "intruder_velocity_mean"
KICK_AMPLITUDE = "kick_amplitude"
ETA = "system.packing_fraction"
FORCE = "intruder.force"
RESTITUTION = "dynamics.restitution"
TEMPERATURE = "driving.temperature"


def value(record: dict, key: str) -> tuple[float, float]:
    """(ensemble mean, sem) of summary key ``key`` in a record; nan where absent or null."""
    def num(x):
        return float(x) if x is not None else float("nan")
    return num(record.get(f"{key}_mean")), num(record.get(f"{key}_sem"))


def grid_value(record: dict, key: str, default=None):
    """The grid coordinate ``key`` ("section.key") of a record, or ``default``."""
    return record.get(key, default)


def select(records, **fixed) -> list[dict]:
    """The records whose grid keys equal ``fixed`` (keyword names use '__' for '.':
    ``select(recs, dynamics__restitution=0.7)``), to 1e-9 relative for numbers."""
    out = []
    for r in records:
        ok = True
        for k, v in fixed.items():
            key = k.replace("__", ".")
            have = r.get(key)
            if isinstance(v, float) and isinstance(have, (int, float)):
                ok &= math.isclose(have, v, rel_tol=1e-9)
            else:
                ok &= have == v
        if ok:
            out.append(r)
    return out


def series(records, x_key: str, y_key: str = VELOCITY):
    """(x, y, y_sem) arrays sorted by the grid coordinate ``x_key``."""
    rows = sorted((float(r[x_key]),) + value(r, y_key) for r in records if x_key in r)
    if not rows:
        return np.array([]), np.array([]), np.array([])
    x, y, s = (np.array(c) for c in zip(*rows))
    return x, y, s


def member_matrix(records, x_key: str = FORCE):
    """(x, V): the sorted grid coordinate ``x_key`` of the records and V (members, len(x)),
    each member's velocity at each x (nan where a member is missing), from the records'
    ``member_velocities``; V has no rows if no record has them."""
    recs = sorted((r for r in records if x_key in r), key=lambda r: float(r[x_key]))
    x = np.array([float(r[x_key]) for r in recs])
    ids = sorted({m for r in recs for m, _ in r.get("member_velocities", ())})
    V = np.full((len(ids), len(x)), np.nan)
    row = {m: i for i, m in enumerate(ids)}
    for j, r in enumerate(recs):
        for m, v in r.get("member_velocities", ()):
            V[row[m], j] = v
    return x, V


def group(records, key: str) -> dict:
    """{value of grid key: [records]} in sorted order of the value."""
    g = defaultdict(list)
    for r in records:
        g[r.get(key)].append(r)
    return dict(sorted(g.items(), key=lambda kv: (kv[0] is None, kv[0])))


def from_members(members, check: bool = True) -> list[dict]:
    """Records from member runs: ``members`` an iterable of (point dict, run directory).
    Each member's intruder velocity comes from evmd.analysis.intruder.IntruderAnalysis
    (stationarity check if ``check``), its other keys from its summary."""
    from evmd.analysis.intruder import IntruderAnalysis
    from evmd.analysis.summary import summarize
    from evmd.io.runfile import RunData

    by_point = defaultdict(list)
    index = defaultdict(list)
    keys = {}
    for point, run_dir in members:
        k = tuple(sorted(point.items()))
        keys[k] = dict(point)
        rd = RunData(run_dir)
        summ = summarize(rd)
        ia = IntruderAnalysis(check=check).compute(rd).results
        summ[VELOCITY] = ia.velocity.mean
        summ["mobility"] = ia.mobility.mean
        summ["stationary"] = float(ia.stationarity.stationary)
        summ["t_start"] = ia.t_start
        mj = Path(run_dir) / "member.json"  # a campaign member knows its index
        index[k].append(int(json.loads(mj.read_text())["member"]) if mj.exists()
                        else len(index[k]))
        by_point[k].append(summ)
    out = []
    for k, summs in by_point.items():
        rec = dict(keys[k])
        rec["members"] = len(summs)
        rec["member_velocities"] = [(m, float(s[VELOCITY])) for m, s in
                                    sorted(zip(index[k], summs), key=lambda ms: ms[0])]
        names = {n for s in summs for n, v in s.items() if isinstance(v, (int, float))
                 and not isinstance(v, bool)}
        for n in sorted(names):
            est = ensemble_mean([s.get(n) if s.get(n) is not None else np.nan for s in summs])
            rec[f"{n}_mean"], rec[f"{n}_sem"] = est.mean, est.sem
        rec["stationary_fraction"] = rec.pop("stationary_mean")
        rec.pop("stationary_sem", None)
        out.append(rec)
    return out
