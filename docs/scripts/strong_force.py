"""The strong-force regime of Fig. 5 in the paper's box, affordably: the fig5 paper-scale
experiment (N = 20000, eps 0.9, gamma 1, T 1, the paper's force kicks, every start
equilibrated 10/gamma with the force off) restricted to the forces F >= 1e3 and a few packing
fractions, with few members and a shorter measurement (run.equilibration 2, run.duration 10:
at these forces v_I is large and its relative error small). Runs as a resumable campaign in
OUT/campaign, then draws Fig. 5 from it (evmd.paper.figures.fig5: the scaled points and the
pooled power law, accepted or not) into OUT, and prints beta.

    python docs/scripts/strong_force.py --out strong [--members 3] [--etas 0.5 0.6 0.7 0.75 0.8]
        [--forces 1e3 3162.28 1e4 31622.8 1e5] [--workers 2] [--n 20000]

docs/paper.md ("beta at the paper's box") has the result and its cost.
"""

import argparse
import json
import time
from pathlib import Path

from evmd.campaign import Campaign
from evmd.campaign.core import member_dir
from evmd.paper import experiment
from evmd.paper import figures as FIG
from evmd.paper import records as REC
from evmd.paper.pipeline import _jsonable


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--members", type=int, default=3)
    ap.add_argument("--etas", type=float, nargs="+", default=[0.5, 0.6, 0.7, 0.75, 0.8])
    ap.add_argument("--forces", type=float, nargs="+",
                    default=[1e3, 3162.28, 1e4, 31622.8, 1e5])
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--equilibration", type=float, default=2.0)
    ap.add_argument("--analyse-only", action="store_true",
                    help="draw from the finished members, run nothing (failed ones stay)")
    a = ap.parse_args()
    exp = experiment("fig5", "paper")
    base = exp.config()
    base["system"]["n"] = a.n
    base["run"].update(duration=a.duration, equilibration=a.equilibration)
    grid = {"system.packing_fraction": a.etas, "intruder.force": a.forces}
    t0 = time.monotonic()
    camp = Campaign(a.out / "campaign", base, grid=grid, members=a.members, root_seed=0)
    if a.analyse_only:
        failed = camp.status()["failures"]
    else:
        failed = camp.run(workers=a.workers).failures
    failed = [{"point": f["point"], "member": f["member"], "error": f["error"]}
              for f in failed]
    for f in failed:  # e.g. the watchdog in a box the intruder heats up: reported, not hidden
        print(f"failed: {f['point']} member {f['member']}: {f['error'][:160]}")
    members = [(m.point, member_dir(camp.dir, m.id)) for m in camp.members
               if (member_dir(camp.dir, m.id) / "summary.json").exists()]
    fo = FIG.fig5(REC.from_members(members), a.out, stem="strong")
    from evmd.io.runfile import RunData

    cpu = sum(RunData(d).wall_seconds for _, d in members)
    fit = fo.data["fit"]
    out = {"data": _jsonable(fo.data), "grid": grid, "members": a.members, "base": base,
           "failed": failed,
           "cost": {"runs": len(members), "cpu_seconds": cpu,
                    "wall_seconds": time.monotonic() - t0}}
    (a.out / "strong_result.json").write_text(json.dumps(out, indent=1))
    if fit is None:
        print("no power law could be fitted")
    else:
        print(f"beta = {fit.beta.mean:.3f} +- {fit.beta.sem:.3f} over scaled forces "
              f"{fit.f_min:.3g}-{fit.f_max:.3g} ({fit.n} points), chi2/dof = {fit.chi2:.1f}/"
              f"{fit.dof}, p = {fit.p_value:.2g}, accepted: {fo.data['fit_accepted']}")
    print(f"{len(members)} runs, {cpu:.0f} CPU-s in the event loop, "
          f"{time.monotonic() - t0:.0f} s wall; {fo.png}")


if __name__ == "__main__":
    main()
