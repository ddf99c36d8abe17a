"""The medium drag sweep of Fig. 3 under the exact constant force, against the paper's kicks.

Runs the fig3 medium experiment (N = 2000, eps 0.7, T = 1, gamma 1, 8 members, eta 0.3-0.8,
F = 1-1e3) with intruder.force_model = "exact" (pressed contacts as given by --pressed) as a
resumable campaign in OUT/campaign, and prints per state point the members that stopped,
the pressed contacts, and the intruder velocity against the kicks campaign's fig3_members.csv
(`evmd paper fig3 --scale medium`): the same members (seeds and force-off starts), so the
difference is also given member by member (mean and standard error of the paired
differences). Writes OUT/exact_vs_kicks.csv.

    python docs/scripts/exact_drag.py --out exact-drag --kicks evmd-paper/medium/fig3
        [--pressed impulses|bounce] [--workers 1] [--etas ...] [--forces ...]

docs/driving.md ("Pressed contacts") has the result.
"""

import argparse
import csv
import math
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from evmd.analysis.intruder import IntruderAnalysis
from evmd.campaign import Campaign
from evmd.campaign.core import member_dir
from evmd.io.runfile import RunData
from evmd.paper import experiment


def kicks_members(path: Path) -> dict:
    """{(eta, F, member): velocity} of a fig3 kicks run (its fig3_members.csv)."""
    out = {}
    with open(path / "fig3_members.csv") as fh:
        for row in csv.DictReader(fh):
            out[(float(row["packing_fraction"]), float(row["force"]), int(row["member"]))] = \
                float(row["velocity"])
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--kicks", type=Path, required=True, help="the kicks fig3 directory")
    ap.add_argument("--pressed", choices=("impulses", "bounce"), default="impulses")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--etas", type=float, nargs="+", default=None)
    ap.add_argument("--forces", type=float, nargs="+", default=None)
    a = ap.parse_args()
    exp = experiment("fig3", "medium")
    base = exp.config()
    base["intruder"].update(force_model="exact", pressed_contacts=a.pressed)
    grid = dict(exp.grid)
    if a.etas:
        grid["system.packing_fraction"] = a.etas
    if a.forces:
        grid["intruder.force"] = a.forces
    t0 = time.monotonic()
    camp = Campaign(a.out / "campaign", base, grid=grid, members=exp.members, root_seed=0)
    report = camp.run(workers=a.workers)
    wall = time.monotonic() - t0
    failed = defaultdict(list)
    for f in report.failures:
        p = f["point"]
        failed[(p["system.packing_fraction"], p["intruder.force"])].append(
            (f["member"], f["error"][:120]))
    kicks = kicks_members(a.kicks)
    rows, cpu = [], 0.0
    by_point = defaultdict(list)
    for m in camp.members:
        d = member_dir(camp.dir, m.id)
        if (d / "summary.json").exists():
            by_point[(m.point["system.packing_fraction"], m.point["intruder.force"])].append(
                (m.member, d))
    print(f"{'eta':>5} {'F':>9} {'stopped':>7} {'pressed':>8} {'v exact':>16} {'v kicks':>16} "
          f"{'paired diff':>16}")
    for (eta, force), mem in sorted(by_point.items()):
        ve, vk, dv, pressed = [], [], [], 0
        for index, d in mem:
            run = RunData(d)
            cpu += run.wall_seconds
            pressed += int(run.counters.get("pressed_contacts", 0))
            v = IntruderAnalysis().compute(run).results.velocity.mean  # as the figures do
            ve.append(v)
            key = (eta, force, index)
            if key in kicks:
                vk.append(kicks[key])
                dv.append(v - kicks[key])

        def ms(x):
            x = np.asarray(x)
            return (x.mean(), x.std(ddof=1) / math.sqrt(len(x))) if len(x) > 1 else (math.nan,) * 2
        (me, se), (mk, sk), (md, sd) = ms(ve), ms(vk), ms(dv)
        nstop = len(failed.get((eta, force), []))
        print(f"{eta:5.3g} {force:9.4g} {nstop:7d} {pressed:8d} {me:9.4g} +- {se:5.2g} "
              f"{mk:9.4g} +- {sk:5.2g} {md:+9.3g} +- {sd:5.2g}")
        rows.append(dict(packing_fraction=eta, force=force, members=len(ve), stopped=nstop,
                         pressed_contacts=pressed, v_exact=me, v_exact_sem=se, v_kicks=mk,
                         v_kicks_sem=sk, paired_diff=md, paired_diff_sem=sd))
    for key, fl in sorted(failed.items()):
        for member, err in fl:
            print(f"stopped: eta {key[0]} F {key[1]} member {member}: {err}")
    a.out.mkdir(parents=True, exist_ok=True)
    with open(a.out / "exact_vs_kicks.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"{sum(len(v) for v in by_point.values())} members finished, "
          f"{sum(len(v) for v in failed.values())} stopped; {cpu:.0f} CPU-s in the event loop, "
          f"{wall:.0f} s wall; {a.out / 'exact_vs_kicks.csv'}")


if __name__ == "__main__":
    main()
