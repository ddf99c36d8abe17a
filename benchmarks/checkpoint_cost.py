"""Cost of a checkpoint (one atomic rewrite of run.h5) and of reading it back, against N and
the number of samples held; prints a table.

    python benchmarks/checkpoint_cost.py [--n 2000 20000] [--samples 1000 100000]

Columns: write = RunFile.write (state copy, observables, digest, fsyncs, rename) [ms];
file = size of run.h5 [MB]; read = read_resume_point + Simulation.from_checkpoint [ms];
frame = one trajectory frame appended [ms]; per unit time = wall time of the event loop per
unit of simulated time, for scale [s]. The machine's load is printed: take numbers when it
is low.
"""

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

import evmd
from evmd.io.runfile import RunFile, read_resume_point
from evmd.operations.sampler import Sampler
from evmd.io.trajectory import TrajectoryWriter
from _host import cpu_model


def measure(n, n_samples, repeat=5):
    cfg = {"system": {"n": n, "packing_fraction": 0.6, "boundary": "periodic-x"},
           "dynamics": {"restitution": 0.9, "friction": 1.0},
           "intruder": {"enabled": True, "force": 10.0}}
    sim = evmd.Simulation(cfg, seed=1)
    with tempfile.TemporaryDirectory() as d:
        log = Sampler(0.1)
        traj = TrajectoryWriter(1.0, d)
        sim.add_operation(traj)
        sim.add_operation(log)
        sim.run(until=0.5)
        per_unit = sim.wall_seconds / 0.5
        cols = log.arrays()
        log = Sampler(0.1, arrays={k: np.resize(v, n_samples) for k, v in cols.items()})
        rf = RunFile(d, target=1.0)
        t_write = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            rf.write(sim, log)
            t_write.append(time.perf_counter() - t0)
        size = os.path.getsize(Path(d) / "run.h5") / 1e6
        t_read = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            ckpt, obs, _ = read_resume_point(d)
            evmd.Simulation.from_checkpoint(ckpt, operations=[
                TrajectoryWriter(1.0, d), Sampler(0.1, arrays=obs)])
            t_read.append(time.perf_counter() - t0)
        t_frame = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            traj(sim)
            t_frame.append(time.perf_counter() - t0)
        traj.abort()
    return np.median(t_write) * 1e3, size, np.median(t_read) * 1e3, np.median(t_frame) * 1e3, \
        per_unit


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, nargs="+", default=[2000, 20000])
    ap.add_argument("--samples", type=int, nargs="+", default=[1000, 100000])
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} (cores: {os.cpu_count()}); CPU {cpu_model()}")
    print(f"{'N':>7} {'samples':>8} {'write ms':>9} {'file MB':>8} {'read ms':>8} "
          f"{'frame ms':>9} {'loop s/unit t':>14}")
    for n in args.n:
        for ns in args.samples:
            w, size, r, f, per = measure(n, ns)
            print(f"{n:>7} {ns:>8} {w:>9.1f} {size:>8.2f} {r:>8.1f} {f:>9.2f} {per:>14.3f}")


if __name__ == "__main__":
    main()
