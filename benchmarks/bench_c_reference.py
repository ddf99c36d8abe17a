"""evmd's event loop against a hand-written C code of the same algorithm family, same machine,
same start states, run alternately (so host noise hits both alike).

    python benchmarks/bench_c_reference.py
    python benchmarks/bench_c_reference.py --cases 2000:0.7 20000:0.7 200000:0.7 --repeat 3
    python benchmarks/bench_c_reference.py --prefetch --cell-arrays   # variants of the C code

`benchmarks/c_reference/edmd2d.c` (elastic disks, periodic box: cells, one event per disk,
lazy invalidation, delayed states, binary tournament tree) is compiled with the system C
compiler (`cc -O3 -march=native`). For each case evmd builds its start state (seed 1), relaxes
it, and writes it to a file the C code reads; then both run --repeat times, alternately, and
the best collisions/s (CPU time) of each is printed with their ratio and, as checks that they
simulate the same thing, their collision frequencies (collisions per disk per unit time; the
same state and, for evmd's first timed run, the same stretch of time, so they agree to the
statistical error of a few 1e6 collisions, ~0.1-1%), the C
run's kinetic-energy drift and its smallest relative gap at the end (negative: a missed
collision).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_engine import case_config  # noqa: E402
from _host import cpu_model  # noqa: E402

from evmd import Simulation  # noqa: E402

SOURCE = Path(__file__).resolve().parent / "c_reference" / "edmd2d.c"


def compile_reference(out_dir: Path, prefetch=False, cell_arrays=False) -> Path:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        sys.exit("no C compiler (cc or gcc) found; set CC")
    flags = (["-DPREFETCH"] if prefetch else []) + (["-DCELLARRAY"] if cell_arrays else [])
    exe = out_dir / "_".join(["edmd2d"] + [f[2:].lower() for f in flags])
    subprocess.run([cc, "-O3", "-march=native", *flags, "-o", str(exe), str(SOURCE), "-lm"],
                   check=True)
    return exe


def write_state(sim: Simulation, path: Path):
    pos = np.mod(sim.positions, [sim.box.lx, sim.box.lz])
    with open(path, "wb") as f:
        np.array([sim.n], dtype=np.int64).tofile(f)
        np.array([sim.box.lx, sim.box.lz], dtype=np.float64).tofile(f)
        for col in (pos[:, 0], pos[:, 1], sim.velocities[:, 0], sim.velocities[:, 1],
                    sim.radii, sim.masses):
            np.ascontiguousarray(col, dtype=np.float64).tofile(f)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", metavar="N:ETA",
                    default=["2000:0.5", "2000:0.7", "20000:0.5", "20000:0.7", "200000:0.7"])
    ap.add_argument("--collisions", type=float, default=3e6, help="timed collisions per run")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--prefetch", action="store_true",
                    help="compile the C code with -DPREFETCH (evmd's level-2 prefetches)")
    ap.add_argument("--cell-arrays", action="store_true",
                    help="compile the C code with -DCELLARRAY (cells as arrays of indices "
                         "instead of linked lists: an experiment)")
    args = ap.parse_args()
    flags = (" -DPREFETCH" if args.prefetch else "") + (" -DCELLARRAY" if args.cell_arrays else "")
    print(f"# evmd against C (edmd2d.c{flags}), "
          f"{time.strftime('%Y-%m-%d %H:%M')}, load average "
          f"{os.getloadavg()[0]:.2f}; best of {args.repeat}, CPU time, elastic, periodic; "
          f"CPU {cpu_model()}")
    print(f"{'N':>7} {'eta':>5} {'C coll/s':>10} {'evmd coll/s':>12} {'evmd/C':>7} "
          f"{'C freq':>9} {'evmd freq':>10} {'C drift':>9} {'C min gap':>10}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        exe = compile_reference(tmp, args.prefetch, args.cell_arrays)
        for spec in args.cases:
            n, eta = int(spec.split(":")[0]), float(spec.split(":")[1])
            cfg = case_config(n, eta, 1.0, 0.0)
            sim = Simulation(cfg)
            rate = sim.derived.expected_event_rate
            # relax the start state (lattice-like when dense): >= 20 events per disk
            sim.run(duration=max(0.2 * args.collisions, 20 * n) / rate)
            write_state(sim, tmp / "state.bin")
            # evmd from the same state with the same warm-up (in collisions) as the C runs, so
            # that the first timed windows of both cover the same stretch of the relaxation
            warm = int(args.collisions / 5)
            sim = Simulation(cfg, state=sim.state)
            while sim.counters["collisions"] < warm:
                sim.run(duration=0.05 * warm / (0.7 * rate))
            dur = args.collisions / (0.7 * rate)  # ~0.7 collisions per event
            best_c = best_e = 0.0
            c_out = e_freq = None
            for _ in range(args.repeat):
                r = subprocess.run([str(exe), str(tmp / "state.bin"), str(warm),
                                    str(int(args.collisions))], check=True, capture_output=True,
                                   text=True)
                out = json.loads(r.stdout)
                if out["collisions_per_second"] > best_c:
                    best_c, c_out = out["collisions_per_second"], out
                c0, t0, s0 = sim.counters["collisions"], time.process_time(), sim.time
                sim.run(duration=dur)
                dc = sim.counters["collisions"] - c0
                best_e = max(best_e, dc / (time.process_time() - t0))
                if e_freq is None:
                    e_freq = 2.0 * dc / n / (sim.time - s0)
            print(f"{n:>7} {eta:>5} {best_c:>10.3g} {best_e:>12.3g} {best_e / best_c:>7.2f} "
                  f"{c_out['collision_frequency']:>9.4f} {e_freq:>10.4f} "
                  f"{c_out['energy_relative_drift']:>9.1e} {c_out['min_gap']:>10.1e}", flush=True)


if __name__ == "__main__":
    main()
