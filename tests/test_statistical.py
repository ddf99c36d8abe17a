"""Statistical physics of the undriven engine against kinetic theory and equations of state.

Every tolerance is a multiple of a measured standard error (blocking for time series, the spread
over independent seeds for ensembles), plus, where stated, the known accuracy of the reference.
"""

import numpy as np
import pytest

from evmd import ObservableRecorder, Simulation
from evmd.analysis.statistics import blocking_sem, rate_estimate
from evmd.model import theory

R = np.array([1.0, 1.25])
M = np.array([1.0, 1.5625])


def equilibrium_run(eta, small_fraction, n=2000, duration=300.0, seed=1):
    cfg = {"system": {"n": n, "packing_fraction": eta, "small_fraction": small_fraction},
           "dynamics": {"restitution": 1.0}, "driving": {"kind": "none"}, "run": {"seed": seed}}
    sim = Simulation(cfg)
    sim.run(duration=20.0)  # forget the start configuration
    rec = sim.add_operation(ObservableRecorder(0.5))
    sim.run(duration=duration)
    return sim, rec.arrays()


def measured_z(sim, a):
    """Z = 1 + (1/2) d(virial)/dt / (N T) and its blocking sem (T is exactly constant)."""
    t_mean = a["temperature"].mean()
    vr = rate_estimate(a["virial"], a["time"])
    return 1.0 + 0.5 * vr.mean / (sim.n * t_mean), 0.5 * vr.sem / (sim.n * t_mean)


# Accuracy of the reference equations of state, relative (see theory.py references):
# Henderson/Jenkins-Mancini and Luding/SYLdH differ by <= 0.05% up to eta = 0.35; at 0.5
# Henderson is 0.6% high and Luding's form is within 0.2% of the virial-series value (~4.10).
@pytest.mark.parametrize("small_fraction", [1.0, 0.5])
@pytest.mark.parametrize("eta, model, ref_accuracy", [
    (0.2, "jenkins-mancini", 5e-4),
    (0.35, "jenkins-mancini", 5e-4),
    (0.5, "luding", 2e-3),
])
def test_compressibility_factor_matches_equation_of_state(eta, model, ref_accuracy, small_fraction):
    sim, a = equilibrium_run(eta, small_fraction)
    z, dz = measured_z(sim, a)
    x = np.array([small_fraction, 1.0 - small_fraction])
    z_ref = theory.compressibility_factor(eta, R, x, model)
    assert abs(z - z_ref) < 3 * dz + ref_accuracy * z_ref, (z, dz, z_ref)
    if eta == 0.5:
        # the run resolves Henderson's known 0.6% overshoot at eta = 0.5
        z_h = theory.compressibility_factor(eta, R, x, "jenkins-mancini")
        assert z_h - z > 2 * dz, (z, dz, z_h)


@pytest.mark.parametrize("eta, small_fraction", [(0.2, 1.0), (0.5, 1.0), (0.35, 0.5), (0.5, 0.5)])
def test_collision_rates_and_pressure_share_contact_values(eta, small_fraction):
    """In equilibrium the rate of i-j collisions and the pressure are both fixed by the contact
    values g_ij: nu_ij = n_j sigma_ij g_ij sqrt(2 pi T/mu_ij) and
    Z = 1 + (pi n/2) sum_ij x_i x_j sigma_ij^2 g_ij. Z predicted from the measured partial
    collision rates must equal Z from the virial; compared per sampling interval (paired), so
    the tolerance is 3 sem of the difference."""
    sim, a = equilibrium_run(eta, small_fraction, duration=200.0)
    n_species = np.array([np.sum(sim.species == 0), np.sum(sim.species == 1)])
    n = sim.n / sim.box.area
    x = n_species / sim.n
    T = a["temperature"].mean()
    dt = np.diff(a["time"])
    counts = {(0, 0): "collisions_small_small", (0, 1): "collisions_small_big",
              (1, 1): "collisions_big_big"}
    z_rates = np.ones(len(dt))
    for (i, j), name in counts.items():
        if n_species[i] == 0 or n_species[j] == 0:
            continue
        dc = np.diff(a[name])
        sig = R[i] + R[j]
        mu = M[i] * M[j] / (M[i] + M[j])
        # rate per particle of species i with species j (a same-species collision counts twice)
        nu_ij = (2.0 if i == j else 1.0) * dc / (n_species[i] * dt)
        g_ij = nu_ij / (n * x[j] * sig * np.sqrt(2 * np.pi * T / mu))
        z_rates += (1.0 if i == j else 2.0) * 0.5 * np.pi * n * x[i] * x[j] * sig**2 * g_ij
    z_virial = 1.0 + 0.5 * np.diff(a["virial"]) / dt / (sim.n * T)
    diff = z_rates - z_virial
    sem, _ = blocking_sem(diff)
    assert abs(diff.mean()) < 3 * sem, (diff.mean(), sem, z_virial.mean())
    # and the contact values themselves are those of the equation of state
    z, dz = measured_z(sim, a)
    assert abs(z_rates.mean() - z) < 3 * dz + 3 * sem


def test_haff_law_free_cooling():
    """Free cooling of the dilute mixture (eta = 0.02, eps = 0.9, gamma = 0) follows Haff's law
    T0/(1 + (1-eps^2) omega_E(T0) t/4)^2 with the Enskog frequency, within 3 ensemble standard
    errors up to t where T has dropped to ~T0/4. (Known corrections are below that: the first
    Sonine correction slows cooling by 0.5% in rate; at eta = 0.05 velocity correlations make
    the measured T ~1-2% higher than Enskog theory by tau ~ 2, so the test stays dilute.)"""
    eta, eps = 0.02, 0.9
    x = np.array([0.5, 0.5])
    w0 = theory.enskog_frequency(eta, R, M, x, 1.0)
    t_end = 8.0 / ((1 - eps**2) * w0)  # tau = (1-eps^2) omega t/4 = 2: T = T0/9
    temps = []
    for seed in range(24):
        cfg = {"system": {"n": 300, "packing_fraction": eta}, "dynamics": {"restitution": eps},
               "driving": {"kind": "none"}, "run": {"seed": seed}}
        sim = Simulation(cfg)
        rec = sim.add_operation(ObservableRecorder(t_end / 8))
        sim.run(until=t_end)
        a = rec.arrays()
        temps.append(a["temperature"])
    temps = np.array(temps)
    t = a["time"]
    mean = temps.mean(axis=0)
    sem = temps.std(axis=0, ddof=1) / np.sqrt(len(temps))
    haff = theory.haff_temperature(t, 1.0, eps, w0)
    assert mean[-1] < 0.2  # it really cooled
    np.testing.assert_array_less(np.abs(mean - haff)[1:], 3 * sem[1:])
