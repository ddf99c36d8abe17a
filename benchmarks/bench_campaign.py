"""Cost of running ensembles as a campaign (evmd.campaign on Dask) instead of a serial loop.

    python benchmarks/bench_campaign.py                 # both parts, a few minutes
    python benchmarks/bench_campaign.py --tiny 40 --members 4 --duration 60

1. Overhead per member: ``--tiny`` members of a tiny system (N = 60, 0.5 time units, each a
   few ms of simulation) run (a) by a serial loop of evmd.run + evmd.summarize in this
   process, (b) as a campaign on an embedded cluster of 1 worker and (c) of 2 workers. The
   campaign's start-up (cluster, worker imports, numba cache load) is timed separately
   (a campaign with one member); overhead per member = (campaign - start-up - serial) / M.
2. Efficiency from 1 to 2 workers on a realistic member (``--n``, ``--eta``, ``--duration``):
   ``--members`` members on 1 worker, then on 2; efficiency = T1 / (2 T2), with and without
   the start-up of part 1. On a host with other load, 2 workers get less than 2 cores.

Prints a table with the CPU model and the load average before and after (the host may be
shared: compare with `uptime`). Wall times [s] from time.perf_counter.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from _host import cpu_model

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def campaign(tmp, name, cfg, members, workers):
    from evmd.campaign import Campaign

    c = Campaign(Path(tmp) / name, cfg, members=members, root_seed=1)
    dt, report = timed(lambda: c.run(workers=workers, progress=False))
    assert report.ok, report
    return dt


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", type=int, default=60, help="tiny members for the overhead")
    ap.add_argument("--members", type=int, default=4, help="realistic members")
    ap.add_argument("--n", type=int, default=2000, help="disks of a realistic member")
    ap.add_argument("--eta", type=float, default=0.7, help="its packing fraction")
    ap.add_argument("--duration", type=float, default=40.0, help="its duration [time]")
    args = ap.parse_args()

    import evmd
    from evmd.campaign.core import member_seed
    from evmd.campaign.engine import default_workers

    print(f"# bench_campaign: CPU {cpu_model()}, {os.cpu_count()} logical CPUs, "
          f"{default_workers()} usable; load average {load()} (1, 5, 15 min)")
    tiny = {"system": {"n": 60, "packing_fraction": 0.3},
            "run": {"duration": 0.5, "sample_interval": 0.1}}
    real = {"system": {"n": args.n, "packing_fraction": args.eta},
            "dynamics": {"restitution": 0.9},
            "run": {"duration": args.duration, "sample_interval": 0.5}}
    with tempfile.TemporaryDirectory(prefix="bench-campaign-") as tmp:
        evmd.run(tiny, Path(tmp) / "warm")  # this process's numba cache, as the workers'
        shutil.rmtree(Path(tmp) / "warm")

        def serial_loop():
            for k in range(args.tiny):
                d = Path(tmp) / "serial" / str(k)
                evmd.run(tiny, d, seed=member_seed(1, k))
                evmd.summarize(evmd.RunData(d))
        t_serial, _ = timed(serial_loop)
        t_start1 = campaign(tmp, "start1", tiny, 1, 1)
        t_c1 = campaign(tmp, "c1", tiny, args.tiny, 1)
        t_start2 = campaign(tmp, "start2", tiny, 1, 2)
        t_c2 = campaign(tmp, "c2", tiny, args.tiny, 2)
        m = args.tiny
        rows = [("serial loop (evmd.run + summarize)", t_serial, t_serial / m, ""),
                ("campaign start-up, 1 worker (1 member)", t_start1, "", ""),
                ("campaign, 1 worker", t_c1, t_c1 / m,
                 f"{1e3 * (t_c1 - t_start1 - t_serial) / m:.1f} ms"),
                ("campaign start-up, 2 workers (1 member)", t_start2, "", ""),
                ("campaign, 2 workers", t_c2, t_c2 / m,
                 f"{1e3 * (2 * (t_c2 - t_start2) - t_serial) / m:.1f} ms (worker time)")]
        print(f"\n## Overhead per member: {m} tiny members (N = 60, 0.5 time units)\n")
        print("| what | wall [s] | per member [s] | overhead per member |")
        print("|---|---|---|---|")
        for what, t, per, over in rows:
            per = f"{per:.4f}" if per != "" else ""
            print(f"| {what} | {t:.2f} | {per} | {over} |")

        t1 = campaign(tmp, "r1", real, args.members, 1)
        t2 = campaign(tmp, "r2", real, args.members, 2)
        m1, m2 = t1 - t_start1, t2 - t_start2  # the start-ups measured above subtracted
        print(f"\n## 1 -> 2 workers: {args.members} members of N = {args.n}, eta = {args.eta}, "
              f"{args.duration:g} time units\n")
        print("| workers | wall [s] | members/hour | efficiency T1/(k Tk) | wall - start-up [s] "
              "| efficiency without start-up |")
        print("|---|---|---|---|---|---|")
        print(f"| 1 | {t1:.1f} | {3600 * args.members / t1:.0f} | 1 | {m1:.1f} | 1 |")
        print(f"| 2 | {t2:.1f} | {3600 * args.members / t2:.0f} | {t1 / (2 * t2):.2f} | "
              f"{m2:.1f} | {m1 / (2 * m2):.2f} |")
    print(f"\n# load average after: {load()}")


if __name__ == "__main__":
    main()
