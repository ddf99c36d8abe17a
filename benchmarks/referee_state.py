"""evmd alone on the referee's start state: collisions per CPU-second, for quick A/B runs.

    python benchmarks/referee_state.py N ETA [--search cells|lists] [--shell S] [--span-factor K]

Runs what ``../shared/anchors/harddisks/compare.py N ETA`` runs for evmd (its cached relaxed
state in ~/.cache/harddisks-anchor/state_N_ETA.pkl, made by one compare.py run; its config;
a warm-up Simulation, then a fresh one timed over the span of 4e6 collisions, times K), and
prints the event counts and collisions per CPU-second, without the C code. Same event counts
mean the same trajectory, so two trees (PYTHONPATH) or two settings can be compared run by run;
alternate them in fresh processes (docs/performance.md: run-to-run spread).
"""

from __future__ import annotations

import argparse
import os
import pickle
import sys
import time
from pathlib import Path

from _host import cpu_model

ANCHOR = Path(__file__).resolve().parents[2] / "shared" / "anchors" / "harddisks"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", type=int)
    ap.add_argument("eta", type=float)
    ap.add_argument("--search", choices=("auto", "cells", "lists"), default="auto")
    ap.add_argument("--shell", type=float, default=None, help="run.neighbour_shell [R_s]")
    ap.add_argument("--span-factor", type=float, default=1.0)
    ap.add_argument("--anchor", type=Path, default=ANCHOR, help="the referee's directory")
    a = ap.parse_args()
    sys.path.insert(0, str(a.anchor))
    import compare  # the referee's script: its config and span

    from evmd import Simulation

    path = Path(os.path.expanduser("~/.cache/harddisks-anchor")) / f"state_{a.n}_{a.eta}.pkl"
    if not path.exists():
        sys.exit(f"no cached state {path}: run compare.py {a.n} {a.eta} once")
    with open(path, "rb") as fh:
        d = pickle.load(fh)
    cfg = compare.config(a.n, a.eta)
    cfg["run"]["neighbour_search"] = a.search
    if a.shell is not None:
        cfg["run"]["neighbour_shell"] = a.shell
    span = a.span_factor * 2.0 * 4e6 / (a.n * d["f"])
    sim = Simulation(cfg, state=d["state"])
    sim.run(duration=1e-3 * span)  # every kernel loaded, outside the timing
    sim = Simulation(cfg, state=d["state"])
    sim.run(duration=0.0)
    c0 = dict(sim.counters)
    p0 = time.process_time()
    sim.run(duration=span)
    cpu = time.process_time() - p0
    c = {k: sim.counters[k] - c0[k] for k in ("events", "collisions", "stale_events",
                                              "cell_crossings", "list_expiries")}
    print(f"# {cpu_model()}; N = {a.n}, eta = {a.eta}, "
          f"search {a.search} (shell {sim.prm.shell:g}), prefetch {sim.prm.prefetch}")
    print(f"{c}  {c['collisions'] / cpu:.4g} collisions per CPU-second")


if __name__ == "__main__":
    main()
