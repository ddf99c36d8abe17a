"""Particle numbering: evmd renumbers the start states it generates along a Morton curve
(state.spatially_ordered) because neighbours close in memory make the event loop faster. This
is only allowed because the dynamics do not depend on the labels; these tests check that, and
that the order is local and is accepted wherever a start state is read."""

import numpy as np
import pytest

import evmd
from evmd.config import Config, ConfigError
from evmd.init.start import start_state
from evmd.init.placement import spatial_order
from evmd.io.states import write_states
from evmd.model.state import INTRUDER


@pytest.mark.parametrize("eta, dynamics, boundary", [
    (0.6, {"restitution": 1.0, "friction": 0.0}, "periodic"),
    (0.6, {"restitution": 0.8, "friction": 0.3}, "periodic"),
    (0.35, {"restitution": 0.8, "friction": 0.3}, "periodic-x"),
    (0.35, {"restitution": 0.9, "friction": 0.0}, "walls"),
])
def test_relabelling_is_bitwise_invariant(eta, dynamics, boundary):
    """Without stochastic kicks (whose random numbers are drawn in label order) the trajectory
    of a relabelled start state is the relabelled trajectory, bit for bit: contact times and
    Eq. (1) are symmetric in the pair, and exact ties, the only place where labels could break
    symmetry, do not occur. A single differing bit would grow by chaos to O(1) over the
    collisions run here, so exact equality is the right tolerance.

    Walls only with random starts: lattice starts put rows of disks exactly at contact with a
    wall (gap 0), whose simultaneous wall events at t = 0 are ordered by label; the two
    trajectories then differ by round-off (1e-14 after ~600 collisions, measured)."""
    cfg = Config.from_dict({"system": {"n": 300, "packing_fraction": eta, "boundary": boundary},
                            "dynamics": dynamics, "driving": {"kind": "none"},
                            "run": {"seed": 5}})
    st = start_state(cfg, np.random.default_rng(1))
    perm = np.random.default_rng(2).permutation(st.n)
    a = evmd.Simulation(cfg, state=st)
    b = evmd.Simulation(cfg, state=st.reordered(perm))
    a.run(duration=10.0)
    b.run(duration=10.0)
    assert a.counters["collisions"] > 500
    assert a.counters["collisions"] == b.counters["collisions"]
    assert np.array_equal(a.positions[perm], b.positions)
    assert np.array_equal(a.velocities[perm], b.velocities)


def test_spatial_order_is_a_local_permutation():
    """A permutation whose consecutive particles are neighbours: the median distance between
    particles k and k+1 is about one bin (2.5 here), against ~L/2 for random labels."""
    rng = np.random.default_rng(3)
    pos = rng.uniform(0.0, 200.0, size=(5000, 2))
    order = spatial_order(pos, 2.5)
    assert np.array_equal(np.sort(order), np.arange(5000))
    step = np.hypot(*(pos[order][1:] - pos[order][:-1]).T)
    assert np.median(step) < 2 * 2.5
    assert np.median(np.hypot(*(pos[1:] - pos[:-1]).T)) > 50.0
    assert np.array_equal(order, spatial_order(pos, 2.5))  # deterministic


@pytest.mark.parametrize("eta", [0.3, 0.7])
def test_generated_start_states_are_spatially_ordered(eta):
    """Random (0.3) and lattice (0.7) starts with an intruder: consecutive disks are neighbours
    and the composition is unchanged (found by species, not by index)."""
    cfg = Config.from_dict({"system": {"n": 2000, "packing_fraction": eta},
                            "intruder": {"enabled": True, "force": 1.0}})
    st = start_state(cfg, np.random.default_rng(4))
    step = np.hypot(*(st.positions[1:] - st.positions[:-1]).T)
    assert np.median(step) < 6.0 < 0.1 * st.box.lx
    assert np.count_nonzero(st.species == INTRUDER) == 1
    assert st.radii[st.intruder_index] == cfg.intruder.radius


def test_start_state_files_are_read_in_any_order(tmp_path):
    """[system] initial accepts a state whatever its particle order, and still rejects one
    whose composition differs from the config."""
    cfg = Config.from_dict({"system": {"n": 300, "packing_fraction": 0.4},
                            "intruder": {"enabled": True}})
    st = start_state(cfg, np.random.default_rng(5))
    shuffled = st.reordered(np.random.default_rng(6).permutation(st.n))
    path = write_states(tmp_path / "s.h5", [shuffled])
    sim = evmd.Simulation(cfg.replace(system={"initial": str(path)}))
    assert np.array_equal(sim.positions, shuffled.positions)
    wrong = shuffled.copy()
    wrong.radii[np.flatnonzero(wrong.species == 0)[0]] = 1.1
    path2 = write_states(tmp_path / "w.h5", [wrong])
    with pytest.raises(ConfigError, match="particle radii"):
        evmd.Simulation(cfg.replace(system={"initial": str(path2)}))


def test_prefetch_changes_nothing_but_speed():
    """Cache prefetches (Params.prefetch, layout.prefetch_level) are hints to the CPU only: a
    driven run with the intruder (kicks, force kicks, the large particle's window) is bit for
    bit the same at every prefetch level."""
    cfg = {"system": {"n": 1200, "packing_fraction": 0.6}, "run": {"seed": 7},
           "dynamics": {"restitution": 0.8, "friction": 0.5},
           "intruder": {"enabled": True, "force": 5.0, "force_model": "kicks"}}
    sims = []
    for level in (0, 1, 2):
        sim = evmd.Simulation(cfg)
        sim.prm = sim.prm._replace(prefetch=level)
        sim.run(duration=10.0)
        sims.append(sim)
    a = sims[0]
    assert a.counters["collisions"] > 2000 and a.counters["force_kicks"] > 0
    for b in sims[1:]:
        assert a.counters == b.counters
        assert np.array_equal(a.positions, b.positions)
        assert np.array_equal(a.velocities, b.velocities)


def test_prefetch_level_follows_the_l2_size():
    """Level 0 for a World within half the L2, 1 above it, 2 above four times the L2."""
    from evmd.kernels import layout as L

    l2 = L.cache_bytes(2)
    assert l2 >= 64 << 10
    assert L.prefetch_level([np.zeros(l2 // 16)]) == 0
    assert L.prefetch_level([np.zeros(l2 // 16 + 1)]) == 1
    assert L.prefetch_level([np.zeros(4 * l2 // 8 + 1)]) == 2
    assert evmd.Simulation({"system": {"n": 100, "packing_fraction": 0.3}}).prm.prefetch == 0


def test_prefetch_leaves_the_compression_unchanged(monkeypatch):
    """The LS growth loop prefetches like the engine; the compressed state is bit for bit
    the same with the prefetches off and at level 2."""
    import evmd.init.packing as P

    cfg = Config.from_dict({"system": {"n": 400, "packing_fraction": 0.78}, "run": {"seed": 2}})
    states = []
    for level in (0, 2):
        monkeypatch.setattr(P.L, "prefetch_level", lambda world, level=level: level)
        states.append(start_state(cfg, np.random.default_rng(4)))
    assert np.array_equal(states[0].positions, states[1].positions)
    assert np.array_equal(states[0].velocities, states[1].velocities)
