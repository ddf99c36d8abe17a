"""Stiffness and time step of the soft-disk model (hooke normal force, coeff_restitution).

A linear spring-dashpot contact between disks of reduced mass mu is a damped oscillator with
omega_0 = sqrt(kn/mu) and damping ratio zeta = -ln(eps)/sqrt(pi^2 + ln^2 eps) (this gives the
restitution eps for every mass pair). Contact time t_c = pi/(omega_0 sqrt(1 - zeta^2)); the
largest overlap at normal speed v is delta_max = v sqrt(mu/kn) exp(-zeta/sqrt(1-zeta^2)
arctan(sqrt(1-zeta^2)/zeta)).

Rule (docs/crosscheck.md): kn is chosen so that delta_max <= 1% of the smallest radius for the
heaviest pair at the largest expected relative normal speed v_max, rounded up to 1, 2 or 5
times a power of ten; dt = t_c(lightest pair)/50 (about 50 steps per contact).
v_max for a thermal fluid: 6 sqrt(T/mu_min) (a flux-weighted normal speed exceeds it with
probability exp(-18) ~ 1.5e-8 per collision).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

OVERLAP = 0.01
STEPS_PER_CONTACT = 50
THERMAL_TAIL = 6.0


def damping_ratio(eps: float) -> float:
    if not 0.0 < eps <= 1.0:
        raise ValueError(f"restitution = {eps} is not allowed; allowed: 0 < eps <= 1")
    le = math.log(eps)
    return -le / math.sqrt(math.pi**2 + le**2)


def contact_time(mu: float, kn: float, eps: float) -> float:
    """Duration of a binary contact [time]."""
    z = damping_ratio(eps)
    return math.pi * math.sqrt(mu / kn) / math.sqrt(1.0 - z * z)


def overlap_factor(eps: float) -> float:
    """delta_max / (v sqrt(mu/kn)) of the damped oscillator (1 for eps = 1)."""
    z = damping_ratio(eps)
    if z == 0.0:
        return 1.0
    s = math.sqrt(1.0 - z * z)
    return math.exp(-z / s * math.atan(s / z))


def max_overlap(v: float, mu: float, kn: float, eps: float) -> float:
    """Largest overlap [R_s] of a contact with normal speed v."""
    return v * math.sqrt(mu / kn) * overlap_factor(eps)


def pair_masses(masses) -> tuple[float, float]:
    """(smallest, largest) reduced mass over the pairs that can occur (a species pairs with
    itself only if it has at least two members)."""
    m = np.asarray(masses, dtype=float)
    vals, counts = np.unique(m, return_counts=True)
    mus = []
    for a in range(len(vals)):
        for b in range(a, len(vals)):
            if a == b and counts[a] < 2:
                continue
            mus.append(vals[a] * vals[b] / (vals[a] + vals[b]))
    if not mus:
        raise ValueError("need at least two particles")
    return min(mus), max(mus)


def thermal_max_speed(temperature: float, masses) -> float:
    """Largest expected relative normal speed in a fluid at T [R_s/time]."""
    mu_min, _ = pair_masses(masses)
    return THERMAL_TAIL * math.sqrt(temperature / mu_min)


def _round_up_125(x: float) -> float:
    e = math.floor(math.log10(x))
    for f in (1.0, 2.0, 5.0, 10.0):
        if f * 10**e >= x * (1 - 1e-12):
            return f * 10**e
    return 10.0 ** (e + 1)


@dataclass(frozen=True)
class ContactModel:
    """Stiffness kn [m_s/time^2], time step dt [time], restitution eps, and how they came."""

    kn: float
    dt: float
    eps: float
    v_max: float
    rule_kn: float
    """kn the overlap rule asks for (before rounding, or for comparison with a given kn)"""
    steps_per_contact: float
    max_overlap: float
    """[R_s] at v_max for the heaviest pair"""

    @classmethod
    def from_rule(cls, masses, radii, eps: float, v_max: float, kn: float | None = None,
                  overlap: float = OVERLAP, steps_per_contact: int = STEPS_PER_CONTACT):
        """Apply the rule; an explicit ``kn`` (convergence studies) overrides the stiffness
        and the time step follows it."""
        if not (v_max > 0 and math.isfinite(v_max)):
            raise ValueError(f"v_max = {v_max} is not allowed; allowed: a finite number > 0")
        mu_min, mu_max = pair_masses(masses)
        r_min = float(np.min(radii))
        rule = mu_max * (v_max * overlap_factor(eps) / (overlap * r_min)) ** 2
        k = _round_up_125(rule) if kn is None else float(kn)
        if not (k > 0 and math.isfinite(k)):
            raise ValueError(f"kn = {kn} is not allowed; allowed: a finite number > 0")
        dt = contact_time(mu_min, k, eps) / steps_per_contact
        return cls(k, dt, eps, float(v_max), rule, float(steps_per_contact),
                   max_overlap(v_max, mu_max, k, eps))

    def steps(self, duration: float) -> int:
        return int(math.ceil(duration / self.dt - 1e-9))
