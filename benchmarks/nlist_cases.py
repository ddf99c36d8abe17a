"""Driven and pulled-intruder cases on the neighbour lists against the cells.

    python benchmarks/nlist_cases.py driven       # eps 0.9, gamma 1, single kicks
    python benchmarks/nlist_cases.py production   # the same with a pulled intruder (F = 10,
                                                  # periodic-x, aspect 0.5, force kicks), and
                                                  # the cells with the exact force beside

Each case runs in fresh processes, cells then lists (run.neighbour_search = "cells" /
"lists" with run.neighbour_shell), ``--rounds`` times,
with bench_engine.py's case_config/measure (warm-up, then ``--events`` events, wall time of
the loop). Prints collisions/s of each and lists / cells, the CPU model and the load.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

from _host import cpu_model

ROOT = Path(__file__).resolve().parent.parent
CODE = r'''
import sys
sys.path.insert(0, sys.argv[5])
from bench_engine import case_config, measure
n, eta, kind, fm = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3], sys.argv[4]
if kind == "production":
    cfg = case_config(n, eta, 0.9, 1.0, intruder_force=10.0, boundary="periodic-x")
    cfg["intruder"]["force_model"] = fm
else:
    cfg = case_config(n, eta, 0.9, 1.0)
shell = float(sys.argv[7])
cfg.setdefault("run", {}).update({"neighbour_search": "lists", "neighbour_shell": shell}
                                 if shell else {"neighbour_search": "cells"})
sim, dt, d, mem = measure(cfg, float(sys.argv[6]))
print(f"{d['events']/dt:.4g} {d['collisions']/dt:.4g} {sim.loop.lists}")
'''
CASES = [(2000, 0.7, "1.6"), (2000, 0.8, "1.2"), (20000, 0.7, "1.6"), (20000, 0.8, "1.2")]


def run(n, eta, kind, shell, fm, events):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", CODE, str(n), str(eta), kind, fm,
                          str(ROOT / "benchmarks"), str(events), shell or "0"], env=env, cwd="/",
                         capture_output=True, text=True)
    if not out.stdout.split():
        raise RuntimeError(out.stderr[-2000:])
    ev, coll, lists = out.stdout.split()
    assert (lists == "True") == bool(shell)
    return float(ev), float(coll)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kind", choices=["driven", "production"])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--events", type=float, default=3e6)
    ap.add_argument("--cases", nargs="+", metavar="N:ETA",
                    help="cases (default 2000:0.7 2000:0.8 20000:0.7 20000:0.8); the shell is "
                         "the auto shell of ETA")
    args = ap.parse_args()
    cases = CASES
    if args.cases:
        from evmd.model.setup import auto_shell
        cases = [(int(c.split(":")[0]), float(c.split(":")[1]),
                  f"{auto_shell(float(c.split(':')[1])):g}") for c in args.cases]
    print(f"# {args.kind}, CPU: {cpu_model()}", flush=True)
    for n, eta, shell in cases:
        for r in range(args.rounds):
            sides = [("cells", "", "kicks"), ("lists", shell, "kicks")]
            if args.kind == "production":
                sides.append(("cells, exact force", "", "exact"))
            res = {label: run(n, eta, args.kind, sh, fm, args.events) for label, sh, fm in sides}
            cols = "; ".join(f"{k} {v[1]:.3g} coll/s ({v[0]:.3g} events/s)" for k, v in res.items())
            print(f"N = {n} eta = {eta} shell {shell} round {r + 1}: {cols}; lists / cells "
                  f"{res['lists'][1] / res['cells'][1]:.3f}; load {os.getloadavg()[0]:.2f}",
                  flush=True)


if __name__ == "__main__":
    main()
