"""Kinetic theory of the driven 2D binary hard-disk fluid (pure numpy; usable on its own).

Conventions: 2D, k_B = 1, sigma_ij = R_i + R_j, mu_ij = m_i m_j/(m_i + m_j), number fractions
x_i, number density n = N/A, packing fraction eta = n pi sum_i x_i R_i^2.

References
* Jenkins & Mancini, J. Appl. Mech. 54, 27 (1987): contact values of a binary disk mixture built
  on Henderson's monodisperse form, g_ij = 1/(1-eta) + (9/16) eta/(1-eta)^2 xi_ij.
* Henderson, Mol. Phys. 30, 971 (1975): g(sigma) = (1 - 7 eta/16)/(1 - eta)^2.
* Luding, Phys. Rev. E 63, 042201 (2001): g = (1 - 7eta/16)/(1-eta)^2 - eta^3/(128 (1-eta)^4),
  accurate to ~0.1% in the fluid (Z(0.5) = 4.109 vs Henderson's 4.125).
* Santos, Yuste & Lopez de Haro, Mol. Phys. 96, 1 (1999): mixture contact values from any
  monodisperse g: g_ij = 1/(1-eta) + [g(eta) - 1/(1-eta)] xi_ij (used with Luding's g).
  xi_ij = [2 R_i R_j/(R_i + R_j)] <R>/<R^2> in both mixture forms.
* Enskog collision frequency: omega_E = sum_i x_i sum_j n_j sigma_ij g_ij sqrt(2 pi T/mu_ij).
* Haff, J. Fluid Mech. 134, 401 (1983): free cooling T(t) = T0/(1 + (1-eps^2) omega_E(T0) t/4)^2.
* The paper (Fiege, Grob, Zippelius), Eqs. 6-7: dT/dt = -2 gamma T - omega_E (1-eps^2) T/2
  + f_dr p_dr^2/(2 m_eff), m_eff = m_s m_b/(m_s + m_b).
"""

from __future__ import annotations

import numpy as np

CONTACT_MODELS = ("jenkins-mancini", "luding")


def _mixture(radii, masses, fractions):
    radii = np.atleast_1d(np.asarray(radii, dtype=float))
    masses = np.atleast_1d(np.asarray(masses, dtype=float))
    x = np.atleast_1d(np.asarray(fractions, dtype=float))
    if not (radii.shape == masses.shape == x.shape):
        raise ValueError("radii, masses and fractions must have the same length")
    if abs(x.sum() - 1.0) > 1e-12:
        raise ValueError(f"number fractions must sum to 1, got {x.sum()}")
    return radii, masses, x


def number_density(packing_fraction, radii, fractions):
    """n = eta / (pi sum_i x_i R_i^2) [1/R_s^2]."""
    radii = np.atleast_1d(np.asarray(radii, dtype=float))
    x = np.atleast_1d(np.asarray(fractions, dtype=float))
    return packing_fraction / (np.pi * np.sum(x * radii**2))


def contact_value_monodisperse(eta, model="jenkins-mancini"):
    """Monodisperse contact value g(sigma): Henderson ("jenkins-mancini") or Luding."""
    eta = np.asarray(eta, dtype=float)
    g = (1.0 - 7.0 * eta / 16.0) / (1.0 - eta) ** 2
    if model == "luding":
        g = g - eta**3 / (128.0 * (1.0 - eta) ** 4)
    elif model != "jenkins-mancini":
        raise ValueError(f"contact model {model!r} unknown; allowed: {CONTACT_MODELS}")
    return g


def contact_values(eta, radii, fractions, model="jenkins-mancini"):
    """Matrix g_ij(sigma_ij) of contact values of a 2D mixture at packing fraction eta."""
    radii = np.atleast_1d(np.asarray(radii, dtype=float))
    x = np.atleast_1d(np.asarray(fractions, dtype=float))
    if not 0.0 <= eta < 1.0:
        raise ValueError(f"packing fraction {eta} outside [0, 1)")
    r_mean = np.sum(x * radii)
    r2_mean = np.sum(x * radii**2)
    ri = radii[:, None]
    rj = radii[None, :]
    xi = 2.0 * ri * rj / (ri + rj) * r_mean / r2_mean
    excess = contact_value_monodisperse(eta, model) - 1.0 / (1.0 - eta)
    return 1.0 / (1.0 - eta) + excess * xi


def enskog_frequency(eta, radii, masses, fractions, temperature=1.0, model="jenkins-mancini"):
    """Enskog collision frequency per particle omega_E [1/time] (each collision counted for
    both partners): sum_i x_i sum_j n_j sigma_ij g_ij sqrt(2 pi T/mu_ij)."""
    radii, masses, x = _mixture(radii, masses, fractions)
    n = number_density(eta, radii, x)
    g = contact_values(eta, radii, x, model)
    sig = radii[:, None] + radii[None, :]
    mu = masses[:, None] * masses[None, :] / (masses[:, None] + masses[None, :])
    rates = n * x[None, :] * sig * g * np.sqrt(2.0 * np.pi * temperature / mu)
    return float(np.sum(x[:, None] * rates))


def partial_frequencies(eta, radii, masses, fractions, temperature=1.0, model="jenkins-mancini"):
    """nu_ij: rate at which one particle of species i collides with particles of species j."""
    radii, masses, x = _mixture(radii, masses, fractions)
    n = number_density(eta, radii, x)
    g = contact_values(eta, radii, x, model)
    sig = radii[:, None] + radii[None, :]
    mu = masses[:, None] * masses[None, :] / (masses[:, None] + masses[None, :])
    return n * x[None, :] * sig * g * np.sqrt(2.0 * np.pi * temperature / mu)


def compressibility_factor(eta, radii, fractions, model="jenkins-mancini"):
    """Z = P/(n T) = 1 + (pi n/2) sum_ij x_i x_j sigma_ij^2 g_ij."""
    radii = np.atleast_1d(np.asarray(radii, dtype=float))
    x = np.atleast_1d(np.asarray(fractions, dtype=float))
    n = number_density(eta, radii, x)
    g = contact_values(eta, radii, x, model)
    sig = radii[:, None] + radii[None, :]
    return float(1.0 + 0.5 * np.pi * n * np.sum(x[:, None] * x[None, :] * sig**2 * g))


def effective_mass(m_small, m_big):
    """m_eff = m_s m_b/(m_s + m_b) of Eq. 6 [m_s]."""
    return m_small * m_big / (m_small + m_big)


def driving_amplitude(temperature, friction, restitution, omega_e, m_eff, frequency=None):
    """p_dr from the stationary balance, Eq. (7) generalised to f_dr != omega_E:
    p_dr^2 = 2 m_eff T [2 gamma/f_dr + (1 - eps^2) omega_E/(2 f_dr)] [m_s R_s/time]."""
    f_dr = omega_e if frequency is None else frequency
    if f_dr <= 0.0:
        raise ValueError(f"driving frequency must be > 0, got {f_dr}")
    p2 = 2.0 * m_eff * temperature * (2.0 * friction / f_dr
                                      + (1.0 - restitution**2) * omega_e / (2.0 * f_dr))
    return float(np.sqrt(p2))


def driving_velocity(p_dr, m_eff):
    """v_dr = p_dr/m_eff, the velocity scale of the paper's Fig. 5 [R_s/time]."""
    return p_dr / m_eff


def haff_temperature(t, t0, restitution, omega_e0):
    """Free cooling without friction: T0/(1 + (1-eps^2) omega_E(T0) t/4)^2."""
    t = np.asarray(t, dtype=float)
    return t0 / (1.0 + (1.0 - restitution**2) * omega_e0 * t / 4.0) ** 2


def cooling_temperature(t, t0, restitution, omega_e0, friction):
    """Free cooling with friction: dT/dt = -2 gamma T - A T^(3/2),
    A = (1-eps^2) omega_E(T0)/(2 sqrt T0):
    T(t) = [(T0^(-1/2) + A/(2 gamma)) e^(gamma t) - A/(2 gamma)]^(-2)."""
    t = np.asarray(t, dtype=float)
    if friction == 0.0:
        return haff_temperature(t, t0, restitution, omega_e0)
    a = (1.0 - restitution**2) * omega_e0 / (2.0 * np.sqrt(t0))
    b = a / (2.0 * friction)
    return ((t0**-0.5 + b) * np.exp(friction * t) - b) ** -2


def driven_ideal_gas_temperature(t, t0, friction, power):
    """Collisionless relaxation dT/dt = -2 gamma T + power (power = f_dr p_dr^2/(2 m_eff), or
    per species f_dr p_dr^2/m_i): T(t) = T_inf + (T0 - T_inf) e^(-2 gamma t), T_inf = power/(2 gamma)."""
    t = np.asarray(t, dtype=float)
    if friction == 0.0:
        return t0 + power * t
    t_inf = power / (2.0 * friction)
    return t_inf + (t0 - t_inf) * np.exp(-2.0 * friction * t)
