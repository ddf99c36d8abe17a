"""Cost of dense start states (LS compression) and the engine at eta = 0.8 on them.

    python benchmarks/bench_packing.py                 # compression table + engine table
    python benchmarks/bench_packing.py --only compress --rates 0.02,0.005,0.002
    python benchmarks/bench_packing.py --jamming       # jamming point vs growth rate
    python benchmarks/bench_packing.py --psi6          # bond-orientational order table
    python benchmarks/bench_packing.py --prefetch-ab 50000  # start state to eta 0.8 with
                                                       # prefetching off / automatic, alternating

Table 1 (compression): wall time of evmd.init.packing.compress (random placement + growth loop,
compilation excluded by a warm-up), events, collisions, events/s, the LS reduced pressure at
the end, psi_6 (local <|psi_6|>, global |<psi_6>|) of the compressed state.
Table 2 (engine): collisions/s of evmd.Simulation started from a compressed and equilibrated
eta = 0.8 state, N = 20000, elastic and eps = 0.9, gamma = 1 (driven), as in issue 2's benchmark.
Prints the machine load (os.getloadavg) with each table: numbers taken at load > 1 on a
2-core machine are not clean.
"""

from __future__ import annotations

import argparse
import os
import re
import time

import numpy as np

from evmd import Simulation
from evmd.analysis.structure import BondOrientationalOrder
from evmd.config import Config, ConfigError
from evmd.init.packing import compress, equilibrate
from _host import cpu_model

CASES = [
    # n, eta, boundary, aspect, intruder
    (20000, 0.80, "periodic", 1.0, None),
    (20000, 0.80, "periodic-x", 0.5, "center"),  # the paper's section 4.2 box
    (5000, 0.84, "periodic", 1.0, None),
    (5000, 0.84, "periodic-x", 0.5, "center"),
    (5000, 0.80, "walls", 5.0, "left"),          # the paper's section 4.1 box
]


def _cfg(n, eta, boundary, aspect, intruder, rate):
    d = {"system": {"n": n, "packing_fraction": eta, "boundary": boundary,
                    "aspect_ratio": aspect},
         "packing": {"growth_rate": rate, "equilibration": 0.0}}
    if intruder:
        d["intruder"] = {"enabled": True, "position": intruder}
    return Config.from_dict(d)


def _load():
    return "load %.2f %.2f %.2f; CPU %s" % (*os.getloadavg(), cpu_model())


def warm_up():
    compress(_cfg(300, 0.6, "periodic", 1.0, None, 0.02), np.random.default_rng(0))
    compress(_cfg(300, 0.6, "walls", 1.0, "center", 0.02), np.random.default_rng(0))


def compression_table(rates, seed):
    print(f"# compression (evmd.init.packing.compress), seed {seed}, {_load()}")
    print(f"{'N':>6} {'eta':>5} {'boundary':>10} {'Lx:Lz':>5} {'intr':>6} {'rate':>7} "
          f"{'wall_s':>7} {'events':>10} {'colls':>10} {'Mev/s':>6} {'Z_end':>8} "
          f"{'psi6_loc':>8} {'psi6_glob':>9}")
    for rate in rates:
        for n, eta, boundary, aspect, intruder in CASES:
            cfg = _cfg(n, eta, boundary, aspect, intruder, rate)
            head = (f"{n:>6} {eta:>5.2f} {boundary:>10} {aspect:>5g} {str(intruder or '-'):>6} "
                    f"{rate:>7g}")
            t0 = time.perf_counter()
            try:
                state, res = compress(cfg, np.random.default_rng(seed))
            except ConfigError as exc:
                m = re.search(r"jammed at packing fraction ([0-9.]+)", str(exc))
                print(f"{head} {time.perf_counter() - t0:>7.1f}  jammed at "
                      f"{m.group(1) if m else '?'}", flush=True)
                continue
            psi = BondOrientationalOrder().compute(state).results
            print(f"{head} {res.wall_seconds:>7.1f} {res.events:>10d} {res.collisions:>10d} "
                  f"{res.events / res.wall_seconds / 1e6:>6.2f} {res.final_pressure:>8.1f} "
                  f"{psi.psi_local:>8.3f} {psi.psi_global:>9.3f}", flush=True)


def jamming_table(seed):
    print(f"# jamming point vs growth rate (target 0.88 forces the jam), {_load()}")
    print(f"{'N':>6} {'boundary':>10} {'Lx:Lz':>5} {'rate':>7} {'eta_jam':>8} {'wall_s':>7}")
    for n, boundary, aspect in ((5000, "periodic", 1.0), (5000, "walls", 5.0),
                                (20000, "walls", 5.0)):
        for rate in (0.02, 0.005, 0.002):
            cfg = _cfg(n, 0.88, boundary, aspect, None, rate)
            t0 = time.perf_counter()
            try:
                compress(cfg, np.random.default_rng(seed))
                eta = "reached"
            except ConfigError as exc:
                m = re.search(r"jammed at packing fraction ([0-9.]+)", str(exc))
                eta = m.group(1) if m else "?"
            print(f"{n:>6} {boundary:>10} {aspect:>5g} {rate:>7g} {eta:>8} "
                  f"{time.perf_counter() - t0:>7.1f}", flush=True)


def psi6_table(seed, n=20000):
    """psi_6 of references and of prepared eta = 0.8 states (compressed + 2 time units of
    elastic equilibration)."""
    import math

    from evmd.model.state import Box, State

    print(f"# psi_6 (6 nearest neighbours), N = {n}, {_load()}")
    print(f"{'sample':>44} {'psi6_loc':>8} {'psi6_glob':>9}")

    def row(name, state):
        r = BondOrientationalOrder().compute(state).results
        print(f"{name:>44} {r.psi_local:>8.3f} {r.psi_global:>9.3f}", flush=True)

    ncol, nrow, a = 140, 144, 2.5
    jj, ii = np.meshgrid(np.arange(nrow), np.arange(ncol), indexing="ij")
    pos = np.column_stack([((ii + 0.5 * (jj % 2)) * a).ravel(),
                           (jj * a * math.sqrt(3) / 2).ravel()])
    k = len(pos)
    one = np.ones(k)
    row("triangular crystal", State(pos, np.zeros((k, 2)), one, one, np.zeros(k, int),
                                    Box(ncol * a, nrow * a * math.sqrt(3) / 2, "periodic")))
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, 300, size=(n, 2))
    one = np.ones(n)
    row("uniform random points", State(pos, np.zeros((n, 2)), one, one, np.zeros(n, int),
                                       Box(300, 300, "periodic")))
    for label, small, rate in (("mixture 4:5, eta 0.8, rate 0.02", 0.5, 0.02),
                               ("mixture 4:5, eta 0.8, rate 0.002", 0.5, 0.002),
                               ("monodisperse, eta 0.8, rate 0.002", 1.0, 0.002)):
        cfg = Config.from_dict({"system": {"n": n, "packing_fraction": 0.8,
                                           "small_fraction": small},
                                "packing": {"growth_rate": rate, "equilibration": 2.0}})
        state, _ = compress(cfg, np.random.default_rng(seed))
        row(label + ", compressed", state)
        row(label + ", + 2 time units elastic", equilibrate(state, cfg, seed=seed))


def engine_table(seed, duration):
    print(f"# engine at eta = 0.8 from a compressed state (N = 20000, periodic), {_load()}")
    base = _cfg(20000, 0.80, "periodic", 1.0, None, 0.002)
    state, _ = compress(base, np.random.default_rng(seed))
    state = equilibrate(state, base, seed=seed, duration=1.0)
    print(f"{'dynamics':>22} {'sim_time':>8} {'collisions':>11} {'wall_s':>7} {'Mcoll/s':>8} "
          f"{'Mev/s':>6}")
    for name, dyn in (("elastic", {"restitution": 1.0, "friction": 0.0}),
                      ("eps=0.9 gamma=1 driven", {"restitution": 0.9, "friction": 1.0})):
        cfg = base.replace(dynamics=dyn)
        sim = Simulation(cfg, seed=seed, state=state)
        sim.run(duration=0.01)  # compile / warm up
        c0, e0, w0 = sim.counters["collisions"], sim.counters["events"], sim.wall_seconds
        sim.run(duration=duration)
        c = sim.counters["collisions"] - c0
        e = sim.counters["events"] - e0
        w = sim.wall_seconds - w0
        print(f"{name:>22} {duration:>8g} {c:>11d} {w:>7.2f} {c / w / 1e6:>8.3f} "
              f"{e / w / 1e6:>6.2f}", flush=True)


def prefetch_ab(n, seed, rounds=2):
    """CPU time of the dense start state (compression to eta = 0.8 and equilibration) with the
    kernels' prefetching off and at its automatic level, alternately in one process."""
    import evmd.kernels.layout as L
    from evmd.init.start import start_state

    cfg = Config.from_dict({"system": {"n": n, "packing_fraction": 0.8}, "run": {"seed": seed}})
    auto = L.prefetch_level
    try:
        for _ in range(rounds):
            for label, rule in (("off", lambda world: 0), ("automatic", auto)):
                L.prefetch_level = rule
                t0 = time.process_time()
                start_state(cfg, np.random.default_rng(seed))
                print(f"N = {n}, eta 0.8 start state, prefetching {label}: "
                      f"{time.process_time() - t0:.1f} s CPU", flush=True)
    finally:
        L.prefetch_level = auto


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=("compress", "engine"), default=None)
    ap.add_argument("--rates", default="0.002", help="growth rates, comma separated")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--engine-duration", type=float, default=2.0)
    ap.add_argument("--jamming", action="store_true", help="only the jamming-point table")
    ap.add_argument("--psi6", action="store_true", help="only the psi_6 table")
    ap.add_argument("--prefetch-ab", type=int, metavar="N",
                    help="only: start state of N disks with prefetching off / automatic")
    a = ap.parse_args()
    warm_up()
    if a.prefetch_ab:
        prefetch_ab(a.prefetch_ab, a.seed)
        return
    if a.jamming:
        jamming_table(a.seed)
        return
    if a.psi6:
        psi6_table(a.seed)
        return
    if a.only in (None, "compress"):
        compression_table([float(r) for r in a.rates.split(",")], a.seed)
    if a.only in (None, "engine"):
        engine_table(a.seed, a.engine_duration)


if __name__ == "__main__":
    main()
