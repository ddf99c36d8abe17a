"""`evmd paper FIGURE --scale S --out DIR`: a figure of the paper from its experiment
(evmd.paper.experiments), run as a campaign (evmd.campaign: resumable, on Dask), analysed
(evmd.paper.records, evmd.analysis) and drawn (evmd.paper.figures).

Layout of DIR, one folder per scale and figure (the scales of one DIR do not collide):

    DIR/S/figN/campaign/   the campaign of the figure at scale S (every member an `evmd run`
                           directory)
    DIR/S/figN/inset/      fig4 only: the campaign of the inset run (fig4's drag points are
                           the F <= 100 members of DIR/S/fig3 and DIR/S/fig5, run if missing)
    DIR/S/figN/figN.png    the figure, figN*.csv the numbers plotted
    DIR/S/figN/result.json the figure's numbers (fits, speeds, ...), the experiment, and the
                           cost: members, CPU seconds inside the event loop (the sum of the
                           members' wall_seconds; each member runs on one core) and the
                           wall time of this command

Running the same command again reads the finished members and resumes the others, so a
killed `evmd paper` loses at most the work since each member's last checkpoint.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, is_dataclass
from pathlib import Path

import numpy as np

from evmd.campaign import Campaign
from evmd.campaign.core import member_dir
from evmd.config import ConfigError
from evmd.io.runfile import RunData
from evmd.paper import figures as FIG
from evmd.paper import records as REC
from evmd.paper.experiments import FIGURES, experiment


class PaperRunError(RuntimeError):
    """Members of a figure's campaign failed; the others are kept."""


def _jsonable(obj):
    """The figure's data as JSON values (dataclasses, numpy numbers and arrays, nan as null)."""
    if is_dataclass(obj) and not isinstance(obj, type):
        return _jsonable(asdict(obj))
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, (np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    return obj


def figures_of(name: str) -> tuple:
    """("fig1", ...) for FIGURE = a figure name or "all"."""
    if name == "all":
        return FIGURES
    if name not in FIGURES:
        raise ConfigError(f"FIGURE = {name!r} unknown; allowed: {' | '.join(FIGURES)} | all")
    return (name,)


def _campaign(directory: Path, config: dict, grid: dict, members: int, run_kw: dict):
    camp = Campaign(directory, config, grid=grid, members=members, root_seed=0)
    report = camp.run(**run_kw)
    if report.failures:
        first = report.failures[0]
        raise PaperRunError(f"{len(report.failures)} member(s) of {directory} failed (first: "
                            f"{first['point']} member {first['member']}: {first['error']}); "
                            f"error.json in their directories; the finished ones are kept: "
                            f"fix the cause and run the same command again")
    if not report.ok:
        raise PaperRunError(f"{directory}: {report.counts} (members still pending or running "
                            f"elsewhere); run the same command again")
    return camp, [(m.point, member_dir(camp.dir, m.id)) for m in camp.members]


def _cpu_seconds(members) -> float:
    return float(sum(RunData(d).wall_seconds for _, d in members))


def _analyse(figure, exp, where, members, inset=None):
    """The figure (FigureOutput) from its finished members; ``inset``: fig4's inset
    observables."""
    dirs = [d for _, d in members]
    if figure == "fig1":
        return FIG.fig1(dirs[0], where, times=exp.extra["times"])
    if figure == "fig2":
        return FIG.fig2(dirs, where, bins=exp.extra.get("bins", 50))
    recs = REC.from_members(members)
    if figure == "fig4":
        return FIG.fig4(recs, where, inset=inset)
    return FIG.FIGURE_FUNCTIONS[figure](recs, where)


def make(figure: str, scale: str, out, force_model: str = "kicks", **run_kw) -> dict:
    """Run, analyse and draw one figure (fig1..fig6) at ``scale`` into ``out``/scale/figure
    (``out``/scale-exact/figure with ``force_model = "exact"``); ``run_kw`` go to
    Campaign.run (client, workers, scheduler, scheduler_file, cluster, progress, stream).
    Returns the result dict also written to result.json."""
    exp = experiment(figure, scale, force_model)
    exp.check()
    tree = Path(out) / (scale if force_model == "kicks" else f"{scale}-{force_model}")
    where = tree / figure
    t0 = time.monotonic()
    shared = {}
    if "sources" in exp.extra:  # fig4: the linear-regime members of fig3 and fig5
        members = []
        for eps, src in exp.extra["sources"].items():
            sx = experiment(src, scale, force_model)
            _, ms = _campaign(tree / src / "campaign", sx.base, sx.grid, sx.members, run_kw)
            used = [({**p, "dynamics.restitution": eps}, d) for p, d in ms
                    if p["intruder.force"] <= exp.extra["f_max"] * (1 + 1e-12)]
            shared[src] = len(used)
            members += used
    else:
        _, members = _campaign(where / "campaign", exp.base, exp.grid, exp.members, run_kw)
    cpu = _cpu_seconds(members)
    runs = len(members)
    inset = None
    if "inset" in exp.extra:  # fig4: one run from the force switch-on
        _, ins = _campaign(where / "inset", exp.extra["inset"], {}, 1, run_kw)
        inset = RunData(ins[0][1]).observables
        cpu += _cpu_seconds(ins)
        runs += 1
    try:
        fo = _analyse(figure, exp, where, members, inset)
    except ValueError as exc:  # the analysis cannot use these runs: say so, keep them
        raise PaperRunError(f"{figure} ({scale}): the analysis of the finished runs failed: "
                            f"{exc}; the runs are kept in {where}") from None
    result = {
        "figure": figure, "scale": scale, "force_model": force_model,
        "description": exp.description,
        "png": str(fo.png), "csv": [str(c) for c in fo.csv], "data": _jsonable(fo.data),
        "experiment": {"base": exp.base, "grid": exp.grid, "members": exp.members,
                       "analysis": exp.analysis, "assumptions": list(exp.assumptions)},
        "cost": {"runs": runs, "cpu_seconds": cpu, "cpu_hours": cpu / 3600.0,
                 "wall_seconds_this_command": time.monotonic() - t0,
                 "runs_shared_with": shared},  # counted in those figures' cost too
    }
    (where / "result.json").write_text(json.dumps(result, indent=1, allow_nan=False))
    return result
