"""Results of a campaign: per grid point, the ensemble mean and standard error over its
finished members of every summary key (evmd.analysis.summary), as JSON and CSV, and a plot of
one observable against one grid axis.

A record: the grid keys as given ({"dynamics.restitution": 0.8}), ``members`` (members done
at this point) and, for every numeric summary key K, ``K_mean`` (mean over the members) and
``K_sem`` (its standard error, std(ddof=1)/sqrt(n); None with fewer than two values). A key
no member has a number for (None: not applicable) gives None.

members.csv beside them has one row per finished member (the grid keys, ``member`` (its
index: the same index is the same start state and seed at every grid point), ``id``, and
every numeric summary key), for analyses across grid points member by member (paired
differences, fits with the members' own scatter).
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from evmd.analysis.statistics import ensemble_mean
from evmd.analysis.summary import KEYS
from evmd.campaign import core
from evmd.campaign.core import CampaignError
from evmd.io.checkpoint import write_bytes_atomically

RESULTS_JSON = "results.json"
RESULTS_CSV = "results.csv"
MEMBERS_CSV = "members.csv"


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def summary_keys(summaries) -> list[str]:
    """The numeric keys of the member summaries: KEYS order first, the *_sem keys after the
    key they belong to, then any other in order of appearance."""
    seen = []
    for s in summaries:
        for k, v in s.items():
            if k not in seen and (_number(v) or v is None):
                seen.append(k)
    order = {k: i for i, k in enumerate(KEYS)}
    from evmd.analysis.summary import sem_key
    sem_of = {sem_key(k): k for k in KEYS}

    def rank(k):
        if k in order:
            return (order[k], 0)
        if k in sem_of:
            return (order[sem_of[k]], 1)
        return (len(order) + seen.index(k), 0)
    return sorted(seen, key=rank)


def member_summaries(campaign) -> list[tuple[core.Member, dict]]:
    """(member, summary) of every finished member (summary.json, made from run.h5 if
    missing)."""
    out = []
    for m in campaign.members:
        d = core.member_dir(campaign.dir, m.id)
        if core.member_status(d) == "done":
            out.append((m, core._summary_of(d)))
    return out


def table(campaign, summaries=None) -> list[dict]:
    summaries = member_summaries(campaign) if summaries is None else summaries
    keys = summary_keys([s for _, s in summaries])
    by_point = {}
    for m, s in summaries:
        by_point.setdefault(m.point_index, []).append(s)
    rows = []
    for i, point in enumerate(campaign.spec.points()):
        ss = by_point.get(i, [])
        row = dict(point)
        row["members"] = len(ss)
        for k in keys:
            e = ensemble_mean([s[k] if _number(s.get(k)) else math.nan for s in ss])
            row[f"{k}_mean"] = e.mean if math.isfinite(e.mean) else None
            row[f"{k}_sem"] = e.sem if math.isfinite(e.sem) else None
        rows.append(row)
    return rows


def member_rows(campaign, summaries=None) -> list[dict]:
    """One record per finished member: its grid point's keys, ``member``, ``id`` and every
    numeric summary key (None where it does not apply), in grid order, member index fastest."""
    summaries = member_summaries(campaign) if summaries is None else summaries
    keys = summary_keys([s for _, s in summaries])
    rows = []
    for m, s in summaries:
        row = dict(m.point)
        row["member"] = m.member
        row["id"] = m.id
        for k in keys:
            row[k] = s[k] if _number(s.get(k)) else None
        rows.append(row)
    return rows


def _csv_text(rows) -> str:
    cols = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(cols)
    for r in rows:
        w.writerow(["" if r.get(k) is None else (repr(r[k]) if isinstance(r[k], float) else
                                                 r[k]) for k in cols])
    return buf.getvalue()


def collect(campaign, out=None, write: bool = True) -> list[dict]:
    """The records of ``campaign`` (a Campaign); with ``write``, also results.json,
    results.csv and members.csv (module doc) in ``out`` (default: the campaign directory),
    each written atomically."""
    summaries = member_summaries(campaign)
    rows = table(campaign, summaries)
    if write:
        d = Path(out) if out is not None else campaign.dir
        d.mkdir(parents=True, exist_ok=True)
        core.write_json_atomic(d / RESULTS_JSON, rows)
        write_bytes_atomically(d / RESULTS_CSV, _csv_text(rows).encode())
        write_bytes_atomically(d / MEMBERS_CSV,
                               _csv_text(member_rows(campaign, summaries)).encode())
        campaign.write_index()
    return rows


def plot(campaign, rows, observable: str, x: str, curves: str | None = None,
         where: dict | None = None, logx: bool = False, logy: bool = False, out=None) -> Path:
    """PNG of ``observable`` (a summary key: its K_mean with K_sem error bars) against grid
    axis ``x``, one curve per value of grid axis ``curves``; every other axis with more than
    one value must be fixed in ``where`` {"key": value}. Returns the path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = campaign.spec.grid
    axes = list(grid)
    where = dict(where or {})
    for name, key in (("--x", x), ("--curves", curves)):
        if key is not None and key not in grid:
            raise CampaignError(f"{name} = {key!r} is not a grid axis; allowed: "
                                f"{', '.join(axes) or '(the grid is empty)'}")
    for k, v in where.items():
        if k not in grid:
            raise CampaignError(f"--where {k} is not a grid axis; allowed: {', '.join(axes)}")
        if not any(core._same(v, g) for g in grid[k]):
            raise CampaignError(f"--where {k} = {v!r} is not a grid value; allowed: {grid[k]}")
    for k in axes:
        if k not in (x, curves) and k not in where and len(grid[k]) > 1:
            raise CampaignError(f"grid axis {k} has {len(grid[k])} values; allowed: choose it "
                                f"as --curves or fix it with --where {k}=VALUE")
    col, sem = f"{observable}_mean", f"{observable}_sem"
    if rows and col not in rows[0]:
        known = sorted({k[:-5] for k in rows[0] if k.endswith("_mean")})
        raise CampaignError(f"--observable = {observable!r} is not a summary key of this "
                            f"campaign; allowed: {', '.join(known)}")
    sel = [r for r in rows if all(core._same(r[k], v) for k, v in where.items())]
    fig, ax = plt.subplots(figsize=(6, 4.2))
    groups = grid[curves] if curves else [None]
    for g in groups:
        pts = [r for r in sel if curves is None or core._same(r[curves], g)]
        pts = [r for r in pts if r.get(col) is not None]
        if not pts:
            continue
        xs = [r[x] for r in pts]
        ys = [r[col] for r in pts]
        es = [r[sem] if r.get(sem) is not None else 0.0 for r in pts]
        ax.errorbar(xs, ys, yerr=es, marker="o", capsize=3,
                    label=f"{curves} = {g}" if curves else None)
    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(x)
    unit = KEYS.get(observable, ("", ""))[0]
    ax.set_ylabel(f"{observable} [{unit}]" if unit else observable)
    if where:
        ax.set_title(", ".join(f"{k} = {v}" for k, v in where.items()), fontsize=9)
    if curves:
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(out) if out is not None else campaign.dir / f"{observable}_vs_{x}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
