"""The pulled intruder under the exact constant force (intruder.force_model = "exact").

References: the closed-form flight of a lone intruder; the naive O(N^2) reference with its own
root finder (tests/naive_forced.py: real time, long double, fine scan + bisection) shadowing
the engine event by event; Eq. 11 of the paper (total momentum under the force).
"""

import math

import numpy as np
import pytest

import evmd
from evmd import Box, ConfigError, Simulation, State
from evmd.kernels import layout as L
from evmd.operations.sampler import ObservableRecorder
from tests.conftest import KernelStepper, make_sim
from tests.naive_forced import LD, NaiveForcedSystem, flight_EB


def lone_intruder(v0, gamma, force, box=100.0):
    st = State([[50.0, 40.0]], [v0], [2.0], [4.0], [2], Box(box, box, "periodic"))
    return make_sim(st, friction=gamma, intruder={"enabled": True, "force": force})


@pytest.mark.parametrize("gamma, t_end", [(0.0, 30.0), (0.5, 40.0), (1.0, 100.0), (10.0, 100.0)])
def test_free_intruder_follows_the_closed_form(gamma, t_end):
    """A lone intruder (no fluid) sampled every 0.5: x(t) = x0 + v0 E + (F/m)(t - E)/gamma,
    v(t) = v0 e^(-gamma t) + (F/m) E (gamma = 0: x0 + v0 t + F t^2/(2m)), up to gamma t = 1e3
    (1000 epochs, each rebased). 1e-12 relative: round-off of a few ulps per epoch; kicks at
    the paper's interval would be off by ~1e-9 and a missing force term in the rebase by O(1)."""
    force, m, v0 = 10.0, 4.0, np.array([0.7, -0.3])
    sim = lone_intruder(v0, gamma, force)
    assert sim.prm.exact_force_x == force and math.isinf(sim.derived.force_interval)
    rec = sim.add_operation(ObservableRecorder(0.5))
    sim.run(until=t_end)
    a = rec.arrays()
    t = a["time"].astype(LD)
    e, b = flight_EB(t, gamma)
    decay = np.exp(-LD(gamma) * t)
    x_ref = (50.0 + v0[0] * e + force / m * b).astype(float)
    vx_ref = (v0[0] * decay + force / m * e).astype(float)
    vz_ref = (v0[1] * decay).astype(float)
    np.testing.assert_allclose(a["intruder_x"], x_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a["intruder_vx"], vx_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a["intruder_vz"], vz_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a["force_impulse_x"], force * a["time"], rtol=1e-12)
    assert sim.counters["force_kicks"] == 0 and sim.counters["cell_crossings"] > 3


# ----------------------------------------------------------------------------- shadowing
class ForcedStepper(KernelStepper):
    """KernelStepper whose synchronised state follows the forced particles' exact paths."""

    def synced(self, s):
        sim, g = self.sim, self.gamma
        pf = sim.w.pf
        sc = pf[:, L.SCLOCK].astype(LD)
        s = LD(s)
        u = pf[:, L.UX:L.UZ + 1].astype(LD)
        acc = np.zeros((sim.n, 2), dtype=LD)
        large = sim.w.pi[:, L.LARGE] != 0
        acc[large, 0] = sim.prm.exact_force_x * pf[large, L.INV_MASS]
        acc[large, 1] = sim.prm.exact_force_z * pf[large, L.INV_MASS]
        lam = (s - sc) / (1 - LD(g) * sc)  # E of the real time since each clock
        tau = lam if g == 0 else -np.log1p(-LD(g) * lam) / LD(g)
        _, b = flight_EB(tau, g)
        pos = pf[:, L.X:L.Z + 1].astype(LD) + u * (s - sc)[:, None] + acc * b[:, None]
        u = u + acc * ((s - sc) / ((1 - LD(g) * sc) * (1 - LD(g) * s)))[:, None]
        box = np.array([sim.prm.lx, sim.prm.lz])
        per = np.array([sim.prm.periodic_x, sim.prm.periodic_z])
        pos = pos.astype(float)
        pos[:, per] %= box[per]
        return pos, (u * (1 - LD(g) * s)).astype(float)


def _small_system(rng, n, boundary, eta):
    from evmd.init.placement import random_placement
    radii = np.append(np.where(np.arange(n) < n // 2, 1.0, 1.25), 2.0)
    masses = radii**2
    area = np.pi * np.sum(radii**2) / eta
    box = Box(math.sqrt(area), math.sqrt(area), boundary)
    pos = random_placement(radii, box, rng, {n: (0.5 * box.lx, 0.5 * box.lz)})
    vel = rng.standard_normal((n + 1, 2)) / np.sqrt(masses)[:, None]
    species = np.where(radii == 1.0, 0, np.where(radii == 1.25, 1, 2))
    return State(pos, vel, radii, masses, species, box)


@pytest.mark.parametrize("boundary, force, eps, gamma", [
    ("periodic-x", 1.0, 0.99, 0.01),
    ("periodic-x", 100.0, 1.0, 0.0),
    ("periodic-x", 1e5, 1.0, 0.2),
    ("periodic-x", 1e4, 0.99, 1.0),
    ("walls", 5.0, 0.99, 0.05),
    ("walls", 1e5, 1.0, 0.0),
])
def test_engine_shadows_naive_forced_reference(boundary, force, eps, gamma, rng):
    """1000 consecutive physical events of the engine, each reproduced by the naive reference
    with its own root finder (tests/naive_forced.py) restarted from the engine's state after the
    previous event: same event, same time (1e-9 relative), positions and velocities to 1e-9
    (relative to the largest speed). Restarting at every event checks every prediction
    (chaos amplifies round-off ~10x per collision, so free runs of two codes diverge)."""
    n = 20
    st = _small_system(rng, n, boundary, 0.3)
    # the force continuous everywhere, as the reference has it (no pressed-contact impulses)
    sim = make_sim(st, restitution=eps, friction=gamma, dynamics={"collapse_guard": "none"},
                   intruder={"enabled": True, "force": force, "pressed_contacts": "bounce"})
    assert sim.prm.exact_force_x == force
    stepper = ForcedStepper(sim, epoch=0.25)
    fvec = np.zeros((n + 1, 2))
    fvec[n, 0] = force
    pos, vel, t = st.positions.copy(), st.velocities.copy(), 0.0
    kinds = {"pair": 0, "wall": 0, "intruder": 0}
    for _ in range(1000):
        ref = NaiveForcedSystem(pos, vel, st.radii, st.masses, st.box.lx, st.box.lz,
                                st.box.periodic_x, st.box.periodic_z, eps, gamma, 1.0,
                                force=fvec)
        dt, kind, i, j = ref.next_event()
        t_ev, ei, epartner, epos, evel = stepper.next_physical()
        assert t_ev == pytest.approx(t + dt, rel=1e-9, abs=1e-12), (kind, i, j, ei, epartner)
        if kind == "pair":
            assert epartner >= 0 and {ei, epartner} == {i, j}
            kinds["intruder"] += n in (i, j)
        else:
            assert epartner < 0 and ei == i
        kinds[kind] += 1
        ref.stream(t_ev - t)
        ref.collide(kind, i, j)
        ref.wrap()
        d = epos - ref.pos
        d -= np.array([st.box.lx, st.box.lz]) * np.round(d / [st.box.lx, st.box.lz])
        vmax = max(1.0, np.abs(ref.vel).max())
        assert np.abs(d).max() < 1e-9 * max(1.0, vmax * 1e-3)
        np.testing.assert_allclose(evel, ref.vel, atol=1e-9 * vmax)
        pos, vel, t = epos, evel, t_ev
    assert kinds["intruder"] >= 30
    if boundary == "walls":
        assert kinds["wall"] > 10


@pytest.mark.parametrize("gamma", [0.0, 1.0])
@pytest.mark.parametrize("angle", [-0.1, 0.1])
def test_naive_reference_takes_no_round_off_jitter_for_a_contact(gamma, angle):
    """A pair left at contact by a collision (|d|^2 - sigma^2 = 0 to round-off) and separating
    slowly (1e-6 along the normal, 5 along the tangent; the force pulls the intruder away) has
    no contact ahead; while it has moved apart by less than an ulp the double-precision samples
    of the reference jitter around 0. The only event is then the free pair (2, 3), 1e-3 ahead.
    With a noise floor of 1e-13 of the sampled range alone (below one ulp of sigma^2 for so
    short a horizon) the reference took a jitter down for a contact 6e-16 to 4e-14 later."""
    sig = 3.0
    n = np.array([math.cos(angle), math.sin(angle)])  # from the disk to the intruder
    intruder = np.array([50.3, 40.7])
    disk = intruder - sig * n
    d = intruder - disk
    assert abs(d @ d - sig**2) <= 4 * np.spacing(sig**2)  # at contact to round-off
    pos = np.array([intruder, disk, [20.0, 80.0], [22.001, 80.0]])
    vel = np.zeros((4, 2))
    vel[0] = 5.0 * np.array([-n[1], n[0]]) + 1e-6 * n
    vel[2:, 0] = 0.5, -0.5
    force = np.zeros((4, 2))
    force[0, 0] = 10.0
    ref = NaiveForcedSystem(pos, vel, [2.0, 1.0, 1.0, 1.0], [4.0, 1.0, 1.0, 1.0], 100.0, 100.0,
                            True, True, 1.0, gamma, 1.0, force=force)
    dt, kind, i, j = ref.next_event()
    t_free = 1e-3 if gamma == 0 else -math.log1p(-gamma * 1e-3) / gamma
    assert (kind, {i, j}) == ("pair", {2, 3}), (dt, kind, i, j)
    assert dt == pytest.approx(t_free, rel=1e-12)


# ----------------------------------------------------------------------------- momentum
def test_frictionless_pull_momentum_is_P0_plus_F_t_at_every_sample():
    """gamma = 0 with pair kicks: collisions, z-walls and pair kicks conserve momentum_x and the
    force adds F t exactly, so sum m v_x = P0 + F t at any time, not only at multiples of a kick
    interval: samples every 0.0731 (no common multiple with anything), to round-off."""
    force = 7.0
    cfg = {"system": {"n": 1000, "packing_fraction": 0.5, "boundary": "periodic-x",
                      "aspect_ratio": 1.0},
           "dynamics": {"restitution": 0.9, "friction": 0.0},
           "intruder": {"enabled": True, "force": force}, "run": {"seed": 0}}
    sim = Simulation(cfg)
    assert sim.derived.kick_kind == "pair" and sim.prm.exact_force_x == force
    p0 = float(np.sum(sim.masses * sim.velocities[:, 0]))
    rec = sim.add_operation(ObservableRecorder(0.0731))
    sim.run(until=5.0)
    a = rec.arrays()
    scale = np.sum(sim.masses * np.abs(sim.velocities[:, 0]))
    np.testing.assert_allclose(a["momentum_x"], p0 + force * a["time"], rtol=0,
                               atol=1e-11 * scale)
    np.testing.assert_allclose(a["force_impulse_x"], force * a["time"], rtol=1e-12)
    c = sim.counters
    assert c["kicks"] > 5_000 and c["collisions_small_intruder"] + c["collisions_big_intruder"] > 10
    assert sim.counters["force_kicks"] == 0


def test_friction_pull_momentum_follows_eq_11_exact():
    """gamma > 0: <sum m v_x>(t) = F (1 - exp(-gamma t))/gamma (Eq. 11, P(0) = 0 on average),
    the ensemble mean over 16 seeds within 4 standard errors (single kicks add noise)."""
    gamma, force = 1.0, 200.0
    cfg = {"system": {"n": 500, "packing_fraction": 0.3, "boundary": "periodic-x"},
           "dynamics": {"restitution": 0.9, "friction": gamma},
           "intruder": {"enabled": True, "force": force}}
    px = []
    for seed in range(16):
        sim = Simulation(cfg, seed=seed)
        rec = sim.add_operation(ObservableRecorder(0.5))
        sim.run(until=4.0)
        px.append(rec.arrays()["momentum_x"])
    t = rec.arrays()["time"]
    px = np.array(px)
    ref = force * (1 - np.exp(-gamma * t)) / gamma
    mean, sem = px.mean(0), px.std(0, ddof=1) / np.sqrt(len(px))
    np.testing.assert_array_less(np.abs(mean - ref)[1:], 4 * sem[1:])
    assert ref[-1] > 10 * sem[-1]


def test_dense_pulled_intruder_is_never_overlapped():
    """eta = 0.7, F = 1e3 and 1e5, driven, friction: the intruder ploughs through the fluid
    and no pair ever overlaps (min_gap over every sample > -1e-10: contacts are resolved to
    round-off; a skipped root shows up as a disk inside the intruder, gap ~ -0.1..-1)."""
    for force in (1e3, 1e5):
        cfg = {"system": {"n": 600, "packing_fraction": 0.7, "boundary": "periodic-x"},
               "dynamics": {"restitution": 0.9, "friction": 1.0},
               "intruder": {"enabled": True, "force": force}, "run": {"seed": 4}}
        sim = Simulation(cfg)
        rec = sim.add_operation(ObservableRecorder(0.05))
        sim.run(until=2.0)
        a = rec.arrays()
        assert a["min_gap"].min() > -1e-10, force
        assert a["intruder_x"][-1] - a["intruder_x"][0] > 10.0
        c = sim.counters
        assert c["collisions_small_intruder"] + c["collisions_big_intruder"] > 100


def test_exact_force_resumes_bitwise_from_a_checkpoint():
    """A checkpoint in the middle of an exact-force run continues bit for bit."""
    cfg = {"system": {"n": 300, "packing_fraction": 0.6, "boundary": "periodic-x"},
           "dynamics": {"restitution": 0.8, "friction": 0.5},
           "intruder": {"enabled": True, "force": 50.0}, "run": {"seed": 2}}
    a = Simulation(cfg)
    a.run(until=3.0)
    ck = a.checkpoint()
    a.run(until=6.0)
    b = Simulation.from_checkpoint(ck)
    b.run(until=6.0)
    assert a.counters == b.counters
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.velocities, b.velocities)
    # checkpoints store the config and derived values; the kernels' Params are rebuilt from
    # them, the exact force included
    assert ck["layout"] == L.LAYOUT_VERSION and b.prm.exact_force_x == 50.0


def test_start_does_not_depend_on_the_unpredicted_event_slots():
    """engine.start predicts every particle once. Under the exact force a disk searches its
    contact with the intruder only up to the intruder's next event (_scan_large_exact), so the
    intruder must be predicted first: the old index-order start read the intruder's slots
    before they were written. Here (seed 1) the intruder's first event is a crossing at s = 0,
    and disk 80, predicted before it, stored a contact with it at s = 0.0925 with the slots at
    inf but none with them at 0: 13334 against 13510 collisions at t = 8. Now the slots filled
    with inf, 0 or 0.37 before start give the same run bit for bit, and no disk holds a
    contact with a large particle beyond that particle's next event."""
    cfg = {"system": {"n": 200, "packing_fraction": 0.5, "boundary": "periodic-x"},
           "dynamics": {"restitution": 0.9, "friction": 1.0},
           "intruder": {"enabled": True, "force": 1000.0}, "run": {"seed": 1}}
    runs = []
    for fill in (math.inf, 0.0, 0.37):
        sim = Simulation(cfg)
        assert sim.intruder_index > 0  # disks before it in index order
        sim.w.pe[:, [L.COLL_S, L.CROSS_S, L.KICK_S, L.FORCE_S]] = fill
        sim.loop.start()
        pe, partner = sim.w.pe, sim.w.pi[:, L.PARTNER]
        for j in sim.w.large_ids:
            nxt = pe[j, [L.COLL_S, L.CROSS_S, L.KICK_S, L.FORCE_S]].min()
            assert np.all(pe[partner == j, L.COLL_S] <= nxt), fill
        sim.run(until=8.0)
        runs.append(sim)
    a = runs[0]
    assert a.counters["collisions_small_intruder"] + a.counters["collisions_big_intruder"] > 100
    for b in runs[1:]:
        assert b.counters == a.counters, (a.counters["collisions"], b.counters["collisions"])
        assert np.array_equal(a.positions, b.positions)
        assert np.array_equal(a.velocities, b.velocities)


def test_prefetch_levels_change_nothing_under_the_exact_force():
    cfg = {"system": {"n": 1200, "packing_fraction": 0.6}, "run": {"seed": 7},
           "dynamics": {"restitution": 0.8, "friction": 0.5},
           "intruder": {"enabled": True, "force": 500.0}}
    sims = []
    for level in (0, 1, 2):
        sim = Simulation(cfg)
        sim.prm = sim.prm._replace(prefetch=level)
        sim.run(duration=3.0)
        sims.append(sim)
    for b in sims[1:]:
        assert sims[0].counters == b.counters
        assert np.array_equal(sims[0].positions, b.positions)


def test_kicks_model_is_kept_and_exact_has_no_force_kicks():
    base = {"system": {"n": 200, "packing_fraction": 0.4, "boundary": "periodic-x"},
            "dynamics": {"restitution": 0.9, "friction": 1.0},
            "intruder": {"enabled": True, "force": 10.0}}
    kicks = Simulation({**base, "intruder": {**base["intruder"], "force_model": "kicks"}})
    exact = Simulation(base)
    assert kicks.prm.exact_force_x == 0.0 and kicks.derived.force_interval > 0
    assert exact.config.intruder.force_model == "exact"
    kicks.run(until=1.0)
    exact.run(until=1.0)
    assert kicks.counters["force_kicks"] > 1000 and exact.counters["force_kicks"] == 0


def test_summary_names_the_force_model(tmp_path):
    from types import SimpleNamespace

    from evmd.analysis.summary import format_table, summarize
    for model in ("exact", "kicks"):
        cfg = evmd.Config.from_dict({
            "system": {"n": 200, "packing_fraction": 0.4, "boundary": "periodic-x"},
            "dynamics": {"restitution": 0.9, "friction": 1.0},
            "intruder": {"enabled": True, "force": 10.0, "force_model": model},
            "run": {"duration": 2.0, "sample_interval": 0.5}})
        sim = Simulation(cfg)
        rec = sim.add_operation(ObservableRecorder(0.5))
        sim.run(until=2.0)
        run = SimpleNamespace(observables=rec.arrays(), config=cfg, counters=sim.counters,
                              wall_seconds=sim.wall_seconds, derived=sim.derived.to_dict())
        out = summarize(run)
        assert out["intruder_force_model"] == model
        assert (out["intruder_kick_interval"] is None) == (model == "exact")
        assert "intruder_force_model" in format_table(out)


@pytest.mark.parametrize("intruder, match", [
    ({"force_model": "continuous"}, r"intruder.force_model = 'continuous' is not allowed; "
                                    r"allowed: exact \| kicks"),
    ({"force_model": 3}, r"intruder.force_model must be a string"),
    ({"force": math.inf}, r"intruder.force = inf is not allowed"),
    ({"force": math.nan}, r"intruder.force = nan is not allowed"),
    ({"pressed_contacts": "rest"}, r"intruder.pressed_contacts = 'rest' is not allowed; "
                                   r"allowed: impulses \| bounce"),
    ({"pressed_contacts": True}, r"intruder.pressed_contacts must be a string"),
])
def test_bad_force_model_input_is_refused_in_one_line(intruder, match):
    with pytest.raises(ConfigError, match=match) as exc:
        evmd.Config.from_dict({"intruder": {"enabled": True, "force_model": "exact", **intruder}})
    assert "\n" not in str(exc.value)


# ----------------------------------------------------------------------------- validation
def _stationary_velocity(model, kick_interval_omega, members, duration):
    """Ensemble estimate of the stationary intruder velocity (the setting of
    tests/test_driving.py's kick-interval test: eta = 0.5, gamma = 1, eps = 0.9, F = 5, N = 1000,
    periodic-x 1:2) with the given force model."""
    from evmd import theory
    from evmd.analysis.statistics import ensemble_mean
    from evmd.jobs.ensemble import run_member
    omega = theory.enskog_frequency(0.5, [1.0, 1.25], [1.0, 1.5625], [0.5, 0.5])
    intruder = {"enabled": True, "force": 5.0, "force_model": model}
    if model == "kicks":
        intruder["kick_interval"] = kick_interval_omega / omega
    cfg = {"system": {"n": 1000, "packing_fraction": 0.5, "boundary": "periodic-x",
                      "aspect_ratio": 0.5},
           "dynamics": {"restitution": 0.9, "friction": 1.0}, "intruder": intruder,
           "run": {"duration": duration, "equilibration": 5.0, "sample_interval": 0.5}}
    return ensemble_mean([run_member(cfg, 11, k)["intruder_velocity_mean"]
                          for k in range(members)])


@pytest.mark.validation
def test_kick_interval_converges_to_the_exact_mobility():
    """The paper's kicks with Delta t = 1e-3, 1e-4, 1e-5 / omega_E approach the exact model's
    stationary intruder velocity: the two finer intervals agree with it within 4 combined
    standard errors (16 members x 100 time units each; the kick members share seeds with the
    exact ones, so the start states are the same)."""
    exact = _stationary_velocity("exact", None, 16, 100.0)
    assert exact.mean > 5 * exact.sem
    for dt in (1e-3, 1e-4, 1e-5):
        kicks = _stationary_velocity("kicks", dt, 16, 100.0)
        print(f"Delta t = {dt:g}/omega_E: {kicks.mean:.4f} +- {kicks.sem:.4f}; "
              f"exact {exact.mean:.4f} +- {exact.sem:.4f}")
        if dt < 1e-3:
            assert abs(kicks.mean - exact.mean) < 4 * math.hypot(kicks.sem, exact.sem)
