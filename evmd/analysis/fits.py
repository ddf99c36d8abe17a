"""Least-squares fits with their standard errors, for the front speeds and the v(F) laws.

``weighted_least_squares(X, y, sigma)``: minimise sum ((y - X b)/sigma)^2. With ``sigma``
the standard errors of the points (independent, Gaussian), the covariance of b is
(X^T W X)^-1, W = diag(1/sigma^2), and chi^2 = sum of the squared normalised residuals has
dof = n - p degrees of freedom; the p-value P(chi^2_dof >= chi^2) tests the model. Without
``sigma`` (ordinary least squares) the point scatter is estimated from the residuals,
s^2 = RSS/(n - p), and the covariance is s^2 (X^T X)^-1: right for independent residuals only
(a single run's front track has correlated residuals: use the spread of replicas).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from evmd.analysis.statistics import Estimate


@dataclass
class LeastSquares:
    coef: np.ndarray
    """(p,) fitted parameters"""
    cov: np.ndarray
    """(p, p) their covariance"""
    chi2: float
    """sum of squared normalised residuals (nan without sigma)"""
    dof: int
    """n - p"""
    n: int

    @property
    def sem(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov))

    @property
    def p_value(self) -> float:
        """P(chi^2_dof >= chi2): small means the model does not describe the points."""
        if not np.isfinite(self.chi2) or self.dof < 1:
            return float("nan")
        return float(stats.chi2.sf(self.chi2, self.dof))

    @property
    def birge_ratio(self) -> float:
        """sqrt(chi2/dof): > 1 when the points scatter more than their error bars say."""
        return float(np.sqrt(self.chi2 / self.dof)) if self.dof > 0 else float("nan")

    def estimate(self, k: int) -> Estimate:
        return Estimate(float(self.coef[k]), float(self.sem[k]), self.n)


def weighted_least_squares(X, y, sigma=None) -> LeastSquares:
    """Linear least squares y ~ X b (X: (n, p)); ``sigma`` (n,) standard errors of y or None
    (module doc). Raises ValueError if there are fewer points than parameters or a sigma is
    not > 0."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    if X.shape[0] == 1 and X.shape[1] != 1:
        X = X.T
    y = np.asarray(y, dtype=float)
    n, p = X.shape
    if len(y) != n:
        raise ValueError(f"X has {n} rows but y has {len(y)} values")
    if n < p:
        raise ValueError(f"{n} points cannot fix {p} parameters")
    if sigma is None:
        coef, *_ = np.linalg.lstsq(X, y, rcond=None)
        resid = y - X @ coef
        dof = n - p
        s2 = float(resid @ resid / dof) if dof > 0 else float("nan")
        cov = s2 * np.linalg.inv(X.T @ X)
        return LeastSquares(coef, cov, float("nan"), dof, n)
    s = np.asarray(sigma, dtype=float)
    if len(s) != n or not np.all(np.isfinite(s) & (s > 0)):
        raise ValueError("sigma must hold one finite standard error > 0 per point")
    Xw, yw = X / s[:, None], y / s
    coef, *_ = np.linalg.lstsq(Xw, yw, rcond=None)
    resid = yw - Xw @ coef
    cov = np.linalg.inv(Xw.T @ Xw)
    return LeastSquares(coef, cov, float(resid @ resid), n - p, n)


def line_fit(t, y, sigma=None) -> tuple[Estimate, Estimate]:
    """(slope, intercept) of y = a t + b over the finite points, each with its standard error
    (ordinary least squares unless ``sigma``); nan Estimates with fewer than 3 points."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    sel = np.isfinite(t) & np.isfinite(y)
    if sigma is not None:
        sigma = np.asarray(sigma, dtype=float)
        sel &= np.isfinite(sigma)
    if sel.sum() < 3:
        nan = Estimate(float("nan"), float("nan"), int(sel.sum()))
        return nan, nan
    X = np.c_[t[sel], np.ones(sel.sum())]
    fit = weighted_least_squares(X, y[sel], None if sigma is None else sigma[sel])
    return fit.estimate(0), fit.estimate(1)
