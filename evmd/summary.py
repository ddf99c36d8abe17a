"""Summary of a run: the numbers a user checks first, each mean with its standard error.

Averages use the samples with time >= run.equilibration (the stationary part). Methods:
* temperature_mean: mean of the sampled T, sem by blocking (evmd.analysis);
* collision_frequency: 2 x collisions / (N x time) over the window (each collision counts for
  both partners), sem from blocking the per-interval rates; compared with omega_E;
* compressibility_factor: Z = P A/(N T) with P A = N T + (1/2) d(sum sigma |dp|)/dt (collisional
  virial, 2D); periodic boxes only (walls add their own virial); sem from blocking the
  per-interval virial rate;
* intruder_velocity_mean: displacement of the intruder over the window divided by its
  duration (the exact time average of v_x), sem from blocking the per-interval mean velocities;
  mobility = velocity / F;
* energy_relative_drift: max |E(t) - E(0)|/E(0); only for conservative runs (eps = 1,
  gamma = 0, no kicks, no force, elastic walls), else null.
"""

from __future__ import annotations

import math

import numpy as np

from .analysis import mean_sem, rate_estimate


def summarize(run) -> dict:
    """Summary dict of a RunData (or anything with .observables, .config, .counters,
    .wall_seconds, .derived)."""
    obs = run.observables
    cfg = run.config
    der = run.derived
    t = obs["time"]
    sel = t >= cfg.run.equilibration - 1e-12
    n = int(der["n_particles"])
    out = {
        "time": float(t[-1]) if len(t) else 0.0,
        "samples": int(len(t)),
        "stationary_samples": int(sel.sum()),
        "events": int(run.counters.get("events", 0)),
        "collisions": int(run.counters.get("collisions", 0)),
        "wall_seconds": float(run.wall_seconds),
    }
    out["events_per_second"] = out["events"] / out["wall_seconds"] if out["wall_seconds"] else None
    if out["collisions"]:
        out["guarded_fraction"] = run.counters.get("guarded_collisions", 0) / out["collisions"]
    ts, tw = t[sel], obs["temperature"][sel]
    est = mean_sem(tw)
    out["temperature_mean"], out["temperature_sem"] = est.mean, est.sem
    out["temperature_target"] = cfg.driving.temperature
    for sp in ("small", "big"):
        e = mean_sem(obs[f"temperature_{sp}"][sel])
        out[f"temperature_{sp}_mean"], out[f"temperature_{sp}_sem"] = e.mean, e.sem
    if sel.sum() >= 2:
        cf = rate_estimate(obs["collisions"][sel], ts)
        out["collision_frequency"] = 2.0 * cf.mean / n
        out["collision_frequency_sem"] = 2.0 * cf.sem / n
        out["enskog_frequency"] = der.get("enskog_frequency")
        if cfg.system.boundary == "periodic":
            vr = rate_estimate(obs["virial"][sel], ts)
            nt = n * est.mean
            out["compressibility_factor"] = 1.0 + 0.5 * vr.mean / nt
            out["compressibility_factor_sem"] = 0.5 * vr.sem / nt
        else:
            out["compressibility_factor"] = None
            out["compressibility_factor_sem"] = None
    e = obs["kinetic_energy"]
    conservative = (cfg.dynamics.restitution == 1.0 and cfg.dynamics.friction == 0.0
                    and der.get("kick_kind") == "none"
                    and (cfg.system.boundary == "periodic" or cfg.dynamics.wall_restitution == 1.0)
                    and not (cfg.intruder.enabled and cfg.intruder.force != 0.0))
    out["energy_relative_drift"] = (float(np.max(np.abs(e - e[0])) / e[0])
                                    if conservative and len(e) else None)
    out["min_gap"] = float(np.min(obs["min_gap"])) if len(obs["min_gap"]) else None
    if "intruder_x" in obs and sel.sum() >= 2:
        v = rate_estimate(obs["intruder_x"][sel], ts)
        out["intruder_velocity_mean"], out["intruder_velocity_sem"] = v.mean, v.sem
        f = cfg.intruder.force
        out["intruder_force"] = f
        if f != 0:
            out["mobility"] = v.mean / f
            out["mobility_sem"] = v.sem / abs(f)
        if cfg.dynamics.friction > 0:
            out["intruder_free_velocity"] = f / (cfg.intruder.mass * cfg.dynamics.friction)
    for k in ("kick_amplitude", "kick_frequency", "enskog_frequency", "packing_fraction"):
        if k in der:
            out[k] = der[k]
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in out.items()}


def format_table(summary: dict) -> str:
    """Human-readable two-column table, means shown with their sem."""
    rows = []
    skip = set()
    for k, v in summary.items():
        if k in skip or k.endswith("_sem"):
            continue
        sem_key = k.replace("_mean", "") + "_sem" if k.endswith("_mean") else k + "_sem"
        if sem_key in summary and summary[sem_key] is not None and v is not None:
            rows.append((k, f"{v:.6g} +- {summary[sem_key]:.2g}"))
        elif isinstance(v, float):
            rows.append((k, f"{v:.6g}"))
        else:
            rows.append((k, str(v)))
    w = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{w}}  {v}" for k, v in rows)
