"""Dense start states: LS growth kernel, compression, ensembles (evmd prepare), system.initial.

References: a naive numpy LS event-driven code (tests/lsref.py), brute-force root finding, an
exact periodic-aware overlap check with scipy's cKDTree written here (independent of
evmd.model.setup.validate_state), a perfect triangular lattice and uniformly random points for
psi_6.
"""

import json
import math
import os

import h5py
import numpy as np
import pytest
from scipy.spatial import cKDTree

import evmd
from evmd.analysis.structure import BondOrientationalOrder
from evmd.config import Config, ConfigError
from evmd.init import packing
from evmd.init.placement import random_placement
from evmd.jobs import prepare
from evmd.kernels import growth
from evmd.kernels import layout as L
from evmd.model.state import Box, State
from tests.lsref import LSReference


# ----------------------------------------------------------------------------- helpers
def pair_gaps(state):
    """(r_ij - sigma_ij)/sigma_ij of every pair closer than 2 R_max + 1, minimum image on
    periodic axes (cKDTree with a huge period standing in for a wall axis)."""
    box = state.box
    far = 1e6 * (box.lx + box.lz)
    period = np.array([box.lx if box.periodic_x else far, box.lz if box.periodic_z else far])
    pos = np.mod(state.positions, period)
    pairs = cKDTree(pos, boxsize=period).query_pairs(2 * state.radii.max() + 1.0,
                                                     output_type="ndarray")
    d = pos[pairs[:, 0]] - pos[pairs[:, 1]]
    d -= period * np.round(d / period)
    sig = state.radii[pairs[:, 0]] + state.radii[pairs[:, 1]]
    return (np.hypot(d[:, 0], d[:, 1]) - sig) / sig


def wall_gaps(state):
    """Smallest distance from a disk surface to a wall, over the wall axes (inf if none)."""
    box = state.box
    out = np.inf
    for axis, length, periodic in ((0, box.lx, box.periodic_x), (1, box.lz, box.periodic_z)):
        if not periodic:
            x = state.positions[:, axis]
            out = min(out, float(np.min(np.minimum(x - state.radii, length - x - state.radii))))
    return out


def cfg_of(n, eta, boundary="periodic", aspect=1.0, intruder=None, **packing_keys):
    d = {"system": {"n": n, "packing_fraction": eta, "boundary": boundary,
                    "aspect_ratio": aspect},
         "packing": {"equilibration": 0.0, **packing_keys}}
    if intruder is not None:
        d["intruder"] = {"enabled": True, "position": intruder}
    return Config.from_dict(d)


# ----------------------------------------------------------------------------- primitives
def _brute_contact(dr, du, s0, sd, t_max=200.0, m=400001):
    """First t on a fine grid where the gap |dr + du t| - (s0 + sd t) turns negative while
    closing, refined by bisection; inf if none before t_max."""
    t = np.linspace(0.0, t_max, m)
    h = np.hypot(dr[0] + du[0] * t, dr[1] + du[1] * t) - (s0 + sd * t)
    k = np.flatnonzero((h[:-1] > 0) & (h[1:] <= 0))
    if not len(k):
        return np.inf
    a, b = t[k[0]], t[k[0] + 1]
    for _ in range(60):
        c = 0.5 * (a + b)
        hc = math.hypot(dr[0] + du[0] * c, dr[1] + du[1] * c) - (s0 + sd * c)
        a, b = (c, b) if hc > 0 else (a, c)
    return 0.5 * (a + b)


def test_growth_contact_time_matches_brute_force():
    """Random approaching, receding and caught-up pairs: the stable root equals a bisected
    grid search to 1e-9 relative (bisection resolves 1e-15 of the grid step)."""
    rng = np.random.default_rng(4)
    kinds = {"finite": 0, "inf": 0, "caught_up": 0}
    for k in range(300):
        s0 = rng.uniform(1.5, 2.5)
        sd = rng.uniform(0.001, 0.3) * s0
        dr = rng.normal(size=2)
        dr *= (s0 + rng.exponential(2.0)) / np.linalg.norm(dr)
        du = rng.normal(size=2) * rng.choice([0.05, 1.0])
        if k % 3 == 2:
            # receding slower than the growth: s0 sd/|dr| < u_parallel < sd
            q = s0 / np.linalg.norm(dr)
            du = dr / np.linalg.norm(dr) * sd * (q + (1 - q) * rng.uniform(0.1, 0.9))
        got = growth.growth_contact_dt(dr[0], dr[1], du[0], du[1], s0, sd)
        ref = _brute_contact(dr, du, s0, sd)
        if np.isinf(ref):
            # beyond the grid the root must be later than t_max, or absent
            assert got > 200.0
            kinds["inf"] += 1
            continue
        assert got == pytest.approx(ref, rel=1e-9, abs=1e-9)
        kinds["finite"] += 1
        if dr @ du - s0 * sd > 0:
            kinds["caught_up"] += 1  # receding, overtaken by the growth (the a < 0 root)
    assert min(kinds.values()) > 5, kinds


def test_growth_contact_time_overlapping_pairs():
    """Round-off overlaps: collide at once if the surfaces approach (g.n < sigma rate), never
    if they separate faster than they grow."""
    s0, sd = 2.0, 0.02
    dr = np.array([s0 * (1 - 1e-14), 0.0])
    assert growth.growth_contact_dt(dr[0], dr[1], 0.01, 0.0, s0, sd) == 0.0  # g.n < sd
    assert growth.growth_contact_dt(dr[0], dr[1], -0.5, 0.0, s0, sd) == 0.0
    assert growth.growth_contact_dt(dr[0], dr[1], 0.5, 0.0, s0, sd) == np.inf


def test_growth_wall_time():
    """Disk at x with radius r0 + rd t: contact with the wall at 0 or L in closed form."""
    dt, side = growth.growth_wall_dt(5.0, 0.5, 1.0, 0.1, 10.0)
    assert side == 1 and dt == pytest.approx((10.0 - 1.0 - 5.0) / 0.6, rel=1e-15)
    dt, side = growth.growth_wall_dt(5.0, -0.5, 1.0, 0.1, 10.0)
    assert side == 0 and dt == pytest.approx((5.0 - 1.0) / 0.6, rel=1e-15)
    dt, side = growth.growth_wall_dt(2.0, 0.0, 1.0, 0.1, 10.0)  # at rest: the near wall
    assert side == 0 and dt == pytest.approx(1.0 / 0.1, rel=1e-15)


# ----------------------------------------------------------------------------- kernel vs reference
@pytest.mark.parametrize("boundary,lx,lz,n", [("periodic", 10.5, 10.2, 14),
                                              ("periodic-x", 10.5, 8.0, 12),
                                              ("walls", 9.0, 8.0, 10)])
@pytest.mark.parametrize("seed", [0, 1])
def test_growth_kernel_matches_naive_reference(boundary, lx, lz, n, seed):
    """The numba growth loop and the naive O(N^2) numpy LS code give the same trajectory:
    same number of pair collisions, positions and velocities to 1e-8 after 20-60
    collisions (round-off ~1e-15 grows through the chaotic dynamics; the kernel also adds a
    1e-12 separation bias per collision)."""
    rng = np.random.default_rng(seed)
    radii = np.where(np.arange(n) % 2 == 0, 1.0, 1.25)
    masses = radii ** 2
    lam0, rate, t_end = 0.6, 0.05, 3.0
    box = Box(lx, lz, boundary)
    pos = random_placement(radii * lam0, box, rng)
    vel = rng.standard_normal((n, 2))
    none = np.zeros(n, dtype=bool)
    w, cells = packing._growth_world(pos, vel, radii, masses, none, none, box, 2.5 * (1 + 1e-7))
    gp = growth.GrowthParams(lam0=lam0, rate=rate, **cells)
    growth.start(w, gp)
    status, _, _ = growth.advance(w, gp, t_end, 10**7, np.inf)
    assert status == L.ST_DONE
    growth.synchronise(w, t_end)
    ref = LSReference(pos, vel, radii, masses, lx, lz, box.periodic_x, box.periodic_z, lam0, rate)
    ref.run(t_end)
    assert ref.collisions >= 15
    assert int(w.counters[L.C_COLLISIONS]) == ref.collisions
    period = np.array([lx, lz])
    d = packing._wrap_into_box(w.pf[:, :2], box) - ref.wrapped()
    d -= period * np.round(d / period)
    np.testing.assert_allclose(d, 0.0, atol=1e-8)
    np.testing.assert_allclose(w.pf[:, L.UX:L.UZ + 1], ref.v, atol=1e-8)


def test_growth_disk_entering_the_intruder_window_by_its_own_crossing_collides():
    """Regression (as tests/test_engine_exact.py's intruder-window case, with growing
    disks): a disk that enters the intruder's window of cells by its own crossing must test
    the intruder itself. Kernel against the naive LS code, which has no cells: the same
    collisions (the knock, then the disk meeting the knocked intruder) and positions to 1e-9."""
    from tests.test_engine_exact import INTRUDER_WINDOW_CASE as c

    radii, masses = np.array(c["radii"]), np.array(c["masses"])
    large = radii > 1.25
    box = Box(c["box"], c["box"], "periodic")
    lam0, rate, t_end = 0.95, 0.002, 15.0
    w, cells = packing._growth_world(np.array(c["pos"]), np.array(c["vel"]), radii, masses,
                                     np.zeros(3, dtype=bool), large, box, 2.0 * (1 + 1e-7))
    assert cells["winx"] == 2
    gp = growth.GrowthParams(lam0=lam0, rate=rate, **cells)
    growth.start(w, gp)
    status, _, _ = growth.advance(w, gp, t_end, 10**6, np.inf)
    assert status == L.ST_DONE
    growth.synchronise(w, t_end)
    ref = LSReference(c["pos"], c["vel"], radii, masses, box.lx, box.lz, True, True, lam0, rate)
    ref.run(t_end)
    assert ref.collisions == 2
    assert int(w.counters[L.C_COLLISIONS]) == ref.collisions
    d = packing._wrap_into_box(w.pf[:, :2], box) - ref.wrapped()
    np.testing.assert_allclose(d, 0.0, atol=1e-9)


def test_growth_conserves_momentum_periodic():
    """LS collisions conserve momentum (periodic box, no pinned disk): to round-off."""
    cfg = cfg_of(300, 0.6)
    radii, masses, _ = evmd.init.placement.composition(cfg)
    box = evmd.init.placement.make_box(cfg, radii)
    rng = np.random.default_rng(1)
    pos = random_placement(radii * 0.8, box, rng)
    vel = evmd.init.placement.maxwell_velocities(masses, 1.0, rng)
    none = np.zeros(len(radii), dtype=bool)
    w, cells = packing._growth_world(pos, vel, radii, masses, none, none, box, 2.5 * (1 + 1e-7))
    gp = growth.GrowthParams(lam0=0.8, rate=0.02, **cells)
    growth.start(w, gp)
    growth.advance(w, gp, 5.0, 10**7, np.inf)
    growth.synchronise(w, 5.0)
    p = (masses[:, None] * w.pf[:, L.UX:L.UZ + 1]).sum(axis=0)
    assert w.counters[L.C_COLLISIONS] > 1000
    np.testing.assert_allclose(p, 0.0, atol=1e-11)


# ----------------------------------------------------------------------------- compression
CASES = [
    # (n, eta, boundary, aspect, intruder)
    (600, 0.5, "periodic", 1.0, None),
    (600, 0.7, "periodic-x", 0.5, "center"),
    (800, 0.8, "periodic", 1.0, "center"),
    (800, 0.8, "periodic-x", 0.5, "left"),
    (800, 0.8, "walls", 5.0, "left"),
    (800, 0.8, "walls", 0.5, [30.0, 20.0]),
    (1500, 0.84, "periodic", 1.0, None),
    (1500, 0.84, "periodic", 0.5, "center"),
]


@pytest.mark.parametrize("n,eta,boundary,aspect,intruder", CASES)
def test_compress_overlap_free_and_exact(n, eta, boundary, aspect, intruder):
    """No pair closer than sigma_ij (strict: the growth overshoots by 1e-9, so gaps must be
    >= ~1e-9 sigma up to round-off 1e-13), no disk through a wall, the packing fraction equal
    to the target to 1e-12, the radii exactly the paper's, the intruder where configured."""
    cfg = cfg_of(n, eta, boundary, aspect, intruder)
    state, res = packing.compress(cfg, np.random.default_rng(11))
    assert pair_gaps(state).min() > 0.0
    assert wall_gaps(state) > 0.0
    assert abs(state.packing_fraction - eta) < 1e-12
    assert res.packing_fraction == state.packing_fraction
    assert set(np.unique(state.radii[state.species < 2])) == {1.0, 1.25}
    assert state.box.lx / state.box.lz == pytest.approx(aspect, rel=1e-12)
    if intruder is not None:
        k = state.intruder_index
        assert state.radii[k] == 2.0
        want = evmd.init.placement.intruder_position(cfg, state.box)
        np.testing.assert_allclose(state.positions[k], want, rtol=0, atol=1e-12)
    assert state.temperature() == pytest.approx(1.0, rel=1e-12)


def test_jamming_is_reported_not_hung():
    """A target beyond jamming stops with a ConfigError naming the reached packing fraction
    (below the target, above 0.8 for this mixture) and the parameter to change."""
    cfg = cfg_of(400, 0.89, growth_rate=0.05)
    with pytest.raises(ConfigError, match="cannot be reached") as exc:
        packing.compress(cfg, np.random.default_rng(0))
    msg = str(exc.value)
    assert "packing.growth_rate" in msg and "system.packing_fraction = 0.89" in msg
    reached = float(msg.split("jammed at packing fraction ")[1].split()[0].rstrip(","))
    assert 0.8 < reached < 0.89


def test_event_budget_is_reported():
    cfg = cfg_of(400, 0.8, max_events=20000)
    with pytest.raises(ConfigError, match="packing.max_events = 20000"):
        packing.compress(cfg, np.random.default_rng(0))


# ----------------------------------------------------------------------------- psi_6
def _triangular_state(ncol=30, nrow=34, a=2.5):
    jj, ii = np.meshgrid(np.arange(nrow), np.arange(ncol), indexing="ij")
    x = (ii + 0.5 * (jj % 2)) * a
    z = jj * a * math.sqrt(3) / 2
    pos = np.column_stack([x.ravel(), z.ravel()])
    n = len(pos)
    return State(pos, np.zeros((n, 2)), np.ones(n), np.ones(n), np.zeros(n, dtype=np.int64),
                 Box(ncol * a, nrow * a * math.sqrt(3) / 2, "periodic"))


def test_psi6_references():
    """Perfect triangular crystal: |psi_6| = 1 for every disk (to round-off). Uniform random
    points: no global order (|<psi_6>| ~ 1/sqrt(N)) and low local order."""
    crystal = BondOrientationalOrder().compute(_triangular_state()).results
    assert crystal.psi_local == pytest.approx(1.0, abs=1e-12)
    assert crystal.psi_global == pytest.approx(1.0, abs=1e-12)
    rng = np.random.default_rng(0)
    n = 4000
    pos = rng.uniform(0, 100, size=(n, 2))
    rand = BondOrientationalOrder().compute(
        State(pos, np.zeros((n, 2)), np.ones(n), np.ones(n), np.zeros(n, dtype=np.int64),
              Box(100, 100, "periodic"))).results
    assert rand.psi_global < 5 / math.sqrt(n)  # 5 sigma of a sum of N unit phases
    assert rand.psi_local < 0.5


def test_mixture_at_08_stays_amorphous():
    """The prepared 4:5 mixture at eta = 0.8 (compressed and equilibrated) has no global
    hexatic order (|<psi_6>| < 0.15, a crystal has 1) and local order well below a crystal's
    (<|psi_6|> < 0.8; a polycrystal or a crystallised monodisperse sample is above 0.85),
    while a monodisperse system compressed the same way to 0.8 (inside its solid phase,
    melting at ~0.72) orders clearly more."""
    def psi(small_fraction):
        cfg = Config.from_dict({"system": {"n": 2000, "packing_fraction": 0.8,
                                           "small_fraction": small_fraction},
                                "packing": {"equilibration": 2.0}})
        state, _ = packing.prepare_state(cfg, np.random.default_rng(5))
        return BondOrientationalOrder().compute(state).results

    mix = psi(0.5)
    mono = psi(1.0)
    assert mix.psi_global < 0.15
    assert mix.psi_local < 0.8
    assert mono.psi_local > mix.psi_local + 0.05


# ----------------------------------------------------------------------------- ensembles
def _small_cfg(**sections):
    d = {"system": {"n": 300, "packing_fraction": 0.8}, "intruder": {"enabled": True},
         "packing": {"equilibration": 0.3}}
    for k, v in sections.items():
        d.setdefault(k, {}).update(v)
    return Config.from_dict(d)


def _arrays(path):
    out = {}
    with h5py.File(path, "r") as h5:
        for k in h5["members"]:
            for name, ds in h5["members"][k].items():
                out[(k, name)] = ds[()]
    return out


def test_prepare_is_bitwise_reproducible(tmp_path):
    """Same config and root seed: identical arrays, bit for bit; another root seed: different
    positions; the members differ from each other."""
    cfg = _small_cfg()
    a = _arrays(prepare.prepare(cfg, tmp_path / "a", members=2, root_seed=7))
    b = _arrays(prepare.prepare(cfg, tmp_path / "b", members=2, root_seed=7))
    c = _arrays(prepare.prepare(cfg, tmp_path / "c", members=2, root_seed=8))
    assert a.keys() == b.keys()
    for key in a:
        assert a[key].dtype == b[key].dtype and a[key].tobytes() == b[key].tobytes(), key
    assert not np.array_equal(a[("0", "positions")], c[("0", "positions")])
    assert not np.array_equal(a[("0", "positions")], a[("1", "positions")])


def test_prepare_file_provenance_and_start_from_it(tmp_path):
    cfg = _small_cfg()
    path = prepare.prepare(cfg, tmp_path, members=2, root_seed=3)
    assert path == tmp_path / "prepared.h5"
    seqs = prepare.member_seeds(3, 2)
    with h5py.File(path, "r") as h5:
        assert h5.attrs["format"] == "evmd-prepared"
        assert h5.attrs["version"] == evmd.__version__
        assert h5.attrs["root_seed"] == 3 and h5.attrs["members"] == 2
        assert Config.from_dict(json.loads(h5.attrs["config"])) == cfg
        assert json.loads(h5.attrs["protocol_parameters"])["protocol"] == cfg.packing.protocol
        g = h5["members/1"]
        assert g.attrs["seed_entropy"] == str(seqs[1].entropy)
        assert json.loads(g.attrs["spawn_key"]) == list(seqs[1].spawn_key)
        assert abs(g.attrs["packing_fraction"] - 0.8) < 1e-12
        comp = json.loads(g.attrs["compression"])
        assert comp["wall_seconds"] > 0 and comp["protocol"] == "lubachevsky-stillinger"
        assert g["positions"].dtype == np.float64
        stored = g["positions"][()]
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]
    run_cfg = cfg.replace(system={"initial": str(path), "member": 1},
                          driving={"temperature": 0.04})
    sim = evmd.Simulation(run_cfg, seed=1)
    assert sim.start_meta["start"].startswith("file:")
    np.testing.assert_array_equal(sim.positions, stored)
    assert sim.state.temperature() == pytest.approx(0.04, rel=1e-12)
    sim.run(duration=0.2)
    assert sim.min_gap()[0] > -1e-10


def test_prepared_state_overlap_free_after_equilibration(tmp_path):
    """After the production engine's equilibration: no overlap beyond round-off (1e-12
    relative: contacts are computed at |r| = sigma in float64 with |r| ~ 100)."""
    state, info = packing.prepare_state(_small_cfg(system={"boundary": "walls"}),
                                        np.random.default_rng(2))
    assert info["equilibration"]["collisions"] > 1000
    assert pair_gaps(state).min() > -1e-12
    assert wall_gaps(state) > -1e-12
    assert state.time == 0.0 and not state.image.any()


def test_equilibration_under_run_dynamics():
    cfg = _small_cfg(dynamics={"restitution": 0.9, "friction": 1.0},
                     packing={"equilibration_dynamics": "run"},
                     intruder={"force": 50.0})
    eq = packing.equilibration_config(cfg)
    assert eq.intruder.force == 0.0 and eq.dynamics.friction == 1.0
    state, info = packing.prepare_state(cfg, np.random.default_rng(2))
    assert info["equilibration"]["dynamics"] == "run"
    assert pair_gaps(state).min() > -1e-10
    el = packing.equilibration_config(cfg.replace(packing={"equilibration_dynamics": "elastic"}))
    assert el.dynamics.restitution == 1.0 and el.dynamics.friction == 0.0
    assert el.driving.kind == "none"


def test_start_state_compresses_beyond_lattice_limit():
    sim = evmd.Simulation({"system": {"n": 300, "packing_fraction": 0.78},
                           "packing": {"equilibration": 0.1}}, seed=4)
    assert sim.start_meta["start"] == "compressed"
    assert abs(sim.state.packing_fraction - 0.78) < 1e-12
    sim2 = evmd.Simulation({"system": {"n": 300, "packing_fraction": 0.6}}, seed=4)
    assert sim2.start_meta["start"] == "lattice"


def test_prepare_is_resumable_member_by_member(tmp_path, monkeypatch):
    """Ctrl-C while member 1 is made keeps member 0 (written atomically, no temp file left);
    the rerun makes only members 1 and 2, and the set equals, bitwise in its arrays, one made
    without interruption. Another root seed in the directory is refused; an existing set
    survives a failed --overwrite."""
    cfg = _small_cfg(packing={"equilibration": 0.0})
    calls = []
    real = prepare.prepare_state

    def failing(cfg, rng):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(cfg, rng)

    monkeypatch.setattr(prepare, "prepare_state", failing)
    with pytest.raises(KeyboardInterrupt):
        prepare.prepare(cfg, tmp_path / "a", members=3, root_seed=4)
    assert sorted(os.listdir(tmp_path / "a")) == [".evmd.lock", "prepared.h5"]
    with h5py.File(tmp_path / "a" / "prepared.h5", "r") as h5:
        assert list(h5["members"]) == ["0"] and h5.attrs["members"] == 1
    calls[:] = [1]  # the next call fails: on the first member, so nothing is left
    with pytest.raises(KeyboardInterrupt):
        prepare.prepare(cfg, tmp_path / "new", members=3)
    assert not (tmp_path / "new").exists()
    monkeypatch.setattr(prepare, "prepare_state", real)
    made = []
    monkeypatch.setattr(prepare, "prepare_state",
                        lambda c, rng: made.append(1) or real(c, rng))
    path = prepare.prepare(cfg, tmp_path / "a", members=3, root_seed=4)
    assert len(made) == 2
    monkeypatch.setattr(prepare, "prepare_state", real)
    whole = prepare.prepare(cfg, tmp_path / "b", members=3, root_seed=4)
    a, b = _arrays(path), _arrays(whole)
    assert a.keys() == b.keys() and len(a) == 18
    for key in a:
        assert a[key].tobytes() == b[key].tobytes(), key
    with pytest.raises(prepare.PreparedExistsError, match="root seed 4 there, 5 here"):
        prepare.prepare(cfg, tmp_path / "a", members=3, root_seed=5)
    before = path.read_bytes()
    monkeypatch.setattr(prepare, "prepare_state", failing)
    calls.clear()
    with pytest.raises(KeyboardInterrupt):
        prepare.prepare(cfg, tmp_path / "a", members=3, root_seed=5, overwrite=True)
    assert path.read_bytes() == before
    assert sorted(os.listdir(tmp_path / "a")) == [".evmd.lock", "prepared.h5"]


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("key,value,match", [
    ("growth_rate", 0.0, "packing.growth_rate"),
    ("growth_rate", -1.0, "packing.growth_rate"),
    ("growth_rate", "fast", "packing.growth_rate must be a number"),
    ("protocol", "swap", "packing.protocol"),
    ("start_fraction", 0.6, "packing.start_fraction"),
    ("max_pressure", 1.0, "packing.max_pressure"),
    ("max_events", -5, "packing.max_events"),
    ("equilibration", float("nan"), "packing.equilibration"),
    ("equilibration_dynamics", "inelastic", "packing.equilibration_dynamics"),
    ("growthrate", 0.1, "did you mean 'growth_rate'"),
])
def test_bad_packing_config(key, value, match):
    with pytest.raises(ConfigError, match=match):
        Config.from_dict({"packing": {key: value}})


def test_bad_initial_files(tmp_path):
    cfg = _small_cfg(packing={"equilibration": 0.0})
    path = prepare.prepare(cfg, tmp_path / "ens", members=1)
    cases = [
        ({"system": {"initial": str(tmp_path / "nope.h5")}}, "does not exist"),
        ({"system": {"initial": str(path), "member": 1}}, r"system.member = 1 .* 0 <= member < 1"),
        ({"system": {"initial": str(path), "n": 301}}, "holds 301 particles, the config 302"),
        ({"system": {"initial": str(path), "packing_fraction": 0.79}}, "box Lx"),
        ({"system": {"initial": str(path), "boundary": "walls"}}, "boundary 'periodic'"),
        ({"system": {"initial": str(path), "aspect_ratio": 2.0}}, "aspect_ratio"),
        ({"system": {"initial": str(path)}, "intruder": {"radius": 2.5}}, "particle radii"),
        ({"system": {"initial": str(path), "small_fraction": 0.4}}, "particle species"),
    ]
    for changes, match in cases:
        with pytest.raises(ConfigError, match=match):
            evmd.Simulation(cfg.replace(**changes))
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    with pytest.raises(ConfigError, match="not a readable HDF5"):
        evmd.Simulation(cfg.replace(system={"initial": str(junk)}))
    # a finished run is a valid start-state file, but this one does not match the config
    run_path = evmd.run({"system": {"n": 200}, "run": {"duration": 0.1}}, tmp_path / "run")
    with pytest.raises(ConfigError, match="holds 200 particles, the config 301"):
        evmd.Simulation(cfg.replace(system={"initial": str(run_path)}))
    with pytest.raises(ConfigError, match="members = 0"):
        prepare.prepare(cfg, tmp_path / "zero", members=0)


def test_cli_prepare(tmp_path):
    """`evmd prepare` writes the file; user errors exit with status 2 and one line, no
    traceback, and leave no file."""
    from typer.testing import CliRunner

    from evmd.cli import app

    runner = CliRunner()
    toml = tmp_path / "c.toml"
    toml.write_text('[system]\nn = 300\npacking_fraction = 0.8\n[packing]\nequilibration = 0.1\n')
    out = tmp_path / "ens"
    res = runner.invoke(app, ["prepare", str(toml), "--members", "2", "--out", str(out),
                              "--seed", "9", "--quiet"])
    assert res.exit_code == 0, res.output
    with h5py.File(out / "prepared.h5", "r") as h5:
        assert h5.attrs["members"] == 2 and h5.attrs["root_seed"] == 9
    res = runner.invoke(app, ["prepare", str(toml), "--members", "1", "--out", str(out),
                              "--seed", "9"])
    assert res.exit_code == 0, res.output  # the set holds member 0 already: nothing to do
    res = runner.invoke(app, ["prepare", str(toml), "--members", "1", "--out", str(out)])
    assert res.exit_code == 2
    assert "already holds an ensemble of another" in res.output and "Traceback" not in res.output
    toml.write_text('[system]\nn = 300\npacking_fraction = 0.89\n[packing]\ngrowth_rate = 0.05\n')
    res = runner.invoke(app, ["prepare", str(toml), "--out", str(tmp_path / "jam")])
    assert res.exit_code == 2 and "cannot be reached" in res.output
    assert not (tmp_path / "jam").exists()


# ----------------------------------------------------------------------------- validation
@pytest.mark.validation
@pytest.mark.parametrize("n,boundary,aspect,rate", [(5000, "periodic", 1.0, 0.002),
                                                    (5000, "periodic-x", 0.5, 0.002),
                                                    (20000, "periodic-x", 0.5, 0.002),
                                                    (20000, "walls", 5.0, 0.001)])
def test_compress_084_large(n, boundary, aspect, rate):
    """eta = 0.84 at the paper's sizes and boxes. Hard walls lower the jamming point (the
    disk layer at a flat wall packs worse): N = 20000 in a 5:1 box jams at ~0.841 with
    growth_rate 0.002, N = 5000 at ~0.838 (docs/packing.md), so walls use N = 20000."""
    cfg = cfg_of(n, 0.84, boundary, aspect, "center" if boundary != "walls" else "left",
                 growth_rate=rate)
    state, _ = packing.compress(cfg, np.random.default_rng(1))
    assert pair_gaps(state).min() > 0.0
    assert wall_gaps(state) > 0.0
    assert abs(state.packing_fraction - 0.84) < 1e-12


@pytest.mark.parametrize("boundary", ["periodic", "periodic-x", "walls"])
@pytest.mark.parametrize("aspect", [0.5, 1.0, 5.0])
def test_lattice_start_is_overlap_free(boundary, aspect):
    """Regression: between x walls the lattice rows are not staggered, and the nearest-site
    check used the staggered (triangular) distance, so walls-boundary lattice starts overlapped
    (found by the LAMMPS crosscheck). Every boundary and aspect ratio must start clean."""
    cfg = Config.from_dict({"system": {"n": 2000, "packing_fraction": 0.65, "boundary": boundary,
                                       "aspect_ratio": aspect},
                            "intruder": {"enabled": True}})
    sim = evmd.Simulation(cfg)  # validate_state raises on any overlap
    assert sim.start_meta["start"] == "lattice"
    assert sim.min_gap()[0] > 0.0
