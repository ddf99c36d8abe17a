"""Force-velocity relation v(F) of the intruder (paper Sec. 4.2, Figs. 3-6): the mobility of
the linear regime, the power law of the strong-force regime, the crossover, the scaling.

Inputs are arrays over forces at one state point: F [m_s R_s/time^2], the ensemble-mean
intruder velocity v [R_s/time] and its standard error (from independent members). Fits are
weighted least squares with these standard errors (evmd.analysis.fits): the parameter errors
are the ones the error bars imply, and chi^2 with its p-value tests the model.

* linear regime (Eq. 12, v = mu F): ``linear_mobility`` fits v = mu F (through the origin) to
  the forces F <= f_max; mobility mu [time/m_s] with its sem; linearity test: the chi^2
  p-value of that fit, and the curvature c of v = mu F + c F^2 with its z-score (|z| < 3: no
  detectable curvature). ``linear_regime`` takes the largest set of smallest forces for which
  the proportional fit passes (p >= p_min = 0.01 and no curvature).
* strong-force regime (v ~ F^beta): ``power_law`` fits log v = log A + beta log F with
  sigma_log v = sem/v (first order; keep sem/v small) to the forces F >= f_min;
  ``strong_force_regime`` takes the largest set of largest forces for which the fit keeps
  p >= p_min.
* crossover F_x where mu F_x = A F_x^beta, F_x = (A/mu)^(1/(1 - beta)), error propagated
  from the two (independent: disjoint points) fits; v_x = mu F_x, to be compared with the
  thermal velocity v_th = sqrt(2 T / m_0) (paper: ~0.7 at T = 1).
* the paper's scaling (Fig. 5): v / v_dr against F / (v_dr^2 eta^(1/2)), v_dr = p_dr/m_eff.

With few members per point (8 at the medium scale) each point's sem is itself uncertain by
~27% (7 degrees of freedom), and a point whose members happen to agree gets a tiny sem and
pulls a weighted fit. ``pooled_sem`` replaces the per-point sems of one state point by a
smooth error model fitted to all of them by maximum likelihood, var(v) = a + b F^c (thermal
scatter plus a part growing with the drive). The members of one campaign share their seed
and start state across forces (common random numbers), so the points of one state point are
correlated and the fit's sem, which assumes independent points, is not the mobility's error:
``member_mobility`` fits each member's own v_k(F) with the same weights and takes the mean
and sem of the member slopes mu_k, which carries that correlation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from evmd.analysis.fits import weighted_least_squares
from evmd.analysis.statistics import Estimate, ensemble_mean

P_MIN = 0.01
Z_CURVATURE = 3.0


def _arrays(force, v, v_sem):
    f = np.asarray(force, dtype=float)
    v = np.asarray(v, dtype=float)
    s = np.asarray(v_sem, dtype=float)
    if not (f.shape == v.shape == s.shape) or f.ndim != 1:
        raise ValueError(f"force, v and v_sem must be 1-D of one length, got shapes "
                         f"{f.shape}, {v.shape}, {s.shape}")
    ok = np.isfinite(f) & np.isfinite(v) & np.isfinite(s) & (s > 0)
    order = np.argsort(f[ok])
    return f[ok][order], v[ok][order], s[ok][order]


@dataclass
class LinearFit:
    mobility: Estimate
    """mu of v = mu F [time/m_s]"""
    chi2: float
    dof: int
    p_value: float
    """of the proportional fit: small means v(F) is not linear over these forces"""
    curvature: Estimate
    """c of v = mu F + c F^2 [R_s time^3/m_s^2] (nan with fewer than 3 forces)"""
    curvature_z: float
    linear: bool
    """p_value >= p_min and |curvature_z| < 3"""
    f_max: float
    """largest force used [m_s R_s/time^2]"""
    n: int


def linear_mobility(force, v, v_sem, f_max: float | None = None,
                    p_min: float = P_MIN) -> LinearFit:
    """Mobility of v = mu F over the forces <= ``f_max`` (all if None) with the linearity test
    (module doc)."""
    f, y, s = _arrays(force, v, v_sem)
    if f_max is not None:
        keep = f <= f_max * (1 + 1e-12)
        f, y, s = f[keep], y[keep], s[keep]
    if len(f) < 1:
        raise ValueError(f"no force <= f_max = {f_max!r} with a finite velocity and sem")
    fit = weighted_least_squares(f[:, None], y, s)
    if len(f) >= 3:
        q = weighted_least_squares(np.c_[f, f * f], y, s)
        curv = q.estimate(1)
        cz = curv.mean / curv.sem if curv.sem > 0 else float("nan")
    else:
        curv, cz = Estimate(float("nan"), float("nan"), len(f)), float("nan")
    p = fit.p_value
    linear = bool((not np.isfinite(p) or p >= p_min) and (not np.isfinite(cz) or abs(cz) < Z_CURVATURE))
    return LinearFit(fit.estimate(0), fit.chi2, fit.dof, p, curv, float(cz), linear,
                     float(f[-1]), len(f))


def linear_regime(force, v, v_sem, p_min: float = P_MIN, min_points: int = 2) -> LinearFit:
    """The proportional fit over the largest set of smallest forces that is linear (p >= p_min
    and no significant curvature); at least ``min_points`` forces (if no set passes, the fit
    over those, with ``linear`` False)."""
    f, y, s = _arrays(force, v, v_sem)
    if len(f) < min_points:
        raise ValueError(f"{len(f)} forces with a finite velocity and sem; need {min_points}")
    best = linear_mobility(f[:min_points], y[:min_points], s[:min_points], p_min=p_min)
    for k in range(min_points + 1, len(f) + 1):  # the largest passing set, not the first
        fit = linear_mobility(f[:k], y[:k], s[:k], p_min=p_min)  # failure: one outlier would
        if fit.linear:                                          # stop a greedy search early
            best = fit
    return best


POOLED_EXPONENT = (0.0, 4.0)
"""bounds of c in the error model var = a + b F^c"""


def pooled_sem(force, v_sem, members) -> np.ndarray:
    """The sem of each point from the error model var = a + b F^c (a, b > 0, 0 <= c <= 4: a
    thermal floor plus a scatter growing with the drive as a power of F) fitted to the member
    variances S_k^2 = n_k sem_k^2 of all points of one state point (module doc); ``members``
    n_k per point (an int for all). The fit is maximum likelihood: (n_k - 1) S_k^2 / var_k is
    chi^2 with n_k - 1 degrees of freedom, so it minimises sum (n_k - 1) (S_k^2/var_k +
    log var_k). Returns sqrt((a + b F^c)/n_k); the input sems where fewer than three points
    have a finite sem and n_k >= 2 (three parameters)."""
    from scipy.optimize import minimize

    f = np.asarray(force, dtype=float)
    s = np.asarray(v_sem, dtype=float)
    n = np.broadcast_to(np.asarray(members, dtype=float), f.shape)
    ok = np.isfinite(f) & (f > 0) & np.isfinite(s) & (s > 0) & (n >= 2)
    if ok.sum() < 3:
        return s.copy()
    scale = float(np.mean(n[ok] * s[ok] ** 2))  # fit in units of the mean variance
    var, dof = n[ok] * s[ok] ** 2 / scale, n[ok] - 1.0
    lf = np.log(f[ok] / np.max(f[ok]))  # F^c = exp(c lf) <= 1: no overflow

    def nll(p):
        ea, eb, c = np.exp(p[0]), np.exp(p[1]), p[2]
        pw = np.exp(c * lf)
        m = ea + eb * pw
        r = var / m
        g_m = dof * (1.0 - r) / m  # d nll / d m
        return float(np.sum(dof * (r + np.log(m)))), np.array(
            [np.sum(g_m * ea), np.sum(g_m * eb * pw), np.sum(g_m * eb * pw * lf)])

    best = None
    for c0 in (0.5, 1.0, 2.0, 3.0):  # the likelihood is not convex in c: a few starts
        r = minimize(nll, [np.log(np.min(var)), np.log(np.max(var)), c0], jac=True,
                     method="L-BFGS-B", bounds=[(-60, 10), (-60, 10), POOLED_EXPONENT],
                     options={"gtol": 1e-12, "ftol": 1e-15, "maxiter": 1000})
        if best is None or r.fun < best.fun:
            best = r
    ea, eb, c = np.exp(best.x[0]), np.exp(best.x[1]), best.x[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        model = scale * (ea + eb * np.exp(c * np.log(f / np.max(f[ok]))))
        out = np.sqrt(model / n)
    return np.where(np.isfinite(out) & (out > 0), out, s)


def member_mobility(force, velocities, v_sem, f_max: float) -> Estimate:
    """The mobility's mean and error from the members' own slopes (module doc):
    ``velocities`` (K members, n forces), nan where a member is missing; ``v_sem`` (n,) the
    weights' sems (the error model's); the forces <= ``f_max``. mu_k = sum(F v_k/s^2) /
    sum(F^2/s^2) over the forces member k has; mean and sem over the K members. With every
    member at every force the mean equals the weighted fit of the ensemble-mean points."""
    f = np.asarray(force, dtype=float)
    v = np.atleast_2d(np.asarray(velocities, dtype=float))
    s = np.asarray(v_sem, dtype=float)
    if v.shape[1] != len(f) or len(s) != len(f):
        raise ValueError(f"velocities must be (members, {len(f)}) and v_sem ({len(f)},); got "
                         f"{v.shape} and {s.shape}")
    use = (f <= f_max * (1 + 1e-12)) & np.isfinite(s) & (s > 0)
    mus = []
    for vk in v:
        k = use & np.isfinite(vk)
        if k.any():
            w = f[k] ** 2 / s[k] ** 2
            mus.append(float(np.sum(f[k] * vk[k] / s[k] ** 2) / np.sum(w)))
    return ensemble_mean(mus)


def window_systematic(force, v, v_sem, velocities, f_max: float, p_min: float = P_MIN,
                      min_points: int = 2) -> float:
    """Half the range of the member mobility (member_mobility) over the windows of smallest
    forces, from ``min_points`` forces up to ``f_max``, whose proportional fit passes the
    linearity test (linear_mobility: p >= p_min, no significant curvature), the window of
    f_max itself included [time/m_s]: the part of the mobility that the choice of window
    decides, which the members' sem does not carry (v/F is not constant inside a "linear"
    regime). 0 when one window is admissible. ``force``, ``v``, ``v_sem``: the state
    point's sorted forces, mean velocities and the error model's sems; ``velocities``
    (K members, n forces)."""
    f, y, s = _arrays(force, v, v_sem)
    f0, v0, s0 = (np.asarray(x, dtype=float) for x in (force, v, v_sem))
    ok = np.isfinite(f0) & np.isfinite(v0) & np.isfinite(s0) & (s0 > 0)
    vel = np.atleast_2d(np.asarray(velocities, dtype=float))[:, ok][:, np.argsort(f0[ok])]
    mus = [member_mobility(f, vel, s, f_max).mean]
    for k in range(min_points, len(f) + 1):
        if f[k - 1] >= f_max * (1 - 1e-12):
            break
        if linear_mobility(f[:k], y[:k], s[:k], p_min=p_min).linear:
            mus.append(member_mobility(f, vel, s, f[k - 1]).mean)
    mus = [m for m in mus if np.isfinite(m)]
    return 0.5 * (max(mus) - min(mus)) if mus else float("nan")


@dataclass
class PowerLawFit:
    beta: Estimate
    """exponent of v = A F^beta"""
    log_prefactor: Estimate
    """log A (natural log; A in R_s/time at F = 1)"""
    cov: np.ndarray
    """(2, 2) covariance of (log A, beta)"""
    chi2: float
    dof: int
    p_value: float
    f_min: float
    f_max: float
    n: int

    @property
    def prefactor(self) -> float:
        return math.exp(self.log_prefactor.mean)

    def __call__(self, force):
        return np.exp(self.log_prefactor.mean) * np.asarray(force, dtype=float) ** self.beta.mean


def power_law(force, v, v_sem, f_min: float | None = None,
              f_max: float | None = None) -> PowerLawFit:
    """Weighted fit of log v = log A + beta log F over f_min <= F <= f_max, with the error of
    log v taken as sem/v (module doc). Needs at least 2 forces with v > 0."""
    f, y, s = _arrays(force, v, v_sem)
    keep = y > 0
    if f_min is not None:
        keep &= f >= f_min * (1 - 1e-12)
    if f_max is not None:
        keep &= f <= f_max * (1 + 1e-12)
    f, y, s = f[keep], y[keep], s[keep]
    if len(f) < 2 or np.any(f <= 0):
        raise ValueError(f"a power law needs at least 2 forces > 0 with v > 0 in the range, "
                         f"got {len(f)}")
    fit = weighted_least_squares(np.c_[np.ones(len(f)), np.log(f)], np.log(y), s / y)
    return PowerLawFit(fit.estimate(1), fit.estimate(0), fit.cov, fit.chi2, fit.dof,
                       fit.p_value, float(f[0]), float(f[-1]), len(f))


def strong_force_regime(force, v, v_sem, p_min: float = P_MIN,
                        min_points: int = 3) -> PowerLawFit:
    """The power-law fit over the largest set of largest forces that the power law describes
    (p >= p_min); at least ``min_points`` forces (if no larger set passes, the fit over
    those)."""
    f, y, s = _arrays(force, v, v_sem)
    pos = y > 0
    f, y, s = f[pos], y[pos], s[pos]
    if len(f) < min_points:
        raise ValueError(f"{len(f)} forces with v > 0; need {min_points}")
    best = power_law(f[-min_points:], y[-min_points:], s[-min_points:])
    for k in range(min_points + 1, len(f) + 1):  # the largest passing set, not the first failure
        fit = power_law(f[-k:], y[-k:], s[-k:])
        if not (np.isfinite(fit.p_value) and fit.p_value < p_min):
            best = fit
    return best


@dataclass
class Crossover:
    force: Estimate
    """F_x where mu F = A F^beta [m_s R_s/time^2]"""
    velocity: Estimate
    """v_x = mu F_x [R_s/time]"""


def crossover(linear: LinearFit, power: PowerLawFit) -> Crossover:
    """Where the linear law meets the power law (module doc); first-order error propagation
    with the covariance of (log A, beta) and the independent error of mu."""
    mu, b = linear.mobility.mean, power.beta.mean
    if not (mu > 0 and b != 1):
        nan = Estimate(float("nan"), float("nan"), 0)
        return Crossover(nan, nan)
    la = power.log_prefactor.mean
    lfx = (la - math.log(mu)) / (1.0 - b)
    # d lfx / d(la, b, log mu)
    g = np.array([1.0 / (1.0 - b), lfx / (1.0 - b)])
    var = float(g @ power.cov @ g) + (linear.mobility.sem / mu / (1.0 - b)) ** 2
    fx = math.exp(lfx)
    s_lfx = math.sqrt(var)
    # v_x = mu F_x: log v_x = log mu + lfx, with d/d log mu = 1 - 1/(1-b)
    g_mu = 1.0 - 1.0 / (1.0 - b)
    var_v = float(g @ power.cov @ g) + (linear.mobility.sem / mu * g_mu) ** 2
    return Crossover(Estimate(fx, fx * s_lfx, 0),
                     Estimate(mu * fx, mu * fx * math.sqrt(var_v), 0))


def thermal_velocity(temperature: float, intruder_mass: float) -> float:
    """v_th = sqrt(2 T / m_0) [R_s/time] (paper Sec. 4.2.3)."""
    return math.sqrt(2.0 * temperature / intruder_mass)


def paper_scaling(force, v, v_sem, p_dr: float, m_eff: float, eta: float):
    """(x, y, y_sem) of Fig. 5: x = F / (v_dr^2 eta^(1/2)), y = v / v_dr, v_dr = p_dr / m_eff
    [R_s/time] (p_dr of Eq. 7 [m_s R_s/time], m_eff = m_s m_b/(m_s + m_b) [m_s])."""
    if not (p_dr > 0 and m_eff > 0 and 0 < eta < 1):
        raise ValueError(f"need p_dr > 0, m_eff > 0, 0 < eta < 1; got {p_dr!r}, {m_eff!r}, "
                         f"{eta!r}")
    vdr = p_dr / m_eff
    f = np.asarray(force, dtype=float)
    return f / (vdr**2 * math.sqrt(eta)), np.asarray(v, float) / vdr, np.asarray(v_sem, float) / vdr


@dataclass
class ResponseResults:
    force: np.ndarray
    velocity: np.ndarray
    velocity_sem: np.ndarray
    linear: LinearFit | None
    power: PowerLawFit | None
    crossover: Crossover | None


class ForceVelocity:
    """The whole v(F) analysis of one state point.

        r = ForceVelocity().compute(F, v, v_sem).results
        r.linear.mobility, r.linear.linear, r.power.beta, r.crossover.force

    A regime is None if the points do not allow its fit (too few forces)."""

    def __init__(self, p_min: float = P_MIN, min_linear: int = 2, min_power: int = 3):
        self.p_min, self.min_linear, self.min_power = float(p_min), int(min_linear), int(min_power)
        self.results: ResponseResults | None = None

    def compute(self, force, v, v_sem) -> ForceVelocity:
        f, y, s = _arrays(force, v, v_sem)
        try:
            lin = linear_regime(f, y, s, self.p_min, self.min_linear)
        except ValueError:
            lin = None
        try:
            pw = strong_force_regime(f, y, s, self.p_min, self.min_power)
            if lin is not None and pw.f_min <= lin.f_max:
                # the two regimes share no forces: the power law starts above the linear one
                above = f > lin.f_max
                pw = power_law(f[above], y[above], s[above]) if above.sum() >= self.min_power \
                    else None
        except ValueError:
            pw = None
        cx = crossover(lin, pw) if (lin is not None and pw is not None) else None
        self.results = ResponseResults(f, y, s, lin, pw, cx)
        return self
