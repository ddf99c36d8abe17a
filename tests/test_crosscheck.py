"""crosscheck: real LAMMPS (PyPI wheel) smoke tests, small and fast, plus the full comparisons
behind the validation marker.

References are independent of both codes: closed forms (terminal velocity, damped-oscillator
contact), exact arithmetic (data-file round trip, momentum conservation), or statistics with
stated error bars.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from crosscheck.lammps_env import missing_extra

if missing_extra():  # LAMMPS and MDAnalysis come with the crosscheck extra
    pytest.skip(missing_extra(), allow_module_level=True)

import evmd
from crosscheck import analysis as A
from crosscheck import runner
from crosscheck.contact import ContactModel, contact_time, max_overlap, thermal_max_speed
from crosscheck.datafile import write_data
from crosscheck.driving import KickLaw, langevin_temperature
from crosscheck.readback import read_frames, read_profiles
from evmd.model.state import Box, State

INPUTS = Path(__file__).resolve().parents[1] / "lammps_inputs"

pytestmark = pytest.mark.lammps


def _run(job, duration, workdir, **kw):
    return runner.run(job, duration, workdir, inputs=INPUTS, **kw)


def _fixed_contact(dt, kn=1e5, eps=0.9):
    return ContactModel(kn=kn, dt=dt, eps=eps, v_max=1.0, rule_kn=kn, steps_per_contact=50,
                        max_overlap=0.0)


# ----------------------------------------------------------------------------- loading
def test_import_and_load_without_environment_variables(tmp_path):
    """`import crosscheck` and loading LAMMPS in a fresh interpreter with LD_LIBRARY_PATH
    unset (a user never sets it)."""
    env = {k: v for k, v in os.environ.items() if k != "LD_LIBRARY_PATH"}
    code = ("import crosscheck, crosscheck.runner\n"
            "from crosscheck.lammps_env import new_lammps\n"
            "lmp = new_lammps(); print(lmp.version()); lmp.close()\n")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.strip()) > 20240000


# ----------------------------------------------------------------------------- round trip
def _small_state():
    cfg = {"system": {"n": 60, "packing_fraction": 0.3, "boundary": "periodic-x"},
           "intruder": {"enabled": True}}
    return evmd.Simulation(cfg, seed=3).state


def test_data_file_round_trip(tmp_path):
    """evmd State -> data file -> LAMMPS (float64, exact to round-off) -> dump -> MDAnalysis
    (float32: to its precision); masses per type from density/disc; the LAMMPS x-momentum
    per bin (fix ave/chunk) equals the shared analysis's profile of the MDAnalysis frame."""
    st = _small_state()
    job = runner.LammpsJob(st, _fixed_contact(1e-4), sample_interval=1e-4,
                           frame_interval=1e-4, profile_interval=1e-4, profile_bins=7)
    # one step: frames at steps 0 and 1; compare step 0
    res = _run(job, 1e-4, tmp_path, nprocs=1)
    frames = read_frames(res.dump, job.contact.dt, st.time)
    t, pos, vel, m, sp = frames[0]
    assert t == 0.0
    np.testing.assert_array_equal(sp, st.species)
    np.testing.assert_allclose(m, st.masses, rtol=1e-12)
    tol = 2 * np.spacing(np.abs(st.positions).astype(np.float32)).astype(float)
    assert np.all(np.abs(pos - st.positions) <= tol)
    tol_v = 2 * np.spacing(np.abs(st.velocities).astype(np.float32)).astype(float) + 1e-12
    assert np.all(np.abs(vel - st.velocities) <= tol_v)
    # LAMMPS's own per-bin momentum vs the shared function on the MDAnalysis frame
    times, centres, prof = read_profiles(res.profile, job.contact.dt)
    c, p = A.momentum_profile(pos[:, 0], vel[:, 0], m, st.box.lx, 7, sp)
    p_all = np.histogram(pos[:, 0], bins=np.linspace(0, st.box.lx, 8), weights=m * vel[:, 0])[0]
    np.testing.assert_allclose(centres * st.box.lx, c, rtol=1e-5)  # bins in units reduced
    np.testing.assert_allclose(prof[0], p_all, atol=1e-5 * np.abs(p_all).max())
    # the shared profile leaves the intruder out
    k = st.intruder_index
    b = min(int(pos[k, 0] / (st.box.lx / 7)), 6)
    assert p_all[b] - p[b] == pytest.approx(m[k] * vel[k, 0], abs=1e-5)


def test_lammps_reads_exact_state(tmp_path):
    """In-process: positions, velocities, radii and masses in LAMMPS's memory equal the
    evmd state to 1e-14 (17-digit data file)."""
    from crosscheck.lammps_env import new_lammps

    st = _small_state()
    job = runner.LammpsJob(st, _fixed_contact(1e-4))
    write_data(st, tmp_path / "start.data")
    lmp = new_lammps(runner._cmdargs(job.variables(tmp_path)))
    try:
        lmp.file(str(INPUTS / "disks.in"))
        ids = lmp.numpy.extract_atom("id") - 1
        x = np.empty((st.n, 3)); x[ids] = lmp.numpy.extract_atom("x")
        v = np.empty((st.n, 3)); v[ids] = lmp.numpy.extract_atom("v")
        m = np.empty(st.n); m[ids] = lmp.numpy.extract_atom("rmass")
        r = np.empty(st.n); r[ids] = lmp.numpy.extract_atom("radius")
    finally:
        lmp.close()
    np.testing.assert_allclose(x[:, :2], st.positions, rtol=0, atol=1e-13)
    np.testing.assert_allclose(v[:, :2], st.velocities, rtol=0, atol=1e-14)
    np.testing.assert_allclose(m, st.masses, rtol=1e-14)
    np.testing.assert_allclose(r, st.radii, rtol=1e-15)


# ----------------------------------------------------------------------------- physics
def test_free_terminal_velocity(tmp_path):
    """Lone intruder, friction -gamma m v (fix viscous scaled by the type's mass), force F:
    v(t) -> F/(m0 gamma). Velocity Verlet has the exact fixed point, so after t = 30/gamma
    (e^-30 ~ 1e-13) it agrees to 1e-10; the transient F/(m gamma)(1 - e^-gamma t) to O(dt)."""
    box = Box(20.0, 20.0, "periodic")
    st = State([[10.0, 10.0]], [[0.0, 0.3]], [2.0], [4.0], [2], box)
    dt, gamma, force = 1e-3, 1.0, 2.0
    job = runner.LammpsJob(st, _fixed_contact(dt), friction=gamma, force=force,
                           sample_interval=0.5)
    o = _run(job, 30.0, tmp_path).observables
    v_inf = force / (4.0 * gamma)
    assert o["intruder_vx"][-1] == pytest.approx(v_inf, rel=1e-10)
    assert abs(o["intruder_vz"][-1]) < 1e-12
    transient = v_inf * -np.expm1(-gamma * o["time"])
    assert np.max(np.abs(o["intruder_vx"] - transient)) < 2 * dt * gamma * v_inf


@pytest.mark.parametrize("eps", [0.7, 0.9])
def test_binary_collision_restitution_and_overlap(tmp_path, eps):
    """Head-on collisions of each mass pair with pair granular (hooke, coeff_restitution):
    the measured restitution is eps within 0.01 at the rule's 50 steps per contact (the
    discretisation error is ~1/50 of the contact; measured <= 0.003), and the deepest
    overlap is the damped oscillator's v sqrt(mu/kn) f(zeta) within 2% (sampled each step)."""
    pairs = [((1.0, 1.0), (1.0, 1.0)), ((1.0, 1.0), (1.5625, 1.25)), ((1.5625, 1.25), (4.0, 2.0))]
    for k, ((ma, ra), (mb, rb)) in enumerate(pairs):
        box = Box(40.0, 40.0, "periodic")
        st = State([[10.0, 20.0], [10.0 + ra + rb + 0.2, 20.0]], [[1.0, 0.0], [-1.0, 0.0]],
                   [ra, rb], [ma, mb], [0, 1 if mb < 4 else 2], box)
        cm = ContactModel.from_rule([ma, mb], [ra, rb], eps, v_max=2.0)
        job = runner.LammpsJob(st, cm, sample_interval=1.0, frame_interval=cm.dt)
        mu = ma * mb / (ma + mb)
        t_c = contact_time(mu, cm.kn, eps)
        res = _run(job, 0.1 + 2 * t_c, tmp_path / f"p{k}")
        fr = read_frames(res.dump, cm.dt)
        gap = np.array([f[1][1, 0] - f[1][0, 0] for f in fr])
        v = fr[-1][2]
        assert (v[1, 0] - v[0, 0]) / 2.0 == pytest.approx(eps, abs=0.01)
        assert ra + rb - gap.min() == pytest.approx(max_overlap(2.0, mu, cm.kn, eps), rel=0.02)
        # momentum is conserved by the contact (float32 read-back)
        assert ma * v[0, 0] + mb * v[1, 0] == pytest.approx(ma - mb, abs=1e-6)


def test_stiffness_rule():
    """The rule's kn keeps the deepest overlap at v_max <= 1% of the smallest radius and gives
    50 steps per contact of the lightest pair."""
    m = np.array([1.0, 1.0, 1.5625, 1.5625, 4.0])
    r = np.array([1.0, 1.0, 1.25, 1.25, 2.0])
    cm = ContactModel.from_rule(m, r, 0.9, thermal_max_speed(1.0, m))
    mu_max = 4.0 * 1.5625 / 5.5625
    assert max_overlap(cm.v_max, mu_max, cm.kn, 0.9) <= 0.01 * 1.0
    assert contact_time(0.5, cm.kn, 0.9) / cm.dt == pytest.approx(50.0)
    assert cm.kn == 1e6  # the rule for T = 1 gives 5.1e5, rounded up to 1, 2, 5 x 10^k
    with pytest.raises(ValueError, match="restitution"):
        ContactModel.from_rule(m, r, 1.5, 1.0)


def test_inprocess_and_mpiexec_paths_agree(tmp_path):
    """The same deterministic run (no noise) in-process and under mpiexec -n 2 on the wheel's
    binary: the temperature series agree to 1e-9 (domain decomposition changes only the
    summation order; 1 time unit is under one collision per disk)."""
    st = evmd.Simulation({"system": {"n": 60, "packing_fraction": 0.3}}, seed=2).state
    cm = ContactModel.from_rule(st.masses, st.radii, 0.9, thermal_max_speed(1.0, st.masses),
                                kn=1e5)
    job = runner.LammpsJob(st, cm, friction=1.0, sample_interval=0.01)
    a = _run(job, 1.0, tmp_path / "inproc")
    b = _run(job, 1.0, tmp_path / "mpi", nprocs=2)
    assert a.mode == "inprocess" and b.mode == "mpi" and b.nprocs == 2
    n = min(len(a.observables["time"]), len(b.observables["time"]))
    assert n > 90
    for k in ("time", "temperature", "temperature_small", "momentum_x"):
        np.testing.assert_allclose(a.observables[k][:n], b.observables[k][:n], rtol=1e-9,
                                   atol=1e-12)
    # friction only: T decays, collisions and round-off aside, like exp(-2 gamma t)
    assert a.observables["temperature"][n - 1] < 0.2 * a.observables["temperature"][0]


def test_bad_runs_are_refused(tmp_path):
    st = _small_state()
    law = KickLaw("single", 1.0, 0.5, 1.0, np.ones(st.n, bool))
    job = runner.LammpsJob(st, _fixed_contact(1e-4), friction=1.0, driving="kicks", kicks=law)
    with pytest.raises(ValueError, match="in-process"):
        _run(job, 0.01, tmp_path, nprocs=2)
    with pytest.raises(ValueError, match="langevin"):
        runner.LammpsJob(st, _fixed_contact(1e-4), driving="langevin")
    with pytest.raises(ValueError, match="whitespace"):
        _run(runner.LammpsJob(st, _fixed_contact(1e-4)), 0.01, tmp_path / "a b")


# ----------------------------------------------------------------------------- driving
def test_pair_kicks_conserve_momentum_and_inject_the_stated_power():
    """Pair kicks: total impulse zero to round-off; single and pair kicks: the mean kinetic
    energy injected into particles at rest equals power_per_particle x N x tau (mean of
    many chunks; tolerance 4 standard errors)."""
    rng = np.random.default_rng(5)
    st = evmd.Simulation({"system": {"n": 200, "packing_fraction": 0.5}}, seed=1).state
    for kind in ("single", "pair"):
        law = KickLaw(kind, 2.0, 0.7, 1.0, np.ones(st.n, bool))
        tau = 0.05
        energies = []
        for _ in range(400):
            dp, _n = law.impulses(tau, st.positions, st.radii, st.box, rng)
            if kind == "pair":
                assert np.abs(dp.sum(axis=0)).max() < 1e-12
            energies.append(0.5 * np.sum((dp**2).sum(axis=1) / st.masses))
        e = np.array(energies)
        expect = law.power_per_particle(st.masses) * st.n * tau
        assert e.mean() == pytest.approx(expect, abs=4 * e.std(ddof=1) / np.sqrt(len(e)))


def test_kicked_ideal_gas_relaxes_to_the_closed_form(tmp_path):
    """Dilute gas (eta = 0.002: ~0.01 collisions per disk per unit time) with friction and
    evmd's single kicks applied from Python: each species' stationary temperature is
    f_dr p_dr^2/(2 gamma m_i) (evmd.theory.driven_ideal_gas_temperature, t -> inf); a
    Langevin bath with the matched power gives the bath temperature for both species.
    Tolerance: 4 blocking standard errors."""
    cfg = {"system": {"n": 200, "packing_fraction": 0.002}, "dynamics": {"friction": 2.0,
           "restitution": 0.9}}
    sim = evmd.Simulation(cfg, seed=4)
    st = sim.state
    law = KickLaw("single", 5.0, 0.8, 1.0, np.ones(st.n, bool))
    cm = _fixed_contact(1e-3, kn=1e3)  # soft: the rare contacts take ~70 steps
    job = runner.LammpsJob(st, cm, friction=2.0, driving="kicks", kicks=law, seed=9,
                           sample_interval=0.05, chunk_steps=10)
    o = _run(job, 40.0, tmp_path / "kicks").observables
    for name, mass in (("temperature_small", 1.0), ("temperature_big", 1.5625)):
        t_inf = float(evmd.theory.driven_ideal_gas_temperature(
            np.inf, 1.0, 2.0, law.frequency * law.amplitude**2 / mass))
        est = A.stationary_mean(o, name, 3.0)
        assert est.mean == pytest.approx(t_inf, abs=4 * est.sem), name
    tb = langevin_temperature(law, st.masses, 2.0)
    job = runner.LammpsJob(st, cm, friction=2.0, driving="langevin", bath_temperature=tb,
                           seed=9, sample_interval=0.05)
    o = _run(job, 40.0, tmp_path / "bath").observables
    for name in ("temperature_small", "temperature_big"):
        est = A.stationary_mean(o, name, 3.0)
        assert est.mean == pytest.approx(tb, abs=4 * est.sem), name


# ----------------------------------------------------------------------------- analysis
def test_front_speeds_of_a_synthetic_pulse():
    """A Gaussian momentum pulse with centre x0 + V t and width w0 + W t, sampled as
    particles: the fitted V_cm and V_br are V and W to the binning/sampling error."""
    rng = np.random.default_rng(0)
    lx, V, W = 400.0, 15.0, 3.0
    frames = []
    for t in np.linspace(1.0, 8.0, 15):
        xc, w = 40.0 + V * t, 5.0 + W * t
        x = rng.normal(xc, w, 200_000)
        frames.append((t, np.c_[x, np.zeros_like(x)], np.c_[np.ones_like(x), 0 * x],
                       np.ones_like(x), np.zeros(len(x), int)))
    tr = A.track_front(frames, lx, 200)
    vc, vb = A.front_speeds(tr, (1.0, 8.0))
    assert vc.mean == pytest.approx(V, rel=2e-3)
    # moments over bins above 10% of the peak: a Gaussian cut at 2.146 sigma has
    # standard deviation 0.8326 sigma
    cut = math.sqrt(2 * math.log(10.0))
    from scipy.stats import truncnorm
    assert vb.mean == pytest.approx(W * truncnorm(-cut, cut).std(), rel=2e-2)


def test_temperature_case_pipeline(tmp_path):
    """A tiny temperature case end to end, one lattice and one compressed start state:
    report.json has the documented layout and the LAMMPS/evmd/target entries; markdown and
    plot are written."""
    from crosscheck import report
    from crosscheck.cases import TemperatureSpec, run_temperature

    spec = TemperatureSpec(n=60, etas=(0.3, 0.8), eps=(0.9,), equilibration=1.0, relax=0.5,
                           measure=1.0, stiffness_point=(0.0, 0.0), langevin=False)
    res = run_temperature(spec, tmp_path, seed=2, inputs=INPUTS, log=lambda m: None)
    path = report.write(res, tmp_path, "test", 2, True)
    data = json.loads(path.read_text())
    for key in ("T(eta=0.30,eps=0.9)", "T(eta=0.80,eps=0.9)"):
        row = data["temperature"][key]
        for code in ("evmd", "lammps", "target_eq7", "lammps_T_small", "evmd_T_big"):
            assert len(row[code]) == 2 and all(np.isfinite(row[code])), (key, code)
        assert row["lammps"][0] > 0 and row["evmd"][0] > 0  # N = 60 for 1 time unit: no physics
    assert data["skipped"] == {}
    assert data["provenance"]["seed"] == 2
    assert (tmp_path / "report.md").exists() and (tmp_path / "temperature.png").exists()


def test_mobility_case_pipeline(tmp_path):
    """A tiny mobility case end to end (one replica of 1 time unit: the layout and the sign of
    the velocity are asserted, no physics); forces must match the packing fractions."""
    from crosscheck.cases import MobilitySpec, run_mobility

    spec = MobilitySpec(n=60, etas=(0.3,), forces=(5.0,), replicas=1, equilibration=0.5,
                        relax=0.2, measure=1.0)
    res = run_mobility(spec, tmp_path, seed=3, inputs=INPUTS, log=lambda m: None)
    row = res.table["mobility(eta=0.30,F=5)"]
    assert row["free_mobility"] == [0.25, 0.0]
    assert row["evmd"][0] > 0 and row["lammps"][0] > 0
    with pytest.raises(ValueError, match="forces"):
        run_mobility(MobilitySpec(forces=(1.0,)), tmp_path, inputs=INPUTS)


def test_cli_errors_are_one_line(tmp_path):
    from crosscheck.cli import main

    out = subprocess.run([sys.executable, "-c", "from crosscheck.cli import main; main()",
                          "run", "nonsense", "--out", str(tmp_path)], capture_output=True,
                         text=True)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "crosscheck: error: case 'nonsense' unknown; allowed: temperature, mobility, front"]
    assert callable(main)


# ----------------------------------------------------------------------------- validation
@pytest.mark.validation
@pytest.mark.parametrize("case", ["temperature", "mobility", "front"])
def test_full_case_agrees(tmp_path, case):
    """Full comparison (docs/crosscheck.md): LAMMPS at the rule's kn and evmd agree within 3
    combined standard errors (temperature: up to eta = 0.6, where the softness is invisible;
    mobility and front: every point); every stiffness series approaches evmd, with |LAMMPS -
    evmd| at the largest kn below its value at the smallest and within 2 standard errors."""
    from crosscheck.cases import RUNNERS

    spec_cls, fn = RUNNERS[case]
    res = fn(spec_cls(), tmp_path, seed=1, inputs=INPUTS, log=lambda m: None)
    assert res.table and not res.skipped
    for key, row in res.table.items():
        if case == "temperature" and "eta=0.80" in key:
            continue
        (e, se), (l, sl) = row["evmd"], row["lammps"]
        assert abs(e - l) < 3 * math.hypot(se, sl), (key, row)
    for series in res.series.get("stiffness", []):
        e, se = series["evmd"]
        runs = sorted(series["runs"], key=lambda r: r["kn"])
        if case == "front":
            # one replica per kn: its scatter is the replica spread, not the fit error
            row = res.table[series["observable"]]
            sig = math.hypot(row["evmd"][1], row["lammps"][1])
            assert all(abs(r["value"][0] - e) < 3 * sig for r in runs), series
            continue
        first, last = (abs(r["value"][0] - e) for r in (runs[0], runs[-1]))
        assert last <= first, series
        assert last < 2 * math.hypot(runs[-1]["value"][1], se), series
