"""The pulled intruder: exact constant force against the paper's force kicks (one core).

    python benchmarks/bench_exact_force.py                 # N = 2000 and 20000, F = 10, 1e3, 1e5
    python benchmarks/bench_exact_force.py --n 2000 --duration 2 --forces 10 1e5

Each N: one dense start state at packing fraction 0.8 (Lubachevsky-Stillinger compression,
as `evmd prepare` / [packing] make it; built once and shared), the paper's setting (gamma = 1,
eps = 0.9, periodic-x, aspect ratio 1:2, kicks at f_dr = omega_E). For each force both models
start from that state, run a warm-up of --warmup time units (the intruder reaches its
stationary speed), then are timed (CPU time of this process, compilation excluded) to the same
physical time --duration. Reported: CPU seconds to the fixed time, collisions per CPU second,
events, the share of force kicks (kicks model) or of pressed-contact impulses (exact model,
intruder.pressed_contacts = "impulses"), and the speed-up kicks/exact of the time to
solution; --bounce adds the exact model with the force continuous in pressed contacts too.
"""

from __future__ import annotations

import argparse
import os
import time

from _host import cpu_model
from evmd import Simulation


def config(n, force, model, eta=0.8):
    """model: kicks | exact | exact-bounce (pressed_contacts = "bounce")."""
    it = {"enabled": True, "force": force, "force_model": model.split("-")[0]}
    if model == "exact-bounce":
        it["pressed_contacts"] = "bounce"
    return {"system": {"n": n, "packing_fraction": eta, "boundary": "periodic-x",
                       "aspect_ratio": 0.5},
            "dynamics": {"restitution": 0.9, "friction": 1.0},
            "intruder": it, "run": {"seed": 1}}


def timed(cfg, state, warmup, duration):
    sim = Simulation(cfg, state=state)
    sim.run(duration=warmup)
    c0 = sim.counters
    t0 = time.process_time()
    sim.run(duration=duration)
    cpu = time.process_time() - t0
    c = sim.counters
    d = {k: c[k] - c0[k] for k in ("events", "collisions", "force_kicks", "pressed_kicks")}
    return cpu, d


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[2000, 20000])
    ap.add_argument("--forces", type=float, nargs="+", default=[10.0, 1e3, 1e5])
    ap.add_argument("--warmup", type=float, default=0.5, help="[time] before timing")
    ap.add_argument("--duration", type=float, default=1.0, help="[time] timed")
    ap.add_argument("--bounce", action="store_true", help="also the exact model with "
                    'pressed_contacts = "bounce"')
    args = ap.parse_args()
    print(f"CPU: {cpu_model()}; load average {os.getloadavg()[0]:.2f}; "
          f"eta = 0.8, gamma = 1, eps = 0.9, periodic-x 1:2; kicks every 1e-4/omega_E; "
          f"warm-up {args.warmup:g}, timed {args.duration:g} time units")
    print(f"{'N':>6} {'F':>7} {'model':>12} {'CPU s':>8} {'coll/CPU s':>11} {'events':>10} "
          f"{'force kicks':>11} {'kicks/exact':>11}")
    models = ("kicks", "exact", "exact-bounce") if args.bounce else ("kicks", "exact")
    for n in args.n:
        t0 = time.perf_counter()
        state = Simulation(config(n, args.forces[0], "exact")).state  # LS compression
        prep = time.perf_counter() - t0
        print(f"# N = {n}: dense state prepared in {prep:.0f} s (packing fraction "
              f"{state.packing_fraction:.4f})", flush=True)
        Simulation(config(n, 1.0, "exact"), state=state).run(duration=1e-3)  # compile both
        Simulation(config(n, 1.0, "kicks"), state=state).run(duration=1e-3)
        for f in args.forces:
            res = {}
            for model in models:
                cpu, d = timed(config(n, f, model), state, args.warmup, args.duration)
                res[model] = cpu
                share = (d["force_kicks"] + d["pressed_kicks"]) / max(d["events"], 1)
                ratio = f"{res['kicks'] / cpu:11.2f}" if model != "kicks" else ""
                print(f"{n:>6} {f:>7.0e} {model:>12} {cpu:>8.2f} {d['collisions'] / cpu:>11.3e} "
                      f"{d['events']:>10} {share:>10.1%} {ratio}", flush=True)


if __name__ == "__main__":
    main()
