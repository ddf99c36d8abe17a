"""How much the collapse guard changes the temperature, against the guarded fraction.

    python docs/scripts/guard_effect.py                 # eps = 0.7, eta = 0.4, pair kicks, N = 400
    python docs/scripts/guard_effect.py --eps 0.5 --duration 100

A physics measurement (not a speed benchmark): the same driven steady state is run with
``collapse_guard = "none"`` (the reference: at these parameters it does not collapse) and
with the TC guard at growing ``tc_time``, so that a growing share of the collisions is made
elastic. The table gives the guarded fraction, the mean temperature with its blocking
standard error and its shift from the reference in units of the combined standard error.
docs/robustness.md uses it to justify the threshold above which the summary warns
(evmd.analysis.summary.GUARD_WARN_FRACTION).
"""

from __future__ import annotations

import argparse

import evmd
from evmd.analysis.summary import summarize
from evmd.jobs.ensemble import _InMemoryRun
from evmd.operations.sampler import ObservableRecorder


def measure(eps, eta, n, duration, guard, tc_time, seed):
    cfg = evmd.Config.from_dict({
        "system": {"n": n, "packing_fraction": eta},
        "dynamics": {"restitution": eps, "friction": 0.0, "collapse_guard": guard,
                     "tc_time": tc_time},
        "run": {"duration": duration, "equilibration": 0.1 * duration, "sample_interval": 0.05,
                "seed": seed}})
    sim = evmd.Simulation(cfg)
    rec = sim.add_operation(ObservableRecorder(cfg.run.sample_interval))
    sim.run(until=1.1 * duration)
    return summarize(_InMemoryRun(rec.arrays(), cfg, sim.counters, sim.wall_seconds,
                                  sim.derived.to_dict()))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--eps", type=float, default=0.7)
    ap.add_argument("--eta", type=float, default=0.4)
    ap.add_argument("--n", type=int, default=400)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--tc", type=float, nargs="*", default=[1e-5, 1e-3, 3e-3, 1e-2, 3e-2])
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    ref = measure(a.eps, a.eta, a.n, a.duration, "none", 0.0, a.seed)
    print(f"eps = {a.eps}, eta = {a.eta}, N = {a.n}, pair kicks, gamma = 0, duration "
          f"{a.duration}, seed {a.seed}; omega_E = {ref['enskog_frequency']:.4g}")
    print("| guard | tc_time | guarded fraction | T mean | T sem | (T - T_none)/T_none | shift / sem |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    t0, s0 = ref["temperature_mean"], ref["temperature_sem"]
    print(f"| none | - | 0 | {t0:.5g} | {s0:.2g} | 0 | 0 |")
    for tc in a.tc:
        s = measure(a.eps, a.eta, a.n, a.duration, "tc", tc, a.seed)
        t, e = s["temperature_mean"], s["temperature_sem"]
        print(f"| tc | {tc:g} | {s['guarded_fraction']:.3g} | {t:.5g} | {e:.2g} | "
              f"{(t - t0) / t0:+.3g} | {(t - t0) / (e * e + s0 * s0) ** 0.5:+.2g} |")


if __name__ == "__main__":
    main()
