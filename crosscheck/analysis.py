"""Analysis shared by both codes: the same functions get evmd's arrays and LAMMPS's.

Inputs are evmd's conventions: observables as dicts of 1-D arrays named as in
evmd.operations.sampler (time, temperature, intruder_x, ...) and frames as (time, positions (N, 2),
velocities (N, 2), masses (N,), species (N,)) in evmd's (x, z) axes.

* stationary temperature: time mean over t >= t_eq, sem by blocking (evmd.analysis.mean_sem);
* intruder velocity: displacement over the window / its duration, sem from blocking the
  per-interval velocities (evmd.analysis.rate_estimate, as `evmd summary`);
* momentum front: P_x(x) = sum of m v_x of the fluid disks in each x bin (the z average up to
  the factor 1/Lz); centre x_cm = sum x P / sum P and width Delta = sqrt(sum (x - x_cm)^2 P /
  sum P), both over the connected bins around the peak with P >= 10% of it; V_cm and V_br are the least-squares slopes of x_cm(t) and Delta(t) in a common time
  window; error bars from independent replicas.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evmd.analysis.statistics import Estimate, ensemble_mean, mean_sem, rate_estimate
from evmd.model.state import INTRUDER

FLOOR = 0.1


def window(obs: dict, t_start: float) -> np.ndarray:
    return obs["time"] >= t_start - 1e-9


def stationary_mean(obs: dict, name: str, t_start: float) -> Estimate:
    """Mean of observable ``name`` over t >= t_start with its blocking sem."""
    return mean_sem(obs[name][window(obs, t_start)])


def intruder_velocity(obs: dict, t_start: float) -> Estimate:
    """Mean intruder velocity v_x over t >= t_start [R_s/time]."""
    sel = window(obs, t_start)
    return rate_estimate(obs["intruder_x"][sel], obs["time"][sel])


def pooled(estimates) -> Estimate:
    """Combine independent estimates of one quantity (replicas): inverse-variance weights
    if all have a sem, else the ensemble mean of the values."""
    est = [e for e in estimates if np.isfinite(e.mean)]
    sems = np.array([e.sem for e in est])
    if len(est) == 1:
        return est[0]
    if np.all(np.isfinite(sems)) and np.all(sems > 0):
        w = 1.0 / sems**2
        return Estimate(float(np.sum(w * [e.mean for e in est]) / w.sum()),
                        float(1.0 / np.sqrt(w.sum())), len(est))
    return ensemble_mean([e.mean for e in est])


# ----------------------------------------------------------------------------- front
def momentum_profile(x, vx, masses, lx: float, bins: int, species=None):
    """(bin centres, P_x per bin) of the fluid disks (the intruder is left out: the front is
    the momentum the fluid carries) [R_s, m_s R_s/time]."""
    x = np.asarray(x, dtype=float)
    w = np.asarray(masses, dtype=float) * np.asarray(vx, dtype=float)
    if species is not None:
        keep = np.asarray(species) != INTRUDER
        x, w = x[keep], w[keep]
    edges = np.linspace(0.0, lx, bins + 1)
    p, _ = np.histogram(np.clip(x, 0.0, lx * (1 - 1e-15)), bins=edges, weights=w)
    return 0.5 * (edges[1:] + edges[:-1]), p


def front_moments(centres, profile, floor: float = FLOOR) -> tuple[float, float]:
    """(x_cm, Delta) of a momentum profile over the connected run of bins around the peak
    that hold at least ``floor`` x the peak value (thermal noise in far bins would otherwise
    dominate the second moment); nan if the profile has no positive peak."""
    p = np.asarray(profile, dtype=float)
    k = int(np.argmax(p))
    if not p[k] > 0:
        return float("nan"), float("nan")
    low = p < floor * p[k]
    left = np.flatnonzero(low[:k])
    right = np.flatnonzero(low[k:])
    lo = left[-1] + 1 if len(left) else 0
    hi = k + right[0] if len(right) else len(p)
    c, w = np.asarray(centres, dtype=float)[lo:hi], p[lo:hi]
    xc = float(np.sum(c * w) / w.sum())
    return xc, float(np.sqrt(np.sum((c - xc) ** 2 * w) / w.sum()))


@dataclass
class FrontTrack:
    """x_cm(t) and Delta(t) of one run, and the profiles they came from."""

    time: np.ndarray
    centre: np.ndarray
    width: np.ndarray
    centres: np.ndarray
    profiles: np.ndarray


def track_front(frames, lx: float, bins: int) -> FrontTrack:
    """Front centre and width for each frame (time, positions, velocities, masses, species)."""
    ts, xc, dw, prof = [], [], [], []
    c = None
    for t, pos, vel, m, sp in frames:
        c, p = momentum_profile(pos[:, 0], vel[:, 0], m, lx, bins, sp)
        a, b = front_moments(c, p)
        ts.append(t)
        xc.append(a)
        dw.append(b)
        prof.append(p)
    return FrontTrack(np.array(ts), np.array(xc), np.array(dw), c, np.array(prof))


def front_window(track: FrontTrack, lx: float, force: float, reach: float = 0.8,
                 start_fraction: float = 0.25) -> tuple[float, float]:
    """Fit window (t_lo, t_hi). The front has formed once the fluid carries at least half of
    the impulse F t given to the intruder; t_hi is the last time before its leading part
    (x_cm + 2 Delta) passes ``reach`` * lx (the far wall reflects it); t_lo = max(formation,
    start_fraction * t_hi). Computed once (from evmd) and used for both codes."""
    carried = track.profiles.sum(axis=1)
    lead = track.centre + 2.0 * track.width
    inside = np.isfinite(lead) & (lead < reach * lx)
    ok = np.flatnonzero((carried >= 0.5 * force * track.time) & (track.time > 0) & inside)
    if not len(ok):
        raise ValueError("no frame where the fluid carries half of the force impulse inside "
                         "the box: no front to fit")
    k0 = ok[0]
    out = np.flatnonzero(~inside[k0:])
    k1 = k0 + out[0] - 1 if len(out) else len(lead) - 1
    if k1 - k0 < 3:
        raise ValueError("the front reaches the far wall before it can be fitted: sample more "
                         "often or use a longer box")
    t_hi = float(track.time[k1])
    return max(float(track.time[k0]), start_fraction * t_hi), t_hi


def _slope(t, y) -> Estimate:
    sel = np.isfinite(y)
    t, y = t[sel], y[sel]
    if len(t) < 3:
        return Estimate(float("nan"), float("nan"), len(t))
    a = np.vstack([t, np.ones_like(t)]).T
    coef, res, *_ = np.linalg.lstsq(a, y, rcond=None)
    resid = y - a @ coef
    s2 = resid @ resid / (len(t) - 2)
    cov = s2 * np.linalg.inv(a.T @ a)
    return Estimate(float(coef[0]), float(np.sqrt(cov[0, 0])), len(t))


def front_speeds(track: FrontTrack, t_window) -> tuple[Estimate, Estimate]:
    """(V_cm, V_br): slopes of x_cm(t) and Delta(t) in the window [R_s/time]; the sem here is
    the least-squares one of a single run (residuals are correlated: use replicas)."""
    lo, hi = t_window
    sel = (track.time >= lo - 1e-9) & (track.time <= hi + 1e-9)
    return _slope(track.time[sel], track.centre[sel]), _slope(track.time[sel], track.width[sel])
