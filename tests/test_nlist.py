"""The neighbour lists (kernels/nlist.py, run.neighbour_search): the same physics as the cell
engine, checked against the naive O(N^2) reference event by event, against the cell engine
run for run, and over long runs by conservation and overlaps; which cases take them."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tests import test_engine_exact
from tests.conftest import KernelStepper, make_sim
from evmd.kernels import layout as L
from evmd.kernels import nlist
from tests.naive_edmd import NaiveSystem
from tests.test_engine_exact import _random_small_system


def lists(shell):
    """The run section of a config on the neighbour lists with this shell [R_s]."""
    return {"neighbour_search": "lists", "neighbour_shell": shell}


CELLS = {"neighbour_search": "cells"}


@pytest.mark.parametrize("n, eta, shell", [(40, 0.3, 0.4), (40, 0.4, 1.5), (60, 0.45, 0.2)])
def test_lists_shadow_naive_reference(rng, n, eta, shell):
    """1000 consecutive collisions, each reproduced by the naive reference restarted from
    the prototype's state after the previous one (as test_engine_shadows_naive_reference)."""
    st = _random_small_system(rng, n, "periodic", False, eta)
    sim = make_sim(st, run=lists(shell))
    assert sim.loop.lists
    stepper = KernelStepper(sim)
    pos, vel, t = st.positions.copy(), st.velocities.copy(), 0.0
    box = np.array([st.box.lx, st.box.lz])
    for _ in range(1000):
        ref = NaiveSystem(pos, vel, st.radii, st.masses, st.box.lx, st.box.lz, True, True,
                          1.0, 0.0, 1.0)
        dt, kind, i, j = ref.next_event()
        t_ev, ei, ej, epos, evel = stepper.next_physical()
        epos %= box
        assert kind == "pair" and {ei, ej} == {i, j}
        assert t_ev == pytest.approx(t + dt, abs=1e-9 * max(1.0, t))
        ref.stream(t_ev - t)
        ref.collide(kind, i, j)
        ref.wrap()
        d = epos - ref.pos
        d -= box * np.round(d / box)
        assert np.abs(d).max() < 1e-9
        np.testing.assert_allclose(evel, ref.vel, atol=1e-9 * max(1.0, np.abs(ref.vel).max()))
        pos, vel, t = epos, evel, t_ev
    assert sim.counters["list_expiries"] > 0 and sim.counters["cell_crossings"] == 0


def _energy_momentum(sim):
    s = sim.state
    m = s.masses[:, None]
    return 0.5 * float(np.sum(m * s.velocities**2)), np.sum(m * s.velocities, axis=0)


def _min_gap(sim):
    s = sim.state
    box = [s.box.lx, s.box.lz]
    pos = np.mod(s.positions, box)
    tree = cKDTree(pos, boxsize=box)
    pairs = tree.query_pairs(2.5 * 1.01, output_type="ndarray")
    d = pos[pairs[:, 0]] - pos[pairs[:, 1]]
    d -= np.array(box) * np.round(d / box)
    sig = s.radii[pairs[:, 0]] + s.radii[pairs[:, 1]]
    return float(np.min(np.hypot(d[:, 0], d[:, 1]) / sig - 1.0))


@pytest.mark.parametrize("eta, shell", [(0.8, 1.2), (0.5, 3.0)])  # 3.0: lists overflow
def test_lists_conserve_and_never_overlap(eta, shell):
    cfg = {"system": {"n": 2000, "packing_fraction": eta, "boundary": "periodic"},
           "dynamics": {"restitution": 1.0, "friction": 0.0}, "driving": {"kind": "none"},
           "run": {"seed": 3, "neighbour_search": "cells"}}
    from evmd import Simulation
    st = Simulation(cfg).state
    cfg["run"].update(lists(shell))
    sim = Simulation(cfg, state=st)
    assert sim.loop.lists
    e0, p0 = _energy_momentum(sim)
    for _ in range(10):
        sim.run(duration=2.0)
        assert _min_gap(sim) > -1e-10
        assert sim.min_gap()[0] == pytest.approx(_min_gap(sim), abs=1e-12)
        pos = sim.positions
        assert pos.min() >= 0.0 and pos[:, 0].max() < sim.box.lx and pos[:, 1].max() < sim.box.lz
    e1, p1 = _energy_momentum(sim)
    assert abs(e1 / e0 - 1.0) < 1e-10
    assert np.abs(p1 - p0).max() < 1e-9
    assert sim.counters["collisions"] > 4e4
    if shell == 3.0:  # a full list: the shell is made smaller, the run goes on
        assert sim.counters["list_shrinks"] > 0 and sim.prm.shell < shell
    counts = sim.w.pi[:, L.NB_COUNT]
    assert counts.max() <= sim.w.nb.shape[1]


def test_which_cases_take_the_lists(rng):
    """run.neighbour_search: "auto" takes the lists from packing fraction 0.6 where they
    apply; "lists" where they cannot apply is a ConfigError naming why."""
    from evmd.config import ConfigError
    st = _random_small_system(rng, 40, "periodic", False, 0.5)
    assert not make_sim(st).loop.lists  # auto below 0.6: cells
    assert not make_sim(st, run=CELLS).loop.lists
    assert make_sim(st, run=lists(0.5)).prm.shell == 0.5
    # friction, inelastic collisions, single kicks and walls run on the lists; pair kicks
    # (their partner search walks the cells) do not
    assert make_sim(st, friction=0.1, run=lists(0.5)).loop.lists
    assert make_sim(st, restitution=0.9, friction=1.0, driving={"kind": "auto"},
                    run=lists(0.5)).loop.lists
    with pytest.raises(ConfigError, match="pair kicks"):
        make_sim(st, restitution=0.9, driving={"kind": "auto"}, run=lists(0.5))
    assert not make_sim(st, restitution=0.9, driving={"kind": "auto"},
                        run={"neighbour_search": "auto"}).loop.lists
    st_w = _random_small_system(rng, 40, "walls", False, 0.5)
    assert make_sim(st_w, run=lists(0.5)).loop.lists  # walls are in
    st_i = _random_small_system(rng, 40, "periodic", True, 0.5)
    assert make_sim(st_i, run=lists(0.5)).loop.lists  # a force-free intruder is in
    pulled = {"enabled": True, "force": 2.0}
    assert make_sim(st_i, intruder=dict(pulled, force_model="kicks"), run=lists(0.5)).loop.lists
    with pytest.raises(ConfigError, match="exact force"):
        make_sim(st_i, intruder=pulled, run=lists(0.5))
    with pytest.raises(ConfigError, match="too short"):
        make_sim(st, run=lists(9.0))


def test_auto_takes_the_lists_in_dense_fluids():
    from evmd import Simulation
    from evmd.model.setup import auto_shell
    cfg = {"system": {"n": 400, "packing_fraction": 0.7, "boundary": "periodic-x"},
           "dynamics": {"restitution": 0.9, "friction": 1.0}}
    sim = Simulation(cfg)
    assert sim.loop.lists and sim.prm.shell == pytest.approx(1.6) == auto_shell(0.7)
    assert sim.derived.neighbour_shell == sim.prm.shell
    assert auto_shell(0.8) == pytest.approx(1.2) and auto_shell(0.3) == 2.0
    # the intruder's force kicks: cells below eta 0.75 (faster there); force-free: lists
    kicks = {"enabled": True, "force": 5.0, "force_model": "kicks"}
    assert not Simulation(dict(cfg, intruder=kicks)).loop.lists
    dense = dict(cfg, system=dict(cfg["system"], packing_fraction=0.78))
    assert Simulation(dict(dense, intruder=kicks)).loop.lists
    assert Simulation(dict(cfg, intruder=dict(kicks, force=0.0))).loop.lists
    assert Simulation(dict(cfg, intruder=kicks, run=lists(1.0))).loop.lists


@pytest.mark.parametrize("restitution, friction", [(0.9, 1.0), (0.5, 0.3)])
def test_driven_lists_follow_the_cell_engine(rng, restitution, friction):
    """Friction, inelastic collisions and single kicks on the lists: the same run as the cell
    engine (same seed, so the same kicks in the same order: crossings and expiries draw no
    random numbers), to round-off over ~250 collisions, and the same collision count."""
    st = _random_small_system(rng, 120, "periodic", False, 0.5)
    runs = {}
    for shell in (0.0, 0.8):
        sim = make_sim(st, restitution=restitution, friction=friction, seed=7,
                       driving={"kind": "auto"}, run=lists(shell) if shell else CELLS)
        assert sim.loop.lists == bool(shell)
        sim.run(duration=1.5)
        runs[shell] = (sim.state, sim.counters)
    (a, ca), (b, cb) = runs[0.0], runs[0.8]
    assert ca["collisions"] == cb["collisions"] > 200
    assert ca["kicks"] == cb["kicks"] > 100
    box = np.array([a.box.lx, a.box.lz])
    d = (a.positions + a.image * box) - (b.positions + b.image * box)
    assert np.abs(d).max() < 1e-8
    assert np.abs(a.velocities - b.velocities).max() < 1e-8


@pytest.mark.parametrize("boundary, intruder, n, eta, eps, gamma, shell", [
    ("walls", False, 20, 0.3, 0.99, 0.002, 0.5),
    ("periodic-x", False, 20, 0.4, 0.995, 0.0, 0.4),
    ("periodic", False, 40, 0.4, 0.99, 0.005, 1.0),
    ("periodic", True, 20, 0.3, 1.0, 0.0, 0.5),
    ("periodic", True, 60, 0.1, 1.0, 0.0, 0.8),  # the intruder's window leaves cells out
    ("walls", True, 20, 0.3, 0.99, 0.002, 0.5),
])
def test_lists_with_walls_and_friction_shadow_naive_reference(rng, boundary, intruder, n, eta,
                                                               eps, gamma, shell):
    """The engine's naive-reference shadowing (tests/test_engine_exact._shadow: 1000 physical
    events, each the naive O(N^2) reference's from the previous state, to 1e-9) on the lists,
    with walls (inelastic walls), periodic-x and friction."""
    st = _random_small_system(rng, n, boundary, intruder, eta)
    eps_wall = 0.9 if boundary == "walls" else 1.0
    sim = make_sim(st, restitution=eps, friction=gamma, wall_restitution=eps_wall,
                   dynamics={"collapse_guard": "none"}, run=lists(shell))
    assert sim.loop.lists
    kinds = test_engine_exact._shadow(st, sim, eps, gamma, eps_wall)
    assert kinds["pair"] + kinds["wall"] >= 500
    if boundary != "periodic":
        assert kinds["wall"] > 10
    assert sim.counters["list_expiries"] > 0 and sim.counters["cell_crossings"] == 0


def test_driven_pulled_intruder_on_the_lists_follows_the_cell_engine(rng):
    """The paper's production case with the paper's force kicks (force_model = "kicks"):
    a driven fluid (eps 0.9, gamma 1, single kicks) with a pulled intruder, periodic-x; the
    lists give the cell engine's run to 1e-8 with the same counts (as the driven test)."""
    st = _random_small_system(rng, 120, "periodic-x", True, 0.5)
    runs = {}
    for shell in (0.0, 0.8):
        sim = make_sim(st, restitution=0.9, friction=1.0, seed=11, driving={"kind": "auto"},
                       intruder={"enabled": True, "force": 5.0, "force_model": "kicks"},
                       run=lists(shell) if shell else CELLS)
        assert sim.loop.lists == bool(shell)
        sim.run(duration=1.0)
        runs[shell] = (sim.state, sim.counters)
    (a, ca), (b, cb) = runs[0.0], runs[0.8]
    for key in ("collisions", "wall_collisions", "kicks", "force_kicks"):
        assert ca[key] == cb[key]
    assert ca["collisions"] > 100 and ca["force_kicks"] > 1000
    box = np.array([a.box.lx, a.box.lz])
    d = (a.positions + a.image * box) - (b.positions + b.image * box)
    assert np.abs(d).max() < 1e-8
    assert np.abs(a.velocities - b.velocities).max() < 1e-8


def _naive_lists(sim):
    """Every disk's and large particle's list from the stored float32 centres and radii, with
    nlist._in_reach's arithmetic in numpy (the same IEEE operations in the same order)."""
    w, prm = sim.w, sim.prm
    c = w.pif[:, [L.NB_CX, L.NB_CZ]].astype(np.float64)
    r = w.pif[:, L.NB_R]
    d = c[:, None, :] - c[None, :, :]
    for axis, length, periodic in ((0, prm.lx, prm.periodic_x), (1, prm.lz, prm.periodic_z)):
        if periodic:
            x = d[..., axis]
            x[x > 0.5 * length] -= length
            x[x < -0.5 * length] += length
    rc = ((r.astype(np.float64)[:, None] + prm.shell) + nlist.SLACK) + r[None, :]
    near = (d[..., 0] ** 2 + d[..., 1] ** 2) < rc * rc
    np.fill_diagonal(near, False)
    large = w.pi[:, L.LARGE] != 0
    near[np.ix_(large, large)] = False  # large particles test each other directly
    return near, large


def test_lists_hold_exactly_the_disks_in_reach(rng):
    """After a run with expiries of disks and of the pulled intruder: each disk's list (and the
    intruder's own list) is the set of disks whose centres are within R_i + R_j + shell, each
    disk within shell/2 of its centre, and the lists are symmetric."""
    st = _random_small_system(rng, 200, "periodic-x", True, 0.45)
    sim = make_sim(st, restitution=0.9, friction=1.0, seed=5, driving={"kind": "auto"},
                   intruder={"enabled": True, "force": 20.0, "force_model": "kicks"},
                   run=lists(0.6))
    sim.run(duration=2.0)
    assert sim.counters["list_expiries"] > 500 and sim.counters["list_shrinks"] == 0
    w = sim.w
    near, large = _naive_lists(sim)
    pos = w.pf[:, L.X:L.Z + 1]
    off = pos - w.pif[:, [L.NB_CX, L.NB_CZ]]
    assert np.hypot(off[:, 0], off[:, 1]).max() <= 0.5 * sim.prm.shell * (1 + 1e-9)
    for i in np.flatnonzero(~large):
        got = set(w.nb[i, :w.pi[i, L.NB_COUNT]].tolist())
        assert got == set(np.flatnonzero(near[i] & ~large).tolist()), i
    (j,) = np.flatnonzero(large)
    got = w.nbl[0, 1:1 + w.nbl[0, 0]]
    assert len(got) == len(set(got.tolist()))  # no disk twice
    assert set(got.tolist()) == set(np.flatnonzero(near[j]).tolist())
    assert len(got) > 0
