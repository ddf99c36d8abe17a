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
    of spinning (here the estimate is made absurdly small to trigger it)."""
    sim = Simulation({"system": {"n": 500, "packing_fraction": 0.3}, "driving": {"kind": "none"}})
    sim.derived.expected_event_rate = 1e-3
    with pytest.raises(SimulationError, match="watchdog"):
        sim.run(duration=2000.0)  # ~600 events per unit time: trips after two 1e5-event windows


def test_watchdog_limit_follows_a_heated_fluid():
    """Event rates grow as sqrt(T): a fluid far hotter than the temperature the estimate was
    made at (a strong force heats it; here an elastic gas started at T = 100 against
    driving.temperature = 1) is not a collapse. Its rate is ~10 x the estimate, above
    run.watchdog_factor = 3 (a fixed limit would stop it), and it runs through; the same
    factor still stops the collapse of a cold gas whose estimate is absurdly small."""
    cfg = {"system": {"n": 500, "packing_fraction": 0.3}, "driving": {"kind": "none"},
           "run": {"watchdog_factor": 3.0}}
    sim = Simulation(cfg)
    hot = sim.state
    hot.velocities *= 10.0 / np.sqrt(hot.temperature())
    sim = Simulation(cfg, state=hot)
    sim.run(duration=60.0)  # 3.3e5 events: the watchdog judges windows of 1e5
    rate = sim.counters["events"] / 60.0
    assert rate > 3.0 * sim.derived.expected_event_rate  # over the fixed limit
    assert abs(sim.state.temperature() - 100.0) < 1e-6 * 100.0  # elastic: still hot
    cold = Simulation(cfg)
    cold.derived.expected_event_rate = 1e-3
    with pytest.raises(SimulationError, match="watchdog"):
        cold.run(duration=2000.0)


def test_watchdog_kernel_status():
    sim = Simulation({"system": {"n": 500, "packing_fraction": 0.3}, "driving": {"kind": "none"}})
    status, _, n_done = engine.advance(sim.w, sim.prm, sim.rng, 1e9, 1 << 40, 1000, 1.0)
    assert status == L.ST_WATCHDOG and n_done <= 2000  # the first window only starts the clock


@pytest.mark.parametrize("boundary, intruder", [("periodic", False), ("periodic-x", True)])
def test_long_inelastic_driven_run_has_no_overlaps(boundary, intruder):
    """eps = 0.7, gamma = 1, kicks on (and an intruder pulled through the fluid): the smallest
    relative gap at every sample stays above -1e-10 (round-off at contact is ~1e-15), by the
    engine's min_gap and by the independent periodic cKDTree check of test_long_runs (a disk
    filed in the wrong cell is invisible to the engine's own, cell-based measure)."""
    from tests.test_long_runs import OverlapCheck

    cfg = {"system": {"n": 2000, "packing_fraction": 0.6, "boundary": boundary,
                      "aspect_ratio": 0.5 if boundary == "periodic-x" else 1.0},
           "dynamics": {"restitution": 0.7, "friction": 1.0},
           "intruder": {"enabled": intruder, "force": 20.0 if intruder else 0.0},
           "run": {"seed": 4}}
    sim = Simulation(cfg)
    rec = sim.add_operation(ObservableRecorder(0.05))
    tree = sim.add_operation(OverlapCheck(0.05))
    sim.run(until=20.0)
    a = rec.arrays()
    assert sim.counters["collisions"] > 80_000  # ~ N omega_E t / 2 = 98000
    assert a["min_gap"].min() > -1e-10
    assert len(tree.gaps) == len(a["min_gap"]) and min(tree.gaps) > -1e-10
    # the tree sees pairs up to 2 r_max apart; none may be closer than the engine's minimum
    assert np.all(a["min_gap"] <= np.array(tree.gaps) + 1e-12)


def test_a_run_stopped_by_the_watchdog_keeps_its_observables(tmp_path):
    """evmd.run stopped by the watchdog (inelastic collapse without a guard: eps = 0.1, no
    driving, stops near t = 0.56) writes DIR/stopped.h5 with the observables sampled up to
    the stop, which the error names; run.h5 keeps the start checkpoint, and an overwriting
    run clears the file."""
    import evmd
    from evmd.io.runfile import read_stopped

    cfg = {"system": {"n": 300, "packing_fraction": 0.5},
           "dynamics": {"restitution": 0.1, "friction": 0.0, "collapse_guard": "none"},
           "driving": {"kind": "none"},
           "run": {"duration": 200.0, "equilibration": 0.0, "sample_interval": 0.01}}
    with pytest.raises(SimulationError, match="watchdog") as err:
        evmd.run(cfg, tmp_path / "r")
    assert "stopped.h5" in str(err.value)
    obs, attrs = read_stopped(tmp_path / "r")
    assert "watchdog" in attrs["error"] and attrs["format"] == "evmd-stopped"
    t = obs["time"]
    assert len(t) >= 10 and np.allclose(np.diff(t), 0.01)
    assert 0 < t[-1] < 200.0 and np.all(np.isfinite(obs["temperature"]))
    assert obs["temperature"][-1] < obs["temperature"][0]  # it cooled on its way to collapse
    assert (tmp_path / "r" / "run.h5").exists()
    cfg["dynamics"]["collapse_guard"] = "tc"
    cfg["run"]["duration"] = 0.1
    evmd.run(cfg, tmp_path / "r", overwrite=True)
    assert not (tmp_path / "r" / "stopped.h5").exists()
