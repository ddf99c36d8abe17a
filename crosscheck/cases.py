"""The three comparisons of issue 6: temperature balance (Eq. 7), mobility, momentum front.

Protocol common to all cases: evmd builds and equilibrates the start state (crosscheck.states);
that state is written as a LAMMPS data file and both codes run the same physical protocol from
it; one analysis (crosscheck.analysis) is applied to both outputs. Each case returns a dict
{observable: {"evmd": [value, sem], "lammps": [value, sem], ...}} plus cost rows and plots.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

import evmd
from crosscheck import analysis as A
from crosscheck import runner
from crosscheck.contact import ContactModel, thermal_max_speed
from crosscheck.driving import KickLaw, langevin_temperature
from crosscheck.evmd_side import run_evmd
from crosscheck.readback import read_frames
from crosscheck.states import NeedsDenseState, equilibrated_state
from evmd.analysis.statistics import Estimate, ensemble_mean

CASES = ("temperature", "mobility", "front")


@dataclass
class CaseResult:
    name: str
    table: dict = field(default_factory=dict)
    """{observable: {"evmd": [v, sem], "lammps": [v, sem], ...}}"""
    cost: list = field(default_factory=list)
    """rows: {point, code, physical_time, wall_seconds, n}"""
    skipped: dict = field(default_factory=dict)
    """{point: reason}"""
    series: dict = field(default_factory=dict)
    """data for plots"""
    settings: dict = field(default_factory=dict)


def _pair(e: Estimate):
    return [float(e.mean), float(e.sem)]


def _cost(res, point, code, t, wall, n):
    res.cost.append({"point": point, "code": code, "physical_time": float(t),
                     "wall_seconds": float(wall), "n": int(n)})


def _seed(base, *keys):
    """A child seed per state point and replica (pure function of the root seed)."""
    ss = np.random.SeedSequence([int(base)] + [int(round(k * 1000)) for k in keys])
    return int(ss.generate_state(1)[0])


# ----------------------------------------------------------------------------- temperature
@dataclass
class TemperatureSpec:
    """Stationary T at gamma = 1, T = 1 (Eq. 7 target), periodic box; times in [time]."""

    n: int = 2000
    etas: tuple = (0.3, 0.6, 0.8)
    eps: tuple = (0.7, 0.9)
    friction: float = 1.0
    temperature: float = 1.0
    equilibration: float = 10.0
    """[time] evmd, building the common start state"""
    relax: float = 5.0
    """[time] both codes, discarded (the soft fluid relaxes to its own T)"""
    measure: float = 50.0
    stiffness_point: tuple = (0.8, 0.9)
    stiffness_kn: tuple = (1e5, 1e6, 1e7)
    langevin: bool = True
    sample_interval: float = 0.05

    @classmethod
    def quick(cls):
        return cls(n=500, equilibration=5.0, relax=2.0, measure=15.0)


def _temperature_cfg(spec, eta, eps):
    return evmd.Config.from_dict({
        "system": {"n": spec.n, "packing_fraction": eta, "boundary": "periodic"},
        "dynamics": {"restitution": eps, "friction": spec.friction},
        "driving": {"temperature": spec.temperature}})


def run_temperature(spec: TemperatureSpec, out: Path, seed: int = 1, nprocs=None,
                    initial=None, inputs=None, log=print) -> CaseResult:
    res = CaseResult("temperature", settings=spec.__dict__.copy())
    points = [(eta, eps) for eta in spec.etas for eps in spec.eps]
    stiff = tuple(spec.stiffness_point)
    res.series["points"] = []
    for eta, eps in points:
        key = f"T(eta={eta:.2f},eps={eps:.1f})"
        cfg = _temperature_cfg(spec, eta, eps)
        try:
            st = equilibrated_state(cfg, _seed(seed, eta, eps), spec.equilibration, initial)
        except NeedsDenseState as exc:
            res.skipped[key] = str(exc)
            log(f"[temperature] skip {key}: no start state")
            continue
        t_eq, total = spec.relax, spec.relax + spec.measure
        ev = run_evmd(cfg, st, _seed(seed, eta, eps, 1), total, spec.sample_interval)
        row = {"evmd": _pair(A.stationary_mean(ev.observables, "temperature", t_eq)),
               "target_eq7": [spec.temperature, 0.0]}
        _cost(res, key, "evmd", total, ev.wall_seconds, st.n)
        sim = evmd.Simulation(cfg, seed=0, state=st)
        law = KickLaw.from_simulation(sim)
        v_max = thermal_max_speed(spec.temperature, st.masses)
        rule_kn = ContactModel.from_rule(st.masses, st.radii, eps, v_max).kn
        kns = sorted(set(spec.stiffness_kn) | {rule_kn}) if (eta, eps) == stiff else [rule_kn]
        conv = []
        for kn in kns:
            cm = ContactModel.from_rule(st.masses, st.radii, eps, v_max, kn=kn)
            job = runner.LammpsJob(st, cm, friction=spec.friction, driving="kicks", kicks=law,
                                   seed=_seed(seed, eta, eps, 2), sample_interval=spec.sample_interval)
            lr = runner.run(job, total, out / "lammps" / f"T_{eta:.2f}_{eps:.1f}_kn{cm.kn:.0e}",
                            inputs=inputs)
            est = A.stationary_mean(lr.observables, "temperature", t_eq)
            _cost(res, key, f"lammps kn={cm.kn:.0e}", total, lr.wall_seconds, st.n)
            conv.append({"kn": cm.kn, "dt": cm.dt, "value": _pair(est)})
            log(f"[temperature] {key} kn={cm.kn:.0e}: lammps T = {est.mean:.4f} +- {est.sem:.4f}"
                f" ({lr.wall_seconds:.1f} s)")
            if cm.kn == rule_kn:  # the table's LAMMPS column is the rule's stiffness
                row["lammps"] = _pair(est)
                row["lammps_kn"] = cm.kn
                for sp in ("small", "big"):
                    row[f"lammps_T_{sp}"] = _pair(A.stationary_mean(
                        lr.observables, f"temperature_{sp}", t_eq))
        if len(conv) > 1:
            res.series["stiffness"] = [{"point": key, "observable": key, "evmd": row["evmd"],
                                        "runs": conv}]
        if spec.langevin:
            cm = ContactModel.from_rule(st.masses, st.radii, eps,
                                        thermal_max_speed(spec.temperature, st.masses))
            tb = langevin_temperature(law, st.masses, spec.friction)
            job = runner.LammpsJob(st, cm, friction=spec.friction, driving="langevin",
                                   bath_temperature=tb, seed=_seed(seed, eta, eps, 3),
                                   sample_interval=spec.sample_interval)
            lr = runner.run(job, total, out / "lammps" / f"T_{eta:.2f}_{eps:.1f}_langevin",
                            nprocs=nprocs, inputs=inputs)
            row["lammps_langevin"] = _pair(A.stationary_mean(lr.observables, "temperature", t_eq))
            row["langevin_bath_T"] = tb
            for sp in ("small", "big"):
                row[f"langevin_T_{sp}"] = _pair(A.stationary_mean(
                    lr.observables, f"temperature_{sp}", t_eq))
            _cost(res, key, f"lammps langevin ({lr.mode})", total, lr.wall_seconds, st.n)
        for sp in ("small", "big"):
            row[f"evmd_T_{sp}"] = _pair(A.stationary_mean(ev.observables, f"temperature_{sp}", t_eq))
        log(f"[temperature] {key}: evmd T = {row['evmd'][0]:.4f} +- {row['evmd'][1]:.4f}")
        res.table[key] = row
        res.series["points"].append({"eta": eta, "eps": eps, **row})
    return res


# ----------------------------------------------------------------------------- mobility
@dataclass
class MobilitySpec:
    """Intruder mobility v/F at gamma = 1, periodic x, elastic walls in z; F [m_s R_s/time^2]."""

    n: int = 1000
    etas: tuple = (0.3, 0.6, 0.75)
    eps: float = 0.9
    friction: float = 1.0
    temperature: float = 1.0
    forces: tuple = (5.0, 10.0, 10.0)
    """F per eta, in the linear regime (evmd: mu(F=2, 5, 10) agree at 0.3; mu(5, 10, 20) =
    0.057, 0.058, 0.061 at 0.6; at 0.75 mu(10, 30, 100) = 0.013, 0.020, 0.028 rises, so
    F = 10 is the largest force there that is near linear)"""
    replicas: int = 4
    equilibration: float = 10.0
    relax: float = 5.0
    measure: float = 100.0
    sample_interval: float = 0.1

    @classmethod
    def quick(cls):
        return cls(n=500, replicas=2, equilibration=5.0, relax=3.0, measure=40.0)


def run_mobility(spec: MobilitySpec, out: Path, seed: int = 1, nprocs=None, initial=None,
                 inputs=None, log=print) -> CaseResult:
    res = CaseResult("mobility", settings=spec.__dict__.copy())
    res.series["points"] = []
    if len(spec.forces) != len(spec.etas):
        raise ValueError(f"MobilitySpec: {len(spec.forces)} forces for {len(spec.etas)} etas")
    for eta, force in zip(spec.etas, spec.forces):
        key = f"mobility(eta={eta:.2f},F={force:g})"
        cfg = evmd.Config.from_dict({
            "system": {"n": spec.n, "packing_fraction": eta, "boundary": "periodic-x"},
            "dynamics": {"restitution": spec.eps, "friction": spec.friction},
            "driving": {"temperature": spec.temperature},
            "intruder": {"enabled": True, "force": force}})
        est = {"evmd": [], "lammps": []}
        try:
            for r in range(spec.replicas):
                st = equilibrated_state(cfg, _seed(seed, eta, r), spec.equilibration, initial, r)
                total = spec.relax + spec.measure
                ev = run_evmd(cfg, st, _seed(seed, eta, r, 1), total, spec.sample_interval)
                est["evmd"].append(A.intruder_velocity(ev.observables, spec.relax))
                _cost(res, key, "evmd", total, ev.wall_seconds, st.n)
                law = KickLaw.from_simulation(evmd.Simulation(cfg, seed=0, state=st))
                cm = ContactModel.from_rule(st.masses, st.radii, spec.eps,
                                            thermal_max_speed(spec.temperature, st.masses))
                job = runner.LammpsJob(st, cm, friction=spec.friction, force=force,
                                       driving="kicks", kicks=law, seed=_seed(seed, eta, r, 2),
                                       sample_interval=spec.sample_interval)
                lr = runner.run(job, total, out / "lammps" / f"mob_{eta:.2f}_r{r}", inputs=inputs)
                est["lammps"].append(A.intruder_velocity(lr.observables, spec.relax))
                _cost(res, key, f"lammps kn={cm.kn:.0e}", total, lr.wall_seconds, st.n)
                log(f"[mobility] {key} replica {r}: v evmd {est['evmd'][-1].mean:.4f} +- "
                    f"{est['evmd'][-1].sem:.4f}, lammps {est['lammps'][-1].mean:.4f} +- "
                    f"{est['lammps'][-1].sem:.4f} ({lr.wall_seconds:.1f} s)")
        except NeedsDenseState as exc:
            res.skipped[key] = str(exc)
            log(f"[mobility] skip {key}: no start state")
            continue
        row = {}
        for code, lst in est.items():
            v = A.pooled(lst)
            row[code] = [v.mean / force, v.sem / force]
        row["free_mobility"] = [1.0 / (cfg.intruder.mass * spec.friction), 0.0]
        res.table[key] = row
        res.series["points"].append({"eta": eta, "force": force, **row})
    return res


# ----------------------------------------------------------------------------- front
@dataclass
class FrontSpec:
    """Momentum front, gamma = 0, elastic walls all round, intruder at the left end."""

    n: int = 5000
    etas: tuple = (0.8, 0.65)
    """0.8 is the paper's (compressed start state); 0.65 from a lattice start"""
    eps: float = 0.9
    temperature: float = 0.1
    force: float = 500.0
    aspect_ratio: float = 5.0
    replicas: int = 3
    equilibration: float = 20.0
    frame_interval: float = 0.05
    bins: int = 50
    stiffness_factors: tuple = (0.1, 1.0, 10.0)
    """kn/kn_rule of the stiffness series (first eta, replica 0); () for none"""
    max_duration_factor: float = 0.2
    """evmd runs until the front passes the far wall, at most this x Lx [time] (the front
    crosses the box at ~15-35 R_s/time)"""

    @classmethod
    def quick(cls):
        return cls(n=1000, replicas=2, equilibration=20.0)


def run_front(spec: FrontSpec, out: Path, seed: int = 1, nprocs=None, initial=None,
              inputs=None, log=print) -> CaseResult:
    res = CaseResult("front", settings=spec.__dict__.copy())
    for eta in spec.etas:
        tag = f"eta={eta:.2f}"
        cfg = evmd.Config.from_dict({
            "system": {"n": spec.n, "packing_fraction": eta, "boundary": "walls",
                       "aspect_ratio": spec.aspect_ratio},
            "dynamics": {"restitution": spec.eps, "friction": 0.0},
            "driving": {"temperature": spec.temperature},
            "intruder": {"enabled": True, "position": "left", "force": spec.force}})
        speeds = {"evmd": ([], []), "lammps": ([], [])}
        tracks = {"evmd": [], "lammps": []}
        try:
            for r in range(spec.replicas):
                st = equilibrated_state(cfg, _seed(seed, eta, r), spec.equilibration, initial, r)
                lx = st.box.lx

                def past_wall(frames, lx=lx):
                    """The front has reached the far wall (or the wall took its momentum)."""
                    tr = A.track_front(frames[-1:], lx, spec.bins)
                    t, carried = tr.time[0], tr.profiles[0].sum()
                    return bool(tr.centre[0] + 2 * tr.width[0] > lx
                                or (t >= 1.0 and carried < 0.25 * spec.force * t))

                ev = run_evmd(cfg, st, _seed(seed, eta, r, 1), spec.max_duration_factor * lx,
                              spec.frame_interval, spec.frame_interval, stop=past_wall,
                              check_interval=0.25)
                tr_e = A.track_front(ev.frames, lx, spec.bins)
                win = A.front_window(tr_e, lx, spec.force)
                # evmd ran past the window to find it; time the window alone (same seed: same run)
                ev_w = run_evmd(cfg, st, _seed(seed, eta, r, 1), win[1], spec.frame_interval)
                _cost(res, tag, "evmd", win[1], ev_w.wall_seconds, st.n)
                vmax = max(float(np.hypot(v[:, 0], v[:, 1]).max()) for t, _, v, _, _ in ev.frames
                           if t <= win[1] + 1e-9)
                vmax += thermal_max_speed(spec.temperature, st.masses)
                cm = ContactModel.from_rule(st.masses, st.radii, spec.eps, vmax)
                law = KickLaw.from_simulation(evmd.Simulation(cfg, seed=0, state=st))
                job = runner.LammpsJob(st, cm, force=spec.force, driving="kicks", kicks=law,
                                       seed=_seed(seed, eta, r, 2), sample_interval=spec.frame_interval,
                                       frame_interval=spec.frame_interval)
                lr = runner.run(job, win[1] + spec.frame_interval, out / "lammps" / f"front_{eta:.2f}_r{r}",
                                inputs=inputs)
                tr_l = A.track_front(read_frames(lr.dump, cm.dt, st.time), lx, spec.bins)
                _cost(res, tag, f"lammps kn={cm.kn:.0e}", win[1], lr.wall_seconds, st.n)
                for code, tr in (("evmd", tr_e), ("lammps", tr_l)):
                    vc, vb = A.front_speeds(tr, win)
                    speeds[code][0].append(vc.mean)
                    speeds[code][1].append(vb.mean)
                    tracks[code].append(tr)
                if r == 0 and eta == spec.etas[0] and spec.stiffness_factors:
                    res.series["stiffness"] = _front_stiffness(
                        spec, tag, job, win, lx, tr_e, tr_l, out, inputs, log)
                log(f"[front] {tag} replica {r}: window {win[0]:.2f}-{win[1]:.2f}, kn {cm.kn:.0e},"
                    f" V_cm evmd {speeds['evmd'][0][-1]:.2f} lammps {speeds['lammps'][0][-1]:.2f};"
                    f" V_br evmd {speeds['evmd'][1][-1]:.2f} lammps {speeds['lammps'][1][-1]:.2f}"
                    f" ({lr.wall_seconds:.1f} s)")
        except NeedsDenseState as exc:
            res.skipped[f"front({tag})"] = str(exc)
            log(f"[front] skip {tag}: no start state")
            continue
        for k, name in ((0, "V_cm"), (1, "V_br")):
            res.table[f"{name}({tag})"] = {code: _pair(ensemble_mean(speeds[code][k]))
                                           for code in speeds}
        res.table[f"V_cm({tag})"]["paper_eta0.80_N5000"] = [16.51, 0.0]
        res.table[f"V_br({tag})"]["paper_eta0.80_N5000"] = [10.89, 0.0]
        res.series.setdefault("fronts", {})[tag] = {"tracks": tracks, "window": win, "lx": lx}
    return res


def _front_stiffness(spec, tag, job, win, lx, tr_e, tr_l, out, inputs, log):
    """V_cm and V_br of one replica for kn = factor x the rule's kn (same start, same kicks;
    factor 1 is the replica's own run tr_l)."""
    ev_c, ev_b = A.front_speeds(tr_e, win)
    runs = {"V_cm": [], "V_br": []}
    for f in spec.stiffness_factors:
        c0 = job.contact
        cm = ContactModel.from_rule(job.state.masses, job.state.radii, c0.eps, c0.v_max,
                                    kn=c0.kn * f)
        if f == 1.0:
            tr, wall = tr_l, float("nan")
        else:
            lr = runner.run(replace(job, contact=cm), win[1] + spec.frame_interval,
                            out / "lammps" / f"front_{tag}_kn{cm.kn:.0e}", inputs=inputs)
            tr = A.track_front(read_frames(lr.dump, cm.dt, job.state.time), lx, spec.bins)
            wall = lr.wall_seconds
        vc, vb = A.front_speeds(tr, win)
        runs["V_cm"].append({"kn": cm.kn, "dt": cm.dt, "value": _pair(vc)})
        runs["V_br"].append({"kn": cm.kn, "dt": cm.dt, "value": _pair(vb)})
        log(f"[front] {tag} stiffness kn={cm.kn:.0e}: V_cm {vc.mean:.2f}, V_br {vb.mean:.2f} "
            f"(evmd {ev_c.mean:.2f}, {ev_b.mean:.2f}; {wall:.1f} s)")
    return [{"point": f"V_{v}({tag}), replica 0", "observable": f"V_{v}({tag})",
             "evmd": _pair(ev), "runs": runs[f"V_{v}"]} for v, ev in (("cm", ev_c), ("br", ev_b))]


RUNNERS = {"temperature": (TemperatureSpec, run_temperature),
           "mobility": (MobilitySpec, run_mobility),
           "front": (FrontSpec, run_front)}
