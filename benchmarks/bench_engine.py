"""Engine benchmark: events/s and collisions/s of the event loop (one core).

    python benchmarks/bench_engine.py            # full table (N up to 200000; ~10 min)
    python benchmarks/bench_engine.py --quick    # N = 2000, 20000 only
    python benchmarks/bench_engine.py --compile  # cold compile and cached load times
    python benchmarks/bench_engine.py --cases 2000:0.7 20000:0.7 20000:0.5 --repeat 3
                                                 # elastic cases only, best of 3 (A/B tests)
    python benchmarks/bench_engine.py --prefetch-levels 10000:0.7 50000:0.7
                                                 # each prefetch level, switched in one process
    python benchmarks/bench_engine.py --random-labels 20000:0.7 200000:0.7
                                                 # Morton numbering against random labels
    python benchmarks/bench_engine.py --hint-accuracy 4000:0.7 20000:0.7 200000:0.7
                                                 # how often the next-event hint is right
    python benchmarks/bench_engine.py --aged-labels 20000:0.7:400 200000:0.5:200
                                                 # what renumbering a long run would gain
    python benchmarks/bench_engine.py --calendar 2000 20000 200000
                                                 # the event calendar's own cost

Each case: build the state, run a warm-up, then time ``--events`` events inside the kernel
(Simulation.wall_seconds: time spent in the event loop, compilation and Python excluded).
Reported: events/s, collisions/s, ns per collision, the share of each event kind, memory per
particle (all kernel arrays), and the cost per collision relative to N = 2000 (flat = O(1)
calendar and neighbour work per event). Results depend on the machine and its load: the
header prints the load average; compare runs made under the same conditions.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

from evmd import Simulation
from _host import cpu_model


def case_config(n, eta, eps, gamma, intruder_force=None, boundary="periodic"):
    cfg = {"system": {"n": n, "packing_fraction": eta, "boundary": boundary},
           "dynamics": {"restitution": eps, "friction": gamma},
           "driving": {"kind": "auto"}, "run": {"seed": 1}}
    if intruder_force is not None:
        cfg["intruder"] = {"enabled": True, "force": intruder_force}
        cfg["system"]["aspect_ratio"] = 0.5
    return cfg


def measure(cfg, events):
    sim = Simulation(cfg)
    rate = sim.derived.expected_event_rate
    sim.run(duration=0.2 * events / rate)  # warm-up: forget the start state
    w0, c0 = sim.wall_seconds, sim.counters
    sim.run(duration=events / rate)
    c = sim.counters
    dt = sim.wall_seconds - w0
    d = {k: c[k] - c0[k] for k in c if isinstance(c[k], int)}
    from evmd.kernels.layout import DERIVED_ARRAYS

    mem = sum(a.nbytes for name, a in sim.w._asdict().items()
              if name not in DERIVED_ARRAYS) / sim.n  # a view (link) is not memory of its own
    return sim, dt, d, mem


def best_of(n, eta, repeat, duration=None):
    """Elastic periodic case: best collisions/s (CPU time of this process) over ``repeat``
    runs of the same simulation; the best is the least disturbed by other load."""
    sim = Simulation(case_config(n, eta, 1.0, 0.0))
    dur = duration or 3e5 / sim.derived.expected_event_rate * 10
    sim.run(duration=0.25 * dur)
    best = 0.0
    for _ in range(repeat):
        c0, t0 = sim.counters["collisions"], time.process_time()
        sim.run(duration=dur)
        best = max(best, (sim.counters["collisions"] - c0) / (time.process_time() - t0))
    return best


def prefetch_levels(n, eta, rounds=6, levels=(0, 1, 2)):
    """Median and best collisions/s (CPU time) of each prefetch level (Params.prefetch),
    switched between consecutive runs of one simulation: the same code and the same
    process, so host noise hits all levels alike."""
    import statistics

    sim = Simulation(case_config(n, eta, 1.0, 0.0))
    dur = 1e6 / sim.derived.expected_event_rate
    sim.run(duration=dur)
    res = {lv: [] for lv in levels}
    for _ in range(rounds):
        for level in res:
            sim.prm = sim.prm._replace(prefetch=level)
            c0, t0 = sim.counters["collisions"], time.process_time()
            sim.run(duration=dur)
            res[level].append((sim.counters["collisions"] - c0) / (time.process_time() - t0))
    return {k: (statistics.median(v), max(v)) for k, v in res.items()}


def _numberings(n, eta, events):
    """An elastic case relaxed for ``events`` events, as two fresh simulations: numbered
    along the Morton curve (as evmd generates it) and under a random permutation (what a long
    run decays to, as the disks diffuse). Returns (simulations by numbering, event rate)."""
    import numpy as np

    cfg = case_config(n, eta, 1.0, 0.0)
    base = Simulation(cfg)
    rate = base.derived.expected_event_rate
    base.run(duration=events / rate)
    perm = np.random.default_rng(0).permutation(n)
    return {"Morton": Simulation(cfg, state=base.state),
            "random": Simulation(cfg, state=base.state.reordered(perm))}, rate


def random_labels(n, eta, repeat=3):
    """Best collisions/s (CPU time) of one relaxed state under both numberings (_numberings),
    runs alternated: what renumbering during a run would be worth."""
    sims, rate = _numberings(n, eta, 2e6)
    return _best_alternated(sims, 3e6 / rate, repeat)


def _best_alternated(sims, dur, repeat):
    """Best collisions/s (CPU time) of each simulation, runs of ``dur`` alternated."""
    best = dict.fromkeys(sims, 0.0)
    for _ in range(repeat):
        for k, sim in sims.items():
            c0, t0 = sim.counters["collisions"], time.process_time()
            sim.run(duration=dur)
            best[k] = max(best[k], (sim.counters["collisions"] - c0) / (time.process_time() - t0))
    return best


def aged_labels(n, eta, age, repeat=3):
    """What renumbering during a run would gain: one elastic state aged for ``age`` [time]
    from the generated (Morton) numbering, then run with its aged numbering, renumbered
    along the Morton curve (evmd.init.placement.spatially_ordered) and with random labels; best
    collisions/s of each, alternated."""
    import numpy as np

    from evmd.init.placement import spatially_ordered

    cfg = case_config(n, eta, 1.0, 0.0)
    base = Simulation(cfg)
    base.run(duration=age)
    st = base.state
    sims = {"aged": Simulation(cfg, state=st),
            "renumbered": Simulation(cfg, state=spatially_ordered(st)),
            "random": Simulation(cfg, state=st.reordered(np.random.default_rng(0).permutation(n)))}
    return _best_alternated(sims, 3e6 / base.derived.expected_event_rate, repeat)


def calendar_cost(n, events=2_000_000, repeat=3):
    """ns per event of the event calendar alone (blocks.top / blocks.update, the kernels the
    engine calls), in the engine's pattern (bench_blocks.pattern: pop the earliest event,
    give its disk a new key, an exponential delay with the keys' own mean, and, 7 times in
    10, also a disk 1-8 labels away, the partner; in a relaxed Morton-numbered state about
    two thirds of the partners are that close), delays drawn beforehand, without the scans
    competing for cache; best of ``repeat`` CPU-time runs."""
    import numpy as np

    from bench_blocks import pattern, run_blocks

    from evmd.kernels import blocks

    keys0, delay, partner = pattern(n, events)
    no_check = np.zeros((0, 2))
    run_blocks(keys0, delay[:1000], partner[:1000], no_check, blocks.PER_BLOCK, blocks.HORIZON)
    best = min(run_blocks(keys0, delay, partner, no_check, blocks.PER_BLOCK, blocks.HORIZON)[0]
               for _ in range(repeat))
    return best / events * 1e9


def hint_accuracy(n, eta, events=100_000):
    """Share of events whose successor is the disk the next-event prefetch named
    (blocks.runner_up as cells.prefetch_next_disk calls it: within the current block), and
    the share for the second earliest event of all (passing over the partner as well);
    events processed one at a time after a relaxation, under both numberings (_numberings).
    Returns {numbering: (hint, second earliest)}."""
    import numpy as np

    from evmd.kernels import blocks, nlist
    from evmd.kernels.layout import PARTNER

    sims, _ = _numberings(n, eta, 20 * n)
    out = {}
    for labels, sim in sims.items():
        w, cal = sim.w, sim.w.cal
        _, advance = nlist.loop_kernels(sim.prm)
        hit = hit_full = 0
        for _ in range(events):
            i, _ = blocks.peek(cal)
            partner = w.pi[i, PARTNER]
            hint = blocks.runner_up(cal, i, partner)
            rest = blocks.keys(cal).copy()
            rest[i] = np.inf
            if partner >= 0:
                rest[partner] = np.inf
            full = int(np.argmin(rest)) if np.isfinite(rest).any() else -1  # ties: lower index
            advance(w, sim.prm, sim.rng, np.inf, 1, 1 << 62, np.inf)
            nxt = blocks.peek(cal)[0]
            hit += nxt == hint
            hit_full += nxt == full
        out[labels] = (hit / events, hit_full / events)
    return out


def _specs(specs):
    """[(N, eta)] from "N:ETA" strings."""
    return [(int(n), float(eta)) for n, eta in (spec.split(":") for spec in specs)]


def fmt_row(cols, widths):
    return "  ".join(str(c).rjust(w) for c, w in zip(cols, widths))


def compile_times():
    """Cold compile (empty cache dir) and cached load, each in a fresh interpreter."""
    code = ("import time; t=time.perf_counter(); import evmd; "
            "s=evmd.Simulation({'system': {'n': 200, 'packing_fraction': 0.3}, "
            "'dynamics': {'restitution': 0.9, 'friction': 1.0}, "
            "'intruder': {'enabled': True, 'force': 1.0}}); s.run(duration=0.1); "
            "print(time.perf_counter()-t)")
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
        for label in ("cold (compile)", "cached"):
            r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                               text=True, check=True)
            out[label] = float(r.stdout.strip().splitlines()[-1])
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 2000 and 20000 only")
    ap.add_argument("--events", type=float, default=4e6, help="timed events per case")
    ap.add_argument("--compile", action="store_true", help="measure compile time only")
    ap.add_argument("--cases", nargs="+", metavar="N:ETA",
                    help="only these elastic cases, best of --repeat CPU-time runs")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--prefetch-levels", nargs="+", metavar="N:ETA",
                    help="elastic cases: collisions/s at each prefetch level (0 none, 1 event "
                         "rows, next event's rows and calendar, 2 also cell blocks) and the "
                         "level chosen")
    ap.add_argument("--random-labels", nargs="+", metavar="N:ETA",
                    help="elastic cases: collisions/s with the Morton numbering and with "
                         "random labels, alternated (best of --repeat)")
    ap.add_argument("--aged-labels", nargs="+", metavar="N:ETA:AGE",
                    help="elastic cases aged for AGE [time]: collisions/s with the aged "
                         "numbering, renumbered, and random labels (best of --repeat)")
    ap.add_argument("--calendar", nargs="+", type=int, metavar="N",
                    help="ns per event of the event calendar alone (pop and 1.7 key updates)")
    ap.add_argument("--hint-accuracy", nargs="+", metavar="N:ETA",
                    help="elastic cases: how often the next-event prefetch names the next event")
    args = ap.parse_args()
    load = os.getloadavg()
    print(f"# evmd engine benchmark, {time.strftime('%Y-%m-%d %H:%M')}, "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, python {sys.version.split()[0]}, "
          f"CPU {cpu_model()}")
    if args.compile:
        for k, v in compile_times().items():
            print(f"start-up to first run, {k}: {v:.1f} s")
        return
    if args.prefetch_levels:
        for n, eta in _specs(args.prefetch_levels):
            res = prefetch_levels(n, eta)
            chosen = Simulation(case_config(n, eta, 1.0, 0.0)).prm.prefetch
            print(f"elastic N = {n} eta = {eta}: " + "  ".join(
                f"level {k} median {m:.3g} best {b:.3g}" for k, (m, b) in res.items())
                + f"  (chosen: {chosen})", flush=True)
        return
    if args.hint_accuracy:
        for n, eta in _specs(args.hint_accuracy):
            res = hint_accuracy(n, eta)
            print(f"elastic N = {n} eta = {eta}: next event named by the hint in " + ", ".join(
                f"{h:.1%} ({labels} labels; the second earliest event: {f:.1%})"
                for labels, (h, f) in res.items()), flush=True)
        return
    if args.random_labels:
        for n, eta in _specs(args.random_labels):
            best = random_labels(n, eta, args.repeat)
            print(f"elastic N = {n} eta = {eta}: Morton {best['Morton']:.3g}, random labels "
                  f"{best['random']:.3g} collisions/s, random / Morton "
                  f"{best['random'] / best['Morton']:.2f} (best of {args.repeat}, CPU time)",
                  flush=True)
        return
    if args.calendar:
        for n in args.calendar:
            print(f"calendar N = {n}: {calendar_cost(n):.0f} ns per event (pop + 1.7 updates, "
                  f"best of 3, CPU time)", flush=True)
        return
    if args.aged_labels:
        for spec in args.aged_labels:
            n, eta, age = spec.split(":")
            best = aged_labels(int(n), float(eta), float(age), args.repeat)
            print(f"elastic N = {n} eta = {eta} aged {age}: " + ", ".join(
                f"{k} {v:.3g}" for k, v in best.items())
                + f" collisions/s; renumbered / aged {best['renumbered'] / best['aged']:.2f} "
                  f"(best of {args.repeat}, CPU time)", flush=True)
        return
    if args.cases:
        for n, eta in _specs(args.cases):
            rate = best_of(n, eta, args.repeat)
            print(f"elastic N = {n} eta = {eta}: {rate:.3g} collisions/s "
                  f"(best of {args.repeat}, CPU time)", flush=True)
        return
    ns = [2000, 20000] if args.quick else [2000, 20000, 200000]
    cases = []
    for eta in (0.5, 0.7):
        for eps, gamma, label in ((1.0, 0.0, "elastic"), (0.9, 1.0, "eps0.9 g1 kicks")):
            for n in ns:
                cases.append((label, n, eta, case_config(n, eta, eps, gamma)))
    for n in ns[:2]:
        cases.append(("driven+intruder F=10", n, 0.7,
                      case_config(n, 0.7, 0.9, 1.0, intruder_force=10.0, boundary="periodic-x")))
    # the paper's density (compressed start states, evmd.init.packing); N = 20000
    for label, eps, gamma, force, boundary in (
            ("elastic", 1.0, 0.0, None, "periodic"),
            ("eps0.9 g1 kicks", 0.9, 1.0, None, "periodic"),
            ("driven+intruder F=10", 0.9, 1.0, 10.0, "periodic-x")):
        cases.append((label, 20000, 0.8, case_config(20000, 0.8, eps, gamma, force, boundary)))
    widths = [22, 7, 5, 9, 9, 8, 6, 6, 6, 6, 6, 6, 7, 8]
    print(fmt_row(["case", "N", "eta", "events/s", "coll/s", "ns/coll", "coll%", "cross%",
                   "stale%", "kick%", "force%", "wall%", "B/part", "vs N=2k"], widths))
    base = {}
    for label, n, eta, cfg in cases:
        sim, dt, d, mem = measure(cfg, args.events)
        ev = d["events"]
        share = {k: 100.0 * d[k] / ev for k in ("collisions", "cell_crossings", "stale_events",
                                                "kicks", "force_kicks", "wall_collisions")}
        ns_coll = 1e9 * dt / max(d["collisions"], 1)
        key = (label, eta)
        base.setdefault(key, ns_coll)
        print(fmt_row([label, n, eta, f"{ev / dt:.3g}", f"{d['collisions'] / dt:.3g}",
                       f"{ns_coll:.0f}", f"{share['collisions']:.0f}",
                       f"{share['cell_crossings']:.0f}", f"{share['stale_events']:.0f}",
                       f"{share['kicks']:.0f}", f"{share['force_kicks']:.0f}",
                       f"{share['wall_collisions']:.0f}", f"{mem:.0f}",
                       f"{ns_coll / base[key]:.2f}"], widths), flush=True)


if __name__ == "__main__":
    main()
