"""Export a run's trajectory to formats other tools read.

LAMMPS text dump (``evmd export DIR --to lammps-dump``), read by OVITO, VMD and MDAnalysis
(format "LAMMPSDUMP"). The simulation plane (x, z) becomes LAMMPS's 2D plane (x, y); the z
column is 0 with box bounds [-0.5, 0.5] (the LAMMPS convention for 2D; MDAnalysis shifts
coordinates to the box origin and so reports z = 0.5). Per frame::

    ITEM: TIMESTEP            step k of the frame (time = k * output.trajectory_interval)
    ITEM: BOX BOUNDS xx yy pp    pp periodic, ff hard walls; bounds 0..lx, 0..lz, -0.5..0.5
    ITEM: ATOMS id type x y z ix iy iz vx vy vz radius mass

``x y`` are wrapped into the box and ``ix iy`` are the periodic image counters
(unwrapped = x + ix * lx); with ``unwrapped=True`` the columns are ``xu yu zu`` instead and the
image counters are left out. id = particle index + 1; type = species + 1 (1 small, 2 big,
3 intruder). Floats are written with 12 significant digits (LAMMPS ``dump_modify format
float %.12g``). A run without trajectory frames exports its final state as one frame (step 0).
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from evmd.io.integrity import verify_segments
from evmd.io.runfile import RunData, RunFileError
from evmd.io.trajectory import Trajectory

FORMATS = ("lammps-dump",)


def _frames(h5, run):
    """(Trajectory-like header, iterator of frames) from a run file."""
    if "particles/all/position/value" in h5:
        traj = Trajectory(h5)
        if len(traj):
            return traj, (traj.frame(k) for k in range(len(traj)))
    st = run.final_state
    if st is None:
        raise RunFileError(f"{run.path} has no trajectory frames and no final state yet "
                           f"(the run is not finished); set output.trajectory_interval")

    class Header:
        edges = np.array([st.box.lx, st.box.lz])
        boundary = ["periodic" if st.box.periodic_x else "none",
                    "periodic" if st.box.periodic_z else "none"]
        species, mass, radius, n = st.species, st.masses, st.radii, st.n

    frame = {"step": 0, "time": st.time, "position": st.positions, "image": st.image,
             "velocity": st.velocities}
    return Header, iter([frame])


def lammps_dump(run_dir, out=None, unwrapped: bool = False) -> tuple[Path, int]:
    """Write the LAMMPS dump of a run (default ``DIR/trajectory.lammpstrj``); returns
    (path, number of frames)."""
    run = RunData(run_dir)
    verify_segments(run.path.parent, run.segments)  # no damaged frame flows into the dump
    out = Path(out) if out is not None else run.path.parent / "trajectory.lammpstrj"
    try:
        h5 = h5py.File(run.path, "r")
    except OSError as exc:
        raise RunFileError(f"{run.path} cannot be read ({exc})") from None
    with h5:
        head, frames = _frames(h5, run)
        n = head.n
        bounds = " ".join("pp" if b == "periodic" else "ff" for b in head.boundary) + " pp"
        box = (f"ITEM: BOX BOUNDS {bounds}\n0 {head.edges[0]:.12g}\n0 {head.edges[1]:.12g}\n"
               f"-0.5 0.5\n")
        cols = ("id type xu yu zu" if unwrapped else "id type x y z ix iy iz") + \
            " vx vy vz radius mass"
        ident = np.arange(1, n + 1)
        kind = np.asarray(head.species) + 1
        zero = np.zeros(n)
        count = 0
        with open(out, "w") as fh:
            for fr in frames:
                pos = np.asarray(fr["position"], dtype=float)
                img = np.asarray(fr["image"])
                vel = np.asarray(fr["velocity"], dtype=float)
                if unwrapped:
                    pos = pos + img * head.edges
                    table = [ident, kind, pos[:, 0], pos[:, 1], zero]
                    fmt = "%d %d %.12g %.12g %.12g"
                else:
                    table = [ident, kind, pos[:, 0], pos[:, 1], zero, img[:, 0], img[:, 1], zero]
                    fmt = "%d %d %.12g %.12g %.12g %d %d %d"
                table += [vel[:, 0], vel[:, 1], zero, head.radius, head.mass]
                fmt += " %.12g %.12g %.12g %.12g %.12g"
                fh.write(f"ITEM: TIMESTEP\n{fr['step']}\nITEM: NUMBER OF ATOMS\n{n}\n{box}"
                         f"ITEM: ATOMS {cols}\n")
                # one float64 table: %d of an integral float64 prints the integer exactly
                np.savetxt(fh, np.column_stack(table).astype(np.float64), fmt=fmt)
                count += 1
    return out, count
