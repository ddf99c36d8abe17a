"""The momentum front (Fig. 2, Sec. 4.1) under the exact constant force, against the kicks.

Runs the fig2 experiment at --scale (gamma = 0, eps 0.9, T = 0.1, eta 0.8, walls 5:1, the
intruder one diameter from the left wall, F = 250-1000) with intruder.force_model = "exact"
(pressed contacts as given by --pressed) as a resumable campaign in OUT/campaign, draws Fig. 2
from it into OUT (evmd.paper.figures.fig2) and prints V_cm, V_br and their ratio per force
beside those of the kicks run's result.json (`evmd paper fig2 --scale SCALE`).

    python docs/scripts/exact_front.py --out exact-front --kicks evmd-paper/medium/fig2
        [--scale medium] [--pressed impulses|bounce] [--workers 1]

docs/paper.md ("The front under the exact force") has the result.
"""

import argparse
import json
import time
from pathlib import Path

from evmd.campaign import Campaign
from evmd.campaign.core import member_dir
from evmd.io.runfile import RunData
from evmd.paper import experiment
from evmd.paper import figures as FIG

ESTIMATE = "moments>0.1"  # the estimator docs/paper.md quotes


def speeds(data: dict) -> dict:
    """{force: {name: (mean, sem)}} of a fig2 result's data (V_cm, V_br, ratio)."""
    out = {}
    for f, d in data["speeds"].items():
        est = d["speeds"][ESTIMATE]
        out[float(f)] = {k: ((est[k]["mean"], est[k]["sem"]) if isinstance(est[k], dict)
                             else (est[k].mean, est[k].sem)) for k in ("V_cm", "V_br", "ratio")}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--kicks", type=Path, required=True, help="the kicks fig2 directory")
    ap.add_argument("--scale", default="medium")
    ap.add_argument("--pressed", choices=("impulses", "bounce"), default="impulses")
    ap.add_argument("--workers", type=int, default=1)
    a = ap.parse_args()
    exp = experiment("fig2", a.scale)
    base = exp.config()
    base["intruder"].update(force_model="exact", pressed_contacts=a.pressed)
    t0 = time.monotonic()
    camp = Campaign(a.out / "campaign", base, grid=exp.grid, members=exp.members, root_seed=0)
    report = camp.run(workers=a.workers)
    for f in report.failures:
        print(f"failed: {f['point']} member {f['member']}: {f['error'][:160]}")
    dirs = [member_dir(camp.dir, m.id) for m in camp.members
            if (member_dir(camp.dir, m.id) / "summary.json").exists()]
    cpu = sum(RunData(d).wall_seconds for d in dirs)
    pressed = sum(int(RunData(d).counters.get("pressed_contacts", 0)) for d in dirs)
    fo = FIG.fig2(dirs, a.out, bins=exp.extra.get("bins", 50))
    exact = speeds(fo.data)
    kicks = speeds(json.loads((a.kicks / "result.json").read_text())["data"])
    print(f"{'F':>7} {'model':>6} {'V_cm':>16} {'V_br':>16} {'ratio':>16}")
    for force in sorted(exact):
        for name, sp in (("exact", exact), ("kicks", kicks)):
            if force in sp:
                print(f"{force:7.4g} {name:>6} " + " ".join(
                    f"{sp[force][k][0]:8.4g} +- {sp[force][k][1]:5.2g}"
                    for k in ("V_cm", "V_br", "ratio")))
    print(f"{len(dirs)} runs finished, {len(report.failures)} failed, {pressed} pressed "
          f"contacts; {cpu:.0f} CPU-s in the event loop, {time.monotonic() - t0:.0f} s wall; "
          f"figure in {a.out}")


if __name__ == "__main__":
    main()
