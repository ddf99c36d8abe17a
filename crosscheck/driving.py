"""evmd's stochastic driving for a time-stepped code, and the matched Langevin bath.

Kick law (the convention of evmd/kernels/driving.py, so that Eq. 6 holds exactly): every
kickable particle takes part in kicks at rate f_dr; a kick adds p_dr xi, xi Gaussian with zero
mean and unit variance per component.

* single kicks (gamma > 0): particle i is kicked k_i ~ Poisson(f_dr tau) times in a chunk of
  duration tau; the k_i kicks sum to p_dr sqrt(k_i) xi (a sum of Gaussians), applied at the end
  of the chunk;
* pair kicks (gamma = 0): i starts k_i ~ Poisson(f_dr tau / 2) pair kicks, each giving +p_dr xi
  to i and -p_dr xi to a partner drawn uniformly among kickable disks with gap r - sigma below
  kick_range (if there is none: the nearest kickable disk), so total momentum is unchanged to
  round-off.

The mean injected power is the same as evmd's; what differs is that kicks land at chunk ends
(every tau) instead of at exact Poisson times, which is harmless while tau << 1/omega_E.

Langevin alternative (fix langevin, drag -m v/damp with damp = 1/gamma, replacing fix viscous):
it injects 2 gamma T_bath per particle (in dT/dt), the same for every species; kicks inject
f_dr p_dr^2/m_i per particle of species i, i.e. f_dr p_dr^2/(2 m_eff) on average in a 50:50
mixture. Equal total power gives T_bath = f_dr p_dr^2/(4 gamma m_eff). The bath is white noise
and heats small and big disks alike; kicks heat the light disks more.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class KickLaw:
    """The stochastic driving of evmd (Eq. 2) as used by evmd.model.setup.derive.

    kind: "single" | "pair" | "none"; frequency f_dr [1/time]; amplitude p_dr [m_s R_s/time];
    kick_range [R_s] (pair partners); kickable: bool mask (N,) of particles taking part.
    """

    kind: str
    frequency: float
    amplitude: float
    kick_range: float
    kickable: np.ndarray

    def __post_init__(self):
        if self.kind not in ("single", "pair", "none"):
            raise ValueError(f"kick kind {self.kind!r} unknown; allowed: single, pair, none")
        self.kickable = np.asarray(self.kickable, dtype=bool)

    @classmethod
    def from_simulation(cls, sim) -> "KickLaw":
        """The kick law an evmd Simulation uses (its Derived values and config)."""
        der, cfg = sim.derived, sim.config
        kickable = np.full(sim.n, der.kick_kind != "none")
        if cfg.intruder.enabled and not cfg.driving.kick_intruder:
            kickable[sim.species == 2] = False
        return cls(der.kick_kind, float(der.kick_frequency), float(der.kick_amplitude),
                   float(cfg.driving.kick_range), kickable)

    def power_per_particle(self, masses) -> float:
        """Mean injected power per particle in the units of T (d/dt of sum m v^2/(2N))
        [m_s R_s^2/time^3]: f_dr p_dr^2 <1/m> over the kickable particles (single and pair)."""
        if self.kind == "none":
            return 0.0
        m = np.asarray(masses, dtype=float)
        return float(self.frequency * self.amplitude**2 * np.sum(self.kickable / m) / len(m))

    def impulses(self, tau, positions, radii, box, rng) -> tuple[np.ndarray, int]:
        """Momentum changes (N, 2) of all kicks in a chunk of duration ``tau`` [time], and
        the number of kicks (pair kicks count once)."""
        n = len(radii)
        dp = np.zeros((n, 2))
        if self.kind == "none" or tau <= 0:
            return dp, 0
        idx = np.flatnonzero(self.kickable)
        if self.kind == "single":
            k = rng.poisson(self.frequency * tau, size=len(idx))
            hit = k > 0
            dp[idx[hit]] = (self.amplitude * np.sqrt(k[hit]))[:, None] * \
                rng.standard_normal((int(hit.sum()), 2))
            return dp, int(k.sum())
        k = rng.poisson(0.5 * self.frequency * tau, size=len(idx))
        starters = np.repeat(idx, k)
        for i in starters:
            j = self._partner(i, positions, radii, box, rng)
            xi = self.amplitude * rng.standard_normal(2)
            dp[i] += xi
            dp[j] -= xi
        return dp, int(len(starters))

    def _partner(self, i, positions, radii, box, rng):
        d = positions - positions[i]
        if box.periodic_x:
            d[:, 0] -= box.lx * np.round(d[:, 0] / box.lx)
        if box.periodic_z:
            d[:, 1] -= box.lz * np.round(d[:, 1] / box.lz)
        gap = np.hypot(d[:, 0], d[:, 1]) - radii - radii[i]
        gap[i] = np.inf
        gap[~self.kickable] = np.inf
        near = np.flatnonzero(gap < self.kick_range)
        if len(near):
            return int(near[rng.integers(len(near))])
        return int(np.argmin(gap))


def langevin_temperature(law: KickLaw, masses, friction: float) -> float:
    """Bath temperature of a Langevin thermostat with damp = 1/gamma that injects the same
    mean power as the kicks: T_bath = P/(2 gamma) [m_s R_s^2/time^2]."""
    if friction <= 0:
        raise ValueError(f"friction = {friction}: a Langevin bath needs gamma > 0 "
                         f"(its drag is the friction)")
    return law.power_per_particle(masses) / (2.0 * friction)
