"""The theory module against published/reference values and independent integrations."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from evmd.model import theory

R = [1.0, 1.25]
M = [1.0, 1.5625]
X = [0.5, 0.5]


@pytest.mark.parametrize("eta, omega", [(0.3, 0.942), (0.5, 2.760), (0.6, 4.876), (0.7, 9.49),
                                        (0.75, 14.17), (0.8, 22.82)])
def test_enskog_frequency_reference_values(eta, omega):
    """Jenkins-Mancini values for the paper's 50:50 mixture at T = 1 (shared/notes/physics.md),
    given to the printed digits."""
    digits = len(str(omega).split(".")[1])
    assert theory.enskog_frequency(eta, R, M, X) == pytest.approx(omega, abs=0.5 * 10**-digits)


def test_driving_amplitude_reference_value():
    """p_dr = 0.4720 at eta = 0.8, gamma = 1, eps = 0.9, T = 1, f_dr = omega_E (Eq. 7)."""
    w = theory.enskog_frequency(0.8, R, M, X)
    p = theory.driving_amplitude(1.0, 1.0, 0.9, w, theory.effective_mass(1.0, 1.5625))
    assert p == pytest.approx(0.4720, abs=5e-5)


def test_monodisperse_limits():
    eta = 0.4
    for model in theory.CONTACT_MODELS:
        g = theory.contact_values(eta, [1.0], [1.0], model)[0, 0]
        assert g == pytest.approx(float(theory.contact_value_monodisperse(eta, model)), rel=1e-14)
        # omega_E = 2 n sigma g sqrt(pi T/m) and Z = 1 + 2 eta g for monodisperse disks
        n = eta / np.pi
        assert theory.enskog_frequency(eta, [1.0], [1.0], [1.0], model=model) == pytest.approx(
            2 * n * 2.0 * g * np.sqrt(np.pi), rel=1e-14)
        assert theory.compressibility_factor(eta, [1.0], [1.0], model) == pytest.approx(
            1 + 2 * eta * g, rel=1e-14)
    # Henderson's Z = (1 + eta^2/8)/(1 - eta)^2
    assert theory.compressibility_factor(eta, [1.0], [1.0]) == pytest.approx(
        (1 + eta**2 / 8) / (1 - eta) ** 2, rel=1e-14)


def test_eq7_balances_eq6():
    """With p_dr from Eq. 7, dT/dt of Eq. 6 vanishes at T (any f_dr)."""
    w = theory.enskog_frequency(0.6, R, M, X)
    m_eff = theory.effective_mass(1.0, 1.5625)
    for f in (w, 3.0):
        p = theory.driving_amplitude(1.3, 0.7, 0.8, w, m_eff, frequency=f)
        dT = -2 * 0.7 * 1.3 - w * (1 - 0.8**2) / 2 * 1.3 + f * p**2 / (2 * m_eff)
        assert abs(dT) < 1e-13


def test_cooling_closed_forms_against_ode():
    """Haff and cooling with friction vs a numerical solution of
    dT/dt = -2 gamma T - (1 - eps^2) omega_E(T0) sqrt(T/T0) T/2."""
    eps, w0, t0 = 0.8, 1.7, 2.0
    t = np.linspace(0, 5, 11)
    for gamma in (0.0, 0.6):
        def rhs(_, y):
            return [-2 * gamma * y[0] - (1 - eps**2) * w0 * np.sqrt(y[0] / t0) * y[0] / 2]
        sol = solve_ivp(rhs, (0, 5), [t0], t_eval=t, rtol=1e-11, atol=1e-13)
        np.testing.assert_allclose(theory.cooling_temperature(t, t0, eps, w0, gamma), sol.y[0],
                                   rtol=1e-8)
    np.testing.assert_allclose(theory.cooling_temperature(t, t0, eps, w0, 0.0),
                               theory.haff_temperature(t, t0, eps, w0), rtol=1e-15)


def test_driven_ideal_gas_against_ode():
    t = np.linspace(0, 3, 7)
    sol = solve_ivp(lambda _, y: [-2 * 0.9 * y[0] + 1.7], (0, 3), [0.2], t_eval=t, rtol=1e-11,
                    atol=1e-13)
    np.testing.assert_allclose(theory.driven_ideal_gas_temperature(t, 0.2, 0.9, 1.7), sol.y[0],
                               rtol=1e-8)


def test_bad_input():
    with pytest.raises(ValueError, match="contact model"):
        theory.contact_values(0.3, R, X, model="hard")
    with pytest.raises(ValueError, match="sum to 1"):
        theory.enskog_frequency(0.3, R, M, [0.5, 0.6])
    with pytest.raises(ValueError, match="packing fraction"):
        theory.contact_values(1.2, R, X)
