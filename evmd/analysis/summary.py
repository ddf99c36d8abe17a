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

from evmd.analysis.statistics import mean_sem, rate_estimate

GUARD_WARN_FRACTION = 0.005
"""guarded_fraction above which the summary warns: the collapse guard (collisions made elastic)
measurably shifts the temperature there; measured with docs/scripts/guard_effect.py, see
docs/robustness.md ("The collapse guard")"""

# unit and meaning of every key summarize() can return (the *_sem keys: the same unit)
KEYS = {
    "complete": ("", "whether the run reached its end time (else in progress or stopped: its "
                     "data end at the last checkpoint; `evmd resume DIR` continues it)"),
    "checkpoint_time": ("time", "simulated time the stored data reach (the last checkpoint)"),
    "target": ("time", "end time of the run"),
    "note": ("", "what an incomplete run holds, in words"),
    "warning": ("", "what in the run may be silently wrong (a large guarded_fraction)"),
    "time": ("time", "time of the last sample"),
    "samples": ("", "samples of the observables"),
    "stationary_samples": ("", "samples at t >= run.equilibration, used for the means"),
    "events": ("", "events of the whole run"),
    "collisions": ("", "pair collisions of the whole run"),
    "wall_seconds": ("s", "wall time inside the event loop (compilation and Python excluded)"),
    "events_per_second": ("1/s", "events / wall_seconds"),
    "guarded_fraction": ("", "share of the collisions made elastic by the collapse guard"),
    "temperature_mean": ("m_s R_s^2/time^2", "granular temperature T = sum m v^2 / (2 N)"),
    "temperature_target": ("m_s R_s^2/time^2", "driving.temperature"),
    "temperature_small_mean": ("m_s R_s^2/time^2", "T of the small disks"),
    "temperature_big_mean": ("m_s R_s^2/time^2", "T of the big disks"),
    "collision_frequency": ("1/time", "collisions per particle per unit time (x2 for the pair)"),
    "enskog_frequency": ("1/time", "omega_E of Enskog theory"),
    "compressibility_factor": ("", "Z = P A / (N T), collisional virial"),
    "energy_relative_drift": ("", "max |E(t) - E(0)| / E(0)"),
    "min_gap": ("", "smallest (r_ij - sigma_ij) / sigma_ij over the samples"),
    "intruder_velocity_mean": ("R_s/time", "mean x-velocity of the intruder"),
    "intruder_force": ("m_s R_s/time^2", "intruder.force"),
    "intruder_force_model": ("", 'how the force acted: "exact" (integrated exactly) or "kicks" '
                                 "(F Delta t every intruder_kick_interval, Eq. 3)"),
    "intruder_kick_interval": ("time", "Delta t of the force kicks"),
    "intruder_pressed_interval": ("time", 'force_model = "exact": Delta t of the impulses '
                                          "F Delta t in pressed contacts"),
    "intruder_pressed_contacts": ("", "contacts the force pressed (they took it as impulses)"),
    "intruder_pressed_kicks": ("", "impulses F Delta t given in pressed contacts"),
    "mobility": ("time/m_s", "intruder_velocity_mean / intruder_force"),
    "intruder_free_velocity": ("R_s/time", "F / (m_0 gamma): the intruder alone in friction"),
    "kick_amplitude": ("m_s R_s/time", "p_dr of Eq. 7"),
    "kick_frequency": ("1/time", "f_dr, kicks per particle per unit time"),
    "packing_fraction": ("", "packing fraction of the box"),
}

# shown next to the value in format_table: what a reader could take for something else
NOTES = {
    "wall_seconds": "inside the event loop: compilation, sampling and output excluded",
}

# why a key is null (None) when it is
NOT_APPLICABLE = {
    "compressibility_factor": "periodic boxes only (walls add a virial of their own)",
    "energy_relative_drift": "conservative runs only (eps = 1, gamma = 0, no kicks or force)",
    "events_per_second": "no time in the event loop",
    "collision_frequency": "fewer than two stationary samples",
    "guarded_fraction": "no collisions yet",
    "time": "no samples stored yet",
    "intruder_force_model": "no force on the intruder",
    "intruder_kick_interval": 'force_model = "exact": no force kicks',
    "intruder_pressed_interval": 'force_model = "kicks" or pressed_contacts = "bounce"',
}


def sem_key(key: str) -> str:
    """The key of the standard error of ``key``: temperature_mean -> temperature_sem,
    mobility -> mobility_sem."""
    return key[:-len("_mean")] + "_sem" if key.endswith("_mean") else key + "_sem"


def summarize(run) -> dict:
    """Summary dict of a RunData (or anything with .observables, .config, .counters,
    .wall_seconds, .derived): the keys of ``KEYS`` (units and meanings there), means with
    their standard errors in ``*_sem``; None where a key does not apply (``NOT_APPLICABLE``).

    Works on runs in progress and on stopped runs (Ctrl-C, watchdog, full disk), also with no
    stored sample at all: ``complete``, ``checkpoint_time`` and ``target`` say what is there,
    ``note`` says it in words, and only the keys that need no sample are given."""
    obs = run.observables
    cfg = run.config
    der = run.derived
    t = np.asarray(obs.get("time", ()), dtype=float)
    n = int(der["n_particles"])
    complete = bool(getattr(run, "complete", True))
    out = {
        "complete": complete,
        "checkpoint_time": float(getattr(run, "time", t[-1] if len(t) else 0.0)),
        "target": float(getattr(run, "target", math.nan)),
    }
    if not complete:
        out["note"] = (f"incomplete run (in progress or stopped): data up to its last checkpoint, "
                       f"t = {out['checkpoint_time']:.6g} of {out['target']:.6g}, "
                       f"{len(t)} sample(s)")
    out.update({
        "time": float(t[-1]) if len(t) else None,
        "samples": int(len(t)),
        "stationary_samples": int(np.sum(t >= cfg.run.equilibration - 1e-12)),
        "events": int(run.counters.get("events", 0)),
        "collisions": int(run.counters.get("collisions", 0)),
        "wall_seconds": float(run.wall_seconds),
    })
    out["events_per_second"] = out["events"] / out["wall_seconds"] if out["wall_seconds"] else None
    out["guarded_fraction"] = (run.counters.get("guarded_collisions", 0) / out["collisions"]
                               if out["collisions"] else None)
    f = out["guarded_fraction"]
    if f is not None and f > GUARD_WARN_FRACTION:
        out["warning"] = (f"guarded_fraction = {f:.3g} > {GUARD_WARN_FRACTION:g}: the collapse "
                          f"guard made that share of the collisions elastic, which shifts the "
                          f"temperature measurably (docs/robustness.md); use a smaller "
                          f"dynamics.tc_time (now {cfg.dynamics.tc_time:g}) or a larger "
                          f"restitution")
    out["temperature_target"] = cfg.driving.temperature
    if len(t):
        _sample_means(out, obs, cfg, der, t, n)
    if out.get("intruder_pressed_interval") is not None:
        out["intruder_pressed_contacts"] = int(run.counters.get("pressed_contacts", 0))
        out["intruder_pressed_kicks"] = int(run.counters.get("pressed_kicks", 0))
    for k in ("kick_amplitude", "kick_frequency", "enskog_frequency", "packing_fraction"):
        if k in der:
            out[k] = der[k]
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in out.items()}


def _sample_means(out, obs, cfg, der, t, n):
    """The keys that need samples (at least one; rates at least two stationary ones)."""
    sel = t >= cfg.run.equilibration - 1e-12
    ts, tw = t[sel], obs["temperature"][sel]
    est = mean_sem(tw)
    out["temperature_mean"], out["temperature_sem"] = est.mean, est.sem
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
        # from the derived quantities stored with the run (runs of evmd before the exact model
        # have no intruder.force_model in their config, and used kicks)
        dt = der.get("force_interval")
        kicks = dt is not None and math.isfinite(float(dt))
        out["intruder_force_model"] = "kicks" if kicks else ("exact" if f != 0 else None)
        out["intruder_kick_interval"] = float(dt) if kicks else None
        pdt = der.get("pressed_interval")
        pressed = pdt is not None and math.isfinite(float(pdt))
        # exact force: the impulse interval of pressed contacts, and how many there were
        out["intruder_pressed_interval"] = float(pdt) if pressed else None
        if f != 0:
            out["mobility"] = v.mean / f
            out["mobility_sem"] = v.sem / abs(f)
        if cfg.dynamics.friction > 0:
            out["intruder_free_velocity"] = f / (cfg.intruder.mass * cfg.dynamics.friction)


def format_table(summary: dict) -> str:
    """Human-readable table: key, value (means with their sem), [unit]; a key that does not
    apply says why."""
    rows = []
    for k, v in summary.items():
        if k.endswith("_sem"):
            continue
        sk = sem_key(k)
        if sk in summary and summary[sk] is not None and v is not None:
            text = f"{v:.6g} +- {summary[sk]:.2g}"
        elif v is None:
            text = f"n/a: {NOT_APPLICABLE[k]}" if k in NOT_APPLICABLE else "n/a"
        elif isinstance(v, float):
            text = f"{v:.6g}"
        else:
            text = str(v)
        unit = KEYS.get(k, ("", ""))[0]
        unit = f"[{unit}]" if unit and v is not None else ""
        rows.append((k, text, f"{unit} {NOTES[k]}" if k in NOTES else unit))
    w = max(len(k) for k, _, _ in rows)
    wv = max(len(t) for _, t, u in rows if u) if any(u for _, _, u in rows) else 0
    return "\n".join(f"{k:<{w}}  {t:<{wv}}  {u}".rstrip() for k, t, u in rows)
