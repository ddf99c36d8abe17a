"""LAMMPS output -> the arrays evmd's analysis uses.

Trajectories are read with MDAnalysis (format LAMMPSDUMP, extra columns radius and mass);
positions come back as float32 (MDAnalysis's storage), velocities too. Axes map back to evmd's:
LAMMPS (x, y) -> evmd (x, z). Times are step * dt + t0 (MDAnalysis's own time unit
conversion is bypassed).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np


def read_frames(dump, dt: float, t0: float = 0.0):
    """Frames of a ``dump custom ... id type x y z vx vy vz radius mass`` file: a list of
    (time [time], positions (N, 2) [R_s], velocities (N, 2) [R_s/time], masses (N,), species
    (N,)), atoms in id order (= evmd order)."""
    from crosscheck.lammps_env import require_extra

    require_extra()
    import MDAnalysis as mda

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # MDAnalysis warns about missing topology attributes
        u = mda.Universe(str(dump), format="LAMMPSDUMP", additional_columns=["radius", "mass"],
                         dt=dt)
    order = np.argsort(u.atoms.ids)
    species = u.atoms.types.astype(int)[order] - 1
    frames = []
    for ts in u.trajectory:
        t = t0 + float(ts.data["step"]) * dt
        pos = np.asarray(ts.positions, dtype=float)[order, :2]
        vel = np.asarray(ts.velocities, dtype=float)[order, :2]
        frames.append((t, pos, vel, np.asarray(ts.data["mass"], dtype=float)[order], species))
    return frames


def read_profiles(path, dt: float, t0: float = 0.0):
    """fix ave/chunk output (bin/1d in x, sum of m vx per bin) -> (times, centres as
    fractions of Lx (disks.in bins in reduced units), P (T, B))."""
    times, profiles, centres = [], [], None
    lines = [ln for ln in Path(path).read_text().splitlines() if ln and not ln.startswith("#")]
    k = 0
    while k < len(lines):
        step, nbins = (int(float(v)) for v in lines[k].split()[:2])
        block = np.array([[float(v) for v in ln.split()] for ln in lines[k + 1:k + 1 + nbins]])
        times.append(t0 + step * dt)
        centres = block[:, 1]
        profiles.append(block[:, 3])
        k += 1 + nbins
    return np.array(times), centres, np.array(profiles)
