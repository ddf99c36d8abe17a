"""What the paper scale of Figs. 3-6 costs, measured on this machine: one member of the
paper-scale experiment (N = 20000, evmd.paper.experiment("fig3" or "fig5", "paper")) per
(eta, F), the start made and equilibrated with the force off as the experiment does, then the
force on for --span time units: CPU seconds and events per unit time after the switch-on,
and the estimate for one member's 10 + 50 time units (run.equilibration + run.duration).

    python docs/scripts/paper_cost.py [--etas 0.5 0.8] [--forces 1 100 1e4 1e5] [--span 1]

Prints a markdown table and the CPU model. The force-off phase and the start are reported
apart (start_s): they do not depend on F.
"""

import argparse
import subprocess
import time

import evmd
from evmd.paper import experiment

ap = argparse.ArgumentParser()
ap.add_argument("--etas", type=float, nargs="+", default=[0.5, 0.8])
ap.add_argument("--forces", type=float, nargs="+", default=[1.0, 100.0, 1e4, 1e5])
ap.add_argument("--span", type=float, default=1.0, help="[time] force on, measured")
ap.add_argument("--restitution", type=float, default=0.9)
a = ap.parse_args()

cpu = subprocess.run("lscpu | grep 'Model name'", shell=True, capture_output=True,
                     text=True).stdout.strip()
print(cpu)
exp = experiment("fig5", "paper")
per_member = exp.base["run"]["equilibration"] + exp.base["run"]["duration"]
print(f"| eta | F | start_s | events per unit time | CPU s per unit time | CPU s per member "
      f"({per_member:g} time units) |")
print("|---|---|---|---|---|---|")
for eta in a.etas:
    for f in a.forces:
        cfg = exp.config({"system.packing_fraction": eta, "intruder.force": f})
        cfg["dynamics"]["restitution"] = a.restitution
        t0 = time.process_time()
        sim = evmd.Simulation(cfg, seed=1)  # the start and the force-off phase
        start_s = time.process_time() - t0
        sim.run(until=0.1 * a.span)  # the switch-on transient is not the steady cost
        e0, t1 = sim.events, time.process_time()
        sim.run(until=1.1 * a.span)
        dt = time.process_time() - t1
        rate = (sim.events - e0) / a.span
        print(f"| {eta:g} | {f:g} | {start_s:.0f} | {rate:.3g} | {dt / a.span:.3g} | "
              f"{dt / a.span * per_member:.3g} |", flush=True)
