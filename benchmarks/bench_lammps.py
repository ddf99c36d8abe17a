"""Cost of the same physics in evmd (event-driven hard disks) and LAMMPS (soft disks):
wall seconds per unit of simulated time at one state point (gamma = 1, eps = 0.9, T = 1).

    python benchmarks/bench_lammps.py --n 2000 --eta 0.3 0.6 0.7 --duration 5

Prints one table row per code/variant: LAMMPS with evmd's kicks (in-process, chunks of 100
steps), LAMMPS with the matched Langevin bath (in-process and mpiexec -n 2), evmd. Take numbers
only on an idle machine (the load average is printed).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import evmd
from crosscheck import runner
from crosscheck.contact import ContactModel, thermal_max_speed
from crosscheck.driving import KickLaw, langevin_temperature
from crosscheck.evmd_side import run_evmd
from crosscheck.states import equilibrated_state
from _host import cpu_model


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--eta", type=float, nargs="+", default=[0.3, 0.6, 0.7])
    ap.add_argument("--duration", type=float, default=5.0, help="[time] simulated per run")
    ap.add_argument("--kn", type=float, default=None, help="stiffness (default: the rule)")
    ap.add_argument("--nprocs", type=int, default=2, help="ranks for the mpiexec row")
    a = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}; CPU {cpu_model()}; N = {a.n}, "
          f"duration {a.duration}")
    print(f"{'eta':>5} {'code':<28} {'kn':>7} {'dt':>9} {'wall [s]':>9} {'s per time':>10} "
          f"{'Matom-steps/s':>13}")
    with tempfile.TemporaryDirectory() as tmp:
        for eta in a.eta:
            cfg = evmd.Config.from_dict({
                "system": {"n": a.n, "packing_fraction": eta},
                "dynamics": {"restitution": 0.9, "friction": 1.0}})
            st = equilibrated_state(cfg, 1, 2.0)
            ev = run_evmd(cfg, st, 2, a.duration, 1.0)
            print(f"{eta:5.2f} {'evmd':<28} {'-':>7} {'-':>9} {ev.wall_seconds:9.3f} "
                  f"{ev.wall_seconds / a.duration:10.4f} {'-':>13}   "
                  f"({ev.counters['events'] / ev.wall_seconds / 1e6:.2f} M events/s)")
            law = KickLaw.from_simulation(evmd.Simulation(cfg, seed=0, state=st))
            cm = ContactModel.from_rule(st.masses, st.radii, 0.9,
                                        thermal_max_speed(1.0, st.masses), kn=a.kn)
            tb = langevin_temperature(law, st.masses, 1.0)
            variants = [("lammps kicks (in-process)", dict(driving="kicks", kicks=law), None),
                        ("lammps langevin (in-process)",
                         dict(driving="langevin", bath_temperature=tb), None),
                        (f"lammps langevin (mpiexec -n {a.nprocs})",
                         dict(driving="langevin", bath_temperature=tb), a.nprocs)]
            for name, kw, nprocs in variants:
                job = runner.LammpsJob(st, cm, friction=1.0, sample_interval=1.0, **kw)
                t0 = time.perf_counter()
                res = runner.run(job, a.duration, Path(tmp) / f"{eta}_{len(name)}_{nprocs}",
                                 nprocs=nprocs)
                wall = time.perf_counter() - t0
                rate = res.steps * st.n / wall / 1e6
                print(f"{eta:5.2f} {name:<28} {cm.kn:7.0e} {cm.dt:9.3g} {wall:9.3f} "
                      f"{wall / a.duration:10.4f} {rate:13.2f}")


if __name__ == "__main__":
    main()
