"""The paper's figures from analysis outputs: PNG, with the plotted numbers as CSV beside
each (same stem; a figure with several panels writes one CSV per panel, named in the
returned ``FigureOutput.csv``). Drawn on matplotlib's Agg canvas (no pyplot state).

* ``fig1(run_dir, out)``: velocity field (an arrow per disk) at t = 2.6, 6.3, 8.5;
* ``fig2(run_dirs, out)``: P_x(x) at those times, front centre and width against t under
  every definition (evmd.analysis.front) with their fits, and with runs at several forces
  the speeds against F (ensemble mean +- sem over the runs at each force);
* ``fig3(records, out)``: v(F) log-log per packing fraction (eps = 0.7 records);
* ``fig4(records, out, inset=None)``: mobility against packing fraction per restitution
  (linear regime, evmd.analysis.response.linear_regime); inset: x and v_x of the intruder
  against t from observables;
* ``fig5(records, out)``: v/v_dr against F/(v_dr^2 eta^(1/2)) with the power-law fit;
* ``fig6(records, out)``: v(F) at T = 0.04 against T = 1 per packing fraction.

Records: evmd.paper.records (the `evmd campaign collect --json` layout). Error bars are the
records' ensemble sems; a point without a finite sem is drawn without one and is left out
of the fits. The fits weight the points of one state point by the error model of
evmd.analysis.response.pooled_sem (few members make each point's own sem unreliable), and
the mobility's error is that of the members' own slopes where the records carry member
velocities (``member_mobility``; the CSVs hold both sems).
"""

from __future__ import annotations

import csv
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from evmd.analysis import front as FR
from evmd.analysis import response as RS
from evmd.analysis.profiles import Profiles, read_frames
from evmd.analysis.statistics import ensemble_mean
from evmd.model import theory
from evmd.paper import records as REC
from evmd.paper.experiments import FRONT_TIMES


@dataclass
class FigureOutput:
    png: Path
    csv: list
    """paths of the CSV files with the plotted numbers"""
    data: dict = field(default_factory=dict)
    """the numbers behind the figure (fits, speeds, ...)"""


def _write_csv(path: Path, header, rows) -> Path:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([_fmt(v) for v in r])
    return path


def _fmt(v):
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return v


def _save(fig: Figure, path: Path) -> Path:
    with warnings.catch_warnings():  # inset axes: tight_layout leaves them where they are
        warnings.simplefilter("ignore", UserWarning)
        fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def _out(out_dir) -> Path:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return out


def _errorbar(ax, x, y, s, **kw):
    s = np.where(np.isfinite(s), s, 0.0)
    return ax.errorbar(x, y, yerr=s, capsize=2, **kw)


# ----------------------------------------------------------------------------- Sec. 4.1
def fig1(run_dir, out_dir, times=FRONT_TIMES, stem: str = "fig1") -> FigureOutput:
    """Velocity-field snapshots (paper Fig. 1): an arrow per disk, at ``times`` [time]."""
    out = _out(out_dir)
    frames = read_frames(run_dir, times)
    fig = Figure(figsize=(10, 2.2 * len(frames) + 0.5))
    axes = fig.subplots(len(frames), 1, squeeze=False)[:, 0]
    rows = []
    for ax, f in zip(axes, frames):
        x, z = f.positions[:, 0], f.positions[:, 1]
        vx, vz = f.velocities[:, 0], f.velocities[:, 1]
        speed = np.hypot(vx, vz)
        ax.quiver(x, z, vx, vz, speed, angles="xy", scale_units="xy",
                  scale=max(float(np.percentile(speed, 99)), 1e-12) / 3.0, width=0.0015,
                  cmap="viridis")
        k = f.intruder_index
        if k >= 0:
            ax.add_patch(_circle(x[k], z[k], f.radii[k]))
        ax.set(xlim=(0, f.lx), ylim=(0, f.lz), aspect="equal", ylabel="z [R_s]",
               title=f"t = {f.time:g}")
        rows += [(f.time, i, x[i], z[i], vx[i], vz[i], int(f.species[i]))
                 for i in range(len(x))]
    axes[-1].set_xlabel("x [R_s]")
    png = _save(fig, out / f"{stem}.png")
    c = _write_csv(out / f"{stem}.csv", ("time", "particle", "x", "z", "vx", "vz", "species"),
                   rows)
    return FigureOutput(png, [c], {"times": [f.time for f in frames]})


def _circle(x, z, r):
    from matplotlib.patches import Circle
    return Circle((x, z), r, color="red", fill=False, lw=1.2)


def front_of_run(run_dir, bins: int = 50, force: float | None = None):
    """(ProfileResults, FrontResults, CompactionResults) of one front run; ``force``
    default: the run's intruder.force."""
    from evmd.io.runfile import RunData

    rd = RunData(run_dir)
    f = rd.config.intruder.force if force is None else force
    prof = Profiles(bins).compute(run_dir).results
    fa = FR.FrontAnalysis(bins).compute(prof, force=f).results
    comp = FR.compaction(prof, fa, intruder_radius=rd.config.intruder.radius)
    return prof, fa, comp, f


def fig2(run_dirs, out_dir, times=None, bins: int = 50,
         stem: str = "fig2") -> FigureOutput:
    """Momentum front (paper Fig. 2) of one run directory or several (replicas and/or
    forces): P_x(x) profiles of the first run at ``times`` [time] (default: the start,
    middle and end of the fit window, where the front is inside the box; the paper does not
    give its times), centre and width against t under every definition, and with more than
    one force the speeds against F."""
    if isinstance(run_dirs, (str, Path)):
        run_dirs = [run_dirs]
    out = _out(out_dir)
    analysed = [front_of_run(d, bins) for d in run_dirs]
    by_force = {}
    for prof, fa, comp, f in analysed:
        by_force.setdefault(f, []).append((fa, comp))
    prof0, fa0, comp0, f0 = analysed[0]
    nforce = len(by_force)
    fig = Figure(figsize=(13 if nforce > 1 else 9, 8))
    if nforce > 1:
        ax_p, ax_c, ax_w, ax_v = fig.subplots(2, 2).ravel()
    else:
        ax_p, ax_c, ax_w = fig.subplots(3, 1)
        ax_v = None
    dx = prof0.centres[1] - prof0.centres[0]
    if times is None:
        times = np.linspace(fa0.window[0], fa0.window[1], 3)
    rows_p = []
    for t in times:
        k = int(np.argmin(np.abs(prof0.time - t)))
        dens = prof0.momentum[k] / (prof0.lz * dx)  # z average of the momentum density
        ax_p.plot(prof0.centres, dens, label=f"t = {prof0.time[k]:g}")
        rows_p += [(prof0.time[k], x, p, d) for x, p, d in
                   zip(prof0.centres, prof0.momentum[k], dens)]
    ax_p.set(xlabel="x [R_s]", ylabel="P_x / (L_z dx) [m_s/(R_s time)]",
             title=f"F = {f0:g}: z-averaged momentum density")
    ax_p.legend(fontsize=8)
    rows_f = []
    lo, hi = fa0.window
    sel = (fa0.time >= lo - 1e-9) & (fa0.time <= hi + 1e-9)
    for name, ser in fa0.series.items():
        line, = ax_c.plot(fa0.time, ser["centre"], lw=0.8, label=name)
        ax_w.plot(fa0.time, ser["width"], lw=0.8, color=line.get_color(), label=name)
        sp = fa0.speeds[name]
        for ax, key, v in ((ax_c, "centre", sp["V_cm"]), (ax_w, "width", sp["V_br"])):
            t = fa0.time[sel]
            y = ser[key][sel]
            ok = np.isfinite(y)
            if ok.sum() >= 2 and np.isfinite(v.mean):
                b = np.mean(y[ok]) - v.mean * np.mean(t[ok])
                ax.plot(t, v.mean * t + b, ls="--", lw=1.2, color=line.get_color())
        rows_f += [(fa0.time[k], name, ser["centre"][k], ser["width"][k], ser["leading"][k])
                   for k in range(len(fa0.time))]
    for ax, lab, top in ((ax_c, "front centre [R_s]", prof0.lx),
                         (ax_w, "front width [R_s]", 0.5 * prof0.lx)):
        ax.axvspan(lo, hi, color="0.9", zorder=0)
        ax.set(xlabel="t [time]", ylabel=lab, ylim=(0, top))  # after the reflection the
        # definitions lose the front (moments of a profile summing to ~0 run off)
    ax_c.legend(fontsize=7)
    ax_c.set_title(f"fits in the window {lo:.2f}-{hi:.2f} (grey)")
    speeds = {}
    rows_v = []
    for f, lst in sorted(by_force.items()):
        ens = FR.ensemble_speeds([fa for fa, _ in lst]) if len(lst) > 1 else {
            n: dict(d) for n, d in lst[0][0].speeds.items()}
        comp_b = ensemble_mean([c.behind_mean.mean for _, c in lst])
        comp_a = ensemble_mean([c.after_mean.mean for _, c in lst])
        speeds[f] = {"speeds": ens, "members": len(lst), "compaction_behind": comp_b,
                     "compaction_after": comp_a}
        for name, d in ens.items():
            r = d["ratio"]
            rows_v.append((f, name, len(lst), d["V_cm"].mean, d["V_cm"].sem, d["V_br"].mean,
                           d["V_br"].sem, d["V_edge"].mean, d["V_edge"].sem,
                           r.mean if hasattr(r, "mean") else r,
                           r.sem if hasattr(r, "sem") else float("nan"),
                           comp_b.mean, comp_b.sem, comp_a.mean, comp_a.sem))
    if ax_v is not None:
        names = list(fa0.series)
        fs = np.array(sorted(by_force))
        for name in names:
            vc = [speeds[f]["speeds"][name]["V_cm"] for f in fs]
            vb = [speeds[f]["speeds"][name]["V_br"] for f in fs]
            h = _errorbar(ax_v, fs, [e.mean for e in vc], np.array([e.sem for e in vc]),
                          marker="o", lw=0.8, label=f"V_cm {name}")
            _errorbar(ax_v, fs, [e.mean for e in vb], np.array([e.sem for e in vb]),
                      marker="s", lw=0.8, ls="--", color=h[0].get_color())
        ax_v.set(xscale="log", xlabel="F", ylabel="V_cm (o), V_br (s) [R_s/time]")
        ax_v.legend(fontsize=6)
    png = _save(fig, out / f"{stem}.png")
    c1 = _write_csv(out / f"{stem}_profiles.csv", ("time", "x", "P_x", "P_x_per_area"), rows_p)
    c2 = _write_csv(out / f"{stem}_front.csv", ("time", "definition", "centre", "width",
                                                 "leading"), rows_f)
    c3 = _write_csv(out / f"{stem}_speeds.csv",
                    ("force", "definition", "runs", "V_cm", "V_cm_sem", "V_br", "V_br_sem",
                     "V_edge", "V_edge_sem", "ratio", "ratio_sem", "compaction_behind",
                     "compaction_behind_sem", "compaction_after", "compaction_after_sem"),
                    rows_v)
    return FigureOutput(png, [c1, c2, c3], {"speeds": speeds, "window": fa0.window,
                                            "compaction": comp0})


# ----------------------------------------------------------------------------- Sec. 4.2
def _vf_rows(records, extra_keys=()):
    rows = []
    for r in records:
        v, s = REC.value(r, REC.VELOCITY)
        rows.append(tuple(r.get(k) for k in extra_keys) + (r.get(REC.FORCE), v, s,
                                                           r.get("members")))
    return rows


@dataclass
class StatePoint:
    """v(F) of one state point as the drag figures fit it: the ensemble means ``v`` with their
    own sems ``sem`` (drawn) and the error model's ``sem_model`` (evmd.analysis.response.
    pooled_sem: the fits' weights), each member's velocities ``members`` (K, len(f))."""

    f: np.ndarray
    v: np.ndarray
    sem: np.ndarray
    sem_model: np.ndarray
    members: np.ndarray
    n: np.ndarray


def state_point(records) -> StatePoint:
    """The StatePoint of the records of one state point (one per force)."""
    recs = sorted((r for r in records if REC.FORCE in r), key=lambda r: float(r[REC.FORCE]))
    f, v, s = REC.series(recs, REC.FORCE)
    n = np.array([int(r.get("members") or 0) for r in recs])
    _, V = REC.member_matrix(recs)
    return StatePoint(f, v, s, RS.pooled_sem(f, s, n), V, n)


def linear_fit(sp: StatePoint, f_max: float | None = None, lin=None):
    """(LinearFit, member estimate) of a state point: the linear regime of
    ``linear_regime`` on the error model's sems over F <= f_max (or ``lin``, that regime
    already found), and the mobility from the members' own slopes over that regime (None
    without two members with velocities); the LinearFit's mobility then carries the member
    sem (its mean is the same)."""
    keep = np.ones(len(sp.f), bool) if f_max is None else sp.f <= f_max * (1 + 1e-12)
    if lin is None:
        lin = RS.linear_regime(sp.f[keep], sp.v[keep], sp.sem_model[keep])
    mem = None
    if sp.members.shape[0] >= 2:
        mem = RS.member_mobility(sp.f[keep], sp.members[:, keep], sp.sem_model[keep],
                                 lin.f_max)
        if np.isfinite(mem.sem):
            lin.mobility = type(lin.mobility)(lin.mobility.mean, mem.sem, mem.n_blocks)
    return lin, mem


def window_sys(sp: StatePoint, lin, f_max: float | None = None) -> float:
    """The mobility's window systematic of a state point (response.window_systematic over
    the windows up to ``lin``'s, among the forces <= f_max) [time/m_s]; nan without two
    members."""
    if sp.members.shape[0] < 2:
        return float("nan")
    keep = np.ones(len(sp.f), bool) if f_max is None else sp.f <= f_max * (1 + 1e-12)
    return RS.window_systematic(sp.f[keep], sp.v[keep], sp.sem_model[keep],
                                sp.members[:, keep], lin.f_max)


def _member_rows(keys: tuple, sp: StatePoint) -> list:
    """CSV rows (keys..., force, member, velocity, velocity_sem_model) of a state point."""
    return [keys + (fi, k, vi, si) for k, vk in enumerate(sp.members)
            for fi, vi, si in zip(sp.f, vk, sp.sem_model) if np.isfinite(vi)]


def _thermal(records, default_t=1.0, m0=4.0):
    t = records[0].get(REC.TEMPERATURE, default_t) if records else default_t
    return RS.thermal_velocity(float(t), m0)


def fig3(records, out_dir, restitution: float | None = 0.7, stem: str = "fig3"
         ) -> FigureOutput:
    """v(F) log-log, one curve per packing fraction (paper Fig. 3), with the linear law of
    each from ``linear_regime``; records filtered to ``restitution`` if they carry it."""
    out = _out(out_dir)
    recs = [r for r in records if restitution is None or REC.RESTITUTION not in r
            or math.isclose(r[REC.RESTITUTION], restitution)]
    fig = Figure(figsize=(7, 5))
    ax = fig.add_subplot()
    fits, rows, rows_m = {}, [], []
    for eta, grp in REC.group(recs, REC.ETA).items():
        sp = state_point(grp)
        f, v, s = sp.f, sp.v, sp.sem
        h = _errorbar(ax, f, v, s, marker="o", ms=4, lw=0.8, label=f"eta = {eta:g}")
        res = RS.ForceVelocity().compute(f, v, sp.sem_model).results
        if res.linear is not None:
            linear_fit(sp, lin=res.linear)  # the member sem on the regime found
        fits[eta] = res
        if res.linear is not None:
            ff = f[f <= res.linear.f_max]
            ax.plot(ff, res.linear.mobility.mean * ff, ls=":", color=h[0].get_color())
        rows += [(eta, fi, vi, si, mi, ni) for fi, vi, si, mi, ni in
                 zip(f, v, s, sp.sem_model, sp.n)]
        rows_m += _member_rows((eta,), sp)
    if recs:
        ax.axhline(_thermal(recs), color="k", lw=0.6, ls="--", label="v_th = sqrt(2T/m_0)")
    ax.set(xscale="log", yscale="log", xlabel="F [m_s R_s/time^2]",
           ylabel="v_I [R_s/time]",
           title=f"intruder velocity, eps = {restitution}, gamma = 1")
    ax.legend(fontsize=7)
    png = _save(fig, out / f"{stem}.png")
    c = _write_csv(out / f"{stem}.csv", ("packing_fraction", "force", "velocity",
                                         "velocity_sem", "velocity_sem_model", "members"), rows)
    cm = _write_csv(out / f"{stem}_members.csv", ("packing_fraction", "force", "member",
                                                  "velocity", "velocity_sem_model"), rows_m)
    return FigureOutput(png, [c, cm], {"fits": fits})


def fig4(records, out_dir, inset: dict | None = None, f_max: float | None = None,
         stem: str = "fig4") -> FigureOutput:
    """Mobility against packing fraction per restitution (paper Fig. 4): mu of the linear
    regime (``linear_regime`` over F <= f_max, all forces if None) with its error. ``inset``:
    observables (time, intruder_x, intruder_vx) of one run, drawn as x(t) and v_x(t)."""
    out = _out(out_dir)
    fig = Figure(figsize=(7, 5))
    ax = fig.add_subplot()
    rows, mob, rows_m, win = [], {}, [], {}
    markers = {0.9: "*", 0.7: "s"}
    for eps, grp_e in REC.group(records, REC.RESTITUTION).items():
        pts = []
        win[eps] = {}
        for eta, grp in REC.group(grp_e, REC.ETA).items():
            sp = state_point(grp)
            try:
                lin, mem = linear_fit(sp, f_max)
            except ValueError:
                continue
            sys_w = window_sys(sp, lin, f_max)
            pts.append((eta, lin))
            win[eps][eta] = sys_w
            rows.append((eps, eta, lin.mobility.mean, lin.mobility.sem, sys_w, lin.f_max,
                         lin.n, lin.p_value, lin.curvature_z, lin.linear,
                         mem.n_blocks if mem is not None else 0))
            rows_m += _member_rows((eps, eta), sp)
        mob[eps] = pts
        if pts:
            # error bars: the members' sem and the window's systematic, in quadrature
            _errorbar(ax, [p[0] for p in pts], [p[1].mobility.mean for p in pts],
                      np.array([math.hypot(p[1].mobility.sem, win[eps][p[0]])
                                if math.isfinite(win[eps][p[0]]) else p[1].mobility.sem
                                for p in pts]),
                      marker=markers.get(eps, "o"), ms=7, lw=0.8, label=f"eps = {eps}")
    ax.axhline(0.25, color="0.5", lw=0.6, ls="--", label="free: 1/(m_0 gamma)")
    ax.set(yscale="log", xlabel="packing fraction eta", ylabel="mobility mu [time/m_s]",
           title="mobility of the linear regime")
    ax.legend(fontsize=8, loc="upper right")  # mobility falls with eta: upper right and
    csvs = []                                   # lower left are free
    if inset is not None:
        t = np.asarray(inset["time"])
        ins_x = ax.inset_axes([0.1, 0.3, 0.38, 0.17])
        ins_v = ax.inset_axes([0.1, 0.08, 0.38, 0.17], sharex=ins_x)
        ins_x.plot(t, np.asarray(inset["intruder_x"]) - inset["intruder_x"][0], lw=0.8)
        ins_v.plot(t, inset["intruder_vx"], lw=0.5, color="C1")
        ins_x.set_ylabel("x - x(0)", fontsize=6)
        ins_v.set_ylabel("v_x", fontsize=6)
        ins_v.set_xlabel("t", fontsize=6)
        ins_x.set_title("inset: the intruder's x and v_x", fontsize=7)
        for a in (ins_x, ins_v):
            a.tick_params(labelsize=6)
        csvs.append(_write_csv(out / f"{stem}_inset.csv", ("time", "intruder_x", "intruder_vx"),
                               zip(t, inset["intruder_x"], inset["intruder_vx"])))
    png = _save(fig, out / f"{stem}.png")
    c = _write_csv(out / f"{stem}.csv", ("restitution", "packing_fraction", "mobility",
                                         "mobility_sem", "mobility_window_sys", "f_max",
                                         "forces", "p_value", "curvature_z", "linear",
                                         "members"), rows)
    cm = _write_csv(out / f"{stem}_members.csv", ("restitution", "packing_fraction", "force",
                                                  "member", "velocity", "velocity_sem_model"),
                    rows_m)
    return FigureOutput(png, [c, cm] + csvs, {"mobility": mob, "mobility_window_sys": win})


def _p_dr(rec) -> float:
    """p_dr of the record (summary kick_amplitude), else Eq. 7 for the paper's mixture."""
    p, _ = REC.value(rec, REC.KICK_AMPLITUDE)
    if np.isfinite(p) and p > 0:
        return p
    eta = float(rec[REC.ETA])
    t = float(rec.get(REC.TEMPERATURE, 1.0))
    eps = float(rec.get(REC.RESTITUTION, 0.9))
    gamma = float(rec.get("dynamics.friction", 1.0))
    w = theory.enskog_frequency(eta, (1.0, 1.25), (1.0, 1.5625), (0.5, 0.5), t)
    return theory.driving_amplitude(t, gamma, eps, w, theory.effective_mass(1.0, 1.5625))


MIN_DECADES_FIT = 10.0
"""fig5 draws the pooled power law only over at least this ratio of scaled forces"""


def fig5(records, out_dir, restitution: float | None = 0.9, stem: str = "fig5"
         ) -> FigureOutput:
    """The scaled v(F) (paper Fig. 5): v/v_dr against F/(v_dr^2 eta^(1/2)) for every packing
    fraction, with the power law fitted to the pooled points of the strong-force regime
    (``strong_force_regime`` on the collapsed points; drawn if accepted: p >= P_MIN over at
    least a decade), and the exponent of each packing fraction alone (``beta_per_eta``,
    figN_beta.csv: the strong-force regime of its own v(F), no scaling involved)."""
    out = _out(out_dir)
    recs = [r for r in records if restitution is None or REC.RESTITUTION not in r
            or math.isclose(r[REC.RESTITUTION], restitution)]
    m_eff = theory.effective_mass(1.0, 1.5625)
    fig = Figure(figsize=(7, 5))
    ax = fig.add_subplot()
    rows, xs, ys, ss, per_eta = [], [], [], [], {}
    for eta, grp in REC.group(recs, REC.ETA).items():
        grp = sorted(grp, key=lambda r: r[REC.FORCE])
        p_dr = _p_dr(grp[0])
        sp = state_point(grp)
        x, y, ys_ = RS.paper_scaling(sp.f, sp.v, sp.sem, p_dr, m_eff, float(eta))
        _, _, ym = RS.paper_scaling(sp.f, sp.v, sp.sem_model, p_dr, m_eff, float(eta))
        _errorbar(ax, x, y, ys_, marker="o", ms=4, lw=0, elinewidth=0.8, label=f"eta = {eta:g}")
        rows += [(eta, fi, p_dr, xi, yi, si, mi) for fi, xi, yi, si, mi in
                 zip(sp.f, x, y, ys_, ym)]
        xs.append(x), ys.append(y), ss.append(ym)
        try:  # the exponent of this packing fraction alone (the scaling does not enter)
            per_eta[eta] = RS.strong_force_regime(sp.f, sp.v, sp.sem_model)
        except ValueError:
            pass
    fit = None
    if xs:
        x, y, s = np.concatenate(xs), np.concatenate(ys), np.concatenate(ss)
        try:
            fit = RS.strong_force_regime(x, y, s)
        except ValueError:
            fit = None
    # the pooled points may reject every power law (points of different eta not collapsed,
    # or still in the crossover): then the fit is reported but not drawn as the law; nor is
    # a law over less than a decade of scaled force (the top points of several eta at one
    # force can pass together and say nothing about an exponent)
    accepted = (fit is not None and np.isfinite(fit.p_value) and fit.p_value >= RS.P_MIN
                and fit.f_max >= MIN_DECADES_FIT * fit.f_min)
    if accepted:
        xx = np.logspace(np.log10(fit.f_min), np.log10(fit.f_max), 50)
        ax.plot(xx, fit(xx), "k-", lw=1.2,
                label=f"beta = {fit.beta.mean:.3f} +- {fit.beta.sem:.3f} (paper 0.55)")
    ax.set(xscale="log", yscale="log", xlabel="F / (v_dr^2 eta^(1/2))", ylabel="v_I / v_dr",
           title=f"scaled force-velocity relation, eps = {restitution}")
    ax.legend(fontsize=7)
    png = _save(fig, out / f"{stem}.png")
    c = _write_csv(out / f"{stem}.csv", ("packing_fraction", "force", "p_dr", "scaled_force",
                                         "scaled_velocity", "scaled_velocity_sem",
                                         "scaled_velocity_sem_model"), rows)
    cf = _write_csv(out / f"{stem}_fit.csv", ("beta", "beta_sem", "log_prefactor",
                                              "log_prefactor_sem", "x_min", "x_max", "points",
                                              "chi2", "dof", "p_value"),
                    [] if fit is None else [(fit.beta.mean, fit.beta.sem,
                                             fit.log_prefactor.mean, fit.log_prefactor.sem,
                                             fit.f_min, fit.f_max, fit.n, fit.chi2, fit.dof,
                                             fit.p_value)])
    cb = _write_csv(out / f"{stem}_beta.csv", ("packing_fraction", "beta", "beta_sem",
                                                "force_min", "force_max", "points", "p_value"),
                    [(eta, b.beta.mean, b.beta.sem, b.f_min, b.f_max, b.n, b.p_value)
                     for eta, b in per_eta.items()])
    return FigureOutput(png, [c, cf, cb], {"fit": fit, "fit_accepted": bool(accepted),
                                           "beta_per_eta": per_eta})


def fig6(records, out_dir, stem: str = "fig6") -> FigureOutput:
    """v(F) at the two temperatures per packing fraction (paper Fig. 6), with each curve's
    crossover force where both regimes can be fitted."""
    out = _out(out_dir)
    fig = Figure(figsize=(7, 5))
    ax = fig.add_subplot()
    rows, fits = [], {}
    styles = {}
    for (i, (eta, grp_eta)) in enumerate(REC.group(records, REC.ETA).items()):
        for temp, grp in REC.group(grp_eta, REC.TEMPERATURE).items():
            sp = state_point(grp)
            f, v, s = sp.f, sp.v, sp.sem
            ls = "-" if temp is not None and temp >= 0.5 else "--"
            _errorbar(ax, f, v, s, marker="o" if ls == "-" else "^", ms=4, lw=0.8, ls=ls,
                      color=f"C{i}", label=f"eta = {eta:g}, T = {temp:g}")
            res = RS.ForceVelocity().compute(f, v, sp.sem_model).results
            if res.linear is not None:
                linear_fit(sp, lin=res.linear)  # the member sem on the regime found
                if res.power is not None:
                    res.crossover = RS.crossover(res.linear, res.power)
            fits[(eta, temp)] = res
            styles[temp] = ls
            cx = res.crossover
            rows += [(temp, eta, fi, vi, si, r.get("members"),
                      cx.force.mean if cx else float("nan"))
                     for fi, vi, si, r in zip(f, v, s, sorted(grp, key=lambda r: r[REC.FORCE]))]
    ax.set(xscale="log", yscale="log", xlabel="F [m_s R_s/time^2]", ylabel="v_I [R_s/time]",
           title="force-velocity relation at T = 1 and T = 0.04, eps = 0.9")
    ax.legend(fontsize=7)
    png = _save(fig, out / f"{stem}.png")
    c = _write_csv(out / f"{stem}.csv", ("temperature", "packing_fraction", "force", "velocity",
                                         "velocity_sem", "members", "crossover_force"), rows)
    return FigureOutput(png, [c], {"fits": fits})


FIGURE_FUNCTIONS = {"fig1": fig1, "fig2": fig2, "fig3": fig3, "fig4": fig4, "fig5": fig5,
                    "fig6": fig6}
