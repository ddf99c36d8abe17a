"""Inelastic collapse guard, the watchdog, and overlap-free long inelastic runs."""

import numpy as np
import pytest

from evmd import ObservableRecorder, Simulation, SimulationError
from evmd.kernels import engine
from evmd.kernels import layout as L
from tests.conftest import make_sim, make_state


def three_collinear():
    # 3 disks on a line, the left one moving: with eps < 7 - 4 sqrt(3) = 0.072 the sequence of
    # collisions accumulates (McNamara & Young 1992)
    return make_state([[10, 20], [12.5, 20], [15, 20]], [[1, 0], [0, 0], [0, 0]],
                      [1, 1, 1], [1, 1, 1], 40, 40)


@pytest.mark.parametrize("guard", ["tc", "velocity", "both"])
def test_three_collinear_disks_collapse_is_cut_off(guard):
    sim = make_sim(three_collinear(), restitution=0.05, dynamics={"collapse_guard": guard})
    sim.run(until=20.0)
    c = sim.counters
    assert 0 < c["guarded_collisions"] <= c["collisions"] < 100
    assert sim.min_gap()[0] > -1e-10
    np.testing.assert_allclose(np.sum(sim.velocities, axis=0), [1.0, 0.0], atol=1e-12)
    # the guard made some collisions elastic, the others dissipated: energy below the start
    assert 0.5 * np.sum(sim.velocities**2) < 0.5


def test_watchdog_stops_with_a_clear_error():
    """If events per unit time exceed run.watchdog_factor x the estimate, run() raises instead
    of spinning (here the limit is made absurdly small to trigger it: the loop's limit is
    run.watchdog_factor = 1000 x an estimate of 1e-3 events per unit time)."""
    sim = Simulation({"system": {"n": 500, "packing_fraction": 0.3}, "driving": {"kind": "none"}})
    sim.loop.max_event_rate = sim.config.run.watchdog_factor * 1e-3
    with pytest.raises(SimulationError, match="watchdog"):
        sim.run(duration=2000.0)  # ~600 events per unit time: trips after two 1e5-event windows


def test_watchdog_kernel_status():
    sim = Simulation({"system": {"n": 500, "packing_fraction": 0.3}, "driving": {"kind": "none"}})
    status, _, n_done = engine.advance(sim.w, sim.prm, sim.rng, 1e9, 1 << 40, 1000, 1.0)
    assert status == L.ST_WATCHDOG and n_done <= 2000  # the first window only starts the clock


@pytest.mark.parametrize("boundary, intruder", [("periodic", False), ("periodic-x", True)])
def test_long_inelastic_driven_run_has_no_overlaps(boundary, intruder):
    """eps = 0.7, gamma = 1, kicks on (and an intruder pulled through the fluid): the smallest
    relative gap at every sample stays above -1e-10 (round-off at contact is ~1e-15)."""
    cfg = {"system": {"n": 2000, "packing_fraction": 0.6, "boundary": boundary,
                      "aspect_ratio": 0.5 if boundary == "periodic-x" else 1.0},
           "dynamics": {"restitution": 0.7, "friction": 1.0},
           "intruder": {"enabled": intruder, "force": 20.0 if intruder else 0.0},
           "run": {"seed": 4}}
    sim = Simulation(cfg)
    rec = sim.add_operation(ObservableRecorder(0.05))
    sim.run(until=20.0)
    a = rec.arrays()
    assert sim.counters["collisions"] > 80_000  # ~ N omega_E t / 2 = 98000
    assert a["min_gap"].min() > -1e-10
