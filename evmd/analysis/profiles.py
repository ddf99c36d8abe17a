"""Profiles along x of a frame: the z-integrated momentum P_x(x) and the local packing
fraction eta(x), for the momentum front of the paper's Sec. 4.1 (Figs. 1-2).

A frame is the state at one time: positions (N, 2) [R_s] (x, z; wrapped into the box on
periodic axes), velocities (N, 2) [R_s/time], masses (N,) [m_s], radii (N,) [R_s], species
(N,) (0 small, 1 big, 2 intruder) and the box (lx, lz [R_s], periodic_x). ``Frame`` holds
one; ``read_frames(run_dir)`` reads them from a run's trajectory (evmd.io.trajectory).

* momentum profile: the x axis [0, lx) cut into ``bins`` equal bins; P_x(bin) = sum of m v_x
  over the disks whose centre lies in the bin [m_s R_s/time]. It is the z integral of the
  momentum density; the paper's z average is P_x / (lz dx) [m_s/(R_s time)]. The bins sum to
  the total momentum of the disks counted (fluid only by default: the front is the momentum
  the fluid carries; ``include_intruder=True`` counts the intruder too).
* packing profile: eta(bin) = (area of all disks that lies inside the strip of the bin) /
  (lz dx), exact: the area of a disk of radius R centred at c left of the line x = u is
  R^2 [s sqrt(1 - s^2) + arcsin(s) + pi/2], s = clip((u - c)/R, -1, 1); a bin takes the
  difference at its two edges. On a periodic x axis a disk crossing x = 0 or lx counts in
  the bins on both sides (its images at c +- lx). Disks never cross walls, so a uniform
  packing of the whole box gives eta(x) = its packing fraction up to the layering at the
  walls; the bins sum (times lz dx) to the total disk area.

``Profiles(bins).compute(frames)`` does both for a sequence of frames (the freud pattern:
parameters at construction, ``compute``, then ``.results``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from evmd.model.state import INTRUDER


@dataclass
class Frame:
    """The state at one time (see the module doc for units)."""

    time: float
    positions: np.ndarray
    velocities: np.ndarray
    masses: np.ndarray
    radii: np.ndarray
    species: np.ndarray
    lx: float
    lz: float
    periodic_x: bool = False
    image: np.ndarray | None = None

    @property
    def intruder_index(self) -> int:
        idx = np.flatnonzero(np.asarray(self.species) == INTRUDER)
        return int(idx[0]) if len(idx) else -1


def as_frame(frame, lx: float | None = None, lz: float | None = None, radii=None,
             periodic_x: bool = False) -> Frame:
    """A Frame from a Frame or from a tuple (time, positions, velocities, masses, species) as
    crosscheck's readers give them (then ``lx`` is needed; ``radii`` default: nan, so that
    only the momentum profile can be taken)."""
    if isinstance(frame, Frame):
        return frame
    t, pos, vel, m, sp = frame
    if lx is None:
        raise ValueError("lx is needed to make a Frame from a tuple")
    r = np.full(len(m), np.nan) if radii is None else np.asarray(radii, dtype=float)
    return Frame(float(t), np.asarray(pos, float), np.asarray(vel, float), np.asarray(m, float),
                 r, np.asarray(sp), float(lx), float("nan") if lz is None else float(lz),
                 bool(periodic_x))


def read_frames(run_dir, times=None, tolerance: float = 1e-6) -> list[Frame]:
    """Frames of the trajectory of the run in ``run_dir`` (or its run.h5); ``times`` [time]:
    only the frames at these times (each must exist within ``tolerance``, else ValueError
    naming the time and the frame times there are)."""
    import h5py

    from evmd.io.runfile import run_path
    from evmd.io.trajectory import Trajectory

    path = run_path(Path(run_dir))
    with h5py.File(path, "r") as h5:
        traj = Trajectory(h5)
        all_t = traj.part["position/time"][()]
        if times is None:
            ks = range(len(all_t))
        else:
            ks = []
            for t in np.atleast_1d(times):
                k = int(np.argmin(np.abs(all_t - t))) if len(all_t) else -1
                if k < 0 or abs(all_t[k] - t) > tolerance:
                    have = (f"{all_t[0]:.6g} .. {all_t[-1]:.6g}" if len(all_t) else "none")
                    raise ValueError(f"no trajectory frame at time {t!r} in {path} "
                                     f"(frames at {have}); set output.trajectory_interval so "
                                     f"that t is a multiple of it")
                ks.append(k)
        lx, lz = (float(v) for v in traj.edges)
        per_x = traj.boundary[0] == "periodic"
        out = []
        for k in ks:
            f = traj.frame(k)
            out.append(Frame(f["time"], np.asarray(f["position"]), np.asarray(f["velocity"]),
                             traj.mass, traj.radius, traj.species, lx, lz, per_x,
                             np.asarray(f["image"])))
    return out


def _bin_edges(lx: float, bins: int) -> np.ndarray:
    if not (isinstance(bins, (int, np.integer)) and bins >= 1):
        raise ValueError(f"bins = {bins!r} is not allowed; allowed: an integer >= 1")
    if not (np.isfinite(lx) and lx > 0):
        raise ValueError(f"lx = {lx!r} is not allowed; allowed: a finite number > 0 [R_s]")
    return np.linspace(0.0, float(lx), int(bins) + 1)


def momentum_profile(x, vx, masses, lx: float, bins: int, species=None,
                     include_intruder: bool = False):
    """(bin centres [R_s], P_x per bin [m_s R_s/time]): sum of m v_x of the disks whose centre
    lies in each of ``bins`` equal bins of [0, lx). With ``species`` the intruder is left out
    unless ``include_intruder``. Centres outside [0, lx) (round-off at a wall) go to the end
    bins, so the bins sum to the total momentum of the disks counted."""
    edges = _bin_edges(lx, bins)
    x = np.asarray(x, dtype=float)
    w = np.asarray(masses, dtype=float) * np.asarray(vx, dtype=float)
    if species is not None and not include_intruder:
        keep = np.asarray(species) != INTRUDER
        x, w = x[keep], w[keep]
    p, _ = np.histogram(np.clip(x, 0.0, lx * (1 - 1e-15)), bins=edges, weights=w)
    return 0.5 * (edges[1:] + edges[:-1]), p


def _area_left(u, c, r):
    """Area [R_s^2] of the disks (centres c, radii r, shape (n, 1)) left of x = u (shape (k,))."""
    s = np.clip((u[None, :] - c) / r, -1.0, 1.0)
    return r * r * (s * np.sqrt(1.0 - s * s) + np.arcsin(s) + 0.5 * np.pi)


def packing_profile(x, radii, lx: float, lz: float, bins: int, periodic_x: bool = False,
                    species=None, include_intruder: bool = True, chunk: int = 4096):
    """(bin centres [R_s], eta per bin): the exact area of the disks inside each x strip of
    width lx/bins divided by the strip's area lz lx/bins (module doc). The intruder counts
    (it takes space) unless ``include_intruder`` is False and ``species`` is given."""
    edges = _bin_edges(lx, bins)
    if not (np.isfinite(lz) and lz > 0):
        raise ValueError(f"lz = {lz!r} is not allowed; allowed: a finite number > 0 [R_s]")
    x = np.asarray(x, dtype=float)
    r = np.asarray(radii, dtype=float)
    if not np.all(np.isfinite(r) & (r > 0)):
        raise ValueError("radii must be finite and > 0 [R_s] (frames without radii give no "
                         "packing profile)")
    if species is not None and not include_intruder:
        keep = np.asarray(species) != INTRUDER
        x, r = x[keep], r[keep]
    area = np.zeros(len(edges))
    shifts = (-lx, 0.0, lx) if periodic_x else (0.0,)
    for lo in range(0, len(x), chunk):
        c, rr = x[lo:lo + chunk, None], r[lo:lo + chunk, None]
        for sh in shifts:
            cs = c + sh
            if sh != 0.0:  # only disks whose image reaches into [0, lx)
                near = ((cs[:, 0] + rr[:, 0]) > 0) & ((cs[:, 0] - rr[:, 0]) < lx)
                if not near.any():
                    continue
                area += _area_left(edges, cs[near], rr[near]).sum(axis=0)
            else:
                area += _area_left(edges, cs, rr).sum(axis=0)
    strip = lz * (edges[1] - edges[0])
    return 0.5 * (edges[1:] + edges[:-1]), np.diff(area) / strip


@dataclass
class ProfileResults:
    time: np.ndarray
    """(F,) [time]"""
    centres: np.ndarray
    """(B,) bin centres [R_s]"""
    momentum: np.ndarray
    """(F, B) P_x per bin [m_s R_s/time] (fluid only unless include_intruder)"""
    packing: np.ndarray
    """(F, B) eta per bin (nan if the frames carry no radii)"""
    intruder_x: np.ndarray
    """(F,) intruder centre x [R_s] (wrapped), nan without an intruder"""
    intruder_vx: np.ndarray
    """(F,) [R_s/time]"""
    lx: float
    lz: float
    settings: dict = field(default_factory=dict)


class Profiles:
    """P_x(x, t) and eta(x, t) of a sequence of frames (Frame objects, crosscheck tuples with
    ``lx``, or a run directory).

        res = Profiles(bins=50).compute("run_dir").results
        res.momentum[k]   # P_x of frame k per bin; res.packing[k]: eta per bin
    """

    def __init__(self, bins: int = 50, include_intruder: bool = False):
        _bin_edges(1.0, bins)
        self.bins = int(bins)
        self.include_intruder = bool(include_intruder)
        self.results: ProfileResults | None = None

    def compute(self, frames, lx: float | None = None, lz: float | None = None) -> Profiles:
        if isinstance(frames, (str, Path)):
            frames = read_frames(frames)
        fs = [as_frame(f, lx, lz) for f in frames]
        if not fs:
            raise ValueError("no frames to compute profiles of")
        lx0, lz0 = fs[0].lx, fs[0].lz
        ts, mom, pack, xi, vi = [], [], [], [], []
        centres = None
        for f in fs:
            centres, p = momentum_profile(f.positions[:, 0], f.velocities[:, 0], f.masses,
                                          f.lx, self.bins, f.species, self.include_intruder)
            if np.all(np.isfinite(f.radii)) and np.isfinite(f.lz):
                _, eta = packing_profile(f.positions[:, 0], f.radii, f.lx, f.lz, self.bins,
                                         f.periodic_x)
            else:
                eta = np.full(self.bins, np.nan)
            k = f.intruder_index
            ts.append(f.time)
            mom.append(p)
            pack.append(eta)
            xi.append(f.positions[k, 0] if k >= 0 else np.nan)
            vi.append(f.velocities[k, 0] if k >= 0 else np.nan)
        self.results = ProfileResults(np.array(ts), centres, np.array(mom), np.array(pack),
                                      np.array(xi), np.array(vi), lx0, lz0,
                                      {"bins": self.bins, "include_intruder": self.include_intruder})
        return self
