"""Exact checks of the event-driven engine against closed forms and a naive reference.

Tolerances: the closed forms are evaluated in double precision with formulas written
differently from the engine's (textbook quadratic root, centre-of-mass collision rule, real time
instead of rescaled time), so agreement is expected to a few ulps times the number of
operations: we ask for 1e-10 absolute on O(10) positions and O(1) velocities. Any wrong event
(missed or spurious collision, wrong time or rule) gives O(1e-2..1) differences.
"""

import math

import numpy as np
import pytest

from evmd import Simulation
from evmd.config import ConfigError
from tests.conftest import KernelStepper, make_sim, make_state
from tests.naive_edmd import NaiveSystem, flight_s, flight_t


def closed_form_two_body(r1, r2, v1, v2, R1, R2, m1, m2, eps, gamma, t_end):
    """Final positions/velocities of two disks after at most one collision (textbook forms)."""
    r1, r2, v1, v2 = (np.array(x, dtype=float) for x in (r1, r2, v1, v2))
    sig = R1 + R2
    dr, dv = r1 - r2, v1 - v2
    a, b, c = dv @ dv, dr @ dv, dr @ dr - sig**2
    disc = b * b - a * c
    t_c = math.inf
    if b < 0 and disc > 0:
        s = (-b - math.sqrt(disc)) / a
        t_c = flight_t(s, gamma)
    if t_c > t_end:
        s = flight_s(t_end, gamma)
        f = math.exp(-gamma * t_end)
        return r1 + v1 * s, r2 + v2 * s, v1 * f, v2 * f, None
    s = flight_s(t_c, gamma)
    f = math.exp(-gamma * t_c)
    p1, p2 = r1 + v1 * s, r2 + v2 * s
    w1, w2 = v1 * f, v2 * f
    n = (p1 - p2) / np.linalg.norm(p1 - p2)
    vcm = (m1 * w1 + m2 * w2) / (m1 + m2)
    g = w1 - w2
    g2 = g - (1 + eps) * (g @ n) * n
    u1, u2 = vcm + m2 / (m1 + m2) * g2, vcm - m1 / (m1 + m2) * g2
    dt = t_end - t_c
    s2 = flight_s(dt, gamma)
    f2 = math.exp(-gamma * dt)
    return p1 + u1 * s2, p2 + u2 * s2, u1 * f2, u2 * f2, t_c


def run_two_body(r1, r2, v1, v2, R1, R2, m1, m2, eps, gamma, t_end, L=40.0):
    st = make_state([r1, r2], [v1, v2], [R1, R2], [m1, m2], L, L)
    sim = make_sim(st, restitution=eps, friction=gamma,
                   dynamics={"collapse_guard": "none"})
    sim.run(until=t_end)
    return sim


CASES = [
    # (impact parameter / sigma, eps, gamma, R2, m2)
    (0.0, 1.0, 0.0, 1.0, 1.0),
    (0.0, 0.5, 0.0, 1.25, 1.5625),
    (0.6, 1.0, 0.3, 1.25, 1.5625),
    (0.6, 0.5, 0.3, 2.0, 4.0),
    (0.95, 0.5, 0.0, 2.0, 4.0),
    (0.3, 1.0, 0.3, 1.0, 1.0),
]


@pytest.mark.parametrize("b, eps, gamma, R2, m2", CASES)
def test_two_body_collision_matches_closed_form(b, eps, gamma, R2, m2):
    R1, m1 = 1.0, 1.0
    sig = R1 + R2
    r1 = [10.0, 20.0]
    r2 = [16.0, 20.0 + b * sig]
    v1 = [2.0, 0.1]
    v2 = [-1.0, 0.1]
    t_end = 4.0
    p1, p2, u1, u2, t_c = closed_form_two_body(r1, r2, v1, v2, R1, R2, m1, m2, eps, gamma, t_end)
    assert t_c is not None and t_c < t_end
    sim = run_two_body(r1, r2, v1, v2, R1, R2, m1, m2, eps, gamma, t_end)
    assert sim.counters["collisions"] == 1
    np.testing.assert_allclose(sim.positions, [p1, p2], atol=1e-10, rtol=0)
    np.testing.assert_allclose(sim.velocities, [u1, u2], atol=1e-10, rtol=0)
    # momentum conserved by the collision; only friction changes it
    P0 = m1 * np.array(v1) + m2 * np.array(v2)
    P = m1 * sim.velocities[0] + m2 * sim.velocities[1]
    np.testing.assert_allclose(P, P0 * math.exp(-gamma * t_end), atol=1e-12)


@pytest.mark.parametrize("rel, hits", [(1 - 1e-9, True), (1 + 1e-9, False)])
def test_grazing_pairs(rel, hits):
    """A pair whose impact parameter is within 1e-9 of sigma collides (just inside) or passes."""
    sig = 2.25
    r1, r2 = [10.0, 20.0], [16.0, 20.0 + rel * sig]
    v1, v2 = [1.0, 0.0], [0.0, 0.0]
    sim = run_two_body(r1, r2, v1, v2, 1.0, 1.25, 1.0, 1.5625, 0.7, 0.0, 8.0)
    assert sim.counters["collisions"] == (1 if hits else 0)
    p1, p2, u1, u2, _ = closed_form_two_body(r1, r2, v1, v2, 1.0, 1.25, 1.0, 1.5625, 0.7, 0.0, 8.0)
    np.testing.assert_allclose(sim.positions, [p1, p2], atol=1e-8)


def test_near_contact_approaching_collides_at_once():
    """Gap 1e-13: the stable root gives a contact time ~1e-13, not a cancelled 0 or a miss."""
    r1, r2 = [10.0, 20.0], [12.0 + 1e-13, 20.0]
    sim = run_two_body(r1, r2, [1.0, 0.0], [-1.0, 0.0], 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 1.0)
    assert sim.counters["collisions"] == 1
    np.testing.assert_allclose(sim.velocities, [[-1.0, 0.0], [1.0, 0.0]], atol=1e-12)


def test_overlapping_pairs():
    """Overlapping and approaching: collide at once; overlapping and receding: nothing."""
    st = make_state([[10.0, 20.0], [12.0 - 1e-11, 20.0]], [[1.0, 0.0], [-1.0, 0.0]],
                    [1.0, 1.0], [1.0, 1.0], 40.0, 40.0)
    st_rec = make_state([[10.0, 20.0], [12.0 - 1e-11, 20.0]], [[-1.0, 0.0], [1.0, 0.0]],
                        [1.0, 1.0], [1.0, 1.0], 40.0, 40.0)
    for state, n_coll in ((st, 1), (st_rec, 0)):
        # validate_state accepts overlaps below 1e-10 sigma (round-off of a previous contact)
        sim = make_sim(state)
        sim.run(until=0.5)
        assert sim.counters["collisions"] == n_coll


def test_contact_out_of_reach_is_no_event():
    """With friction a disk travels at most v0/gamma: a contact needing more never happens."""
    gamma = 1.0
    r1, r2 = [10.0, 20.0], [14.5, 20.0]          # gap 2.5 > reach 2 * (v0/gamma) = 2
    v1, v2 = [1.0, 0.0], [-1.0, 0.0]
    sim = run_two_body(r1, r2, v1, v2, 1.0, 1.0, 1.0, 1.0, 1.0, gamma, 30.0)
    assert sim.counters["collisions"] == 0
    s = flight_s(30.0, gamma)
    np.testing.assert_allclose(sim.positions, [[10 + s, 20], [14.5 - s, 20]], atol=1e-12)


def test_huge_gamma_t_stays_finite():
    """gamma * t up to 1e3: no overflow or NaN; velocities decay to (almost) zero."""
    st = make_state([[10.0, 20.0], [20.0, 20.0]], [[3.0, 1.0], [-2.0, 0.5]], [1.0, 1.0],
                    [1.0, 1.0], 40.0, 40.0)
    sim = make_sim(st, friction=10.0)
    sim.run(until=100.0)
    assert np.all(np.isfinite(sim.positions)) and np.all(np.isfinite(sim.velocities))
    np.testing.assert_allclose(sim.positions, [[10.3, 20.1], [19.8, 20.05]], atol=1e-12)
    assert np.abs(sim.velocities).max() < 1e-300 or np.abs(sim.velocities).max() == 0.0


def _random_small_system(rng, n, boundary, intruder, eta):
    radii = np.where(np.arange(n) < n // 2, 1.0, 1.25)
    masses = radii**2
    if intruder:
        radii = np.append(radii, 2.0)
        masses = np.append(masses, 4.0)
    area = np.pi * np.sum(radii**2) / eta
    lz = math.sqrt(area)
    cfg_box = {"lx": lz, "lz": lz}
    from evmd.init.placement import random_placement
    from evmd.model.state import Box
    box = Box(cfg_box["lx"], cfg_box["lz"], boundary)
    fixed = {len(radii) - 1: (0.5 * box.lx, 0.5 * box.lz)} if intruder else None
    pos = random_placement(radii, box, rng, fixed)
    vel = rng.standard_normal((len(radii), 2)) / np.sqrt(masses)[:, None]
    species = np.where(radii == 1.0, 0, np.where(radii == 1.25, 1, 2))
    return make_state(pos, vel, radii, masses, box.lx, box.lz, boundary, species)


def _shadow(st, sim, eps, gamma, eps_wall, events=1000, epoch=1.0, tc=0.0, guard_velocity=0.0):
    """Shadow ``events`` physical events of the engine with the naive reference, restarted from
    the engine's state after every event (with each particle's last collision time, for the
    collapse guard). Returns the counts of pair and wall events and of guarded collisions."""
    stepper = KernelStepper(sim, epoch=epoch)
    pos, vel = st.positions.copy(), st.velocities.copy()
    last = np.full(len(st.radii), -np.inf)
    t = 0.0
    kinds = {"pair": 0, "wall": 0, "guarded": 0}
    for _ in range(events):
        ref = NaiveSystem(pos, vel, st.radii, st.masses, st.box.lx, st.box.lz,
                          st.box.periodic_x, st.box.periodic_z, eps, gamma, eps_wall,
                          tc=tc, guard_velocity=guard_velocity, last_collision=last - t)
        dt, kind, i, j = ref.next_event()
        if not np.isfinite(dt):  # friction and dissipation have stopped all contacts
            break
        t_ev, ei, epartner, epos, evel = stepper.next_physical()
        assert t_ev == pytest.approx(t + dt, abs=1e-9 * max(1.0, t))
        if kind == "pair":
            assert epartner >= 0 and {ei, epartner} == {i, j}
        else:
            assert epartner < 0 and ei == i
        kinds[kind] += 1
        ref.stream(t_ev - t)
        ref.collide(kind, i, j)
        ref.wrap()
        kinds["guarded"] += ref.guarded
        d = epos - ref.pos
        d -= np.array([st.box.lx, st.box.lz]) * np.round(d / [st.box.lx, st.box.lz])
        assert np.abs(d).max() < 1e-9
        np.testing.assert_allclose(evel, ref.vel, atol=1e-9 * max(1.0, np.abs(ref.vel).max()))
        pos, vel, last, t = epos, evel, ref.last + t, t_ev
    return kinds


@pytest.mark.parametrize("boundary, intruder, n, eta, eps, gamma", [
    # friction and dissipation small enough that 1000 events happen before motion dies out
    ("periodic", False, 20, 0.3, 0.99, 0.005),
    ("periodic", True, 20, 0.3, 1.0, 0.0),
    ("periodic", True, 60, 0.1, 1.0, 0.0),  # the intruder's window leaves most cells out
    ("walls", True, 20, 0.3, 0.99, 0.002),
    ("periodic-x", False, 20, 0.4, 0.995, 0.0),
])
def test_engine_shadows_naive_reference(boundary, intruder, n, eta, eps, gamma, rng):
    """1000 consecutive physical events of the engine, each reproduced by the naive O(N^2)
    reference started from the engine's state after the previous event: same event (pair or
    wall), same time, same positions and post-event velocities to 1e-9.

    Why shadowing and not one free run: hard-disk dynamics is chaotic (round-off grows ~10x per
    collision), so two correct codes diverge after a few collisions per disk; restarting the
    reference at every event checks every prediction and collision of the engine exactly."""
    st = _random_small_system(rng, n, boundary, intruder, eta)
    eps_wall = 0.9 if boundary == "walls" else 1.0
    sim = make_sim(st, restitution=eps, friction=gamma, wall_restitution=eps_wall,
                   dynamics={"collapse_guard": "none"})
    kinds = _shadow(st, sim, eps, gamma, eps_wall)
    assert kinds["pair"] + kinds["wall"] >= 500
    if boundary == "walls":
        assert kinds["wall"] > 10


@pytest.mark.parametrize("boundary, guard, eps, gamma, eta, tc, vg, epoch, events", [
    ("walls", "both", 0.7, 0.001, 0.4, 0.05, 0.05, 0.25, 500),
    ("periodic", "tc", 0.8, 0.002, 0.5, 0.5, 0.0, 0.25, 500),
    ("periodic-x", "velocity", 0.7, 0.001, 0.4, 0.0, 0.05, 0.25, 500),
    # strong friction, long epochs: t_c in rescaled time depends on when in the epoch the last
    # collision was (recently_collided's factor 1 - gamma s_last, here down to 0.9)
    ("walls", "tc", 0.9, 0.1, 0.5, 0.3, 0.0, 1.0, 300),
])
def test_collapse_guard_shadows_naive_reference(boundary, guard, eps, gamma, eta, tc, vg, epoch,
                                                events, rng):
    """The collapse guard against the naive reference's own (real-time) guard: a collision is
    elastic if either partner collided less than t_c ago, or (velocity guard) its relative
    normal speed is below guard_velocity. t_c and the threshold are chosen so that 40-70% of
    the collisions are guarded, and the kernel's epochs are shorter than t_c or than the time
    between a disk's collisions, so the last-collision times are carried over epoch starts
    (engine.rebase), with friction. The run ends when friction and dissipation leave no
    contact within reach (300-1000 events here). Same events, times, positions and velocities
    to 1e-9 as in the shadowing test above, and the same guarded collisions."""
    eps_wall = 0.8
    st = _random_small_system(rng, 20, boundary, False, eta)
    sim = make_sim(st, restitution=eps, friction=gamma, wall_restitution=eps_wall,
                   dynamics={"collapse_guard": guard, "tc_time": max(tc, 1e-5),
                             "guard_velocity": max(vg, 1e-6)})
    kinds = _shadow(st, sim, eps, gamma, eps_wall, epoch=epoch, tc=tc, guard_velocity=vg)
    assert kinds["pair"] + kinds["wall"] >= events
    assert 0.2 < kinds["guarded"] / (kinds["pair"] + kinds["wall"]) < 0.9
    assert sim.counters["guarded_collisions"] == kinds["guarded"]


def test_bad_input_names_parameter():
    base = {"system": {"n": 100, "packing_fraction": 0.3}}
    for section, key, value, allowed in [
        ("dynamics", "restitution", 1.5, "0 < restitution <= 1"),
        ("dynamics", "restitution", 0.0, "0 < restitution <= 1"),
        ("dynamics", "restitution", float("nan"), "0 < restitution <= 1"),
        ("dynamics", "friction", -1.0, ">= 0"),
        ("dynamics", "friction", float("inf"), ">= 0"),
        ("dynamics", "friction", float("nan"), ">= 0"),
        ("system", "packing_fraction", 0.95, "0.9069"),
        ("system", "packing_fraction", -0.1, "0.9069"),
        ("system", "boundary", "torus", "periodic"),
    ]:
        cfg = {**base, section: {**base.get(section, {}), key: value}}
        with pytest.raises(ConfigError) as err:
            Simulation(cfg)
        msg = str(err.value)
        assert f"{section}.{key}" in msg and allowed in msg, msg


def test_too_few_cells_is_an_error():
    """Periodic axes need 2 w + 2 cells (w = 1 for disks, 2 for the intruder's window)."""
    with pytest.raises(ConfigError, match="at least 4"):
        Simulation({"system": {"n": 5, "packing_fraction": 0.3}})
    Simulation({"system": {"n": 8, "packing_fraction": 0.3}})  # 4 x 4 cells: allowed
    with pytest.raises(ConfigError, match="at least 6 for the intruder"):
        Simulation({"system": {"n": 8, "packing_fraction": 0.3}, "intruder": {"enabled": True}})
    # two large particles (R = 5, 24-wide box of 11 cells): one is allowed (window 3, 8
    # cells), two need their contact distance 10 in cells: ceil(10 / 2.18) = 5, 12 cells
    pos = [[5.0, 5.0], [17.0, 17.0], [5.0, 17.0]]
    one = make_state(pos, np.zeros((3, 2)), [5.0, 1.0, 1.0], [25.0, 1.0, 1.0], 24.0, 24.0)
    assert make_sim(one).derived.window_x == 3
    two = make_state(pos, np.zeros((3, 2)), [5.0, 5.0, 1.0], [25.0, 25.0, 1.0], 24.0, 24.0)
    with pytest.raises(ConfigError, match="at least 12 for two large particles"):
        make_sim(two)


def test_small_periodic_box_has_no_missed_collisions():
    """Regression: with 3 periodic cells the minimum image at prediction time was not always
    the colliding image and disks passed through each other (min_gap -0.99). The smallest box
    allowed now (4 cells per axis) keeps every gap >= 0 over thousands of collisions."""
    from evmd import ObservableRecorder
    from evmd.init.placement import maxwell_velocities, random_placement
    from evmd.model.state import Box, State
    for seed in range(5):
        rng = np.random.default_rng(seed)
        radii = np.array([1.0, 1.0, 1.25, 1.25, 1.0, 1.25])
        masses = radii**2
        box = Box(10.2, 10.1, "periodic")
        pos = random_placement(radii, box, rng)
        st = State(pos, maxwell_velocities(masses, 1.0, rng), radii, masses,
                   np.array([0, 0, 1, 1, 0, 1]), box)
        sim = make_sim(st)
        assert (sim.prm.ncx, sim.prm.ncz) == (4, 4)
        rec = sim.add_operation(ObservableRecorder(0.05))  # an overlap would last ~1 time unit
        sim.run(until=400.0)
        assert sim.counters["collisions"] > 500
        assert rec.arrays()["min_gap"].min() > -1e-10


# The intruder I at rest in the middle, a disk k that knocks it towards the path of a disk j
# which, on its own, would pass I at an offset of 3.5 > sigma = 3. At the knock (t = 2) j is
# outside I's window of cells (2 cells either side of I's cell, 2.07 wide); it enters the
# window by its own crossings and meets I at t = 11.5, with no other event of I or j between.
INTRUDER_WINDOW_CASE = {
    "pos": [[30.5, 30.0], [45.0, 33.5], [30.5, 25.0]], "vel": [[0.0, 0.0], [-1.0, 0.0], [0.0, 1.0]],
    "radii": [2.0, 1.0, 1.0], "masses": [4.0, 1.0, 1.0], "box": 60.0}


def test_disk_entering_the_intruder_window_by_its_own_crossing_collides():
    """Regression: a large particle scans its window of cells only at its own events and
    crossings, and a disk's crossing scanned only the new strip of cells, so a disk that
    entered the window by its own crossing passed through the intruder (min_gap down to
    -0.77 in the many-body test below). Three bodies against the naive reference, which
    has no cells: the same two collisions, the same final positions (to 1e-9: a few
    collisions, no chaos to amplify round-off)."""
    c = INTRUDER_WINDOW_CASE
    st = make_state(c["pos"], c["vel"], c["radii"], c["masses"], c["box"], c["box"])
    sim = make_sim(st)
    # the case needs j outside I's window at the knock (t = 2, j at x = 43)
    w = c["box"] / sim.derived.ncx
    assert int(43.0 / w) - int(30.5 / w) > sim.derived.window_x
    ref = NaiveSystem(c["pos"], c["vel"], c["radii"], c["masses"], c["box"], c["box"],
                      True, True)
    events = []
    while ref.t + ref.next_event()[0] < 15.0:
        events.append(ref.step()[1:])
    ref.stream(15.0 - ref.t)
    ref.wrap()
    assert events == [("pair", 2, 0), ("pair", 1, 0)]
    sim.run(until=15.0)
    assert sim.counters["collisions"] == 2
    np.testing.assert_allclose(sim.positions, ref.pos, rtol=0, atol=1e-9)


def test_two_large_particles_meet_through_the_periodic_edge():
    """Regression (found by an audit): two large particles never meet through the cells, and
    a large particle's crossing tested only fluid disks, so two that recede in the minimum
    image of their last test and approach through the periodic edge passed through each
    other (min_gap -1.0). Closed form: A at x = 5 moving -1, B at rest at x = 23, a 40-wide
    box: they touch through the edge when 40 - 18 - t = 4, at t = 18, and (equal masses,
    elastic, head-on) exchange velocities; at t = 30 A is at 5 - 18 = -13 = 27 and B at
    23 - 12 = 11."""
    pos = [[5.0, 20.0], [23.0, 20.0], [20.0, 5.0]]  # the third disk only fills the lists
    st = make_state(pos, [[-1.0, 0.0], [0.0, 0.0], [0.0, 0.0]], [2.0, 2.0, 1.0],
                    [4.0, 4.0, 1.0], 40.0, 40.0)
    sim = make_sim(st)
    assert len(sim.w.large_ids) == 2
    sim.run(until=30.0)
    assert sim.counters["collisions"] == 1
    want = [[27.0, 20.0], [11.0, 20.0], [20.0, 5.0]]
    np.testing.assert_allclose(sim.positions, want, rtol=0, atol=1e-9)
    # the naive reference must see it too (it solves pairs in several periodic images)
    ref = NaiveSystem(st.positions, st.velocities, st.radii, st.masses, 40.0, 40.0, True, True)
    assert ref.step() == (18.0, "pair", 1, 0)
    ref.stream(12.0)
    ref.wrap()
    np.testing.assert_allclose(ref.pos, want, rtol=0, atol=1e-9)


def test_force_free_intruder_in_a_dilute_fluid_is_never_overlapped():
    """Regression for the intruder-window case above in a many-body run: a force-free
    intruder among 2000 elastic disks at eta = 0.05, where disks fly far between collisions
    (before the fix min_gap fell to -0.77 here: a disk deep inside the intruder). The
    smallest gap over all pairs, intruder included (measure.min_gap), sampled every 0.05 (an
    overlap lasts ~1)."""
    from evmd import ObservableRecorder

    sim = Simulation({"system": {"n": 2000, "packing_fraction": 0.05, "boundary": "periodic"},
                      "dynamics": {"restitution": 1.0, "friction": 0.0},
                      "driving": {"kind": "none"}, "intruder": {"enabled": True, "force": 0.0},
                      "run": {"duration": 60.0, "seed": 1}}, seed=1)
    rec = sim.add_operation(ObservableRecorder(0.05))
    sim.run(until=60.0)
    assert sim.counters["collisions"] > 2000
    assert rec.arrays()["min_gap"].min() > -1e-10


def test_unreachable_packing_fraction_is_an_error():
    with pytest.raises(ConfigError, match="packing_fraction"):
        Simulation({"system": {"n": 100, "packing_fraction": 0.88}})


def test_state_views_are_read_only_and_state_can_be_set():
    """Writing into sim.velocities would leave every event predicted from the old velocities,
    so the views refuse writes; assigning sim.state predicts everything again. Reference: a
    fresh Simulation started from the same modified state, which must follow the identical
    trajectory (elastic, undriven: nothing else differs), bit for bit."""
    cfg = {"system": {"n": 400, "packing_fraction": 0.5}, "run": {"seed": 8}}
    sim = Simulation(cfg)
    sim.run(duration=2.0)
    for name in ("positions", "velocities", "radii", "masses", "species", "image"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(sim, name)[0] = 1
    st = sim.state
    st.velocities[:] = st.velocities[::-1] + np.array([0.3, -0.1])
    # positions and images too: a periodic translation by (0.6, 0.3) L, rewrapped
    L = np.array([st.box.lx, st.box.lz])
    shifted = st.positions + np.array([0.6, 0.3]) * L
    st.image = st.image + np.floor(shifted / L).astype(np.int64)
    st.positions = shifted - np.floor(shifted / L) * L
    sim.state = st
    assert np.array_equal(sim.positions, st.positions) and np.array_equal(sim.image, st.image)
    fresh = Simulation(cfg, state=st)
    c0 = sim.counters["collisions"]
    sim.run(duration=3.0)
    fresh.run(duration=3.0)
    assert sim.time == fresh.time
    assert sim.counters["collisions"] - c0 == fresh.counters["collisions"] > 1000
    assert np.array_equal(sim.positions, fresh.positions)
    assert np.array_equal(sim.velocities, fresh.velocities)


def test_state_set_from_an_operation_with_friction_is_a_clean_restart():
    """gamma > 0, velocities changed by an operation at t = 1.4 (an epoch start, where the
    stored scaled velocities are the true ones): the run continues bit for bit as a fresh
    Simulation started from that state with the same operation intervals."""
    cfg = {"system": {"n": 600, "packing_fraction": 0.5},
           "dynamics": {"restitution": 1.0, "friction": 0.2}, "driving": {"kind": "none"},
           "run": {"seed": 3}}
    captured = []

    class Modify:
        interval = 0.7

        def __call__(self, s):
            if abs(s.time - 1.4) < 1e-12:
                st = s.state
                st.velocities = 1.3 * st.velocities + np.array([0.2, -0.1])
                s.state = st
                captured.append(s.state)

    sim = Simulation(cfg)
    sim.add_operation(Modify())
    sim.run(until=4.2)
    class Tick:  # the same stops (epoch starts), no change
        interval = 0.7

        def __call__(self, s):
            pass

    fresh = Simulation(cfg, state=captured[0])
    fresh.add_operation(Tick())
    c0 = fresh.counters["collisions"]
    fresh.run(until=4.2)
    assert fresh.counters["collisions"] - c0 > 1000
    assert np.array_equal(sim.positions, fresh.positions)
    assert np.array_equal(sim.velocities, fresh.velocities)


def test_state_cannot_be_set_inside_an_epoch():
    """From a progress callback the particles' clocks differ: refused."""
    sim = Simulation({"system": {"n": 400, "packing_fraction": 0.5}, "run": {"seed": 1}})
    errors = []

    def progress(s, n_done):
        try:
            s.state = s.state
        except RuntimeError as e:
            errors.append(str(e))

    sim.run(duration=5.0, progress=progress, events_per_call=1000)
    assert errors and "progress callback" in errors[0]


def test_setting_a_different_system_is_refused():
    sim = Simulation({"system": {"n": 100, "packing_fraction": 0.3}, "run": {"seed": 1}})
    st = sim.state
    st.radii[0] *= 1.1
    with pytest.raises(ValueError, match=r"state.radii\[0\] = [\d.]+ differs from this simulation's [\d.]+"):
        sim.state = st
    st = sim.state
    st.positions[1] = st.positions[0]
    with pytest.raises(ConfigError, match="overlap"):
        sim.state = st
    with pytest.raises(ValueError, match="n = 99 particles"):
        sim.state = sim.state.reordered(np.arange(99))


def test_time_reversal_through_a_state_set_by_an_operation():
    """Hard-disk dynamics (eps = 1, gamma = 0) is time reversible: an operation that reverses
    every velocity at t = 2 (through sim.state) brings the system back to its start at t = 4,
    up to round-off amplified by the chaos of ~10 collisions per disk (hence 1e-7 [R_s]: far
    above the 8e-13 seen, far below the O(1) a wrong restart gives)."""
    cfg = {"system": {"n": 400, "packing_fraction": 0.5}, "run": {"seed": 5}}
    sim = Simulation(cfg)
    start = sim.state

    class Reverse:
        interval = 2.0

        def __call__(self, s):
            if s.time == 2.0:
                st = s.state
                st.velocities *= -1.0
                s.state = st

    sim.add_operation(Reverse())
    sim.run(until=4.0)
    assert sim.counters["collisions"] > 1000
    L = np.array([sim.box.lx, sim.box.lz])
    np.testing.assert_allclose(sim.positions + sim.image * L,
                               start.positions + start.image * L, rtol=0, atol=1e-7)
    np.testing.assert_allclose(sim.velocities, -start.velocities, rtol=0, atol=1e-7)


def test_counter_keys_do_not_change_during_a_run():
    """Simulation.counters has the same keys before and after a run (per-pair collision counts
    of every pair of species the system holds, zero included): code that takes differences of
    two readings, such as benchmarks/bench_engine.py, failed on the first intruder collision."""
    sim = Simulation({"system": {"n": 200, "packing_fraction": 0.3},
                      "intruder": {"enabled": True, "force": 0.0}})
    before = sim.counters
    assert before["collisions_small_intruder"] == 0 and "collisions_intruder_intruder" not in before
    sim.run(until=20.0)
    after = sim.counters
    assert after.keys() == before.keys() and after["collisions_small_intruder"] > 0
