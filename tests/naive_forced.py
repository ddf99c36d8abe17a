"""The naive O(N^2) reference (tests/naive_edmd.py) with a constant force on some particles.

Independent of the engine's exact-force code: real time, extended precision (numpy longdouble)
for the flight, and its own root finder: every contact function is sampled on a fine grid
(geometric near 0, where a pair that just collided may come back under the force, then
uniform), the first downward sign change is refined by bisection (scipy's brentq), and every
discrete local minimum of the samples is refined (bounded scalar minimisation) so that a
contact whose dip below zero falls between two samples is found as well.

Flight of a forced particle (m dv/dt = F - gamma m v):
    v(t) = v0 e^(-gamma t) + a E(t),   r(t) = r0 + v0 E(t) + a (t - E(t))/gamma,   a = F/m,
    E(t) = (1 - e^(-gamma t))/gamma    (gamma = 0: r0 + v0 t + a t^2/2).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from tests.naive_edmd import NaiveSystem, flight_t

LD = np.longdouble


def flight_EB(t, gamma, dtype=LD):
    """E(t) and B(t) = (t - E(t))/gamma in long double (gamma = 0: t, t^2/2)."""
    t = np.asarray(t, dtype=dtype)
    if gamma == 0:
        return t, t * t / 2
    g = dtype(gamma)
    e = -np.expm1(-g * t) / g
    small = g * t < dtype(1e-4)
    b = np.where(small, t * t / 2 - g * t**3 / 6 + g * g * t**4 / 24, (t - e) / g)
    return e, b


def _bisect(fun, a, b):
    """Root of fun in [a, b] with fun(a) > 0 >= fun(b) (brentq); the double-precision samples
    that chose the bracket may disagree with fun in long double at round-off level: then the
    bracket end that is in contact."""
    fa, fb = float(fun(a)), float(fun(b))
    if fa <= 0:
        return a
    if fb > 0:
        return b
    return brentq(fun, a, b, xtol=1e-300, rtol=1e-15, maxiter=500)


class NaiveForcedSystem(NaiveSystem):
    """NaiveSystem in which particle k feels the constant force ``force[k]`` (an (N, 2) array)."""

    grid = 4000

    def __init__(self, *args, force=None, **kw):
        super().__init__(*args, **kw)
        self.acc = np.asarray(force, dtype=float) / self.m[:, None]
        self.forced = np.any(self.acc != 0.0, axis=1)

    # ---------------------------------------------------------------- flight
    def stream(self, dt):
        e, b = flight_EB(dt, self.gamma)
        pos = self.pos.astype(LD) + self.vel.astype(LD) * e + self.acc.astype(LD) * b
        vel = self.vel.astype(LD) * np.exp(-LD(self.gamma) * LD(dt)) + self.acc.astype(LD) * e
        self.pos = pos.astype(float)
        self.vel = vel.astype(float)
        self.t += dt

    def _times(self, h):
        geo = h * np.geomspace(1e-13, 1.0 / self.grid, 60)
        return np.concatenate([[0.0], geo, np.linspace(h / self.grid, h, self.grid)])

    @staticmethod
    def _first_entry(fun, ts, fs, slope0, scale):
        """First t at which fun goes from > 0 to <= 0 (fs = fun(ts) sampled in double precision);
        ``slope0`` = fun'(0), ``scale`` the magnitude of the terms fun subtracts (sigma^2 for a
        pair, the coordinate for a wall).

        Round-off floor: 1e-13 of the sampled range, and at least 16 ulps of ``scale``: a pair
        left at contact by a collision has fs[0] = 0 to round-off, and while it separates by
        less than an ulp the samples jitter around 0; with only the first term (tiny when the
        horizon is short) a jitter down was taken for a contact 1e-13 h later."""
        if fs[0] <= 0 and slope0 < 0:
            return 0.0
        start = 0
        noise = 1e-13 * (np.abs(fs).max() + 1e-300) + 16 * np.finfo(float).eps * scale
        if fs[0] <= noise and slope0 >= 0:
            # leaving a contact: skip until the function is clear of round-off
            pos = np.flatnonzero(fs > noise)
            if len(pos) == 0:
                return np.inf
            start = pos[0]
        end = len(fs) - 1
        down = np.flatnonzero((fs[start:-1] > 0) & (fs[start + 1:] <= 0))
        if len(down):
            end = start + down[0]
        # sampled local minima before the first sign change whose parabola through the three
        # samples dips to (near) zero: refine, a contact may fall between two samples
        k = np.arange(max(start, 1), end)
        k = k[(fs[k] <= fs[k - 1]) & (fs[k] <= fs[k + 1])]
        if len(k):
            curv = np.maximum(fs[k + 1] - 2 * fs[k] + fs[k - 1], 1e-300)
            low = fs[k] - (fs[k + 1] - fs[k - 1]) ** 2 / (8 * curv)
            near = k[low <= 0.25 * (fs[k - 1] + fs[k + 1] - 2 * fs[k]) + 1e-14 * np.abs(fs[0])]
            for q in near:
                res = minimize_scalar(fun, bounds=(ts[q - 1], ts[q + 1]), method="bounded",
                                      options={"xatol": 1e-15 * ts[q + 1]})
                if res.fun <= 0:
                    return _bisect(fun, ts[q - 1], res.x)
        if len(down):
            return _bisect(fun, ts[end], ts[end + 1])
        return np.inf

    def _pair_fun(self, i, j, shift):
        d0 = self.pos[i] - self.pos[j]
        for a in range(2):
            if self.periodic[a]:
                d0[a] -= self.L[a] * np.round(d0[a] / self.L[a])
        d0 = d0 + shift
        dv = self.vel[i] - self.vel[j]
        da = self.acc[i] - self.acc[j]
        sig2 = (self.r[i] + self.r[j]) ** 2

        def fun(t):
            e, b = flight_EB(t, self.gamma)
            d = d0.astype(LD) + dv.astype(LD) * np.asarray(e)[..., None] + da.astype(LD) * np.asarray(b)[..., None]
            return np.asarray((d * d).sum(-1) - LD(sig2), dtype=float)
        return fun, 2.0 * float(d0 @ dv)

    def _sample(self, i, j, shift, eb):
        """|d|^2 - sigma^2 of pair (i, j) on the grid ts, in double precision (signs only)."""
        d0 = self.pos[i] - self.pos[j]
        for a in range(2):
            if self.periodic[a]:
                d0[a] -= self.L[a] * np.round(d0[a] / self.L[a])
        d0 = d0 + shift
        e, b = eb
        d = d0 + (self.vel[i] - self.vel[j]) * e[:, None] + (self.acc[i] - self.acc[j]) * b[:, None]
        return (d * d).sum(-1) - (self.r[i] + self.r[j]) ** 2

    def _wall_fun(self, i, axis, side):
        lim = (self.L[axis] - self.r[i]) if side else self.r[i]
        sgn = 1.0 if side else -1.0
        x0, v0, a0 = self.pos[i, axis], self.vel[i, axis], self.acc[i, axis]

        def fun(t):
            e, b = flight_EB(t, self.gamma)
            return np.asarray(sgn * (LD(lim) - (LD(x0) + LD(v0) * e + LD(a0) * b)), dtype=float)
        return fun, -sgn * v0

    def next_event(self, max_images=2):
        """(delay t, kind, i, j) as NaiveSystem.next_event, forced particles included."""
        n = len(self.r)
        best = (np.inf, "pair", 0, 0)
        free = ~self.forced
        for axis in range(2):  # walls, particles without force (closed form)
            if self.periodic[axis]:
                continue
            v = self.vel[:, axis]
            x = self.pos[:, axis]
            with np.errstate(divide="ignore", invalid="ignore"):
                sw = np.where(v > 0, (self.L[axis] - self.r - x) / v,
                              np.where(v < 0, (self.r - x) / v, np.inf))
            sw = np.where(free, np.maximum(sw, 0.0), np.inf)
            q = int(np.argmin(sw))
            t = flight_t(sw[q], self.gamma)
            if t < best[0]:
                best = (t, "wall", q, axis)
        s, _ = self._pair_s(max_images)  # pairs without force (closed form)
        s[self.forced, :] = np.inf
        s[:, self.forced] = np.inf
        k = int(np.argmin(s))
        i, j = np.unravel_index(k, s.shape)
        t = flight_t(s[i, j], self.gamma)
        if t <= best[0]:
            best = (t, "pair", int(i), int(j))
        h = best[0] if np.isfinite(best[0]) else 1.0
        while True:  # forced particles: scan [0, h], grown until something is found
            ts = self._times(h)
            eb = flight_EB(ts, self.gamma, np.float64)
            found = best
            for i in np.flatnonzero(self.forced):
                for axis in range(2):
                    if self.periodic[axis]:
                        continue
                    for side in (0, 1):
                        fun, slope = self._wall_fun(i, axis, side)
                        lim = (self.L[axis] - self.r[i]) if side else self.r[i]
                        y = self.pos[i, axis] + self.vel[i, axis] * eb[0] + self.acc[i, axis] * eb[1]
                        t = self._first_entry(fun, ts, (1.0 if side else -1.0) * (lim - y), slope,
                                              max(abs(lim), np.abs(y).max()))
                        if t < found[0]:
                            found = (t, "wall", int(i), axis)
                kx = (-1, 0, 1) if self.periodic[0] else (0,)
                kz = (-1, 0, 1) if self.periodic[1] else (0,)
                for j in range(n):
                    if j == i or (self.forced[j] and j < i):
                        continue
                    dv = np.linalg.norm(self.vel[i] - self.vel[j])
                    da = np.linalg.norm(self.acc[i] - self.acc[j])
                    reach = dv * h + 0.5 * da * h * h + self.r[i] + self.r[j]
                    for ix in kx:
                        for iz in kz:
                            shift = np.array([ix * self.L[0], iz * self.L[1]])
                            d0 = self.pos[i] - self.pos[j]
                            d0 -= np.where(self.periodic, self.L * np.round(d0 / self.L), 0.0)
                            if np.hypot(*(d0 + shift)) > reach:
                                continue  # cannot reach contact within h in this image
                            fs = self._sample(i, j, shift, eb)
                            fun, slope = self._pair_fun(i, j, shift)
                            t = self._first_entry(fun, ts, fs, slope,
                                                  (self.r[i] + self.r[j]) ** 2)
                            if t < found[0]:
                                found = (t, "pair", int(max(i, j)), int(min(i, j)))
            if np.isfinite(found[0]) or h > 1e6:
                return found
            h *= 4.0
