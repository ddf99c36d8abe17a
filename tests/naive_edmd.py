"""A naive O(N^2) event-driven reference for damped inelastic disks, in pure numpy.

Independent of the engine: it works in real time t (not the engine's rescaled time), solves
every pair's contact condition from scratch at every step, has no cells, no calendar, no
delayed states. Only for small N (tests).

Free flight:  r(t) = r0 + v0 (1 - exp(-gamma t))/gamma,  v(t) = v0 exp(-gamma t)   (Eq. 8)
Contact:      |dr + dv s| = sigma with s = (1 - exp(-gamma t))/gamma   ->  t = -log(1-gamma s)/gamma (Eq. 9)
Collision:    (g.n)' = -eps (g.n)                                                  (Eq. 1)
"""

from __future__ import annotations

import numpy as np


def flight_s(t, gamma):
    return t if gamma == 0 else (1.0 - np.exp(-gamma * t)) / gamma


def flight_t(s, gamma):
    if gamma == 0:
        return s
    if gamma * s >= 1:
        return np.inf
    return -np.log(1.0 - gamma * s) / gamma


class NaiveSystem:
    """State (positions, velocities) with radii, masses and a box; periodic or walls per axis."""

    def __init__(self, pos, vel, radii, masses, lx, lz, periodic_x, periodic_z, restitution=1.0,
                 friction=0.0, wall_restitution=1.0, tc=0.0, guard_velocity=0.0,
                 last_collision=None):
        """Collapse guard (Luding & McNamara's TC model and a velocity threshold): a collision is
        elastic if eps < 1 and either partner collided less than ``tc`` ago (real time; walls
        count) or the true relative normal speed is below ``guard_velocity``.
        ``last_collision``: each particle's last collision time relative to t = 0 (-inf: none)."""
        self.pos = np.array(pos, dtype=float)
        self.vel = np.array(vel, dtype=float)
        self.r = np.asarray(radii, dtype=float)
        self.m = np.asarray(masses, dtype=float)
        self.L = np.array([lx, lz], dtype=float)
        self.periodic = np.array([periodic_x, periodic_z])
        self.eps = restitution
        self.eps_w = wall_restitution
        self.gamma = friction
        self.t = 0.0
        self.tc = tc
        self.vg = guard_velocity
        self.last = (np.full(len(self.r), -np.inf) if last_collision is None
                     else np.array(last_collision, dtype=float))
        self.guarded = 0

    def _separations(self):
        d = self.pos[:, None, :] - self.pos[None, :, :]
        for a in range(2):
            if self.periodic[a]:
                d[..., a] -= self.L[a] * np.round(d[..., a] / self.L[a])
        return d

    def _pair_s(self, images):
        """Earliest contact s of every pair (i > j), over the periodic images -images..images
        of the current minimum-image separation: the touching image need not be the minimum
        image now (a pair receding in it may approach through an edge)."""
        n = len(self.r)
        d0 = self._separations()
        dv = self.vel[:, None, :] - self.vel[None, :, :]
        a = np.einsum("ijk,ijk->ij", dv, dv)
        sig2 = (self.r[:, None] + self.r[None, :]) ** 2
        best = np.full((n, n), np.inf)
        kx = range(-images, images + 1) if self.periodic[0] else (0,)
        kz = range(-images, images + 1) if self.periodic[1] else (0,)
        for ix in kx:
            for iz in kz:
                d = d0 + np.array([ix * self.L[0], iz * self.L[1]])
                b = np.einsum("ijk,ijk->ij", d, dv)
                c = np.einsum("ijk,ijk->ij", d, d) - sig2
                disc = b * b - a * c
                with np.errstate(divide="ignore", invalid="ignore"):
                    s = np.where((b < 0) & (disc > 0), (-b - np.sqrt(np.maximum(disc, 0))) / a,
                                 np.inf)
                best = np.minimum(best, np.where(np.isfinite(s) & (s < 0), 0.0, s))
        best[np.triu_indices(n)] = np.inf  # each pair once (i > j)
        return best, float(np.sqrt(a.max())) if n > 1 else 0.0

    def next_event(self, max_images=64):
        """(delay t, kind, i, j): kind "pair" or "wall" (j = axis), from the current state.
        Pairs are solved in enough periodic images to cover their relative travel up to the
        event found (grown until it does, at most ``max_images``)."""
        best = (np.inf, "pair", 0, 0)
        for axis in range(2):
            if self.periodic[axis]:
                continue
            v = self.vel[:, axis]
            x = self.pos[:, axis]
            with np.errstate(divide="ignore", invalid="ignore"):
                sw = np.where(v > 0, (self.L[axis] - self.r - x) / v,
                              np.where(v < 0, (self.r - x) / v, np.inf))
            sw = np.maximum(sw, 0.0)
            q = int(np.argmin(sw))
            if sw[q] < best[0]:
                best = (sw[q], "wall", q, axis)
        images = 1
        while True:
            s, vmax = self._pair_s(images)
            k = int(np.argmin(s))
            horizon = min(s.flat[k], best[0], 1.0 / self.gamma if self.gamma > 0 else np.inf)
            if not self.periodic.any() or images >= max_images:
                break
            if not np.isfinite(horizon):  # nothing in these images: look further
                images = min(2 * images, max_images)
                continue
            need = int(np.ceil(vmax * horizon / self.L[self.periodic].min())) + 1
            if need <= images:
                break
            images = min(need, max_images)
        i, j = np.unravel_index(k, s.shape)
        if s[i, j] <= best[0]:
            best = (s[i, j], "pair", int(i), int(j))
        s_ev, kind, i, j = best
        return flight_t(s_ev, self.gamma), kind, i, j

    def stream(self, dt):
        s = flight_s(dt, self.gamma)
        self.pos += self.vel * s
        self.vel *= np.exp(-self.gamma * dt)
        self.t += dt

    def wrap(self):
        for a in range(2):
            if self.periodic[a]:
                self.pos[:, a] %= self.L[a]

    def _guarded(self, eps, particles, un):
        if eps >= 1.0:
            return False
        recent = any(self.t - self.last[k] < self.tc for k in particles)
        return bool(recent or abs(un) < self.vg)

    def collide(self, kind, i, j):
        if kind == "wall":
            guarded = self._guarded(self.eps_w, (i,), self.vel[i, j])
            self.guarded += guarded
            self.vel[i, j] *= -(1.0 if guarded else self.eps_w)
            self.last[i] = self.t
            return
        d = self.pos[i] - self.pos[j]
        for a in range(2):
            if self.periodic[a]:
                d[a] -= self.L[a] * np.round(d[a] / self.L[a])
        n = d / np.linalg.norm(d)
        gn = np.dot(self.vel[i] - self.vel[j], n)
        mu = self.m[i] * self.m[j] / (self.m[i] + self.m[j])
        guarded = self._guarded(self.eps, (i, j), gn)
        self.guarded += guarded
        jn = (1 + (1.0 if guarded else self.eps)) * mu * gn
        self.vel[i] -= jn / self.m[i] * n
        self.vel[j] += jn / self.m[j] * n
        self.last[i] = self.last[j] = self.t

    def step(self):
        """Advance to the next event and apply it; returns (time, kind, i, j)."""
        dt, kind, i, j = self.next_event()
        if not np.isfinite(dt):
            return None
        self.stream(dt)
        self.collide(kind, i, j)
        self.wrap()
        return self.t, kind, i, j
