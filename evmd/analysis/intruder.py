"""The pulled intruder: its velocity in the lab frame and relative to the fluid's drift, and
the stationarity check that decides where the measurement may start (paper Sec. 3.2: "the
final velocity of the intruder was measured after stationarity was attained").

Inputs are the sampled observables (evmd.operations.sampler): ``time`` [time],
``intruder_x`` (unwrapped) [R_s], ``intruder_vx`` [R_s/time], ``momentum_x`` (sum m v_x of
all particles, intruder included) [m_s R_s/time].

* lab velocity v_I: displacement over the window / its duration (the exact time average of
  v_x), sem from blocking the per-interval velocities (evmd.analysis.rate_estimate);
* fluid drift u(t) = (momentum_x - m_0 intruder_vx) / M_fluid: the centre-of-mass velocity
  of the fluid [R_s/time]. With friction and a periodic x axis the total momentum relaxes to
  F/gamma (Eq. 11), so the fluid drifts at about (F/gamma - m_0 v_I)/M_fluid;
* relative velocity v_I - u: the time mean of the per-interval intruder velocity minus the
  fluid drift at the interval's midpoint (mean of its two ends), blocking sem.

Stationarity (``stationarity``): the mean rate (or mean value) of parts of the window, each
with the sem it would have under stationarity (the blocking sem of the second half, scaled
by the square root of the length ratio: a blocking sem of a part with a transient in it would
absorb the transient). The window counts as stationary if (1) its two halves agree within
``z_max`` combined standard errors, (2) its first eighth agrees with the rest (a start-up
transient, which the halves dilute), and (3) a straight line through the means of 8 equal
blocks has a slope compatible with 0 within ``z_max`` of its error (a drift test: block
means longer than the correlation time are independent).
``stationary_start`` moves the start forward in steps until the rest of the window passes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evmd.analysis.fits import line_fit, weighted_least_squares
from evmd.analysis.statistics import Estimate, mean_sem, rate_estimate

Z_MAX = 3.0


def _window(obs, t_start, t_end=None):
    t = np.asarray(obs["time"], dtype=float)
    sel = t >= t_start - 1e-9
    if t_end is not None:
        sel &= t <= t_end + 1e-9
    if sel.sum() < 2:
        raise ValueError(f"the window t >= {t_start!r}"
                         + (f", t <= {t_end!r}" if t_end is not None else "")
                         + f" holds {int(sel.sum())} samples; at least 2 are needed "
                         f"(samples span {t[0]:.6g} .. {t[-1]:.6g})" if len(t) else "no samples")
    return sel


def intruder_velocity(obs: dict, t_start: float = 0.0, t_end: float | None = None) -> Estimate:
    """Mean intruder velocity v_x in the lab frame over [t_start, t_end] [R_s/time]."""
    sel = _window(obs, t_start, t_end)
    return rate_estimate(obs["intruder_x"][sel], obs["time"][sel])


def fluid_drift_series(obs: dict, intruder_mass: float, fluid_mass: float) -> np.ndarray:
    """u(t) = (momentum_x - m_0 intruder_vx) / M_fluid per sample [R_s/time]."""
    if not (fluid_mass > 0 and intruder_mass > 0):
        raise ValueError(f"masses must be > 0 [m_s], got intruder {intruder_mass!r}, "
                         f"fluid {fluid_mass!r}")
    return (np.asarray(obs["momentum_x"]) - intruder_mass * np.asarray(obs["intruder_vx"])) \
        / fluid_mass


def fluid_drift(obs: dict, intruder_mass: float, fluid_mass: float, t_start: float = 0.0,
                t_end: float | None = None) -> Estimate:
    """Time mean of the fluid's drift velocity u [R_s/time] with its blocking sem."""
    sel = _window(obs, t_start, t_end)
    return mean_sem(fluid_drift_series(obs, intruder_mass, fluid_mass)[sel])


def relative_velocity(obs: dict, intruder_mass: float, fluid_mass: float,
                      t_start: float = 0.0, t_end: float | None = None) -> Estimate:
    """Mean of v_I - u over the window [R_s/time] (module doc), blocking sem."""
    sel = _window(obs, t_start, t_end)
    t = np.asarray(obs["time"])[sel]
    x = np.asarray(obs["intruder_x"])[sel]
    u = fluid_drift_series(obs, intruder_mass, fluid_mass)[sel]
    rel = np.diff(x) / np.diff(t) - 0.5 * (u[1:] + u[:-1])
    est = mean_sem(rel)
    # the mean weighted by interval length, as the lab velocity (equal intervals: the same)
    dt = np.diff(t)
    return Estimate(float(np.sum(rel * dt) / dt.sum()), est.sem, est.n_blocks)


@dataclass
class Stationarity:
    first: Estimate
    """mean of the first half of the window"""
    second: Estimate
    """mean of the second half"""
    z_halves: float
    """|second - first| / combined sem"""
    z_start: float
    """|first block - the rest| / combined sem: a start-up transient"""
    slope: Estimate
    """slope of the block means against time [unit/time]"""
    z_slope: float
    """|slope| / its sem"""
    stationary: bool
    """every z below z_max"""
    t_start: float
    t_end: float


def _z(a: Estimate, b: Estimate) -> float:
    den = float(np.hypot(a.sem, b.sem))
    if den > 0:
        return abs(b.mean - a.mean) / den
    return 0.0 if a.mean == b.mean else float("inf")


def stationarity(time, values, cumulative: bool = False, z_max: float = Z_MAX,
                 blocks: int = 8, min_blocks: int = 8) -> Stationarity:
    """Is the window stationary (module doc)? Three tests, each passed if its z < ``z_max``:
    the two halves agree; the first of ``blocks`` equal blocks agrees with the rest (a
    start-up transient, which the halves dilute); the block means show no linear drift.
    ``values``: a series sampled at ``time`` [time]; ``cumulative``: it is a cumulative
    quantity (e.g. intruder_x) whose rate is tested (per-interval rates), else the values
    themselves (e.g. temperature)."""
    t = np.asarray(time, dtype=float)
    y = np.asarray(values, dtype=float)
    if len(t) != len(y):
        raise ValueError(f"time has {len(t)} samples but values {len(y)}")
    if cumulative:
        series = np.diff(y) / np.diff(t)
        ts = 0.5 * (t[1:] + t[:-1])
    else:
        series, ts = y, t
    if len(series) < 4 * blocks:
        raise ValueError(f"{len(series)} samples are too few for the stationarity test; "
                         f"at least {4 * blocks} are needed")
    # Under the null hypothesis (stationary) every part has the noise of the second half, so
    # the sem of a part of length L is that of the second half times sqrt(len_second / L).
    # (The blocking sem of a part holding a transient would absorb the transient itself.)
    h = len(series) // 2
    b = mean_sem(series[h:], min_blocks)
    scale = b.sem * np.sqrt(len(series) - h)
    a = Estimate(float(np.mean(series[:h])), float(scale / np.sqrt(h)), b.n_blocks)
    m = len(series) // blocks
    first = Estimate(float(np.mean(series[:m])), float(scale / np.sqrt(m)), b.n_blocks)
    rest = Estimate(float(np.mean(series[m:])), float(scale / np.sqrt(len(series) - m)),
                    b.n_blocks)
    bm = series[:m * blocks].reshape(blocks, m).mean(axis=1)
    bt = ts[:m * blocks].reshape(blocks, m).mean(axis=1)
    if scale > 0:  # block means with the null-hypothesis sem: a normal z, not Student's t
        fit = weighted_least_squares(np.c_[bt, np.ones(blocks)], bm,
                                     np.full(blocks, scale / np.sqrt(m)))
        slope = fit.estimate(0)
    else:
        slope = line_fit(bt, bm)[0]
    z_s = abs(slope.mean) / slope.sem if slope.sem > 0 else (0.0 if slope.mean == 0 else np.inf)
    z_h, z_0 = _z(a, b), _z(first, rest)
    return Stationarity(a, b, float(z_h), float(z_0), slope, float(z_s),
                        bool(z_h < z_max and z_0 < z_max and z_s < z_max),
                        float(t[0]), float(t[-1]))


def stationary_start(time, values, cumulative: bool = False, z_max: float = Z_MAX,
                     step: float = 0.1, max_fraction: float = 0.5, **kw) -> tuple[float, Stationarity]:
    """(t_start [time], its Stationarity): the first start among t0 + j step (t_end - t0),
    j = 0, 1, ..., up to ``max_fraction`` of the window, from which the rest of the window
    passes ``stationarity`` (starts that leave too few samples for the test are not tried).
    If none passes, the last candidate tried, with ``stationary`` False (the caller decides:
    run longer)."""
    t = np.asarray(time, dtype=float)
    y = np.asarray(values, dtype=float)
    t0, t1 = t[0], t[-1]
    res, t_res = None, t0
    need = 4 * kw.get("blocks", 8) + (1 if cumulative else 0)
    for j in range(round(max_fraction / step) + 1):
        ts = t0 + j * step * (t1 - t0)
        sel = t >= ts - 1e-9
        if res is not None and sel.sum() < need:
            break  # later starts leave too few samples for the test
        res, t_res = stationarity(t[sel], y[sel], cumulative, z_max, **kw), ts
        if res.stationary:
            return float(ts), res
    return float(t_res), res


@dataclass
class IntruderResults:
    t_start: float
    """start of the measurement window [time] (after equilibration and the stationarity
    check)"""
    stationarity: Stationarity
    velocity: Estimate
    """lab-frame v_I [R_s/time]"""
    fluid_drift: Estimate
    """u [R_s/time]"""
    relative_velocity: Estimate
    """v_I - u [R_s/time]"""
    force: float
    mobility: Estimate
    """v_I / F [time/m_s]"""


class IntruderAnalysis:
    """Intruder velocity of one run after a stationarity check.

        ia = IntruderAnalysis().compute("run_dir")   # or compute(obs, force=, intruder_mass=,
        ia.results.velocity, ia.results.stationarity.stationary    #   fluid_mass=, t_start=)

    The window starts at run.equilibration (from a run directory) or ``t_start``; with
    ``check=True`` it is moved forward by ``stationary_start`` on intruder_x.
    """

    def __init__(self, check: bool = True, z_max: float = Z_MAX):
        self.check = bool(check)
        self.z_max = float(z_max)
        self.results: IntruderResults | None = None

    def compute(self, run, force: float | None = None, intruder_mass: float | None = None,
                fluid_mass: float | None = None, t_start: float | None = None
                ) -> IntruderAnalysis:
        if isinstance(run, dict):
            obs = run
            if None in (force, intruder_mass, fluid_mass):
                raise ValueError("with observables give force, intruder_mass and fluid_mass")
            t0 = 0.0 if t_start is None else float(t_start)
        else:
            from evmd.init.placement import composition
            from evmd.io.runfile import RunData

            rd = run if hasattr(run, "observables") else RunData(run)
            obs, cfg = rd.observables, rd.config
            if "intruder_x" not in obs:
                raise ValueError(f"{getattr(rd, 'path', 'the run')} has no intruder")
            _, masses, species = composition(cfg)
            force = cfg.intruder.force if force is None else force
            intruder_mass = cfg.intruder.mass if intruder_mass is None else intruder_mass
            fluid_mass = float(masses[species != 2].sum()) if fluid_mass is None else fluid_mass
            t0 = (obs["time"][0] + cfg.run.equilibration) if t_start is None else float(t_start)
        sel = np.asarray(obs["time"]) >= t0 - 1e-9
        t, x = np.asarray(obs["time"])[sel], np.asarray(obs["intruder_x"])[sel]
        if self.check:
            ts, st = stationary_start(t, x, cumulative=True, z_max=self.z_max)
        else:
            ts, st = t0, stationarity(t, x, cumulative=True, z_max=self.z_max)
        v = intruder_velocity(obs, ts)
        mob = Estimate(v.mean / force, v.sem / abs(force), v.n_blocks) if force else \
            Estimate(float("nan"), float("nan"), 0)
        self.results = IntruderResults(ts, st, v, fluid_drift(obs, intruder_mass, fluid_mass, ts),
                                       relative_velocity(obs, intruder_mass, fluid_mass, ts),
                                       float(force), mob)
        return self
