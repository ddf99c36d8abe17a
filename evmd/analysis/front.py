"""The momentum front of the frictionless system (paper Sec. 4.1, Figs. 1-2): its position,
width and leading edge against time, their speeds, and the compaction it leaves.

The paper quotes a centre-of-mass speed V_cm = 16.51 and a broadening speed V_br = 10.89
(width Delta = V_br t) without defining centre or width. So every plausible definition is
computed side by side on the same profiles P_x(x, t) (evmd.analysis.profiles), fitted in the
same time window:

* ``moments>F`` (F = floor, 0.1 by default; crosscheck's definition): over the connected run
  of bins around the peak holding at least F x the peak, centre x_cm = sum x P / sum P and
  width Delta = sqrt(sum (x - x_cm)^2 P / sum P) [R_s];
* ``moments(all)``: the same over all bins (thermal noise in far bins enters the width);
* ``gaussian``: a least-squares fit A exp(-(x - x_c)^2 / (2 sigma^2)) to the profile;
  centre x_c, width sigma;
* ``edge>T`` (T = 0.5 and 0.1): the trailing and leading edges where P crosses T x the peak
  (linear interpolation between bin centres, walking out from the peak); centre = their
  midpoint, width = (leading - trailing)/sqrt(12), the standard deviation of a uniform
  plateau between the two edges, so that it compares with the moment widths.

Every definition also has a leading edge: x_c + 2 width for moments and Gaussian, the edge
itself for ``edge>T``. Speeds are least-squares slopes of centre, width and leading edge
against time [R_s/time]; the sem of one run is the least-squares one (residuals are
correlated in time: quote the spread of replicas, ``ensemble_speeds``).

A uniform plateau from a fixed trailing end to an edge moving at V has centre speed V/2 and
width speed V/sqrt(12), so V_br/V_cm = 1/sqrt(3) = 0.577 whatever the definition of the
moments: a plateau cannot give the paper's 10.89/16.51 = 0.66.

Compaction (``compaction``): the mean packing fraction of the bins between the intruder and
the leading edge (behind the front), and between the intruder and the far wall once the
front has been reflected there (paper: eta ~ 0.839).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import OptimizeWarning, curve_fit

from evmd.analysis.fits import line_fit
from evmd.analysis.profiles import ProfileResults, Profiles, as_frame, momentum_profile
from evmd.analysis.statistics import Estimate, ensemble_mean, mean_sem

FLOOR = 0.1
THRESHOLDS = (0.5, 0.1)
UNIFORM_RATIO = 1.0 / math.sqrt(3.0)
"""V_br/V_cm of a uniform plateau growing from a fixed end (any moment definition)"""


# ----------------------------------------------------------------------------- one profile
def front_moments(centres, profile, floor: float | None = FLOOR) -> tuple[float, float]:
    """(x_cm, Delta) [R_s] of a momentum profile over the connected run of bins around the
    peak that hold at least ``floor`` x the peak value (thermal noise in far bins would
    otherwise dominate the second moment); ``floor=None``: over all bins. nan if the profile
    has no positive peak (or, over all bins, a non-positive sum or variance)."""
    p = np.asarray(profile, dtype=float)
    c = np.asarray(centres, dtype=float)
    k = int(np.argmax(p))
    if not p[k] > 0:
        return float("nan"), float("nan")
    if floor is None:
        lo, hi = 0, len(p)
    else:
        low = p < floor * p[k]
        left = np.flatnonzero(low[:k])
        right = np.flatnonzero(low[k:])
        lo = left[-1] + 1 if len(left) else 0
        hi = k + right[0] if len(right) else len(p)
    c, w = c[lo:hi], p[lo:hi]
    total = w.sum()
    if not total > 0:
        return float("nan"), float("nan")
    xc = float(np.sum(c * w) / total)
    var = float(np.sum((c - xc) ** 2 * w) / total)
    return xc, (math.sqrt(var) if var > 0 else float("nan"))


def _gauss(x, a, xc, s):
    return a * np.exp(-0.5 * ((x - xc) / s) ** 2)


def gaussian_front(centres, profile) -> tuple[float, float, float]:
    """(x_c [R_s], sigma [R_s], amplitude [m_s R_s/time]) of a least-squares Gaussian fit to
    the profile, started from the moments above the floor; nan if the fit fails."""
    c = np.asarray(centres, dtype=float)
    p = np.asarray(profile, dtype=float)
    xc, w = front_moments(c, p)
    if not (np.isfinite(xc) and np.isfinite(w)):
        return float("nan"), float("nan"), float("nan")
    dx = c[1] - c[0] if len(c) > 1 else 1.0
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OptimizeWarning)
            popt, _ = curve_fit(_gauss, c, p, p0=(p.max(), xc, max(w, dx)), maxfev=5000)
    except (RuntimeError, ValueError):
        return float("nan"), float("nan"), float("nan")
    a, x0, s = popt
    if not (a > 0 and np.isfinite(x0)):
        return float("nan"), float("nan"), float("nan")
    return float(x0), float(abs(s)), float(a)


def front_edges(centres, profile, threshold: float = 0.5) -> tuple[float, float]:
    """(trailing, leading) [R_s]: where the profile falls below ``threshold`` x its peak,
    walking left and right from the peak bin, linearly interpolated between the bin centres
    on either side of the crossing; the first/last bin centre if it never falls below (the
    front fills the box on that side). nan if the profile has no positive peak."""
    if not 0 < threshold < 1:
        raise ValueError(f"threshold = {threshold!r} is not allowed; allowed: 0 < threshold < 1")
    c = np.asarray(centres, dtype=float)
    p = np.asarray(profile, dtype=float)
    k = int(np.argmax(p))
    if not p[k] > 0:
        return float("nan"), float("nan")
    level = threshold * p[k]

    def cross(j_in, j_out):
        a, b = p[j_in], p[j_out]
        return float(c[j_in] + (a - level) / (a - b) * (c[j_out] - c[j_in]))

    right = np.flatnonzero(p[k:] < level)
    lead = cross(k + right[0] - 1, k + right[0]) if len(right) else float(c[-1])
    left = np.flatnonzero(p[:k] < level)
    trail = cross(left[-1] + 1, left[-1]) if len(left) else float(c[0])
    return trail, lead


def definitions(floor: float = FLOOR, thresholds=THRESHOLDS) -> list[str]:
    """Names of the front definitions computed (module doc)."""
    return ([f"moments>{floor:g}", "moments(all)", "gaussian"]
            + [f"edge>{t:g}" for t in thresholds])


def measure_profile(centres, profile, floor: float = FLOOR, thresholds=THRESHOLDS) -> dict:
    """{definition: (centre, width, leading edge)} [R_s] of one profile (module doc)."""
    out = {}
    for name, fl in ((f"moments>{floor:g}", floor), ("moments(all)", None)):
        xc, w = front_moments(centres, profile, fl)
        out[name] = (xc, w, xc + 2 * w)
    xc, s, _ = gaussian_front(centres, profile)
    out["gaussian"] = (xc, s, xc + 2 * s)
    for t in thresholds:
        a, b = front_edges(centres, profile, t)
        out[f"edge>{t:g}"] = (0.5 * (a + b), (b - a) / math.sqrt(12.0), b)
    return out


# ----------------------------------------------------------------------------- tracks
@dataclass
class FrontTrack:
    """x_cm(t) and Delta(t) of one run (moments above the floor), and the profiles they came
    from: time (F,) [time], centre, width (F,) [R_s], centres (B,) [R_s], profiles (F, B)
    [m_s R_s/time]."""

    time: np.ndarray
    centre: np.ndarray
    width: np.ndarray
    centres: np.ndarray
    profiles: np.ndarray


def track_front(frames, lx: float, bins: int, floor: float = FLOOR) -> FrontTrack:
    """Front centre and width (moments above ``floor``) for each frame: Frame objects or
    tuples (time, positions, velocities, masses, species)."""
    ts, xc, dw, prof = [], [], [], []
    c = None
    for f in frames:
        f = as_frame(f, lx)
        c, p = momentum_profile(f.positions[:, 0], f.velocities[:, 0], f.masses, lx, bins,
                                f.species)
        a, b = front_moments(c, p, floor)
        ts.append(f.time)
        xc.append(a)
        dw.append(b)
        prof.append(p)
    return FrontTrack(np.array(ts), np.array(xc), np.array(dw), c, np.array(prof))


def front_window(track: FrontTrack, lx: float, force: float, reach: float = 0.8,
                 start_fraction: float = 0.25) -> tuple[float, float]:
    """Fit window (t_lo, t_hi) [time], time counted from the force switch-on. The front has
    formed once the fluid carries at least half of the impulse F t given to the intruder;
    t_hi is the last time before its leading part (x_cm + 2 Delta) passes ``reach`` * lx (the
    far wall reflects it); t_lo = max(formation, start_fraction * t_hi). The window is the
    longest run of consecutive frames that satisfy both: in the first frames, before a weak
    front (small F) stands out of the thermal momentum, its moments can jump across the box
    for a frame or two."""
    carried = track.profiles.sum(axis=1)
    lead = track.centre + 2.0 * track.width
    inside = np.isfinite(lead) & (lead < reach * lx)
    good = (carried >= 0.5 * force * track.time) & (track.time > 0) & inside
    if not good.any():
        raise ValueError("no frame where the fluid carries half of the force impulse inside "
                         "the box: no front to fit")
    edges = np.diff(np.r_[0, good.astype(np.int8), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    longest = int(np.argmax(ends - starts))
    k0, k1 = int(starts[longest]), int(ends[longest])
    if k1 - k0 < 3:
        raise ValueError("the front reaches the far wall before it can be fitted: sample more "
                         "often or use a longer box")
    t_hi = float(track.time[k1])
    return max(float(track.time[k0]), start_fraction * t_hi), t_hi


def _in_window(time, t_window):
    lo, hi = t_window
    return (time >= lo - 1e-9) & (time <= hi + 1e-9)


def front_speeds(track: FrontTrack, t_window) -> tuple[Estimate, Estimate]:
    """(V_cm, V_br): slopes of x_cm(t) and Delta(t) in the window [R_s/time]; the sem here is
    the least-squares one of a single run (residuals are correlated: use replicas)."""
    sel = _in_window(track.time, t_window)
    return (line_fit(track.time[sel], track.centre[sel])[0],
            line_fit(track.time[sel], track.width[sel])[0])


@dataclass
class FrontResults:
    time: np.ndarray
    """(F,) [time]"""
    centres: np.ndarray
    """(B,) bin centres [R_s]"""
    profiles: np.ndarray
    """(F, B) P_x [m_s R_s/time]"""
    series: dict
    """{definition: {"centre", "width", "leading": (F,) arrays [R_s]}}"""
    window: tuple
    """(t_lo, t_hi) of the fits [time]"""
    speeds: dict
    """{definition: {"V_cm", "V_br", "V_edge": Estimate [R_s/time], "ratio": V_br/V_cm}}"""
    track: FrontTrack
    """the moments-above-floor track (what ``front_window`` uses)"""
    settings: dict = field(default_factory=dict)


class FrontAnalysis:
    """Front position, width and leading edge under every definition (module doc), and their
    speeds in one common window.

        fa = FrontAnalysis(bins=50).compute(frames_or_run_dir, force=500.0)
        fa.results.speeds["gaussian"]["V_cm"]    # Estimate [R_s/time]
        print(format_speeds(fa.results))

    ``window``: (t_lo, t_hi) [time]; default ``front_window`` of the moments track (needs
    ``force``, the pulling force [m_s R_s/time^2]).
    """

    def __init__(self, bins: int = 50, floor: float = FLOOR, thresholds=THRESHOLDS,
                 reach: float = 0.8, start_fraction: float = 0.25):
        if not 0 < floor < 1:
            raise ValueError(f"floor = {floor!r} is not allowed; allowed: 0 < floor < 1")
        self.bins, self.floor, self.thresholds = int(bins), float(floor), tuple(thresholds)
        self.reach, self.start_fraction = float(reach), float(start_fraction)
        self.results: FrontResults | None = None

    def compute(self, frames, force: float | None = None, window=None,
                lx: float | None = None) -> FrontAnalysis:
        if isinstance(frames, ProfileResults):
            prof = frames
        else:
            prof = Profiles(self.bins).compute(frames, lx).results
        names = definitions(self.floor, self.thresholds)
        series = {n: {"centre": [], "width": [], "leading": []} for n in names}
        for p in prof.momentum:
            m = measure_profile(prof.centres, p, self.floor, self.thresholds)
            for n in names:
                for key, v in zip(("centre", "width", "leading"), m[n]):
                    series[n][key].append(v)
        series = {n: {k: np.array(v) for k, v in d.items()} for n, d in series.items()}
        base = series[names[0]]
        track = FrontTrack(prof.time, base["centre"], base["width"], prof.centres, prof.momentum)
        if window is None:
            if force is None:
                raise ValueError("give the pulling force (force=) or the fit window (window=)")
            window = front_window(track, prof.lx, force, self.reach, self.start_fraction)
        sel = _in_window(prof.time, window)
        speeds = {}
        for n in names:
            t = prof.time[sel]
            vc = line_fit(t, series[n]["centre"][sel])[0]
            vb = line_fit(t, series[n]["width"][sel])[0]
            ve = line_fit(t, series[n]["leading"][sel])[0]
            speeds[n] = {"V_cm": vc, "V_br": vb, "V_edge": ve,
                         "ratio": vb.mean / vc.mean if vc.mean else float("nan")}
        self.results = FrontResults(prof.time, prof.centres, prof.momentum, series,
                                    tuple(float(v) for v in window), speeds, track,
                                    {"bins": self.bins, "floor": self.floor,
                                     "thresholds": self.thresholds})
        return self


def ensemble_speeds(results) -> dict:
    """{definition: {"V_cm", "V_br", "V_edge", "ratio": Estimate}}: means over independent
    runs (FrontResults) and the standard error of the mean from their spread."""
    results = list(results)
    out = {}
    for n in results[0].speeds:
        out[n] = {}
        for k in ("V_cm", "V_br", "V_edge"):
            out[n][k] = ensemble_mean([r.speeds[n][k].mean for r in results])
        out[n]["ratio"] = ensemble_mean([r.speeds[n]["ratio"] for r in results])
    return out


def format_speeds(speeds) -> str:
    """A text table of the speeds per definition (FrontResults or ``ensemble_speeds``)."""
    sp = speeds.speeds if isinstance(speeds, FrontResults) else speeds

    def fmt(e):
        if isinstance(e, Estimate):
            return f"{e.mean:.3f} +- {e.sem:.2g}" if np.isfinite(e.sem) else f"{e.mean:.3f}"
        return f"{e:.3f}"

    rows = [("definition", "V_cm", "V_br", "V_edge", "V_br/V_cm")]
    for n, d in sp.items():
        rows.append((n, fmt(d["V_cm"]), fmt(d["V_br"]), fmt(d["V_edge"]), fmt(d["ratio"])))
    w = [max(len(r[i]) for r in rows) for i in range(5)]
    return "\n".join("  ".join(c.ljust(w[i]) for i, c in enumerate(r)).rstrip() for r in rows)


# ----------------------------------------------------------------------------- compaction
@dataclass
class CompactionResults:
    time: np.ndarray
    """(F,) [time]"""
    behind_front: np.ndarray
    """(F,) mean eta of the bins between the intruder and the leading edge (nan where the
    front is not inside the box or the region holds no bin)"""
    after_reflection: np.ndarray
    """(F,) mean eta between the intruder and the far wall, for t >= t_reflection (nan
    before)"""
    peak: np.ndarray
    """(F,) largest bin eta right of the intruder (bin-width dependent)"""
    t_reflection: float
    """first time the leading edge reaches the far wall [time] (nan: never)"""
    behind_mean: Estimate
    """time mean of behind_front over the fit window (blocking sem, few frames: rough)"""
    after_mean: Estimate
    """time mean of after_reflection over t >= t_reflection + settle"""
    initial: float
    """mean eta right of the intruder in the first frame"""


def compaction(profiles: ProfileResults, front: FrontResults, definition: str | None = None,
               intruder_radius: float = 2.0, margin: float = 2.5, settle: float = 0.0
               ) -> CompactionResults:
    """Packing fraction behind the front and after its reflection (module doc). Bins count if
    they lie wholly right of x_I + R_0 + ``margin`` and left of leading - ``margin`` (behind
    the front) or lx - ``margin`` (after the reflection; the wall's layering is left out)
    [R_s]. ``definition``: whose leading edge (default the half-peak edge ``edge>0.5`` if
    computed, else the first). The reflection time is the first frame where that leading
    edge passes lx - margin - one bin or, if earlier, where the momentum the fluid carries
    peaks (inside the series: the far wall starts taking it back); ``settle`` [time] after
    it the after-reflection mean starts."""
    if not np.all(np.isfinite(profiles.packing)):
        raise ValueError("the profiles hold no packing fraction (frames without radii)")
    names = list(front.series)
    if definition is None:
        definition = "edge>0.5" if "edge>0.5" in names else names[0]
    lead = front.series[definition]["leading"]
    c = profiles.centres
    half = 0.5 * (c[1] - c[0]) if len(c) > 1 else 0.5 * profiles.lx
    lx = profiles.lx
    xi = profiles.intruder_x
    n = len(profiles.time)
    behind, after, peak = (np.full(n, np.nan) for _ in range(3))
    # the reflection: the leading edge reaches the far wall, or (whichever is first) the
    # momentum the fluid carries peaks (the wall starts taking it back)
    reached = np.flatnonzero(np.isfinite(lead) & (lead >= lx - margin - 2 * half))
    carried = profiles.momentum.sum(axis=1)
    k_peak = int(np.argmax(carried))
    cands = ([profiles.time[reached[0]]] if len(reached) else []) + (
        [profiles.time[k_peak]] if 0 < k_peak < n - 1 else [])
    t_ref = float(min(cands)) if cands else float("nan")
    for k in range(n):
        x0 = (xi[k] if np.isfinite(xi[k]) else 0.0) + intruder_radius + margin
        eta = profiles.packing[k]
        right = (c - half) >= x0
        inner = right & ((c + half) <= lx - margin)
        if inner.any():
            peak[k] = float(eta[inner].max())
        if np.isfinite(lead[k]) and lead[k] < lx - margin:
            sel = right & ((c + half) <= lead[k] - margin)
            if sel.any():
                behind[k] = float(eta[sel].mean())
        if np.isfinite(t_ref) and profiles.time[k] >= t_ref:
            sel = right & ((c + half) <= lx - margin)
            if sel.any():
                after[k] = float(eta[sel].mean())
    win = _in_window(profiles.time, front.window)
    late = np.isfinite(t_ref) & (profiles.time >= t_ref + settle)
    k0 = 0
    x0 = (xi[k0] if np.isfinite(xi[k0]) else 0.0) + intruder_radius + margin
    init_sel = ((c - half) >= x0) & ((c + half) <= lx - margin)
    initial = float(profiles.packing[k0][init_sel].mean()) if init_sel.any() else float("nan")
    return CompactionResults(profiles.time, behind, after, peak, t_ref,
                             mean_sem(behind[win], min_blocks=4),
                             mean_sem(after[late], min_blocks=4), initial)
