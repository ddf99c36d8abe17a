"""The analysis layer of the paper's figures (evmd.analysis.profiles, front, intruder,
response, fits) on synthetic input with known answers.

References: closed forms (plateau and Gaussian fronts, the area of a disk in a strip by
numerical quadrature of its chord), exact sums (momentum), and for the fits the coverage of
the stated error bars over many noise realisations, with binomial tolerances.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, stats

from evmd.analysis import fits
from evmd.analysis import front as F
from evmd.analysis import intruder as I
from evmd.analysis import response as R
from evmd.analysis.profiles import (
    Frame,
    ProfileResults,
    Profiles,
    momentum_profile,
    packing_profile,
)


def _coverage_tolerance(p, n, k=3.0):
    """k binomial standard deviations of a fraction p over n trials"""
    return k * math.sqrt(p * (1 - p) / n)


# ----------------------------------------------------------------------------- profiles
def test_momentum_profile_sums_to_the_total_momentum(rng):
    n, lx = 5000, 120.0
    x = rng.uniform(0, lx, n)
    x[:3] = [0.0, lx, lx * (1 - 1e-17)]  # on the walls: round-off must not lose them
    vx = rng.normal(0, 1, n)
    m = rng.choice([1.0, 1.5625], n)
    sp = np.zeros(n, int)
    sp[7] = 2
    m[7] = 4.0
    c, p = momentum_profile(x, vx, m, lx, 37, sp, include_intruder=True)
    assert p.sum() == pytest.approx(np.sum(m * vx), abs=1e-9)
    c, p = momentum_profile(x, vx, m, lx, 37, sp)
    assert p.sum() == pytest.approx(np.sum(m * vx) - m[7] * vx[7], abs=1e-9)
    np.testing.assert_allclose(c, (np.arange(37) + 0.5) * lx / 37)
    # one bin by hand
    k = 5
    inbin = (x >= k * lx / 37) & (x < (k + 1) * lx / 37) & (sp != 2)
    assert p[k] == pytest.approx(np.sum(m[inbin] * vx[inbin]), abs=1e-9)


def test_packing_profile_of_a_uniform_lattice_is_its_packing_fraction():
    """Disks on a lattice whose period along x is the bin width: every bin holds the same
    area, whatever straddles the bin edges (and, periodic in x, the box ends)."""
    lx, lz, bins = 60.0, 20.0, 12
    a = lx / bins
    xs = 0.37 * a + a * np.arange(bins)
    zs = 2.0 + 4.0 * np.arange(5)
    x = np.repeat(xs, len(zs))
    r = np.full(len(x), 1.9)  # 1.9 > 0.37 a = 1.85: every disk crosses its bin's left edge
    eta_true = len(x) * np.pi * 1.9**2 / (lx * lz)
    _, eta = packing_profile(x, r, lx, lz, bins, periodic_x=True)
    np.testing.assert_allclose(eta, eta_true, rtol=1e-12)
    # without the periodic images the first bin loses what crosses x = 0
    _, eta_w = packing_profile(x, r, lx, lz, bins, periodic_x=False)
    assert eta_w[-1] < eta_true - 1e-3 and abs(eta_w[3] - eta_true) < 1e-12


def test_packing_profile_equals_quadrature_of_the_chords(rng):
    """Area of each disk in each strip = integral of its chord 2 sqrt(R^2 - (x - c)^2)."""
    lx, lz, bins = 30.0, 10.0, 7
    n = 12
    x = rng.uniform(2.0, lx - 2.0, n)  # inside the box (the largest radius is 2)
    r = rng.choice([1.0, 1.25, 2.0], n)
    edges = np.linspace(0, lx, bins + 1)
    ref = np.zeros(bins)
    for c, rr in zip(x, r):
        for k in range(bins):
            lo, hi = max(edges[k], c - rr), min(edges[k + 1], c + rr)
            if hi > lo:
                ref[k] += integrate.quad(lambda u, c=c, rr=rr: 2 * math.sqrt(max(rr**2 - (u - c) ** 2, 0)),
                                         lo, hi, epsabs=1e-13)[0]
    _, eta = packing_profile(x, r, lx, lz, bins)
    np.testing.assert_allclose(eta * lz * lx / bins, ref, rtol=1e-9, atol=1e-10)
    assert np.sum(eta) * lz * lx / bins == pytest.approx(np.sum(np.pi * r**2), rel=1e-12)


def test_profiles_of_frames(rng):
    n, lx, lz = 400, 50.0, 10.0
    pos = np.c_[rng.uniform(2, lx - 2, n), rng.uniform(2, lz - 2, n)]
    vel = rng.normal(size=(n, 2))
    m = np.ones(n)
    r = np.full(n, 0.5)
    sp = np.zeros(n, int)
    sp[0] = 2
    frames = [Frame(t, pos + [t, 0], vel, m, r, sp, lx, lz) for t in (0.0, 0.5)]
    res = Profiles(bins=10).compute(frames).results
    assert res.momentum.shape == (2, 10) and res.packing.shape == (2, 10)
    np.testing.assert_allclose(res.momentum.sum(axis=1), np.sum(m[1:] * vel[1:, 0]))
    np.testing.assert_allclose(res.packing.sum(axis=1) * lz * lx / 10, n * np.pi * 0.25)
    assert res.intruder_x[1] == pytest.approx(pos[0, 0] + 0.5)


# ----------------------------------------------------------------------------- fronts
def _synthetic(time, centres, shape):
    prof = np.array([shape(centres, t) for t in time])
    return ProfileResults(np.asarray(time), centres, prof, np.full_like(prof, np.nan),
                          np.full(len(time), np.nan), np.full(len(time), np.nan),
                          float(centres[-1] + centres[0]), 1.0)


def _plateau_bins(edges, a, b, h=1.0):
    """exact bin averages x bin width of a plateau of height h on [a, b]"""
    lo, hi = np.maximum(edges[:-1], a), np.minimum(edges[1:], b)
    return h * np.clip(hi - lo, 0, None)


def test_plateau_front_moving_at_known_speed():
    """A plateau from a fixed trailing end x0 to an edge x0 + V t: the edge moves at V, the
    centre at V/2 and the moment width at V/sqrt(12) (so V_br/V_cm = 1/sqrt(3)) under every
    definition; edges are interpolated between bins, so the slopes are exact to a fraction
    of a bin over the distance travelled."""
    lx, bins, x0, V = 400.0, 400, 20.0, 15.0
    edges = np.linspace(0, lx, bins + 1)
    c = 0.5 * (edges[1:] + edges[:-1])
    t = np.linspace(2.0, 20.0, 61)
    prof = _synthetic(t, c, lambda c_, tt: _plateau_bins(edges, x0, x0 + V * tt, 100.0))
    res = F.FrontAnalysis(bins=bins).compute(prof, window=(2.0, 20.0)).results
    tol = 2 * (lx / bins) / (V * 18)  # relative: two bins over the distance travelled
    for name in ("moments>0.1", "moments(all)", "edge>0.5", "edge>0.1"):
        sp = res.speeds[name]
        assert sp["V_cm"].mean == pytest.approx(V / 2, rel=tol), name
        assert sp["V_br"].mean == pytest.approx(V / math.sqrt(12), rel=2 * tol), name
        assert sp["ratio"] == pytest.approx(F.UNIFORM_RATIO, rel=3 * tol), name
    assert res.speeds["edge>0.5"]["V_edge"].mean == pytest.approx(V, rel=tol)
    assert res.speeds["edge>0.1"]["V_edge"].mean == pytest.approx(V, rel=tol)
    # the leading edge of the moments is x_cm + 2 Delta = x0 + V t (1/2 + 2/sqrt(12))
    assert res.speeds["moments(all)"]["V_edge"].mean == pytest.approx(
        V * (0.5 + 2 / math.sqrt(12)), rel=2 * tol)


def test_gaussian_front_broadening_linearly():
    """Centre x0 + V t, width w0 + W t: the Gaussian fit and the all-bin moments return V
    and W; the moments above 10% of the peak see a Gaussian cut at sqrt(2 ln 10) sigma,
    whose standard deviation is that of the truncated normal."""
    lx, bins, V, W = 600.0, 300, 16.5, 4.0
    edges = np.linspace(0, lx, bins + 1)
    c = 0.5 * (edges[1:] + edges[:-1])
    t = np.linspace(1.0, 12.0, 40)  # the profile stays inside the box (x_c + 4 sigma < lx)
    shape = lambda c_, tt: 50.0 * np.exp(-0.5 * ((c_ - 40.0 - V * tt) / (5.0 + W * tt)) ** 2)
    res = F.FrontAnalysis(bins=bins).compute(_synthetic(t, c, shape), window=(1.0, 12.0)).results
    g = res.speeds["gaussian"]
    assert g["V_cm"].mean == pytest.approx(V, rel=1e-6)
    assert g["V_br"].mean == pytest.approx(W, rel=1e-6)
    assert g["V_edge"].mean == pytest.approx(V + 2 * W, rel=1e-6)
    m = res.speeds["moments(all)"]
    assert m["V_cm"].mean == pytest.approx(V, rel=1e-4)
    assert m["V_br"].mean == pytest.approx(W, rel=1e-3)  # binning: sigma^2 + dx^2/12
    cut = math.sqrt(2 * math.log(10.0))
    assert res.speeds["moments>0.1"]["V_br"].mean == pytest.approx(
        W * stats.truncnorm(-cut, cut).std(), rel=1e-2)
    # the half-maximum edges of a Gaussian sit at +- sqrt(2 ln 2) sigma
    assert res.speeds["edge>0.5"]["V_edge"].mean == pytest.approx(
        V + math.sqrt(2 * math.log(2)) * W, rel=1e-2)
    text = F.format_speeds(res)
    assert "gaussian" in text and "edge>0.1" in text


def test_front_of_particle_frames_and_window(rng):
    """Frames as particles (crosscheck's tuples): the fluid carries F t in a Gaussian pulse;
    the window starts once it carries half of it and ends before the pulse nears the wall."""
    lx, V, W, force = 400.0, 15.0, 3.0, 1.0
    frames = []
    for t in np.linspace(0.5, 20.0, 40):
        xc, w = 40.0 + V * t, 5.0 + W * t
        x = rng.normal(xc, w, 20_000)
        frames.append((t, np.c_[x, np.zeros_like(x)], np.c_[np.full_like(x, force * t / len(x)),
                                                          0 * x], np.ones_like(x),
                       np.zeros(len(x), int)))
    fa = F.FrontAnalysis(bins=200).compute(frames, force=force, lx=lx)
    _, hi = fa.results.window
    lead = fa.results.track.centre + 2 * fa.results.track.width
    assert lead[fa.results.time <= hi].max() < 0.8 * lx
    assert not np.any(lead[fa.results.time > hi] < 0.8 * lx)  # nan: the pulse left the box
    assert fa.results.speeds["gaussian"]["V_cm"].mean == pytest.approx(V, rel=1e-2)
    assert fa.results.speeds["gaussian"]["V_br"].mean == pytest.approx(W, rel=3e-2)
    ens = F.ensemble_speeds([fa.results, fa.results])
    assert ens["gaussian"]["V_cm"].mean == fa.results.speeds["gaussian"]["V_cm"].mean


def test_compaction_behind_and_after_reflection():
    """eta = 0.84 between the intruder (at x = 10 + t) and an edge at 20 + 30 t, 0.80 ahead;
    once the edge has reached the wall, 0.84 all the way to it."""
    lx, lz, bins = 300.0, 10.0, 150
    edges = np.linspace(0, lx, bins + 1)
    c = 0.5 * (edges[1:] + edges[:-1])
    t = np.linspace(0.5, 15.0, 30)
    lead = np.minimum(20.0 + 30.0 * t, lx)
    mom = np.array([_plateau_bins(edges, 10.0 + tt + 2.0, le, 10.0) for tt, le in zip(t, lead)])
    pack = np.array([np.where(c < le, 0.84, 0.80) for le in lead])
    prof = ProfileResults(t, c, mom, pack, 10.0 + t, np.ones_like(t), lx, lz)
    fa = F.FrontAnalysis(bins=bins).compute(prof, window=(0.5, 6.0)).results
    comp = F.compaction(prof, fa, intruder_radius=2.0, margin=2.5)
    assert comp.behind_mean.mean == pytest.approx(0.84, abs=1e-12)
    assert comp.t_reflection == pytest.approx(t[np.argmax(lead >= lx - 2.5 - 2.0)])
    assert comp.after_mean.mean == pytest.approx(0.84, abs=1e-12)
    assert comp.initial == pytest.approx(0.80 + 0.04 * (20.0 + 15.0 - 14.5) / (
        lx - 2.5 - 14.5), abs=0.01)


# ----------------------------------------------------------------------------- fits
def test_line_fit_error_covers_the_truth(rng):
    """Known sigma: the slope lies within 1 sem of the truth in 68.3% of realisations."""
    t = np.linspace(0, 10, 12)
    sig = 0.3 + 0.1 * t
    n, hits = 2000, 0
    for _ in range(n):
        y = 2.0 * t + 1.0 + sig * rng.normal(size=t.size)
        s, _ = fits.line_fit(t, y, sig)
        hits += abs(s.mean - 2.0) < s.sem
    p = stats.norm.cdf(1) - stats.norm.cdf(-1)
    assert abs(hits / n - p) < _coverage_tolerance(p, n)


def test_power_law_slope_within_its_stated_error(rng):
    """v = A F^beta with 3% noise and its sem: beta within 1 sem in 68.3% and within 2 sem in
    95.4% of 1500 realisations (binomial tolerance 3 sd); the chi^2 p-value is uniform."""
    f = np.logspace(2, 5, 8)
    beta, a = 0.55, 0.02
    v0 = a * f**beta
    n = 1500
    h1 = h2 = 0
    pvals = []
    for _ in range(n):
        sem = 0.03 * v0
        v = v0 + sem * rng.normal(size=f.size)
        fit = R.power_law(f, v, sem)
        d = abs(fit.beta.mean - beta)
        h1 += d < fit.beta.sem
        h2 += d < 2 * fit.beta.sem
        pvals.append(fit.p_value)
    for k, hits in ((1, h1), (2, h2)):
        p = stats.norm.cdf(k) - stats.norm.cdf(-k)
        assert abs(hits / n - p) < _coverage_tolerance(p, n), (k, hits / n)
    assert stats.kstest(pvals, "uniform").pvalue > 1e-3


def test_mobility_error_covers_and_linearity_test(rng):
    f = np.array([0.5, 1, 2, 4, 8, 16])
    mu = 0.12
    n, hits, flagged = 1500, 0, 0
    for _ in range(n):
        sem = 0.05 * mu * f + 0.002
        v = mu * f + sem * rng.normal(size=f.size)
        fit = R.linear_mobility(f, v, sem)
        hits += abs(fit.mobility.mean - mu) < fit.mobility.sem
        flagged += not fit.linear
    p = stats.norm.cdf(1) - stats.norm.cdf(-1)
    assert abs(hits / n - p) < _coverage_tolerance(p, n)
    # false alarms of the linearity test: at most p_min (chi^2) + 0.27% (|z| >= 3), plus noise
    assert flagged / n < R.P_MIN + 0.0027 + _coverage_tolerance(R.P_MIN + 0.0027, n)
    # a curved v(F) is caught
    sem = 0.01 * mu * f + 0.001
    v = mu * f / (1 + f / 10.0)
    assert not R.linear_mobility(f, v, sem).linear


def test_force_velocity_regimes_and_crossover(rng):
    """v = mu F below F_x, A F^beta above (continuous at F_x), 2% noise: mobility, beta and
    F_x within 3 of their stated errors; the linear regime ends near F_x."""
    mu, beta, fx = 0.2, 0.55, 50.0
    a = mu * fx ** (1 - beta)
    f = np.logspace(-1, 5, 25)
    v0 = np.where(f <= fx, mu * f, a * f**beta)
    sem = 0.02 * v0
    v = v0 + sem * rng.normal(size=f.size)
    r = R.ForceVelocity().compute(f, v, sem).results
    assert abs(r.linear.mobility.mean - mu) < 3 * r.linear.mobility.sem
    assert r.linear.linear and 10 <= r.linear.f_max <= 3 * fx
    assert abs(r.power.beta.mean - beta) < 3 * r.power.beta.sem
    assert r.power.f_min > r.linear.f_max
    assert abs(math.log(r.crossover.force.mean / fx)) < 3 * r.crossover.force.sem / \
        r.crossover.force.mean
    assert r.crossover.velocity.mean == pytest.approx(
        r.linear.mobility.mean * r.crossover.force.mean)


def test_paper_scaling_and_thermal_velocity():
    x, y, ys = R.paper_scaling([100.0], [2.0], [0.1], p_dr=0.472, m_eff=0.6098, eta=0.8)
    vdr = 0.472 / 0.6098
    assert x[0] == pytest.approx(100.0 / (vdr**2 * math.sqrt(0.8)))
    assert y[0] == pytest.approx(2.0 / vdr) and ys[0] == pytest.approx(0.1 / vdr)
    assert R.thermal_velocity(1.0, 4.0) == pytest.approx(math.sqrt(0.5))  # the paper's ~0.7
    with pytest.raises(ValueError, match="eta"):
        R.paper_scaling([1.0], [1.0], [0.1], 0.5, 0.6, 1.2)


# ----------------------------------------------------------------------------- intruder
def _ar1(rng, n, phi=0.9, sd=1.0):
    e = rng.normal(0, sd, n)
    out = np.empty(n)
    out[0] = e[0]
    for k in range(1, n):
        out[k] = phi * out[k - 1] + math.sqrt(1 - phi**2) * e[k]
    return out


def test_stationarity_false_alarms_and_detection(rng):
    t = np.arange(2000) * 0.1
    n, alarms = 300, 0
    for _ in range(n):
        alarms += not I.stationarity(t, 1.0 + 0.2 * _ar1(rng, t.size)).stationary
    # two 3-sigma tests with conservative (blocking) errors: a few per cent at most
    # three 3-sigma tests (0.8% if the sems were exact); blocking underestimates the sem of
    # this strongly correlated series a little (tau_int = 19 samples): 2.5% measured over 1000
    assert alarms / n < 0.06
    drift = 1.0 + 0.2 * _ar1(rng, t.size) + 0.002 * t  # 0.4 over the window, sem ~0.01
    st = I.stationarity(t, drift)
    assert not st.stationary and max(st.z_halves, st.z_slope) > 3


def test_stationary_start_skips_the_transient(rng):
    """Intruder approaching its terminal velocity v (relaxation time 5): the whole window
    fails, the start found lies after the transient, and the velocity there is v."""
    t = np.arange(4000) * 0.05
    v, tau = 2.0, 5.0
    x = v * (t - tau * (1 - np.exp(-t / tau))) + np.cumsum(0.05 * rng.normal(0, 1, t.size))
    assert not I.stationarity(t, x, cumulative=True).stationary
    ts, st = I.stationary_start(t, x, cumulative=True)
    assert st.stationary and ts >= 3 * tau * 0.5
    obs = {"time": t, "intruder_x": x, "intruder_vx": np.gradient(x, t),
           "momentum_x": 4.0 * np.gradient(x, t) + 1000.0 * 0.01}
    res = I.IntruderAnalysis().compute(obs, force=8.0, intruder_mass=4.0, fluid_mass=1000.0).results
    assert res.t_start == ts
    assert abs(res.velocity.mean - v) < 4 * res.velocity.sem + 0.02 * v * math.exp(-ts / tau)
    assert res.fluid_drift.mean == pytest.approx(0.01, abs=1e-12)
    assert res.relative_velocity.mean == pytest.approx(res.velocity.mean - 0.01, abs=1e-9)
    assert res.mobility.mean == pytest.approx(res.velocity.mean / 8.0)


def test_intruder_velocity_lab_and_relative():
    t = np.linspace(0, 10, 101)
    obs = {"time": t, "intruder_x": 5.0 + 2.0 * t, "intruder_vx": np.full_like(t, 2.0),
           "momentum_x": 4.0 * 2.0 + 800.0 * 0.5 + 0 * t}
    assert I.intruder_velocity(obs, 1.0).mean == pytest.approx(2.0)
    assert I.fluid_drift(obs, 4.0, 800.0).mean == pytest.approx(0.5)
    assert I.relative_velocity(obs, 4.0, 800.0).mean == pytest.approx(1.5)
    with pytest.raises(ValueError, match="samples"):
        I.intruder_velocity(obs, 20.0)


def test_pooled_sem_reproduces_an_exact_error_model():
    """Sems that follow var = a + b F^c exactly are returned unchanged (the maximum of the
    likelihood is there; to the optimiser's tolerance, 1e-6), at any member count."""
    f = np.logspace(0, 3, 7)
    n = np.array([4, 4, 3, 4, 4, 2, 4])
    for a, b, c in ((0.02, 3e-6, 2.0), (0.01, 1e-3, 1.1), (0.05, 0.0, 1.0)):
        s = np.sqrt((a + b * f**c) / n)
        assert R.pooled_sem(f, s, n) == pytest.approx(s, rel=1e-6), (a, b, c)


def test_pooled_sem_does_not_trust_a_lucky_point():
    """One point whose 4 members happened to agree (sem 10x below the six others, which all
    have 0.1) gets a sem near its neighbours' back: the model is fitted to all seven
    variances, so the lucky one moves it by at most its 1/7 share (the constant fit gives
    sqrt(6/7) 0.1 = 0.093 everywhere)."""
    f = np.logspace(0, 3, 7)
    s = np.full(7, 0.1)
    s[2] = 0.01
    out = R.pooled_sem(f, s, 4)
    assert 0.1 * 0.65 < out[2] < 0.1 * 1.35
    assert np.all(np.abs(out / 0.1 - 1) < 0.35)


def test_member_mobility_is_the_mean_of_the_member_slopes(rng):
    """With every member at every force the mean is the weighted slope of the mean points
    (the identity of a linear estimator) and the sem is that of the K slopes, each computed
    here independently by a weighted least-squares fit through the origin."""
    f = np.array([1.0, 3.0, 10.0, 30.0])
    s = np.array([0.1, 0.1, 0.12, 0.2])
    V = 0.2 * f + rng.normal(0, 0.1, (5, 4))
    est = R.member_mobility(f, V, s, f_max=30.0)
    slopes = [fits.weighted_least_squares(f[:, None], vk, s).coef[0] for vk in V]
    assert est.mean == pytest.approx(np.mean(slopes), rel=1e-12)
    assert est.sem == pytest.approx(np.std(slopes, ddof=1) / np.sqrt(5), rel=1e-12)
    whole = fits.weighted_least_squares(f[:, None], V.mean(0), s)
    assert est.mean == pytest.approx(whole.coef[0], rel=1e-12)
    assert R.member_mobility(f, V, s, f_max=3.0).mean == pytest.approx(
        np.mean([fits.weighted_least_squares(f[:2, None], vk[:2], s[:2]).coef[0]
                 for vk in V]), rel=1e-12)


def test_window_systematic_is_half_the_range_over_admissible_windows(rng):
    """A shear-thinning v = mu F (1 + c F) whose curvature the noise hides over the first
    windows: every window of smallest forces that passes the linearity test gives its own
    member-slope mobility (computed here independently by weighted least squares per member);
    the systematic is half their range (0 where one window is admissible); at least one case
    has several admissible windows, so the range is exercised."""
    f = np.array([1.0, 3.16, 10.0, 31.6, 100.0])
    s = np.array([0.02, 0.03, 0.06, 0.15, 0.5])
    K = 8
    windows = []
    for c in (0.0, 0.003, 0.01):
        V = 0.1 * f * (1 + c * f) + rng.normal(0, 1, (K, 5)) * s * np.sqrt(K)
        v = V.mean(0)
        lin = R.linear_regime(f, v, s)
        mus = []
        for k in range(2, len(f) + 1):
            if f[k - 1] <= lin.f_max * (1 + 1e-12) and (
                    R.linear_mobility(f[:k], v[:k], s[:k]).linear or f[k - 1] == lin.f_max):
                mus.append(np.mean([fits.weighted_least_squares(f[:k, None], vk[:k],
                                                                s[:k]).coef[0] for vk in V]))
        sys_w = R.window_systematic(f, v, s, V, lin.f_max)
        assert sys_w == pytest.approx(0.5 * (max(mus) - min(mus)), rel=1e-12, abs=1e-15)
        if len(mus) == 1:
            assert sys_w == 0.0
        windows.append(len(mus))
    assert max(windows) >= 3, windows
    # shuffled input (the function sorts by force, velocities with it)
    perm = np.array([3, 0, 4, 1, 2])
    assert R.window_systematic(f[perm], v[perm], s[perm], V[:, perm], lin.f_max) == \
        pytest.approx(sys_w, rel=1e-12, abs=1e-15)


def test_member_mobility_covers_under_common_random_numbers(rng):
    """Members that share their seed across forces: v_k(F) = (mu + d_k) F + noise, with a
    member offset d_k common to all forces (the correlation of a campaign's members). Over
    2000 trials of K = 4 members the member-slope interval mu +- sem covers the truth at the
    Student-t rate for 3 dof, 0.609, within 4 binomial sd (0.011 each); the fit of the mean
    points with the points' own sems, which takes them as independent, covers far less."""
    f = np.array([1.0, 3.16, 10.0, 31.6, 100.0])
    mu, trials, k = 0.1, 2000, 4
    hit_m = hit_f = 0
    for _ in range(trials):
        V = (mu + rng.normal(0, 0.01, (k, 1))) * f + rng.normal(0, 0.05, (k, len(f)))
        s_pts = V.std(0, ddof=1) / np.sqrt(k)
        est = R.member_mobility(f, V, np.full(len(f), 0.05), f_max=100.0)  # fixed weights
        hit_m += abs(est.mean - mu) < est.sem
        fit = R.linear_mobility(f, V.mean(0), s_pts)
        hit_f += abs(fit.mobility.mean - mu) < fit.mobility.sem
    p_t = 2 * stats.t.cdf(1.0, k - 1) - 1
    sd = math.sqrt(p_t * (1 - p_t) / trials)
    assert abs(hit_m / trials - p_t) < 4 * sd, hit_m / trials
    assert hit_f / trials < p_t - 10 * sd, hit_f / trials


def test_front_window_skips_noisy_first_frames():
    """A weak front (the paper-scale F = 100 runs) has no shape in its first frames: its
    moments jump across the box for a frame or two. The window is the longest stretch of
    frames with a formed front inside the box: the two jumps at the start are skipped, and
    the window ends before the lead passes reach * lx, as for a clean track."""
    lx, F_ = 200.0, 100.0
    t = np.linspace(0.05, 10.0, 200)
    centre = 10.0 + 8.0 * t
    width = 2.0 + 2.0 * t
    centre[1] = centre[2] = 0.9 * lx  # lead beyond 0.8 lx: not inside
    prof = np.full((len(t), 5), F_ * t[:, None] / 5)  # carries the whole impulse F t
    track = F.FrontTrack(t, centre, width, np.linspace(0, lx, 5), prof)
    lo, hi = F.front_window(track, lx, F_)
    lead = centre + 2 * width
    last = np.flatnonzero(lead < 0.8 * lx)[-1]
    assert hi == t[last]
    assert lo == max(t[3], 0.25 * hi)
    clean = F.FrontTrack(t, 10.0 + 8.0 * t, width, track.centres, prof)
    assert F.front_window(clean, lx, F_)[1] == hi
