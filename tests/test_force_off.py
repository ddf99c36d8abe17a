"""intruder.force_off_equilibration: the start runs with the force off before the switch-on
(the paper's Sec. 3.2), for every kind of start; 0 (the default) leaves the start untouched
(tests/test_bitwise.py holds the goldens of that)."""

import numpy as np
import pytest

import evmd
from evmd.config import Config, ConfigError
from evmd.init.placement import intruder_position, make_box, composition
from evmd.init.start import start_state
from evmd.model import theory


def _cfg(force_off, force=100.0, eta=0.3):
    return Config.from_dict({
        "system": {"n": 200, "packing_fraction": eta, "boundary": "periodic-x",
                   "aspect_ratio": 0.5},
        "dynamics": {"restitution": 0.9, "friction": 1.0},
        "intruder": {"enabled": True, "force": force, "force_model": "kicks",
                     "force_off_equilibration": force_off},
        "run": {"equilibration": 0.0, "duration": 2.0, "sample_interval": 0.1}})


def test_the_force_is_off_before_the_switch_on():
    """With F = 100 at eta 0.3 the intruder drifts ~mu F t = 0.18 x 100 x 2 = 36 R_s in two
    time units (docs/paper.md's medium mobility); during a force-off phase of the same length
    it only diffuses, rms sqrt(2 D t) ~ 1 R_s with D <= T/(m_0 gamma) = 0.25: it ends within
    5 R_s of where it was placed, and the start's meta records the phase and time 0."""
    cfg = _cfg(2.0)
    radii, _, _ = composition(cfg)
    x0 = np.asarray(intruder_position(cfg, make_box(cfg, radii)))
    st = start_state(cfg, np.random.default_rng(3))
    assert st.time == 0.0 and st.meta["force_off_equilibration"] == 2.0
    # the phase ran the driven fluid: N omega_E t / 2 = 188 pair collisions expected
    # (Enskog, eta 0.3, T = 1; Poisson sd 14, T within ~10% of 1): within 30%
    want = 200 * theory.enskog_frequency(0.3, (1.0, 1.25), (1.0, 1.5625), (0.5, 0.5), 1.0)
    assert abs(st.meta["force_off_collisions"] / want - 1) < 0.3
    assert st.meta["start"] == "random"
    i = int(np.argmax(st.radii))
    assert np.linalg.norm(st.positions[i] - x0) < 5.0
    sim = evmd.Simulation(_cfg(0.0), seed=3, state=st)  # the same state, force on
    sim.run(until=2.0)
    assert sim.positions[i, 0] - st.positions[i, 0] > 15.0


def test_force_off_applies_to_a_compressed_start_too():
    cfg = _cfg(0.5, eta=0.75).replace(packing={"equilibration": 0.0})
    st = start_state(cfg, np.random.default_rng(1))
    assert st.meta["start"] == "compressed" and st.meta["force_off_equilibration"] == 0.5


def test_default_start_is_untouched_and_bad_values_refused():
    a = start_state(_cfg(0.0), np.random.default_rng(5))
    assert "force_off_equilibration" not in a.meta
    for bad in (-1.0, float("nan"), "soon"):
        with pytest.raises(ConfigError, match="intruder.force_off_equilibration"):
            _cfg(bad)
