"""Stochastic driving (Eqs. 2, 6, 7) and the pulled intruder (Eqs. 3, 11).

Statistical tolerances are multiples of the standard error over independent seeds; since a run
is a pure function of (config, seed) the outcome of each test is deterministic, and the chosen
multiple (4) makes a false failure of a correct code improbable (< 1e-4 per comparison).
"""

import math

import numpy as np
import pytest

from evmd import ObservableRecorder, Simulation
from evmd.model import theory
from evmd.model.state import Box, State
from tests.conftest import make_sim


def ideal_gas_state(n, seed, lx=400.0):
    """n point-like disks (radius 1e-6: no collisions in practice), half small, half big."""
    rng = np.random.default_rng(seed)
    species = np.repeat([0, 1], n // 2)
    masses = np.where(species == 0, 1.0, 1.5625)
    pos = rng.random((n, 2)) * lx
    vel = rng.standard_normal((n, 2)) / np.sqrt(masses)[:, None]
    return State(pos, vel, np.full(n, 1e-6), masses, species, Box(lx, lx, "periodic"))


def test_ideal_gas_kicks_relax_each_species_to_its_closed_form():
    """No collisions, gamma > 0, single kicks at rate f: each species relaxes as
    dT_i/dt = -2 gamma T_i + f p_dr^2/m_i, i.e. T_i(t) = T_i,inf + (T0 - T_i,inf) e^(-2 gamma t)
    with T_i,inf = f p_dr^2/(2 gamma m_i); the mixture mean obeys Eq. 6 with m_eff."""
    gamma, f, T = 1.0, 2.0, 1.0
    m_eff = theory.effective_mass(1.0, 1.5625)
    p_dr = theory.driving_amplitude(T, gamma, 1.0, omega_e=1.0, m_eff=m_eff, frequency=f)
    times = np.array([0.25, 0.5, 1.0, 2.0, 4.0])
    runs = {0: [], 1: [], "all": []}
    for seed in range(8):
        st = ideal_gas_state(2000, seed)
        sim = make_sim(st, friction=gamma, seed=seed, system={"cell_size": 20.0},
                       driving={"kind": "single", "frequency": f, "temperature": T})
        assert sim.derived.kick_amplitude == pytest.approx(p_dr)
        rec = sim.add_operation(ObservableRecorder(0.25))
        sim.run(until=4.0)
        a = rec.arrays()
        idx = np.searchsorted(a["time"], times)
        runs[0].append(a["temperature_small"][idx])
        runs[1].append(a["temperature_big"][idx])
        runs["all"].append(a["temperature"][idx])
        assert sim.counters["collisions"] == 0
    for key, mass in ((0, 1.0), (1, 1.5625), ("all", None)):
        x = np.array(runs[key])
        mean, sem = x.mean(0), x.std(0, ddof=1) / np.sqrt(len(x))
        power = f * p_dr**2 / mass if mass else f * p_dr**2 / (2 * m_eff)
        ref = theory.driven_ideal_gas_temperature(times, 1.0, gamma, power)
        np.testing.assert_array_less(np.abs(mean - ref), 4 * sem + 1e-12)
    # the species end at different temperatures (kicks inject p^2/m): T_s/T_b = m_b/m_s
    assert np.mean(np.array(runs[0])[:, -1]) / np.mean(np.array(runs[1])[:, -1]) == pytest.approx(
        1.5625, rel=0.05)


def test_kicks_inject_the_power_of_eq_6():
    """Measured kick energy per particle and time equals f_dr p_dr^2/(2 m_eff) within error."""
    cfg = {"system": {"n": 2000, "packing_fraction": 0.3}, "dynamics": {"restitution": 0.9,
           "friction": 1.0}, "run": {"seed": 2}}
    energies = []
    for seed in range(6):
        sim = Simulation(cfg, seed=seed)
        sim.run(until=5.0)
        energies.append(sim.counters["kick_energy"] / (sim.n * 5.0))
    d = sim.derived
    expected = d.kick_frequency * d.kick_amplitude**2 / (2 * d.m_eff)
    e = np.array(energies)
    assert abs(e.mean() - expected) < 4 * e.std(ddof=1) / np.sqrt(len(e))


def frictionless_pull_config(force, seed=0, boundary="periodic-x"):
    return {"system": {"n": 1000, "packing_fraction": 0.5, "boundary": boundary,
                       "aspect_ratio": 1.0},
            "dynamics": {"restitution": 0.9, "friction": 0.0},
            "driving": {"kind": "auto", "temperature": 1.0},
            "intruder": {"enabled": True, "force": force, "kick_interval": 1e-3,
                         "force_model": "kicks"},
            "run": {"seed": seed}}


def test_frictionless_pull_momentum_grows_as_F_t():
    """gamma = 0: collisions, walls normal to z and pair kicks conserve momentum_x, so
    sum m v_x = F t exactly (Eq. 11) at multiples of the force-kick interval (kicks at
    (k - 1/2) Delta t)."""
    force = 7.0
    sim = Simulation(frictionless_pull_config(force))
    assert sim.derived.kick_kind == "pair"
    rec = sim.add_operation(ObservableRecorder(0.1))
    sim.run(until=5.0)
    a = rec.arrays()
    scale = np.sum(sim.masses * np.abs(sim.velocities[:, 0]))
    np.testing.assert_allclose(a["momentum_x"], force * a["time"], rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(a["force_impulse_x"], force * a["time"], rtol=1e-12)
    assert sim.counters["kicks"] > 5_000 and sim.counters["collisions"] > 5_000


def test_pair_kicks_conserve_momentum():
    cfg = frictionless_pull_config(0.0, boundary="periodic")
    cfg["intruder"]["enabled"] = False
    sim = Simulation(cfg)
    rec = sim.add_operation(ObservableRecorder(0.5))
    sim.run(until=10.0)
    a = rec.arrays()
    scale = np.sum(sim.masses * np.hypot(*sim.velocities.T))
    assert np.abs(a["momentum_x"]).max() < 1e-12 * scale
    assert np.abs(a["momentum_z"]).max() < 1e-12 * scale
    assert sim.counters["kicks"] > 10_000


def test_friction_pull_momentum_follows_eq_11():
    """gamma > 0: <sum m v_x>(t) = F (1 - exp(-gamma t))/gamma (Eq. 11, P(0) = 0), the ensemble
    mean over seeds within 4 standard errors (single kicks add momentum noise)."""
    gamma, force = 1.0, 200.0
    cfg = {"system": {"n": 500, "packing_fraction": 0.3, "boundary": "periodic-x"},
           "dynamics": {"restitution": 0.9, "friction": gamma},
           "intruder": {"enabled": True, "force": force, "kick_interval": 1e-3,
                         "force_model": "kicks"}}
    px = []
    for seed in range(16):
        sim = Simulation(cfg, seed=seed)
        rec = sim.add_operation(ObservableRecorder(0.5))
        sim.run(until=4.0)
        a = rec.arrays()
        px.append(a["momentum_x"])
    px = np.array(px)
    t = a["time"]
    ref = force * (1 - np.exp(-gamma * t)) / gamma
    mean, sem = px.mean(0), px.std(0, ddof=1) / np.sqrt(len(px))
    np.testing.assert_array_less(np.abs(mean - ref)[1:], 4 * sem[1:])
    assert ref[-1] > 10 * sem[-1]  # the test resolves the signal


def test_free_intruder_reaches_terminal_velocity():
    """A lone intruder: v(t) = F/(m0 gamma) (1 - e^(-gamma t)); force kicks at midpoints give
    O((gamma Delta t)^2) = 1e-6 relative error for Delta t = 1e-3."""
    st = State([[50.0, 50.0]], [[0.0, 0.0]], [2.0], [4.0], [2], Box(100.0, 100.0, "periodic"))
    sim = make_sim(st, friction=1.0, intruder={"enabled": True, "force": 10.0,
                                               "kick_interval": 1e-3, "force_model": "kicks"})
    rec = sim.add_operation(ObservableRecorder(1.0))
    sim.run(until=8.0)
    a = rec.arrays()
    v_ref = 10.0 / 4.0 * (1 - np.exp(-a["time"]))
    np.testing.assert_allclose(a["intruder_vx"], v_ref, rtol=1e-6, atol=1e-12)


def test_fluid_slows_the_intruder():
    """In the driven fluid the intruder's mean velocity is well below the free F/(m0 gamma)."""
    cfg = {"system": {"n": 1000, "packing_fraction": 0.5, "boundary": "periodic-x",
                      "aspect_ratio": 0.5},
           "dynamics": {"restitution": 0.9, "friction": 1.0},
           "intruder": {"enabled": True, "force": 10.0}, "run": {"seed": 3}}
    sim = Simulation(cfg)
    rec = sim.add_operation(ObservableRecorder(0.5))
    sim.run(until=40.0)
    a = rec.arrays()
    sel = a["time"] >= 5
    from evmd.analysis.statistics import rate_estimate
    v = rate_estimate(a["intruder_x"][sel], a["time"][sel])
    free = 10.0 / 4.0
    assert v.mean > 5 * v.sem          # it moves along F
    assert v.mean + 5 * v.sem < 0.8 * free


def test_driven_temperature_meets_eq_7_when_dilute():
    """Eq. 7 fixes p_dr so that dT/dt = 0 at T = 1 if collisions dissipate at the Enskog rate
    with a Maxwellian. With small frequent kicks (f_dr = 20 >> omega_E = 0.096) the velocity
    distribution stays close to Maxwellian and at eta = 0.05 Enskog is accurate, so T = 1
    (the residual (1-eps^2)(omega_E - omega) T/(4 gamma) is ~1e-4): |T - 1| < 4 sem with
    sem < 0.3%. (With the paper's f_dr = omega_E << gamma the kicks are rare and large and T
    approaches 1 only as ~sqrt(eta): 0.977 at eta = 0.05, 0.991 at 0.005, 1.002 at 0.001; see
    docs/driving.md.)"""
    cfg = {"system": {"n": 4000, "packing_fraction": 0.05},
           "dynamics": {"restitution": 0.7, "friction": 1.0},
           "driving": {"frequency": 20.0}, "run": {"seed": 9}}
    sim = Simulation(cfg)
    sim.run(until=3.0)
    rec = sim.add_operation(ObservableRecorder(0.5))
    sim.run(until=103.0)
    from evmd.analysis.statistics import mean_sem
    est = mean_sem(rec.arrays()["temperature"])
    assert est.sem < 0.003
    assert abs(est.mean - 1.0) < 4 * est.sem, (est.mean, est.sem)


@pytest.mark.parametrize("kind, friction", [("single", 1.0), ("pair", 0.0)])
def test_kick_convention_rates(kind, friction):
    """Each particle takes part in kicks at rate f_dr: single kicks N f_dr per unit time, pair
    kicks N f_dr/2 events (each moving two disks). Poisson counts: 4 sqrt(expected)."""
    cfg = {"system": {"n": 1000, "packing_fraction": 0.3},
           "dynamics": {"restitution": 0.9, "friction": friction},
           "driving": {"kind": kind}, "run": {"seed": 5}}
    sim = Simulation(cfg)
    sim.run(until=10.0)
    d = sim.derived
    expected = sim.n * d.kick_frequency * 10.0 * (1.0 if kind == "single" else 0.5)
    assert abs(sim.counters["kicks"] - expected) < 4 * math.sqrt(expected)


def _intruder_velocity(kick_interval_omega, members, duration):
    """Ensemble estimate of the stationary intruder velocity at eta = 0.5, gamma = 1,
    eps = 0.9, F = 5 with force kicks every kick_interval_omega / omega_E."""
    from evmd.analysis.statistics import ensemble_mean
    from evmd.jobs.ensemble import run_member
    omega = theory.enskog_frequency(0.5, [1.0, 1.25], [1.0, 1.5625], [0.5, 0.5])
    cfg = {"system": {"n": 1000, "packing_fraction": 0.5, "boundary": "periodic-x",
                      "aspect_ratio": 0.5},
           "dynamics": {"restitution": 0.9, "friction": 1.0},
           "intruder": {"enabled": True, "force": 5.0, "force_model": "kicks",
                        "kick_interval": kick_interval_omega / omega},
           "run": {"duration": duration, "equilibration": 5.0, "sample_interval": 0.5}}
    return ensemble_mean([run_member(cfg, 11, k)["intruder_velocity_mean"]
                          for k in range(members)])


def _assert_kick_interval_converged(members, duration):
    coarse = _intruder_velocity(1e-3, members, duration)
    fine = _intruder_velocity(1e-4, members, duration)
    err = math.hypot(coarse.sem, fine.sem)
    assert fine.mean > 5 * fine.sem  # the intruder moves: a signal to compare
    assert abs(coarse.mean - fine.mean) < 4 * err, (coarse, fine)


def test_kick_interval_convergence_quick():
    """Stationary intruder velocity is the same for Delta t = 1e-3/omega_E and 1e-4/omega_E
    (Eq. 3's 1e-4 is converged): within 4 combined standard errors (~4% here)."""
    _assert_kick_interval_converged(members=8, duration=60.0)


@pytest.mark.validation
def test_kick_interval_convergence_precise():
    """The same at ~0.5% precision (32 members x 400 time units each)."""
    _assert_kick_interval_converged(members=32, duration=400.0)


def test_measured_amplitude_reaches_the_target_temperature():
    """driving.amplitude = "measured" (evmd.model.calibration): the stationary temperature is
    the target within 4 blocking sem, where Eq. (7) with omega_E misses it (eta = 0.6,
    eps = 0.7, gamma = 0.1: collisions dominate the dissipation and dissipate less per
    collision than molecular chaos says; measured T = 1.08 +- 0.006 with N = 600, seed 1).
    The reference is the target itself: the calibration's purpose. The calibrated run's
    temperature has two independent errors: its own (the blocking sem) and the last
    calibration round's, which sets p_dr from T measured over half a round: a relative error
    d in that T gives the same relative error in the run's T (the amplitude's T^(3/2) rule).
    The variance of a time average goes as 1/length beyond the correlation time, so that
    error is the run's sem x sqrt(run length / half a round); the tolerance is 4 of the two
    combined. (With the default 10-unit half rounds, seeds 1-3 on cells and lists gave T =
    0.96-1.02; calibration_time = 60 makes that error sqrt(3) smaller.)"""
    from evmd.analysis import mean_sem

    half = 30.0
    base = {"system": {"n": 600, "packing_fraction": 0.6},
            "dynamics": {"restitution": 0.7, "friction": 0.1},
            "run": {"duration": 60.0, "equilibration": 5.0, "sample_interval": 0.2}}
    temps = {}
    for amplitude in ("enskog", "measured"):
        sim = Simulation(dict(base, driving={"amplitude": amplitude,
                                             "calibration_time": 2 * half}), seed=1)
        rec = sim.add_operation(ObservableRecorder(0.2))
        sim.run(until=65.0)
        a = rec.arrays()
        t_run = a["temperature"][a["time"] >= 5.0]
        temps[amplitude] = mean_sem(t_run)
        if amplitude == "measured":
            cal = sim.derived.calibration
            assert len(cal) == 3 and sim.derived.kick_amplitude_source == "measured"
            assert sim.derived.kick_amplitude == cal[-1]["next_kick_amplitude"]
            sigma_cal = temps[amplitude].sem * math.sqrt(base["run"]["duration"] / half)
    ens, meas = temps["enskog"], temps["measured"]
    assert abs(ens.mean - 1.0) > 4 * ens.sem, ens  # the effect the option corrects
    assert abs(meas.mean - 1.0) < 4 * np.hypot(meas.sem, sigma_cal), (meas, sigma_cal)


def test_given_amplitude_is_used_as_is():
    sim = Simulation({"system": {"n": 200, "packing_fraction": 0.3},
                      "dynamics": {"restitution": 0.8, "friction": 1.0},
                      "driving": {"amplitude": 0.25}}, seed=1)
    assert sim.derived.kick_amplitude == 0.25 and sim.prm.kick_amplitude == 0.25
    assert sim.derived.kick_amplitude_source == "given"
