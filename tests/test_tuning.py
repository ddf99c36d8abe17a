"""The measured prefetch level (evmd/kernels/tuning.py): measured once, cached, and never a
cause of different results. Timing decides only *which* level is kept; nothing here asserts
a speed."""

import json

import numpy as np
import pytest

import evmd
from evmd.kernels import layout as L
from evmd.kernels import tuning
from tests.test_checkpoint import same_bytes

# large enough to be measured on any CPU (World above L2 / 8 for an L2 up to 2 MB)
CFG = {"system": {"n": 1500, "packing_fraction": 0.6}, "run": {"seed": 3},
       "dynamics": {"restitution": 0.9, "friction": 0.5}}


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("EVMD_TUNING_DIR", str(tmp_path))
    monkeypatch.delenv("EVMD_PREFETCH", raising=False)
    monkeypatch.setattr(tuning, "_MEMO", {})
    return tmp_path


def test_level_is_measured_once_then_read_from_the_cache(fresh_cache, monkeypatch):
    calls = []
    real = tuning.measure_engine_levels

    def counting(*args, **kw):
        calls.append(1)
        return real(*args, rounds=2, events=5000)

    monkeypatch.setattr(tuning, "measure_engine_levels", counting)
    sim = evmd.Simulation(CFG)
    assert 8 * tuning.world_bytes(sim.w) >= L.cache_bytes(2)
    assert calls == [1]
    entries = json.loads(tuning.cache_file().read_text())
    (key, entry), = entries.items()
    assert sim.prm.prefetch == entry["level"] in (0, 1, 2)
    assert set(entry["median_events_per_s"]) == {"0", "1", "2"}
    assert all(v > 0 for v in entry["median_events_per_s"].values())
    # another process (empty memo) reads the file and does not measure again
    monkeypatch.setattr(tuning, "_MEMO", {})
    monkeypatch.setattr(tuning, "measure_engine_levels",
                        lambda *a, **k: pytest.fail("measured although cached"))
    assert evmd.Simulation(CFG).prm.prefetch == entry["level"]


def test_measurement_changes_no_result(fresh_cache, monkeypatch):
    """A run whose level was measured (on a copy of its World) is bit for bit the run with
    the level fixed by EVMD_PREFETCH, at every level."""
    real = tuning.measure_engine_levels
    monkeypatch.setattr(tuning, "measure_engine_levels",
                        lambda *a, **k: real(*a, rounds=1, events=5000))
    measured = evmd.Simulation(CFG).run(duration=3.0)
    assert measured.counters["collisions"] > 5000
    for level in (0, 1, 2):
        monkeypatch.setenv("EVMD_PREFETCH", str(level))
        fixed = evmd.Simulation(CFG)
        assert fixed.prm.prefetch == level
        fixed.run(duration=3.0)
        assert fixed.counters == measured.counters
        assert np.array_equal(fixed.positions, measured.positions)
        assert np.array_equal(fixed.velocities, measured.velocities)


def test_copy_world_is_deep_and_keeps_the_link_view():
    sim = evmd.Simulation({"system": {"n": 200, "packing_fraction": 0.5}, "run": {"seed": 1}})
    w = tuning.copy_world(sim.w)
    for name in sim.w._fields:  # bytes: cal's links and pif (float views of integers) hold NaNs
        assert same_bytes(getattr(w, name), getattr(sim.w, name)), name
    assert np.shares_memory(w.link, w.pf) and not np.shares_memory(w.pf, sim.w.pf)
    assert np.shares_memory(w.pif, w.pi) and not np.shares_memory(w.pi, sim.w.pi)
    w.link[0, L.COUNT] += 1
    assert sim.w.link[0, L.COUNT] + 1 == w.link[0, L.COUNT]
    assert w.pf.ctypes.data % 64 == 0


def test_small_worlds_and_the_override_need_no_measurement(fresh_cache, monkeypatch):
    monkeypatch.setattr(tuning, "measure_engine_levels",
                        lambda *a, **k: pytest.fail("measured"))
    assert evmd.Simulation({"system": {"n": 100, "packing_fraction": 0.3}}).prm.prefetch == 0
    monkeypatch.setenv("EVMD_PREFETCH", "2")
    assert evmd.Simulation(CFG).prm.prefetch == 2
    monkeypatch.setenv("EVMD_PREFETCH", "3")
    with pytest.raises(ValueError, match="EVMD_PREFETCH"):
        evmd.Simulation(CFG)
