"""The paper's experiment definitions and figure functions (evmd.paper).

Figures 3-6 are drawn from synthetic campaign records (the `evmd campaign collect --json`
layout) made from known laws: the CSV beside each PNG must hold exactly the numbers that went
in, and the fits drawn must return the laws within their stated errors. Figures 1-2 are drawn
from the quick scale's single run (N = 400, about 20 s), asserting the front analysis on it.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

import evmd
from evmd.analysis.profiles import read_frames
from evmd.paper import EXPERIMENTS, FIGURES, SCALES, experiment
from evmd.paper import figures as FG
from evmd.paper import records as REC


def _read(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


# ----------------------------------------------------------------------------- definitions
def test_every_experiment_validates():
    for (fig, scale), exp in EXPERIMENTS.items():
        assert exp.check() == len(exp.points()) >= 1, (fig, scale)
        assert exp.members >= 1 and exp.assumptions
    assert {f for f, _ in EXPERIMENTS} == set(FIGURES) and {s for _, s in EXPERIMENTS} == set(SCALES)


def test_paper_scale_parameters():
    """The parameters the paper states (Secs. 4.1, 4.2) are the ones configured."""
    e = experiment("fig1", "paper")
    s, d, dr, it = (e.base[k] for k in ("system", "dynamics", "driving", "intruder"))
    assert (s["n"], s["aspect_ratio"], s["boundary"], s["packing_fraction"]) == (5000, 5.0, "walls", 0.8)
    assert (d["restitution"], d["friction"], dr["temperature"], it["force"]) == (0.9, 0.0, 0.1, 500.0)
    assert it["position"] == "left"
    for fig in ("fig3", "fig4", "fig5", "fig6"):
        e = experiment(fig, "paper")
        cfg = e.config(e.points()[0])
        assert cfg["system"]["n"] == 20000 and cfg["system"]["aspect_ratio"] == 0.5
        assert cfg["system"]["boundary"] == "periodic-x" and cfg["dynamics"]["friction"] == 1.0
        assert (cfg["intruder"]["radius"], cfg["intruder"]["mass"]) == (2.0, 4.0)
        assert cfg["driving"]["frequency"] == "enskog" and e.members == 100
    f3 = experiment("fig3", "paper")
    assert f3.base["dynamics"]["restitution"] == 0.7
    assert min(f3.grid["intruder.force"]) == 1.0 and max(f3.grid["intruder.force"]) == 1e5
    etas = f3.grid["system.packing_fraction"]
    assert min(etas) == 0.3 and max(etas) == 0.8
    assert set(experiment("fig4", "paper").grid["dynamics.restitution"]) == {0.7, 0.9}
    assert set(experiment("fig6", "paper").grid["driving.temperature"]) == {1.0, 0.04}
    with pytest.raises(evmd.ConfigError, match="fig7"):
        experiment("fig7")


# ----------------------------------------------------------------------------- records
MU = {0.3: 0.2, 0.6: 0.08, 0.8: 0.01}
BETA, FX = 0.55, {0.3: 3.0, 0.6: 30.0, 0.8: 300.0}


def _law(eta, f, t=1.0):
    fx = FX[eta] * (1.0 if t >= 0.5 else 0.1)
    mu = MU[eta] * (1.0 if t >= 0.5 else 3.0)
    return np.where(f <= fx, mu * f, mu * fx * (f / fx) ** BETA)


def _records(rng, eps=(0.7, 0.9), temps=(1.0,), rel=0.02, forces=None):
    forces = np.logspace(-1, 5, 19) if forces is None else forces
    recs = []
    for e in eps:
        for t in temps:
            for eta in MU:
                for f in forces:
                    v0 = float(_law(eta, f, t))
                    recs.append({"dynamics.restitution": e, "driving.temperature": t,
                                 "system.packing_fraction": eta, "intruder.force": float(f),
                                 "members": 10,
                                 "intruder_velocity_mean_mean": v0 * (1 + rel * rng.normal()),
                                 "intruder_velocity_mean_sem": rel * v0,
                                 "kick_amplitude_mean": 0.5 + eta, "kick_amplitude_sem": 0.0})
    return recs


def test_record_access(rng):
    recs = _records(rng)
    sel = REC.select(recs, dynamics__restitution=0.7, system__packing_fraction=0.6)
    assert len(sel) == 19
    f, _, s = REC.series(sel, REC.FORCE)
    assert np.all(np.diff(f) > 0) and np.all(s > 0)
    assert REC.value({"x_mean": None}, "x")[0] != REC.value({"x_mean": None}, "x")[0]  # nan


def test_fig3_csv_holds_the_input_and_fits(tmp_path, rng):
    recs = _records(rng)
    out = FG.fig3(recs, tmp_path)
    assert out.png.stat().st_size > 10_000
    rows = _read(out.csv[0])
    want = REC.select(recs, dynamics__restitution=0.7)
    assert len(rows) == len(want)
    got = {(float(r["packing_fraction"]), float(r["force"])): float(r["velocity"]) for r in rows}
    for r in want:
        assert got[(r["system.packing_fraction"], r["intruder.force"])] == \
            r["intruder_velocity_mean_mean"]
    for eta, res in out.data["fits"].items():
        assert abs(res.linear.mobility.mean - MU[eta]) < 4 * res.linear.mobility.sem
        assert abs(res.power.beta.mean - BETA) < 4 * res.power.beta.sem


def test_fig4_mobility_and_inset(tmp_path, rng):
    recs = _records(rng)
    t = np.linspace(0, 5, 51)
    inset = {"time": t, "intruder_x": 3.0 + 2 * t, "intruder_vx": np.full_like(t, 2.0)}
    out = FG.fig4(recs, tmp_path, inset=inset)
    rows = _read(out.csv[0])
    assert len(rows) == 6  # 2 restitutions x 3 packing fractions
    for r in rows:
        mu, sem = float(r["mobility"]), float(r["mobility_sem"])
        assert abs(mu - MU[float(r["packing_fraction"])]) < 4 * sem
        assert r["linear"] == "True"
    ins = _read(next(c for c in out.csv if c.name.endswith("_inset.csv")))
    assert [float(r["intruder_x"]) for r in ins] == pytest.approx(list(3.0 + 2 * t))
    assert out.png.exists()


def test_fig5_scaling_and_beta(tmp_path, rng):
    """Records that collapse by construction: v = v_dr g(F / (v_dr^2 eta^(1/2))), g linear
    below x_c = 10 and ~ x^beta above; the pooled power-law fit returns beta."""
    m_eff = 1.5625 / 2.5625
    recs = []
    for eta in MU:
        p_dr = 0.5 + eta
        vdr = p_dr / m_eff
        for f in np.logspace(-1, 5, 19):
            x = f / (vdr**2 * math.sqrt(eta))
            g = 0.3 * x if x <= 10 else 3.0 * (x / 10) ** BETA
            recs.append({"dynamics.restitution": 0.9, "system.packing_fraction": eta,
                         "intruder.force": float(f), "members": 10,
                         "intruder_velocity_mean_mean": vdr * g * (1 + 0.02 * rng.normal()),
                         "intruder_velocity_mean_sem": 0.02 * vdr * g,
                         "kick_amplitude_mean": p_dr, "kick_amplitude_sem": 0.0})
    out = FG.fig5(recs, tmp_path)
    rows = _read(out.csv[0])
    assert len(rows) == len(recs)
    for r in rows:
        vdr = float(r["p_dr"]) / m_eff
        eta = float(r["packing_fraction"])
        assert float(r["p_dr"]) == pytest.approx(0.5 + eta)
        assert float(r["scaled_force"]) == pytest.approx(float(r["force"]) / (vdr**2 * math.sqrt(eta)))
    fit = out.data["fit"]
    assert abs(fit.beta.mean - BETA) < 4 * fit.beta.sem and fit.f_min > 10
    assert out.data["fit_accepted"]
    fr = _read(out.csv[1])[0]
    assert float(fr["beta"]) == fit.beta.mean
    # each packing fraction alone: its strong-force regime has the same exponent
    per = {float(r["packing_fraction"]): r for r in _read(out.csv[2])}
    assert set(per) == set(MU)
    for eta, b in out.data["beta_per_eta"].items():
        assert abs(b.beta.mean - BETA) < 4 * b.beta.sem, eta
        assert float(per[eta]["beta"]) == b.beta.mean


def test_fig5_does_not_accept_a_law_over_less_than_a_decade(tmp_path):
    """Points that do not collapse (what the paper's box gave at F <= 3e4): each eta has
    v ~ F^0.7, and the scaled velocity at the largest force is the same (400 v_dr) for every
    eta. The top scaled points of the three eta then lie within a factor 1.2 of scaled force
    at one velocity and a power law through them alone passes chi^2 (beta = 0, chi^2 = 0);
    fig5 must not draw that as the law (less than a decade), while each eta's own exponent
    is 0.7."""
    m_eff = 1.5625 / 2.5625
    vdr = 1.0 / m_eff
    recs = []
    for eta in (0.5, 0.6, 0.7):
        for f in (1e3, 3162.28, 1e4, 31622.8):
            v = vdr * 400.0 * (f / 31622.8) ** 0.7
            recs.append({"dynamics.restitution": 0.9, "system.packing_fraction": eta,
                         "intruder.force": f, "members": 8,
                         "intruder_velocity_mean_mean": v,
                         "intruder_velocity_mean_sem": 0.01 * v,
                         "kick_amplitude_mean": 1.0, "kick_amplitude_sem": 0.0})
    out = FG.fig5(recs, tmp_path)
    fit = out.data["fit"]
    assert fit.p_value >= 0.01 and abs(fit.beta.mean) < 1e-6  # what the old rule drew
    assert fit.f_max < FG.MIN_DECADES_FIT * fit.f_min
    assert not out.data["fit_accepted"]
    for b in out.data["beta_per_eta"].values():
        assert b.beta.mean == pytest.approx(0.7, abs=1e-6)


def test_fig6_two_temperatures(tmp_path, rng):
    recs = _records(rng, eps=(0.9,), temps=(1.0, 0.04))
    out = FG.fig6(recs, tmp_path)
    rows = _read(out.csv[0])
    assert {float(r["temperature"]) for r in rows} == {1.0, 0.04}
    assert len(rows) == len(recs)
    # the law's crossover at T = 0.04 is ten times lower: the fits see it
    for eta in MU:
        hot, cold = out.data["fits"][(eta, 1.0)], out.data["fits"][(eta, 0.04)]
        if hot.crossover and cold.crossover:
            assert cold.crossover.force.mean < hot.crossover.force.mean


# ----------------------------------------------------------------------------- fig1, fig2
@pytest.fixture(scope="module")
def quick_front_run(tmp_path_factory):
    exp = experiment("fig1", "quick")
    out = tmp_path_factory.mktemp("fig1") / "run"
    evmd.run(exp.config(), out)
    return out


def test_fig1_quick(quick_front_run, tmp_path):
    want = experiment("fig1", "quick").extra["times"]
    assert want == (0.75, 1.8, 2.4)  # the paper's 2.6, 6.3, 8.5 scaled to the quick box
    out = FG.fig1(quick_front_run, tmp_path, times=want)
    rows = _read(out.csv[0])
    times = sorted({float(r["time"]) for r in rows})
    assert times == pytest.approx(list(want))
    frames = read_frames(quick_front_run, [1.8])
    sel = [r for r in rows if abs(float(r["time"]) - 1.8) < 1e-9]
    assert len(sel) == frames[0].positions.shape[0]
    assert [float(r["vx"]) for r in sel] == pytest.approx(list(frames[0].velocities[:, 0]))


def test_fig2_quick(quick_front_run, tmp_path):
    out = FG.fig2(quick_front_run, tmp_path)
    sp = out.data["speeds"][500.0]["speeds"]
    for name, d in sp.items():  # the front runs away from the intruder under every definition
        assert d["V_cm"].mean > 5 and d["V_edge"].mean > d["V_cm"].mean, name
    comp = out.data["compaction"]
    # the fluid right of the pushed intruder is denser than at the start, and than 0.8
    assert comp.after_mean.mean > comp.initial and comp.after_mean.mean > 0.8
    prof = _read(out.csv[0])
    t0 = float(prof[0]["time"])  # profiles drawn in the fit window
    lo, hi = out.data["window"]
    assert lo - 0.05 <= t0 <= hi + 0.05
    f = read_frames(quick_front_run, [t0])[0]
    fluid = f.species != 2
    tot = sum(float(r["P_x"]) for r in prof if abs(float(r["time"]) - t0) < 1e-9)
    assert tot == pytest.approx(float(np.sum(f.masses[fluid] * f.velocities[fluid, 0])),
                                rel=1e-9, abs=1e-9)
    speeds = _read(out.csv[2])
    assert {r["definition"] for r in speeds} == set(sp)


def test_records_from_member_runs(tmp_path):
    """fig3's quick config, two forces x two members run serially: the records carry the
    grid keys, the member count, the stationarity-checked velocity (the mean of the members'
    IntruderAnalysis velocities) and the fraction that passed; fig3 draws them."""
    from evmd.analysis.intruder import IntruderAnalysis

    exp = experiment("fig3", "quick")
    members, v = [], {}
    for f in (1.0, 100.0):
        point = {"system.packing_fraction": 0.3, "intruder.force": f}
        for m in range(2):
            cfg = exp.config(point, m)
            cfg["run"].update(duration=3.0, equilibration=1.0)
            d = tmp_path / f"F{f:g}_m{m}"
            evmd.run(cfg, d)
            members.append((point, d))
            v.setdefault(f, []).append(IntruderAnalysis().compute(d).results.velocity.mean)
    recs = REC.from_members(members)
    assert len(recs) == 2
    for r in recs:
        f = r["intruder.force"]
        assert r["members"] == 2 and r["system.packing_fraction"] == 0.3
        mean, sem = REC.value(r, REC.VELOCITY)
        assert mean == pytest.approx(np.mean(v[f])) and sem == pytest.approx(
            np.std(v[f], ddof=1) / np.sqrt(2))
        assert 0.0 <= r["stationary_fraction"] <= 1.0
        assert REC.value(r, "kick_amplitude")[0] > 0
    # F = 100 pulls the intruder faster than F = 1 (free terminal velocity F/4)
    assert REC.value(REC.select(recs, intruder__force=100.0)[0], REC.VELOCITY)[0] > 5 * max(
        abs(REC.value(REC.select(recs, intruder__force=1.0)[0], REC.VELOCITY)[0]), 0.1)
    out = FG.fig3(recs, tmp_path / "fig", restitution=None)
    assert len(_read(out.csv[0])) == 2
