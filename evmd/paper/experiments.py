"""The paper's figures as experiments: for fig1..fig6 and each scale (quick, medium, paper) a
base config (TOML layout, the keys of evmd.config), a grid ({"section.key": [values]}, the
`evmd campaign run -g section.key=v1,v2` layout), a member count, the analysis and the figure
function, and every assumption the paper leaves open.

    from evmd.paper import experiment, EXPERIMENTS
    exp = experiment("fig3", "quick")
    exp.points()            # [{"system.packing_fraction": 0.3, "intruder.force": 1.0}, ...]
    exp.config(point)       # the full config dict of one grid point
    exp.check()             # every point validates (Config.from_dict + check_run_plan)

Scales: ``paper`` is the paper's own protocol where it states one (N, box, parameters,
forces; 100 start configurations in Sec. 4.2); ``medium`` keeps every parameter but N, the
members (8), the run lengths (5/gamma + 20 time units) and the force range (to 1e3: the
small box heats up at larger forces), and runs on one 2-core machine in under an hour
(docs/paper.md, the cost table);
``quick`` is small enough to run
in CI (about a minute per figure on one core, numba cache warm) and tests the pipeline, not
the physics.

Common assumptions (the paper does not state them; each experiment adds its own):
* units R_s = 1, m_s = 1; R_b = 1.25, m_b = 1.5625 (4:5 and 16:25, Sec. 2); 50:50 mixture by
  number (the paper says "bidisperse", not the fractions);
* f_dr = omega_E from Enskog theory with the Jenkins-Mancini contact value
  (driving.contact_model), so the stationary T at eta = 0.8 is 0.86-0.90, not the target 1
  (docs/driving.md); the paper's omega_E prescription is not given;
* the inelastic-collapse guard is the TC model of ref. [16] with t_c = 1e-5 (dynamics.tc_time;
  the paper gives no value); the fraction of guarded collisions is in every summary;
* the force kicks F Delta t come every Delta t = 1e-4/omega_E ("4 orders of magnitude higher
  than the frequency of the stochastic driving and the collision frequency", Sec. 2);
* the intruder takes part in the stochastic kicks (Eq. 4 kicks every particle);
* start states: random placement up to eta = 0.45, a melted triangular lattice up to 0.70,
  Lubachevsky-Stillinger compression beyond (the paper reuses the data sets of ref. [22]);
  the front's compressed start is equilibrated with the force off by
  ``packing.equilibration`` (``equilibration_dynamics = "run"``), every drag start by
  ``intruder.force_off_equilibration`` (the force-off equilibration of Sec. 3.2); after the
  switch-on ``run.equilibration`` is excluded from the averages and the stationarity check
  (evmd.analysis.intruder) decides where the measurement starts.
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass, field, replace

import numpy as np

from evmd.config import Config, ConfigError, check_run_plan

FIGURES = ("fig1", "fig2", "fig3", "fig4", "fig5", "fig6")
SCALES = ("quick", "medium", "paper")

COMMON_ASSUMPTIONS = (
    "50:50 mixture by number, R_b = 1.25, m_b = 1.5625 (ratios of Sec. 2)",
    "f_dr = omega_E with the Jenkins-Mancini contact value (stationary T at eta 0.8 is "
    "0.86-0.90, not 1)",
    "collapse guard: TC model with t_c = 1e-5 (the paper gives no t_c)",
    "force kicks every 1e-4/omega_E (Sec. 2: four orders above the collision frequency)",
    "the intruder takes part in the stochastic kicks (Eq. 4)",
    "start states: random (eta <= 0.45), melted lattice (<= 0.70), LS compression beyond "
    "(the paper reuses the data sets of ref. [22])",
)


# ----------------------------------------------------------------------------- Sec. 4.1
FRONT_TIMES = (2.6, 6.3, 8.5)
"""[time] the snapshots of Fig. 1, counted from the force switch-on"""


def front_times(n: int) -> tuple:
    """The Fig. 1 snapshot times for a box of n disks (same shape and eta as the paper's
    N = 5000): the paper's times scaled with the box length, Lx ~ sqrt(n), and rounded to
    the trajectory interval 0.05, so that the snapshots show the same stages (front formed,
    half way, at the far wall) in a smaller box. n = 5000: the paper's times."""
    if n == 5000:
        return FRONT_TIMES
    f = (n / 5000.0) ** 0.5
    return tuple(round(round(t * f / 0.05) * 0.05, 2) for t in FRONT_TIMES)


def _example(name: str) -> dict:
    """The config dict of evmd/examples/<name>.toml (the shipped examples are the base of the
    experiments, so that the paper's parameters are written down once)."""
    import tomllib
    from pathlib import Path

    with open(Path(__file__).resolve().parents[1] / "examples" / f"{name}.toml", "rb") as fh:
        return tomllib.load(fh)


def _merged(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for sec, vals in over.items():
        out.setdefault(sec, {}).update(vals)
    return out


def _front_base(n: int, equilibration: float, duration: float) -> dict:
    """Sec. 4.1 (Figs. 1-2): evmd/examples/front.toml (gamma = 0, eps = 0.9, T = 0.1,
    F = 500, eta = 0.8, walls, 5:1, intruder at the left) plus what the figures need."""
    return _merged(_example("front"), {
        "system": {"n": n},
        "dynamics": {"wall_restitution": 1.0},
        "driving": {"frequency": "enskog"},
        "intruder": {"radius": 2.0, "mass": 4.0, "force_model": "kicks"},
        "packing": {"equilibration": equilibration, "equilibration_dynamics": "run"},
        "run": {"equilibration": 0.0, "duration": duration, "sample_interval": 0.1},
        "output": {"trajectory_interval": 0.05},
    })


FRONT_ASSUMPTIONS = (
    "the force is applied as the paper's kicks (intruder.force_model = 'kicks'), the paper's "
    "scheme; the exact constant force gives the same front within a few per cent at the "
    "medium scale (docs/paper.md, 'The front under the exact force')",
    "walls reflect elastically (wall_restitution = 1: 'fixed walls, which reflect the "
    "particles elastically')",
    "gamma = 0: pair kicks of neighbours with equal and opposite momenta (Sec. 2), partners "
    "within a gap of 1 R_s (driving.kick_range)",
    "the intruder starts one intruder diameter from the left wall, at mid height (the paper: "
    "'at the left hand side')",
    "before the force is switched on the compressed state is equilibrated with the force off "
    "under the T = 0.1 driving (packing.equilibration; the paper does not say how long)",
    "times are counted from the force switch-on; the snapshots at t = 2.6, 6.3, 8.5 are "
    "trajectory frames (trajectory_interval 0.05, as crosscheck's front); at the quick and "
    "medium scales they are scaled with the box length (front_times)",
    "Fig. 2's three profile times are not given: the figure shows the start, middle and "
    "end of the fit window (the front inside the box)",
    "P_x is the momentum of the fluid disks (intruder left out) in 50 x bins, z-integrated",
    "the paper's width Delta and centre are undefined: every definition of "
    "evmd.analysis.front is reported",
)


# ----------------------------------------------------------------------------- Sec. 4.2
def _drag_base(n: int, restitution: float, temperature: float, equilibration: float,
               duration: float, compress_equilibration: float) -> dict:
    """Sec. 4.2 (Figs. 3-6): evmd/examples/intruder.toml (gamma = 1, walls in z, periodic in
    x, aspect 1:2, R_0 = 2, m_0 = 4, f_dr = omega_E) at N grains; every start (placement,
    lattice or compression) is equilibrated ``compress_equilibration`` with the force off
    (intruder.force_off_equilibration), then the force is switched on and the first
    ``equilibration`` is discarded."""
    return _merged(_example("intruder"), {
        "system": {"n": n, "packing_fraction": 0.6},
        "dynamics": {"restitution": restitution},
        "driving": {"temperature": temperature},
        "intruder": {"force": 1.0, "position": "center", "force_model": "kicks",
                     "force_off_equilibration": compress_equilibration},
        "packing": {"equilibration": 0.0, "equilibration_dynamics": "run"},
        "run": {"equilibration": equilibration, "duration": duration, "sample_interval": 0.05},
    })


DRAG_ASSUMPTIONS = (
    "the force is applied as the paper's kicks F Delta t (intruder.force_model = 'kicks'), "
    "the paper's scheme; evmd's exact constant force (pressed contacts as impulses) gives "
    "the same v(F) over Fig. 3's medium grid with a third of the events (docs/driving.md)",
    "aspect ratio 1:2 means Lx/Lz = 0.5 (x along the force, periodic; walls at z = 0, Lz)",
    "hard walls in z reflect elastically",
    "the intruder starts at the centre of the box",
    "velocity = displacement of the intruder over the measurement window / its duration, "
    "in the lab frame (the fluid's drift, ~F/(gamma M_fluid), is reported beside it)",
    "force-off equilibration of every start: 10/gamma at the paper scale (5 medium), under "
    "the run's dynamics and driving (the paper: 'first equilibrating ... then switching on "
    "the force'; its length is not given)",
    "measurement window: after run.equilibration (10/gamma at paper scale) and the "
    "stationarity check; its duration is not in the paper",
    "error bars: standard error of the mean over the members (independent start states)",
    "packing fractions: the paper shows 0.3 <= eta <= 0.8 (Fig. 3 legend includes 0.725, "
    "0.75); the exact set is not listed",
    "forces: two per decade over 1 <= F <= 1e5 (Sec. 4.2.2 gives the range only)",
)

PAPER_ETAS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.725, 0.75, 0.775, 0.8)
PAPER_FORCES = tuple(float(f) for f in np.round(np.logspace(0, 5, 11), 6))
MEDIUM_ETAS = (0.3, 0.5, 0.6, 0.7, 0.75, 0.8)
MEDIUM_FORCES = tuple(float(f) for f in np.round(np.logspace(0, 3, 7), 6))
"""1 to 1e3, two per decade: in the N = 2000 box the intruder heats the fluid at F >= 1e4
(measured at eta 0.8, eps 0.7: T = 2.3 at F = 1e3, 47 at 1e4), so the strong-force regime
beyond 1e3 needs the paper's N = 20000 (and costs ~20x more per run)"""
QUICK_ETAS = (0.3, 0.6)
QUICK_FORCES = (1.0, 100.0, 10000.0)

_DRAG_SCALE = {
    # n, members, run.equilibration, run.duration, intruder.force_off_equilibration
    "paper": (20000, 100, 10.0, 50.0, 10.0),
    "medium": (2000, 8, 5.0, 20.0, 5.0),
    "quick": (200, 2, 2.0, 5.0, 2.0),
}
_ETAS = {"paper": PAPER_ETAS, "medium": MEDIUM_ETAS, "quick": QUICK_ETAS}
_FORCES = {"paper": PAPER_FORCES, "medium": MEDIUM_FORCES, "quick": QUICK_FORCES}
FIG6_ETAS = {"paper": (0.6, 0.775), "medium": (0.6, 0.775), "quick": (0.6,)}
FIG6_FORCES = {"paper": tuple(float(f) for f in np.round(np.logspace(-1, 5, 13), 6)),
               "medium": tuple(float(f) for f in np.round(np.logspace(-1, 3, 9), 6)),
               "quick": (1.0, 100.0, 10000.0)}


# ----------------------------------------------------------------------------- the type
@dataclass(frozen=True)
class Experiment:
    """One figure at one scale (module doc)."""

    figure: str
    scale: str
    description: str
    base: dict
    grid: dict
    """{"section.key": [values]}: the campaign grid (empty: one config)"""
    members: int
    """independent members (start states and seeds) per grid point"""
    analysis: str
    """what turns the runs into the figure's numbers (dotted name)"""
    plot: str
    """the figure function (evmd.paper.figures)"""
    assumptions: tuple = ()
    extra: dict = field(default_factory=dict)
    """figure-specific settings (snapshot times, bins, the inset run, ...)"""

    def points(self) -> list[dict]:
        """Every grid point as {"section.key": value} (the product of the grid axes, in the
        grid's order); [{}] without a grid."""
        keys = list(self.grid)
        return [dict(zip(keys, vals)) for vals in itertools.product(*self.grid.values())]

    def config(self, point: dict | None = None, member: int = 0) -> dict:
        """The config dict of one grid point; ``member`` offsets run.seed (a campaign derives
        its own seeds; this is for single runs)."""
        cfg = copy.deepcopy(self.base)
        for key, value in (point or {}).items():
            sec, name = key.split(".", 1)
            cfg.setdefault(sec, {})[name] = value
        cfg["run"]["seed"] = int(cfg["run"].get("seed", 0)) + int(member)
        return cfg

    def check(self) -> int:
        """Validate every grid point's config (Config.from_dict and check_run_plan); returns
        the number checked; ConfigError naming the figure, scale and point otherwise."""
        pts = self.points()
        for p in pts:
            try:
                check_run_plan(Config.from_dict(self.config(p)))
            except ConfigError as exc:
                raise ConfigError(f"{self.figure} ({self.scale}) at {p}: {exc}") from None
        return len(pts)

    @property
    def runs(self) -> int:
        return len(self.points()) * self.members


def _front(figure: str, scale: str) -> Experiment:
    n, members, eq, forces = {"quick": (400, 1, 2.0, (500.0,)),
                              "medium": (2000, 2, 10.0, (250.0, 500.0, 1000.0)),
                              "paper": (5000, 3, 20.0, (100.0, 250.0, 500.0, 1000.0))}[scale]
    times = front_times(n)
    base = _front_base(n, eq, duration=2.5 if scale == "quick" else 10.0)
    if figure == "fig1":
        return Experiment(
            "fig1", scale, "velocity field snapshots of the momentum front (Sec. 4.1)",
            base, {}, 1, "evmd.analysis.profiles.read_frames", "fig1",
            COMMON_ASSUMPTIONS + FRONT_ASSUMPTIONS, {"times": times})
    return Experiment(
        "fig2", scale, "P_x(x, t) profiles, front centre and width against t, speeds "
        "against F (Sec. 4.1)",
        base, {"intruder.force": list(forces)} if len(forces) > 1 else {}, members,
        "evmd.analysis.front.FrontAnalysis", "fig2",
        COMMON_ASSUMPTIONS + FRONT_ASSUMPTIONS + (
            "the speeds against F (paper: 'both velocities increase with pulling force, "
            "while their ratio is approximately constant') use the forces of the grid; the "
            "paper does not say which",),
        {"times": times, "bins": 50})


def _drag(figure: str, scale: str) -> Experiment:
    n, members, eq, dur, ceq = _DRAG_SCALE[scale]
    etas, forces = list(_ETAS[scale]), list(_FORCES[scale])
    if figure == "fig3":
        base = _drag_base(n, 0.7, 1.0, eq, dur, ceq)
        return Experiment(
            "fig3", scale, "v(F) log-log per packing fraction, eps = 0.7, T = 1",
            base, {"system.packing_fraction": etas, "intruder.force": forces}, members,
            "evmd.analysis.response.ForceVelocity", "fig3",
            COMMON_ASSUMPTIONS + DRAG_ASSUMPTIONS)
    if figure == "fig4":
        base = _drag_base(n, 0.9, 1.0, eq, dur, ceq)
        lin = [f for f in forces if f <= 100.0]
        inset = _drag_base(n, 0.9, 1.0, eq, dur, ceq)
        inset["system"]["packing_fraction"] = 0.8
        inset["intruder"]["force"] = 100000.0
        inset["run"]["equilibration"] = 0.0
        # the transient of the inset lasts ~3 R_0 / v_I ~ 0.1 time units at F = 1e5: two time
        # units sampled every 0.005 show it and the stationary fluctuations after it
        inset["run"]["duration"] = 2.0
        inset["run"]["sample_interval"] = 0.005
        return Experiment(
            "fig4", scale, "mobility against packing fraction for eps = 0.9 and 0.7, inset: "
            "x and v_x of the intruder against t at eta = 0.8, F = 1e5, eps = 0.9",
            base, {"dynamics.restitution": [0.9, 0.7], "system.packing_fraction": etas,
                   "intruder.force": lin}, members,
            "evmd.analysis.response.linear_regime", "fig4",
            COMMON_ASSUMPTIONS + DRAG_ASSUMPTIONS + (
                "the mobility is the slope of the linear regime found by "
                "evmd.analysis.response.linear_regime over F <= 100 (the paper: 'from the "
                "slope'); the eps = 0.7 points are fig3's",
                "the inset run samples from the force switch-on (run.equilibration = 0) for "
                "2 time units every 0.005",
                "fig4 runs no drag members of its own: its points are the F <= 100 members "
                "of fig3 (eps 0.7) and fig5 (eps 0.9), the same runs at the same scale"),
            {"inset": inset, "sources": {0.7: "fig3", 0.9: "fig5"}, "f_max": 100.0})
    if figure == "fig5":
        base = _drag_base(n, 0.9, 1.0, eq, dur, ceq)
        return Experiment(
            "fig5", scale, "scaled v(F) for all forces, eps = 0.9: v/v_dr against "
            "F/(v_dr^2 eta^(1/2)), with the power-law fit of the strong-force regime",
            base, {"system.packing_fraction": etas, "intruder.force": forces}, members,
            "evmd.analysis.response.strong_force_regime", "fig5",
            COMMON_ASSUMPTIONS + DRAG_ASSUMPTIONS + (
                "v_dr = p_dr/m_eff with p_dr of Eq. 7 as the run used it "
                "(derived kick_amplitude), m_eff = m_s m_b/(m_s + m_b)",
                "beta is fitted to the collapsed points of all packing fractions above the "
                "crossover (weighted, log-log); the paper does not give its fit range"))
    base = _drag_base(n, 0.9, 1.0, eq, dur, ceq)
    return Experiment(
        "fig6", scale, "v(F) at T = 0.04 against T = 1, eps = 0.9, eta = 0.6 and 0.775",
        base, {"driving.temperature": [1.0, 0.04],
               "system.packing_fraction": list(FIG6_ETAS[scale]),
               "intruder.force": list(FIG6_FORCES[scale])}, members,
        "evmd.analysis.response.ForceVelocity", "fig6",
        COMMON_ASSUMPTIONS + DRAG_ASSUMPTIONS + (
            "T = 0.04 changes only the driving target (p_dr from Eq. 7 at T = 0.04) and the "
            "initial velocities; v_th = sqrt(2T/m_0) = 0.14 there",
            "the T = 1 points at eps = 0.9 are fig5's"))


FORCE_MODELS = ("kicks", "exact")
"""how the pulling force acts in an experiment: the paper's kicks (the default) or evmd's
exact constant force (intruder.force_model; docs/driving.md)"""


def experiment(figure: str, scale: str = "quick", force_model: str = "kicks") -> Experiment:
    """The Experiment of ``figure`` (fig1..fig6) at ``scale`` (quick | medium | paper), the
    force as the paper's kicks or, ``force_model = "exact"``, as evmd's exact constant force
    (every run of it and of the fig4 inset; the rest of the protocol unchanged)."""
    if figure not in FIGURES:
        raise ConfigError(f"figure {figure!r} unknown; allowed: {', '.join(FIGURES)}")
    if scale not in SCALES:
        raise ConfigError(f"scale {scale!r} unknown; allowed: {', '.join(SCALES)}")
    if force_model not in FORCE_MODELS:
        raise ConfigError(f"force model {force_model!r} unknown; allowed: "
                          f"{' | '.join(FORCE_MODELS)}")
    exp = _front(figure, scale) if figure in ("fig1", "fig2") else _drag(figure, scale)
    return exp if force_model == "kicks" else _exact_force(exp)


def _exact_force(exp: Experiment) -> Experiment:
    """``exp`` with intruder.force_model = "exact" in its runs (and the fig4 inset's)."""
    base = copy.deepcopy(exp.base)
    base["intruder"]["force_model"] = "exact"
    extra = copy.deepcopy(exp.extra)
    if "inset" in extra:
        extra["inset"]["intruder"]["force_model"] = "exact"
    note = ("force_model = 'exact' (evmd paper --force-model exact): the force integrated "
            "exactly between events, pressed contacts as impulses F Delta t at the paper's "
            "Delta t (docs/driving.md), in place of the paper's kicks stated above")
    return replace(exp, base=base, extra=extra,
                               assumptions=tuple(exp.assumptions) + (note,))


EXPERIMENTS = {(f, s): experiment(f, s) for f in FIGURES for s in SCALES}
