"""The table of docs/driving.md, "A self-consistent amplitude": stationary T with p_dr from
Eq. (7) (driving.amplitude = "enskog") and from the measured energy balance ("measured").

    python docs/scripts/driving_amplitude.py ETA GAMMA EPS [N]

N disks (default 600), periodic, seed 1, 60 time units after 5 of equilibration; T with its
blocking standard error.
"""

import sys

import evmd
from evmd.analysis import mean_sem


def main(eta: float, gamma: float, eps: float, n: int = 600):
    for amplitude in ("enskog", "measured"):
        cfg = {"system": {"n": n, "packing_fraction": eta},
               "dynamics": {"restitution": eps, "friction": gamma},
               "driving": {"amplitude": amplitude},
               "run": {"duration": 60, "equilibration": 5, "sample_interval": 0.2}}
        sim = evmd.Simulation(cfg, seed=1)
        rec = sim.add_operation(evmd.Sampler(0.2))
        sim.run(until=65)
        a = rec.arrays()
        t = mean_sem(a["temperature"][a["time"] >= 5])
        print(f"eta {eta} gamma {gamma} eps {eps} amplitude {amplitude}: T = {t.mean:.4f} +- "
              f"{t.sem:.4f}, p_dr = {sim.derived.kick_amplitude:.4f}", flush=True)


if __name__ == "__main__":
    main(float(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]),
         *(int(a) for a in sys.argv[4:5]))
