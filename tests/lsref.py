"""Naive pure-numpy Lubachevsky-Stillinger reference (O(N^2) per event) for the growth kernel.

Independent of evmd.kernels.growth: contact times are the smallest positive real root of the
gap polynomial found with numpy.roots over all 9 periodic images, every event re-predicts all
pairs, and the collision rule is written in momentum form. Radii R_i (lam0 + rate t).
"""

import numpy as np


def _pair_time(dr, du, s0, sd):
    """Smallest t >= 0 with |dr + du t| = s0 + sd t, the pair approaching there; else inf."""
    coeffs = [du @ du - sd * sd, 2.0 * (dr @ du - s0 * sd), dr @ dr - s0 * s0]
    if abs(coeffs[0]) < 1e-300:
        coeffs = coeffs[1:]
    best = np.inf
    for root in np.roots(coeffs):
        if abs(root.imag) > 1e-12 * max(1.0, abs(root.real)) or root.real < -1e-12:
            continue
        t = max(root.real, 0.0)
        r = dr + du * t
        # approaching: d/dt (|r| - sigma(t)) < 0
        if (r @ du) / np.sqrt(r @ r) - sd < 0.0 and t < best:
            best = t
    return best


def _wall_time(x, u, r0, rd, length):
    best, side = np.inf, None
    if u + rd > 0:
        best, side = max((length - r0 - x) / (u + rd), 0.0), "hi"
    if rd - u > 0:
        t = max((x - r0) / (rd - u), 0.0)
        if t < best:
            best, side = t, "lo"
    return best, side


class LSReference:
    def __init__(self, pos, vel, radii, masses, lx, lz, periodic_x, periodic_z, lam0, rate):
        self.r = np.array(pos, float)
        self.v = np.array(vel, float)
        self.R = np.asarray(radii, float)
        self.m = np.asarray(masses, float)
        self.L = np.array([lx, lz])
        self.per = (periodic_x, periodic_z)
        self.lam0 = lam0
        self.rate = rate
        self.t = 0.0
        self.collisions = 0

    def lam(self, t=None):
        return self.lam0 + self.rate * (self.t if t is None else t)

    def _min_image(self, d):
        """Separation reduced to the minimum image (positions are never wrapped, so after a
        long drift the raw difference can be several box lengths)."""
        d = d.copy()
        for a in range(2):
            if self.per[a]:
                d[a] -= self.L[a] * np.round(d[a] / self.L[a])
        return d

    def _images(self):
        ks = [(-1, 0, 1) if self.per[0] else (0,), (-1, 0, 1) if self.per[1] else (0,)]
        return [np.array([a * self.L[0], b * self.L[1]]) for a in ks[0] for b in ks[1]]

    def _next(self):
        best = (np.inf, None)
        n = len(self.R)
        lam = self.lam()
        for i in range(n):
            for j in range(i + 1, n):
                sig = self.R[i] + self.R[j]
                # images around the minimum image (run() stores the image it collided in)
                to_min = self._min_image(self.r[i] - self.r[j]) - (self.r[i] - self.r[j])
                for img in self._images():
                    img = img + to_min
                    t = _pair_time(self.r[i] - self.r[j] + img, self.v[i] - self.v[j],
                                   sig * lam, sig * self.rate)
                    if t < best[0]:
                        best = (t, ("pair", i, j, img))
            for axis in range(2):
                if not self.per[axis]:
                    t, side = _wall_time(self.r[i, axis], self.v[i, axis], self.R[i] * lam,
                                         self.R[i] * self.rate, self.L[axis])
                    if t < best[0]:
                        best = (t, ("wall", i, axis, side))
        return best

    def run(self, t_end):
        while True:
            dt, ev = self._next()
            if self.t + dt >= t_end:
                self.r += self.v * (t_end - self.t)
                self.t = t_end
                return
            self.r += self.v * dt
            self.t += dt
            if ev[0] == "pair":
                _, i, j, img = ev
                d = self.r[i] - self.r[j] + img
                nrm = d / np.linalg.norm(d)
                sd = (self.R[i] + self.R[j]) * self.rate
                gn = (self.v[i] - self.v[j]) @ nrm
                mu = self.m[i] * self.m[j] / (self.m[i] + self.m[j])
                dp = 2.0 * mu * (sd - gn) * nrm   # momentum given to i, taken from j
                self.v[i] += dp / self.m[i]
                self.v[j] -= dp / self.m[j]
                self.collisions += 1
            else:
                _, i, axis, side = ev
                rd = self.R[i] * self.rate
                u = self.v[i, axis]
                self.v[i, axis] = -u - 2 * rd if side == "hi" else -u + 2 * rd

    def wrapped(self):
        r = self.r.copy()
        for a in range(2):
            if self.per[a]:
                r[:, a] = np.mod(r[:, a], self.L[a])
        return r
