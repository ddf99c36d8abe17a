"""The exact-force contact chatter of issue 18, reproduced: the fig3 medium member of
docs/configs/exact_force_chatter.toml (eta 0.3, F = 31.6, eps 0.7, gamma 1, member 1 of root
seed 0, observables every 0.05 as `evmd run` samples them) runs to t = 33.9, then in steps
of 0.01 prints the events, collisions, guarded collisions and intruder collisions of each
step, and at the end the particles that collided last. Seen here: from before t = 33.9 to
34.17 the intruder presses a chain of two large disks and ~3.4e5 collisions per unit time
(99.7% made elastic by the TC guard; the whole fluid has ~4e3 events per unit time) chatter
at the guard's time scale; then the chain breaks up. `evmd run` of the same member (stops
at other times) was stopped by the watchdog at t = 34.04 inside that episode. With
``--pressed impulses`` (the default of intruder.pressed_contacts) the pressed contacts take
the force as impulses and the same steps show ~3-5e3 events per unit time.

    python docs/scripts/exact_force_chatter.py [--from 33.9] [--to 34.2] [--pressed impulses]
"""

import argparse
import tomllib
from pathlib import Path

import numpy as np

import evmd
from evmd.campaign.core import member_seed
from evmd.kernels import layout as L

ap = argparse.ArgumentParser()
ap.add_argument("--from", dest="t0", type=float, default=33.9)
ap.add_argument("--to", dest="t1", type=float, default=34.2)
ap.add_argument("--step", type=float, default=0.01)
ap.add_argument("--pressed", choices=("bounce", "impulses"), default="bounce",
                help="intruder.pressed_contacts (the config's: bounce, the chatter)")
a = ap.parse_args()
cfg = tomllib.loads((Path(__file__).parents[1] / "configs" / "exact_force_chatter.toml")
                    .read_text())
cfg["intruder"]["pressed_contacts"] = a.pressed
sim = evmd.Simulation(cfg, seed=member_seed(0, 1))
sim.add_operation(evmd.Sampler(interval=cfg["run"]["sample_interval"]))
sim.run(until=a.t0)
keys = ("events", "collisions", "guarded_collisions", "collisions_big_intruder",
        "collisions_small_intruder", "kicks", "cell_crossings", "pressed_kicks")
prev = dict(sim.counters)
print("t      " + " ".join(f"{k:>24s}" for k in keys))
t = a.t0
while t < a.t1 - 1e-12:
    t = round(t + a.step, 10)
    try:
        sim.run(until=t)
    except evmd.SimulationError as exc:
        print(f"stopped: {exc}")
        break
    c = sim.counters
    print(f"{t:<7.3f}" + " ".join(f"{c[k] - prev[k]:>24d}" for k in keys))
    prev = dict(c)
pf, pe = sim.w.pf, sim.w.pe
print("the particles that collided last (index, radius, x, z, scaled velocity):")
for i in np.argsort(-pe[:, L.LAST_COLL])[:4]:
    print(f"  {i:5d} R = {pf[i, L.RADIUS]:.2f} at ({pf[i, L.X]:.3f}, {pf[i, L.Z]:.3f}) "
          f"u = ({pf[i, L.UX]:.3f}, {pf[i, L.UZ]:.3f})")
