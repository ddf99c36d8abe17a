"""Analysis shared by both codes: the same functions get evmd's arrays and LAMMPS's.

Inputs are evmd's conventions: observables as dicts of 1-D arrays named as in
evmd.operations.sampler (time, temperature, intruder_x, ...) and frames as (time, positions (N, 2),
velocities (N, 2), masses (N,), species (N,)) in evmd's (x, z) axes.

* stationary temperature: time mean over t >= t_eq, sem by blocking (evmd.analysis.mean_sem);
* intruder velocity: displacement over the window / its duration, sem from blocking the
  per-interval velocities (evmd.analysis.rate_estimate, as `evmd summary`);
* momentum front: evmd.analysis.front (profiles from evmd.analysis.profiles): P_x(x) = sum
  of m v_x of the fluid disks in each x bin; centre x_cm = sum x P / sum P and width Delta =
  sqrt(sum (x - x_cm)^2 P / sum P), both over the connected bins around the peak with P >= 10%
  of it; V_cm and V_br are the least-squares slopes of x_cm(t) and Delta(t) in a common time
  window; error bars from independent replicas. The other front definitions
  (evmd.analysis.front.FrontAnalysis) apply to both codes' frames alike.
"""

from __future__ import annotations

import numpy as np

from evmd.analysis.front import (  # noqa: F401  (the front analysis is evmd's)
    FLOOR,
    FrontTrack,
    front_moments,
    front_speeds,
    front_window,
    track_front,
)
from evmd.analysis.intruder import intruder_velocity as _intruder_velocity
from evmd.analysis.profiles import momentum_profile  # noqa: F401
from evmd.analysis.statistics import Estimate, ensemble_mean, mean_sem


def window(obs: dict, t_start: float) -> np.ndarray:
    return obs["time"] >= t_start - 1e-9


def stationary_mean(obs: dict, name: str, t_start: float) -> Estimate:
    """Mean of observable ``name`` over t >= t_start with its blocking sem."""
    return mean_sem(obs[name][window(obs, t_start)])


def intruder_velocity(obs: dict, t_start: float) -> Estimate:
    """Mean intruder velocity v_x over t >= t_start [R_s/time] (nan with fewer than two
    samples there)."""
    try:
        return _intruder_velocity(obs, t_start)
    except ValueError:
        return Estimate(float("nan"), float("nan"), 0)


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
