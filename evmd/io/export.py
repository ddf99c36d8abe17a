"""Export a run's trajectory to formats other tools read: ``evmd export DIR --to FORMAT``.

Steps and times (both formats). A frame at time t [time] gets the integer step
round(t / dt), with ``dt`` the ``--dt`` option, by default output.trajectory_interval (the
run's frame interval; run.sample_interval for a run without trajectory frames, whose final
state is exported as the one frame). A ``dt`` of which some frame time is not a multiple
(to 1e-9 relative) is refused: the step would not give the time back. The time of a frame
is then step * dt, and that is the ``dt`` to give a reader::

    import MDAnalysis as mda
    u = mda.Universe("trajectory.lammpstrj", format="LAMMPSDUMP", dt=DT)  # ts.time = t
    with gsd.hoomd.open("trajectory.gsd") as f:                          # or the log entry
        t = f[k].configuration.step * DT                                 # evmd/time

``evmd export`` prints the dt it used.

LAMMPS text dump (``--to lammps-dump``, default ``DIR/trajectory.lammpstrj``), read by OVITO,
VMD and MDAnalysis (format "LAMMPSDUMP"). The simulation plane (x, z) becomes LAMMPS's 2D
plane (x, y); the z column is 0 with box bounds [-0.5, 0.5] (the LAMMPS convention for 2D;
MDAnalysis shifts coordinates to the box origin and so reports z = 0.5). Per frame::

    ITEM: TIME                (only with --time) t [time], as LAMMPS's dump_modify time yes
    ITEM: TIMESTEP            round(t / dt)
    ITEM: BOX BOUNDS xx yy pp    pp periodic, ff hard walls; bounds 0..lx, 0..lz, -0.5..0.5
    ITEM: ATOMS id type x y z ix iy iz vx vy vz radius mass

``ITEM: TIME`` lets OVITO show the simulated time; MDAnalysis (2.11) cannot parse a dump
with it, so it is off by default. ``x y`` are wrapped into the box and ``ix iy`` are the
periodic image counters (unwrapped = x + ix * lx); with ``unwrapped=True`` the columns are
``xu yu zu`` instead and the image counters are left out. id = particle index + 1; type =
species + 1 (1 small, 2 big, 3 intruder). Floats are written with 12 significant digits
(LAMMPS ``dump_modify format float %.12g``).

GSD (``--to gsd``, default ``DIR/trajectory.gsd``, the ``gsd`` package's hoomd schema), read
by HOOMD-blue, freud, OVITO and MDAnalysis. Per frame: configuration/step = round(t / dt),
dimensions = 2, box = [lx, lz, 0, 0, 0, 0] (Lz = 0: a 2D box); particles N, types
["small", "big", "intruder"], typeid = species, position (x, z, 0), velocity (vx, vz, 0),
image (ix, iz, 0), diameter = 2 * radius, mass; log/evmd/time = [t] (float64). Caveats:

* positions are float32 (the schema's type): about 7 significant digits, so an absolute
  error up to ~L * 6e-8 [R_s] (the run file keeps float64);
* positions are relative to the box centre, in [-L/2, L/2) as GSD and HOOMD expect
  (evmd's are in [0, L)): x_gsd = x - lx / 2, y_gsd = z - lz / 2;
* a GSD box is periodic along every axis: hard walls (boundary "walls" in z) are not
  represented; the wall axis is written as a periodic axis of length lz with the walls at
  y = -lz/2 and lz/2 and image 0, so a reader that computes periodic distances (freud
  neighbour queries, HOOMD itself) sees pairs across the walls that evmd does not have.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from evmd.config import ConfigError
from evmd.io.runfile import RunData, RunFileError
from evmd.io.trajectory import Trajectory

FORMATS = ("lammps-dump", "gsd")
GSD_TYPES = ["small", "big", "intruder"]  # typeid = species (evmd.model.state)


def _frames(h5, run):
    """(Trajectory-like header, iterator of frames, their times [time], whether they are
    trajectory frames (else the final state)) of a run file."""
    if "particles/all/position/value" in h5:
        traj = Trajectory(h5)
        if len(traj):
            times = h5["particles/all/position/time"][()]
            return traj, (traj.frame(k) for k in range(len(traj))), times, True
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
    return Header, iter([frame]), [float(st.time)], False


def default_dt(run, final_time=None) -> float:
    """The dt of round(t / dt) [time]: output.trajectory_interval; for a run exported as its
    final state (``final_time``: no trajectory frames) run.sample_interval if the final time
    is a multiple of it, else the final time itself (step 1)."""
    interval = float(run.config.output.trajectory_interval)
    if final_time is None and interval > 0:
        return interval
    si = float(run.config.run.sample_interval)
    t = float(final_time or 0.0)
    return si if abs(round(t / si) * si - t) <= 1e-9 * max(abs(t), si) or t <= 0 else t


def _check_dt(dt) -> float:
    try:
        value = float(dt)
    except (TypeError, ValueError):
        value = float("nan")
    if not (np.isfinite(value) and value > 0):
        raise ConfigError(f"--dt = {dt!r} is not allowed; allowed: a finite time > 0")
    return value


def step_of(t: float, dt: float) -> int:
    """round(t / dt), refused (ConfigError) if t is not a multiple of dt to 1e-9 relative."""
    step = round(t / dt)
    if abs(step * dt - t) > 1e-9 * max(abs(t), dt):
        raise ConfigError(f"--dt = {dt!r}: the frame at t = {t!r} is not at a multiple of it "
                          f"(t / dt = {t / dt!r}); allowed: a dt that divides every frame time "
                          f"(the default, output.trajectory_interval, does)")
    return step


class _Export:
    """An open run file with its frames, for the writers below."""

    def __init__(self, run_dir, dt, suffix, out):
        self.run = RunData(run_dir)
        self.dt = None if dt is None else _check_dt(dt)
        self.out = Path(out) if out is not None else self.run.path.parent / suffix
        try:
            self.h5 = h5py.File(self.run.path, "r")
        except OSError as exc:
            raise RunFileError(f"{self.run.path} cannot be read ({exc})") from None

    def __enter__(self):
        try:
            self.head, self.frames, times, traj = _frames(self.h5, self.run)
            if self.dt is None:
                self.dt = default_dt(self.run, None if traj else times[0])
            for t in times:  # refuse a dt before anything is written
                step_of(float(t), self.dt)
        except BaseException:
            self.h5.close()
            raise
        return self

    def __exit__(self, *exc):
        self.h5.close()
        return False


def lammps_dump(run_dir, out=None, unwrapped: bool = False, dt: float | None = None,
                time: bool = False) -> tuple[Path, int]:
    """Write the LAMMPS dump of a run (default ``DIR/trajectory.lammpstrj``): TIMESTEP =
    round(t / dt) (dt [time] default: see ``default_dt``), with ``time`` an ``ITEM: TIME``
    line per frame. Returns (path, number of frames)."""
    path, count, _ = export(run_dir, "lammps-dump", out, dt=dt, unwrapped=unwrapped, time=time)
    return path, count


def _write_lammps(ex, unwrapped, time) -> int:
    """The dump of ``ex``'s frames into ex.out; returns the number of frames."""
    head, dt = ex.head, ex.dt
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
    with open(ex.out, "w") as fh:
        for fr in ex.frames:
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
            t = float(fr["time"])
            stamp = f"ITEM: TIME\n{t!r}\n" if time else ""
            fh.write(f"{stamp}ITEM: TIMESTEP\n{step_of(t, dt)}\nITEM: NUMBER OF ATOMS\n"
                     f"{n}\n{box}ITEM: ATOMS {cols}\n")
            # one float64 table: %d of an integral float64 prints the integer exactly
            np.savetxt(fh, np.column_stack(table).astype(np.float64), fmt=fmt)
            count += 1
    return count


def gsd_frame(head, fr, step: int):
    """One gsd.hoomd.Frame of an evmd frame (see the module docstring for the conventions)."""
    import gsd.hoomd

    n = head.n
    edges = np.asarray(head.edges, dtype=np.float64)
    periodic = np.array([b == "periodic" for b in head.boundary])
    box32 = edges.astype(np.float32)
    pos = np.zeros((n, 3), dtype=np.float32)
    pos[:, :2] = np.asarray(fr["position"], dtype=np.float64) - edges / 2
    img = np.zeros((n, 3), dtype=np.int32)
    img[:, :2] = np.asarray(fr["image"])
    for k in range(2):  # float32 rounding can land on +L/2: wrap into [-L/2, L/2)
        if periodic[k]:
            over = pos[:, k] >= box32[k] / 2
            pos[over, k] -= box32[k]
            img[over, k] += 1
    vel = np.zeros((n, 3), dtype=np.float32)
    vel[:, :2] = np.asarray(fr["velocity"], dtype=np.float64)
    frame = gsd.hoomd.Frame()
    frame.configuration.step = int(step)
    frame.configuration.dimensions = 2
    frame.configuration.box = [float(edges[0]), float(edges[1]), 0.0, 0.0, 0.0, 0.0]
    p = frame.particles
    p.N = n
    p.types = list(GSD_TYPES)
    p.typeid = np.asarray(head.species, dtype=np.uint32)
    p.position = pos
    p.velocity = vel
    p.image = img
    p.diameter = (2.0 * np.asarray(head.radius, dtype=np.float64)).astype(np.float32)
    p.mass = np.asarray(head.mass, dtype=np.float32)
    frame.log["evmd/time"] = np.array([float(fr["time"])], dtype=np.float64)
    return frame


def gsd_export(run_dir, out=None, dt: float | None = None) -> tuple[Path, int]:
    """Write the run's frames as a GSD file (default ``DIR/trajectory.gsd``; conventions and
    caveats in the module docstring). Returns (path, number of frames)."""
    path, count, _ = export(run_dir, "gsd", out, dt=dt)
    return path, count


def _write_gsd(ex) -> int:
    import gsd.hoomd

    count = 0
    with gsd.hoomd.open(str(ex.out), mode="w") as f:
        for fr in ex.frames:
            f.append(gsd_frame(ex.head, fr, step_of(float(fr["time"]), ex.dt)))
            count += 1
    return count


SUFFIX = {"lammps-dump": "trajectory.lammpstrj", "gsd": "trajectory.gsd"}


def export(run_dir, to: str = "lammps-dump", out=None, dt: float | None = None,
           unwrapped: bool = False, time: bool = False) -> tuple[Path, int, float]:
    """``evmd export``: the run's frames in format ``to`` (FORMATS). Returns (path, frames,
    the dt used [time])."""
    if to not in FORMATS:
        raise ConfigError(f"--to = {to!r} is not allowed; allowed: {' | '.join(FORMATS)}")
    if to == "gsd" and (unwrapped or time):
        raise ConfigError("--unwrapped and --time are options of --to lammps-dump; a GSD "
                          "file has images and log/evmd/time")
    with _Export(run_dir, dt, SUFFIX[to], out) as ex:
        n = _write_gsd(ex) if to == "gsd" else _write_lammps(ex, unwrapped, time)
    return ex.out, n, ex.dt
