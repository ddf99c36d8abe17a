"""Do the paper's observables converge as the collapse guard's t_c -> 0? (issue 17, item 5)

    python docs/scripts/guard_convergence.py --out guard-study --workers 2
    python docs/scripts/guard_convergence.py --out /tmp/g --scale quick --members 2  # a test

The collapse guard is the TC model (dynamics.collapse_guard = "tc"): a collision is elastic
when either disk collided less than dynamics.tc_time = t_c ago (evmd/kernels/interactions.py).
At the paper's t_c = 1e-5 it makes about a quarter of the collisions of the momentum front
elastic. Two studies, each a resumable campaign (evmd.campaign.Campaign) over t_c, so running
the same command again reads the finished members and runs or resumes the others:

* front (Sec. 4.1): the fig2 experiment at F = 500 (evmd.paper.experiment("fig2", scale)),
  t_c in FRONT_TC, ``--members`` K (default 4) per t_c, run.watchdog_factor = 1e4 (at
  t_c <= 1e-6 the default 1000 stops runs after the front's reflection at the far wall).
  Each t_c's members are analysed by evmd.paper.figures.fig2 itself (FrontAnalysis per run,
  ensemble_speeds, compaction behind the front and after the reflection; its figure and
  CSVs go to OUT/front/tc=.../): V_cm, V_br and V_br/V_cm under ``moments>0.1`` and
  ``edge>0.5`` and the compaction after the reflection, mean +- sem over the members;
* mobility (Sec. 4.2): the fig5 experiment at eta = 0.8, F = 100, t_c in MOBILITY_TC,
  ``--members`` K (default 8); the intruder velocity of each member from
  evmd.analysis.intruder.IntruderAnalysis, as evmd.paper.records.from_members takes it.

Both report the guarded fraction (evmd.analysis.summary: guarded / all pair collisions of
the run) and, for every observable, the shift between successive t_c in units of the
combined sem, sqrt(sem_a^2 + sem_b^2). A member stopped by the watchdog is counted per t_c
and left out of the means (its data end at its last checkpoint); any other failure stops
the study with the campaign's message. Members k of different t_c share their seed (the
campaign's seeds depend on the member index only) and so their start placement, and part of
the spread between members goes with it (the front's V_cm: member 2 is the slowest at every
t_c). The combined sem counts that part twice, so the shifts are also given paired by
member: mean/sem of the differences b_k - a_k. The numbers go to OUT/guard_convergence.json;
docs/robustness.md ("Convergence as t_c -> 0") has the full-size result: at the default 4
front members the sems are too unreliable for a 3-sem test (a 5.9 sem shift that 16 members
do not confirm), so tests/test_guard_convergence.py grows both campaigns to 16 members
(``--members 16`` here).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from evmd.analysis.statistics import ensemble_mean
from evmd.analysis.summary import summarize
from evmd.campaign import Campaign
from evmd.campaign.core import ERROR_FILE, member_dir, member_status, read_json
from evmd.io.runfile import RunData
from evmd.paper import experiment
from evmd.paper import figures as FIG
from evmd.paper import records as REC
from evmd.paper.pipeline import PaperRunError, _cpu_seconds, _jsonable

FRONT_TC = (1e-4, 3e-5, 1e-5, 1e-6)
MOBILITY_TC = (1e-4, 1e-5, 1e-6)
FRONT_FORCE = 500.0
FRONT_DEFINITIONS = ("moments>0.1", "edge>0.5")
MOBILITY_POINT = {"system.packing_fraction": 0.8, "intruder.force": 100.0}
WATCHDOG_FACTOR = 1e4
TC_KEY = "dynamics.tc_time"


def front_config(scale: str = "medium") -> dict:
    """The base config of the front study: fig2 at F = 500, watchdog factor 1e4."""
    cfg = experiment("fig2", scale).config({"intruder.force": FRONT_FORCE})
    cfg["run"]["watchdog_factor"] = WATCHDOG_FACTOR
    return cfg


def mobility_config(scale: str = "medium") -> dict:
    """The base config of the mobility study: fig5 at eta = 0.8, F = 100."""
    return experiment("fig5", scale).config(dict(MOBILITY_POINT))


def _is_watchdog(d: Path) -> str:
    """The watchdog's message when member directory ``d`` stopped at the watchdog, else ""."""
    try:
        msg = read_json(d / ERROR_FILE).get("message", "")
    except (OSError, ValueError):
        return ""
    return msg if msg.startswith("watchdog") else ""


def run_members(directory, config: dict, tcs, members: int, workers: int | None = None,
                progress: bool = True) -> dict:
    """Run (or read, or resume) the campaign in ``directory`` over t_c = ``tcs`` with
    ``members`` members each. Returns {t_c: {"done": [dirs], "index": [their member
    indices], "watchdog": [(dir, message)]}}.
    Members that stopped at the watchdog are not run again when nothing else is left (their
    resume would stop at the same event: it is bitwise the first run); any other failure or
    a member still pending raises PaperRunError."""
    camp = Campaign(directory, config, grid={TC_KEY: list(tcs)}, members=members,
                    root_seed=0)
    camp.create()
    left = [m for m in camp.members
            if member_status(member_dir(camp.dir, m.id)) != "done"
            and not _is_watchdog(member_dir(camp.dir, m.id))]
    if left:
        camp.run(workers=workers, progress=progress)
    out = {float(tc): {"done": [], "index": [], "watchdog": []} for tc in tcs}
    bad = []
    for m in camp.members:
        d = member_dir(camp.dir, m.id)
        tc = float(m.point[TC_KEY])
        if member_status(d) == "done":
            out[tc]["done"].append(d)
            out[tc]["index"].append(m.member)
        elif _is_watchdog(d):
            out[tc]["watchdog"].append((d, _is_watchdog(d)))
        else:
            bad.append((m, member_status(d)))
    if bad:
        m, st = bad[0]
        err = ""
        if st == "failed":
            err = read_json(member_dir(camp.dir, m.id) / ERROR_FILE).get("message", "?")
        raise PaperRunError(f"{len(bad)} member(s) of {directory} neither done nor stopped at "
                            f"the watchdog (first: {m.point} member {m.member}: {st} {err}); "
                            f"fix the cause and run the same command again")
    return out


def _cpu_of(runs) -> float:
    """CPU seconds inside the event loop of every member, the watchdog stops included."""
    return _cpu_seconds([(None, d) for r in runs.values()
                         for d in r["done"] + [d for d, _ in r["watchdog"]]])


def _est(e) -> dict:
    """{"mean", "sem"} of an Estimate or of a bare number (one member: no sem)."""
    if hasattr(e, "mean"):
        return {"mean": float(e.mean), "sem": float(e.sem)}
    return {"mean": float(e), "sem": math.nan}


def _study(name: str, out, config: dict, tcs, members, workers, progress, analyse,
           names) -> dict:
    """Run the campaign OUT/name/campaign over ``tcs`` and make one row per t_c: the members
    done and stopped at the watchdog, the guarded fraction, and what ``analyse(tc, dirs)``
    returns for the members done: ({name: {"mean", "sem"}}, {name: [value per member]})."""
    runs = run_members(Path(out) / name / "campaign", config, tcs, members, workers,
                       progress)
    rows = []
    for tc, r in runs.items():
        row = {"tc_time": tc, "members": len(r["done"]), "watchdog": len(r["watchdog"]),
               "watchdog_messages": [m for _, m in r["watchdog"]]}
        if r["done"]:
            ens, per = analyse(tc, r["done"])
            per["guarded fraction"] = [summarize(RunData(d))["guarded_fraction"]
                                       for d in r["done"]]
            est = ensemble_mean(per["guarded fraction"])
            ens["guarded fraction"] = {"mean": est.mean, "sem": est.sem}
            row.update(ens)
            row["per_member"] = {n: dict(zip(r["index"], v)) for n, v in per.items()}
        rows.append(row)
    names = list(names) + ["guarded fraction"]
    return {"study": name, "config": config, "rows": rows, "cpu_seconds": _cpu_of(runs),
            "observables": names, "shifts": shifts(rows, names)}


def front_study(out, members: int = 4, workers: int | None = None, scale: str = "medium",
                tcs=FRONT_TC, progress: bool = True) -> dict:
    """The front study in ``out``/front (module doc). Returns {"rows": [one dict per t_c],
    "observables": [names], "shifts": {...}, ...}; every value {"mean", "sem"}."""
    bins = experiment("fig2", scale).extra.get("bins", 50)

    def analyse(tc, dirs):
        sp = FIG.fig2(dirs, Path(out) / "front" / f"tc={tc:g}", bins=bins).data["speeds"]
        sp = sp[FRONT_FORCE]
        row, per = {}, {}
        runs = [FIG.front_of_run(d, bins)[1:3] for d in dirs]  # (FrontResults, compaction)
        for name in FRONT_DEFINITIONS:
            d = sp["speeds"][name]
            for q, key in (("V_cm", "V_cm"), ("V_br", "V_br"), ("V_br/V_cm", "ratio")):
                row[f"{q} {name}"] = _est(d[key])
                per[f"{q} {name}"] = [float(getattr(fa.speeds[name][key], "mean",
                                                    fa.speeds[name][key])) for fa, _ in runs]
        row["compaction after"] = _est(sp["compaction_after"])
        per["compaction after"] = [c.after_mean.mean for _, c in runs]
        return row, per

    names = ([f"{q} {n}" for n in FRONT_DEFINITIONS for q in ("V_cm", "V_br", "V_br/V_cm")]
             + ["compaction after"])
    return _study("front", out, front_config(scale), tcs, members, workers, progress,
                  analyse, names)


def mobility_study(out, members: int = 8, workers: int | None = None, scale: str = "medium",
                   tcs=MOBILITY_TC, progress: bool = True) -> dict:
    """The mobility study in ``out``/mobility (module doc); the layout of front_study."""

    def analyse(tc, dirs):
        rec, = REC.from_members([({TC_KEY: tc}, d) for d in dirs])
        v, s = REC.value(rec, REC.VELOCITY)
        return ({"intruder velocity": {"mean": v, "sem": s},
                 "stationary fraction": rec["stationary_fraction"]},
                {"intruder velocity": [v for _, v in rec["member_velocities"]]})

    return _study("mobility", out, mobility_config(scale), tcs, members, workers, progress,
                  analyse, ["intruder velocity"])


def shifts(rows, names) -> dict:
    """{name: {"pairs": [(t_c a, t_c b, (b - a)/sqrt(sem_a^2 + sem_b^2))], "max": the
    largest |shift| (nan: none finite), "paired": [(t_c a, t_c b, mean(d)/sem(d))],
    "paired_max"}} between successive rows, d = b_k - a_k the differences of the members k
    run at both t_c (same seed and start: they share the start-state part of the spread,
    which the combined sem counts twice)."""
    res = {}
    for n in names:
        pairs, paired = [], []
        for a, b in zip(rows, rows[1:]):
            if n not in a or n not in b:
                continue
            ea, eb = a[n], b[n]
            s = math.hypot(ea["sem"], eb["sem"])
            pairs.append((a["tc_time"], b["tc_time"],
                          (eb["mean"] - ea["mean"]) / s if s > 0 else math.nan))
            va, vb = a["per_member"][n], b["per_member"][n]
            d = ensemble_mean([vb[k] - va[k] for k in va if k in vb])
            paired.append((a["tc_time"], b["tc_time"],
                           d.mean / d.sem if d.sem > 0 else math.nan))
        res[n] = {"pairs": pairs, "max": _max_abs(pairs), "paired": paired,
                  "paired_max": _max_abs(paired)}
    return res


def _max_abs(pairs) -> float:
    fin = [abs(p[2]) for p in pairs if math.isfinite(p[2])]
    return max(fin) if fin else math.nan


def _cell(e, digits: int = 4) -> str:
    if not math.isfinite(e["mean"]):
        return "-"
    if not math.isfinite(e["sem"]):
        return f"{e['mean']:.{digits}g}"
    return f"{e['mean']:.{digits}g} +- {e['sem']:.2g}"


def table(result: dict) -> str:
    """The study as a markdown table (one row per t_c), then the largest shifts."""
    names = result["observables"]
    lines = ["| t_c | members | watchdog stops | " + " | ".join(names) + " |",
             "|---:|---:|---:|" + "---:|" * len(names)]
    for r in result["rows"]:
        cells = [_cell(r[n], 3 if "fraction" in n else 4) if n in r else "-" for n in names]
        lines.append(f"| {r['tc_time']:g} | {r['members']} | {r['watchdog']} | "
                     + " | ".join(cells) + " |")
    for key, what in (("pairs", "Largest shift between successive t_c, in combined sem (each "
                                "pair: t_c a -> t_c b: (b - a)/sqrt(sem_a^2 + sem_b^2))"),
                      ("paired", "The same, paired by member (mean/sem of the members' "
                                 "differences b_k - a_k; member k runs from the same seed at "
                                 "every t_c)")):
        lines += ["", what + ":", ""]
        for n in names:
            sh = result["shifts"][n]
            pairs = ", ".join(f"{a:g}->{b:g}: {s:+.2f}" for a, b, s in sh[key])
            lines.append(f"- {n}: max |{'paired ' if key == 'paired' else ''}shift| = "
                         f"{_max_abs(sh[key]):.2f} ({pairs})")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="guard-study", help="directory of both campaigns")
    ap.add_argument("--members", type=int, default=None,
                    help="members per t_c (default: 4 front, 8 mobility)")
    ap.add_argument("--workers", type=int, default=None,
                    help="worker processes (default: one per core)")
    ap.add_argument("--scale", default="medium", choices=("quick", "medium"),
                    help="experiment scale (quick: a test of the script, not of the physics)")
    ap.add_argument("--study", default="both", choices=("both", "front", "mobility"))
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    t0 = time.monotonic()
    results = {}
    kw = {"workers": a.workers, "scale": a.scale, "progress": not a.no_progress}
    if a.study in ("both", "front"):
        results["front"] = front_study(a.out, a.members or 4, **kw)
    if a.study in ("both", "mobility"):
        results["mobility"] = mobility_study(a.out, a.members or 8, **kw)
    wall = time.monotonic() - t0
    for name, res in results.items():
        print(f"\n## {name}\n")
        print(table(res))
    for name, res in results.items():
        print(f"{name}: {res['cpu_seconds']:.0f} CPU-s in the members' event loops")
    print(f"wall time of this command: {wall:.0f} s")
    path = Path(a.out) / "guard_convergence.json"
    path.write_text(json.dumps(_jsonable({**results, "wall_seconds": wall}), indent=1,
                               allow_nan=False))
    print(f"written: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
