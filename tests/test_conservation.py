"""Conservation laws and the exact friction decay, with collisions on."""

import numpy as np
import pytest

from evmd import ObservableRecorder, Simulation


def elastic_config(n, eta, friction=0.0, boundary="periodic", seed=1):
    return {"system": {"n": n, "packing_fraction": eta, "boundary": boundary},
            "dynamics": {"restitution": 1.0, "friction": friction},
            "driving": {"kind": "none"}, "run": {"seed": seed}}


def test_energy_conserved_over_a_million_collisions():
    """eps = 1, gamma = 0: kinetic energy is conserved to 1e-10 relative over >= 1e6 collisions.
    Each collision conserves energy to a few ulps; the accumulated error is a random walk,
    ~1e-16 * sqrt(1e6) ~ 1e-13, so 1e-10 flags any systematic leak."""
    sim = Simulation(elastic_config(2000, 0.5))
    rec = sim.add_operation(ObservableRecorder(5.0))
    sim.run(until=400.0)
    assert sim.counters["collisions"] >= 1_000_000
    e = rec.arrays()["kinetic_energy"]
    assert np.max(np.abs(e - e[0])) / e[0] < 1e-10
    # total momentum starts at 0 and stays at round-off: |P| << sum m |v|
    p = np.array([rec.arrays()["momentum_x"], rec.arrays()["momentum_z"]])
    scale = np.sum(sim.masses * np.hypot(*sim.velocities.T))
    assert np.abs(p).max() < 1e-12 * scale


def test_friction_decay_exact_with_collisions():
    """eps = 1, gamma > 0: collisions conserve energy and momentum, so E(t) = E0 exp(-2 gamma t)
    and P(t) = P0 exp(-gamma t) exactly; checked to 1e-10 relative with a drifting start."""
    gamma = 0.2
    sim = Simulation(elastic_config(1000, 0.6, friction=gamma, seed=3))
    st = sim.state
    st.velocities += np.array([0.8, -0.3])  # give the system a total momentum
    sim.state = st  # events predicted again from the new velocities
    rec = sim.add_operation(ObservableRecorder(0.25))
    sim.run(until=10.0)
    a = rec.arrays()
    t = a["time"]
    assert sim.counters["collisions"] > 5_000
    np.testing.assert_allclose(a["kinetic_energy"], a["kinetic_energy"][0] * np.exp(-2 * gamma * t),
                               rtol=1e-10)
    for comp in ("momentum_x", "momentum_z"):
        np.testing.assert_allclose(a[comp], a[comp][0] * np.exp(-gamma * t), rtol=1e-10)


@pytest.mark.parametrize("boundary", ["periodic-x", "walls"])
def test_elastic_walls_conserve_energy(boundary):
    sim = Simulation(elastic_config(1000, 0.4, boundary=boundary, seed=5))
    rec = sim.add_operation(ObservableRecorder(2.0))
    sim.run(until=100.0)
    assert sim.counters["wall_collisions"] > 100
    e = rec.arrays()["kinetic_energy"]
    assert np.max(np.abs(e - e[0])) / e[0] < 1e-12
    if boundary == "periodic-x":  # walls normal to z do not change momentum_x
        px = rec.arrays()["momentum_x"]
        assert np.abs(px).max() < 1e-12 * np.sum(sim.masses * np.hypot(*sim.velocities.T))
