"""A/B speed test of this working tree against another git revision, interleaved.

    python benchmarks/ab.py --base HEAD~1
    python benchmarks/ab.py --base main --cases 2000:0.7 20000:0.7 200000:0.7 --rounds 3
    python benchmarks/ab.py --base main --compress --cases 20000:0.8 --rounds 3

On a shared host identical runs differ by 10-40% (docs/performance.md), so one run of each
side says little. This checks the base revision out into a temporary git worktree (its own
numba cache), then runs ``bench_engine.py --cases ... --repeat K`` alternately for the base
and for this tree, ``--rounds`` times, and prints per case the best and the median of each
side and the ratio of the medians (new / base) with its range over rounds. Only the
elastic ``--cases`` of bench_engine.py are measured (best of --repeat CPU-time runs each).
``--compress`` measures the Lubachevsky-Stillinger compression instead (the growth dynamics on
the same event loop): events per CPU-second of ``evmd.init.packing.compress`` to each case's
packing fraction (seed 1, kernels warmed up on a small system first).
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from _host import cpu_model

ROOT = Path(__file__).resolve().parent.parent
LINE = re.compile(r"elastic N = (\d+) eta = ([\d.]+): ([\d.e+]+) collisions/s")
COMPRESS_LINE = re.compile(r"compress N = (\d+) eta = ([\d.]+): ([\d.e+]+) events/s")
# one compression per case, CPU time of compress alone; runs on any evmd that has
# init.packing.compress and Config.from_dict
COMPRESS = """
import sys, time
import numpy as np
from evmd.config import Config
from evmd.init import packing
packing.compress(Config.from_dict({"system": {"n": 200, "packing_fraction": 0.5}}),
                 np.random.default_rng(0))
for case in sys.argv[1:]:
    n, eta = case.split(":")
    cfg = Config.from_dict({"system": {"n": int(n), "packing_fraction": float(eta)}})
    t0 = time.process_time()
    _, res = packing.compress(cfg, np.random.default_rng(1))
    rate = res.events / (time.process_time() - t0)
    print(f"compress N = {n} eta = {eta}: {rate:.4e} events/s ({res.events} events)")
"""


def run_cases(tree: Path, cases, repeat, compress=False):
    """{(n, eta): collisions/s} of one bench_engine.py run on the code in ``tree``
    (``compress``: events/s of the LS compression, best of ``repeat``)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    if compress:
        best = {}
        for _ in range(repeat):
            out = subprocess.run([sys.executable, "-c", COMPRESS, *cases], env=env, cwd=tree,
                                 capture_output=True, text=True, check=True).stdout
            for m in COMPRESS_LINE.finditer(out):
                best[(m[1], m[2])] = max(best.get((m[1], m[2]), 0.0), float(m[3]))
        return best
    out = subprocess.run([sys.executable, str(tree / "benchmarks" / "bench_engine.py"),
                          "--cases", *cases, "--repeat", str(repeat)],
                         env=env, cwd=tree, capture_output=True, text=True, check=True).stdout
    return {(m[1], m[2]): float(m[3]) for m in LINE.finditer(out)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="git revision to compare against")
    ap.add_argument("--cases", nargs="+", default=["2000:0.7", "20000:0.5", "20000:0.7"],
                    metavar="N:ETA")
    ap.add_argument("--rounds", type=int, default=2, help="base/new pairs of runs")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many runs per case")
    ap.add_argument("--compress", action="store_true",
                    help="measure the LS compression (events/s) instead of the engine")
    args = ap.parse_args()
    rev = subprocess.run(["git", "rev-parse", "--short", args.base], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                           capture_output=True, text=True).stdout.strip()
    print(f"# A/B: base {args.base} ({rev}) against this tree"
          f"{' (uncommitted changes)' if dirty else ''}; {args.rounds} rounds, best of "
          f"{args.repeat}; load average {os.getloadavg()[0]:.2f}; CPU {cpu_model()}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        base_tree = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", str(base_tree), rev], cwd=ROOT,
                       check=True, capture_output=True)
        try:
            res = {"base": [], "new": []}
            for r in range(args.rounds):
                for side, tree in (("base", base_tree), ("new", ROOT)):
                    res[side].append(run_cases(tree, args.cases, args.repeat, args.compress))
                    print(f"  round {r + 1} {side}: " + ", ".join(
                        f"{n}:{eta} {v:.3g}" for (n, eta), v in res[side][-1].items()),
                        flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base_tree)], cwd=ROOT,
                           capture_output=True)
    print(f"\n{'case':>14} {'base best':>10} {'base med':>10} {'new best':>10} {'new med':>10}"
          f" {'new/base':>9} {'range':>12}")
    for key in res["base"][0]:
        b = [x[key] for x in res["base"]]
        n = [x[key] for x in res["new"]]
        ratios = [y / x for x, y in zip(b, n)]
        print(f"{key[0] + ':' + key[1]:>14} {max(b):>10.3g} {statistics.median(b):>10.3g} "
              f"{max(n):>10.3g} {statistics.median(n):>10.3g} "
              f"{statistics.median(n) / statistics.median(b):>9.3f} "
              f"{min(ratios):>5.2f}-{max(ratios):<5.2f}")


if __name__ == "__main__":
    main()
