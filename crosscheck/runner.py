"""Run the soft-disk counterpart of an evmd state in LAMMPS: in-process or under mpiexec.

Both paths run the same input (lammps_inputs/disks.in) with the same -var settings and write
the same files into the work directory:

* ``start.data`` (the evmd start state), ``obs.txt`` (fix ave/time: temperature, per-species
  temperatures, momentum, intruder position/velocity), ``traj.dump`` (optional frames),
  ``profile.txt`` (optional x-momentum per bin), ``log.lammps``.

In-process (``nprocs=None``): the lammps Python module runs ``run M pre no post no`` chunks and
evmd's kick law (crosscheck.driving) is applied to the velocities between chunks.
MPI (``nprocs=K``): ``mpiexec -n K`` on the wheel's binary with lammps_inputs/run.in; Python
cannot act between steps there, so the driving is "none" or "langevin".
"""

from __future__ import annotations

import math
import subprocess
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from crosscheck import lammps_env
from crosscheck.contact import ContactModel
from crosscheck.datafile import state_variables, write_data
from crosscheck.driving import KickLaw
from evmd.model.state import State

DRIVINGS = ("none", "kicks", "langevin")
OBS_COLUMNS = ("temperature", "temperature_small", "temperature_big", "momentum_x",
               "momentum_z", "intruder_x", "intruder_z", "intruder_vx", "intruder_vz")


class LammpsRunError(RuntimeError):
    """LAMMPS stopped with an error (the message quotes it)."""


@dataclass
class LammpsJob:
    """One LAMMPS run of an evmd state.

    state: start state (evmd); contact: stiffness/time step; friction gamma [1/time];
    wall_restitution (1: wall/reflect, < 1: wall/gran); force F on the intruder [m_s R_s/time^2];
    driving: "none" | "kicks" (evmd's law, needs ``kicks``) | "langevin" (bath at
    ``bath_temperature`` with damp 1/friction); sample/frame/profile intervals [time]
    (0: off for frames and profiles); chunk_steps: steps between kicks.
    """

    state: State
    contact: ContactModel
    friction: float = 0.0
    wall_restitution: float = 1.0
    force: float = 0.0
    driving: str = "none"
    kicks: KickLaw | None = None
    bath_temperature: float = 0.0
    seed: int = 0
    sample_interval: float = 0.1
    frame_interval: float = 0.0
    profile_interval: float = 0.0
    profile_bins: int = 50
    chunk_steps: int = 100

    def __post_init__(self):
        if self.driving not in DRIVINGS:
            raise ValueError(f"driving = {self.driving!r} unknown; allowed: {', '.join(DRIVINGS)}")
        if self.driving == "kicks" and self.kicks is None:
            raise ValueError("driving = 'kicks' needs a KickLaw (kicks=...)")
        if self.driving == "langevin" and not (self.friction > 0 and self.bath_temperature > 0):
            raise ValueError(f"driving = 'langevin' needs friction > 0 and bath_temperature > 0, "
                             f"got {self.friction}, {self.bath_temperature}")
        if int(self.chunk_steps) < 1:
            raise ValueError(f"chunk_steps = {self.chunk_steps}; allowed: an integer >= 1")

    def every(self, interval: float) -> int:
        """Steps between outputs for an interval [time] (0: off)."""
        if interval <= 0:
            return 0
        return max(1, int(round(interval / self.contact.dt)))

    def variables(self, workdir: Path) -> dict:
        v = state_variables(self.state)
        v.update(data=workdir / "start.data", kn=self.contact.kn, eps=self.contact.eps,
                 wall_eps=self.wall_restitution, dt=self.contact.dt, gamma=self.friction,
                 bath=int(self.driving == "langevin"), tbath=self.bath_temperature or 1.0,
                 seed=1 + (int(self.seed) % 900_000_000), force=self.force,
                 obs_file=workdir / "obs.txt", obs_every=self.every(self.sample_interval),
                 dump_file=workdir / "traj.dump", dump_every=self.every(self.frame_interval),
                 prof_file=workdir / "profile.txt", prof_every=self.every(self.profile_interval),
                 prof_bins=self.profile_bins)
        return v


@dataclass
class LammpsResult:
    """What a run left behind: observables (evmd's names, ``time`` from t0 = state.time),
    file paths, cost."""

    observables: dict
    workdir: Path
    steps: int
    wall_seconds: float
    mode: str
    nprocs: int
    contact: ContactModel
    kicks: int = 0
    info: dict = field(default_factory=dict)

    @property
    def dump(self) -> Path:
        return self.workdir / "traj.dump"

    @property
    def profile(self) -> Path:
        return self.workdir / "profile.txt"


def _cmdargs(variables: dict) -> list[str]:
    args = []
    for k, v in variables.items():
        args += ["-var", k, str(v)]
    return args


def read_observables(path, dt: float, t0: float = 0.0) -> dict:
    """obs.txt (fix ave/time) -> dict of float64 arrays named as evmd.operations.sampler."""
    a = np.loadtxt(path, comments="#", ndmin=2)
    if a.shape[1] != 1 + len(OBS_COLUMNS):
        raise LammpsRunError(f"{path}: {a.shape[1]} columns, expected {1 + len(OBS_COLUMNS)}")
    # restarts of fix ave/time repeat a step; keep the first line of each step
    _, first = np.unique(a[:, 0], return_index=True)
    a = a[np.sort(first)]
    out = {"step": a[:, 0], "time": t0 + a[:, 0] * dt}
    for k, name in enumerate(OBS_COLUMNS):
        out[name] = a[:, k + 1]
    return out


def run(job: LammpsJob, duration: float, workdir, nprocs: int | None = None,
        inputs=None) -> LammpsResult:
    """Run ``job`` for ``duration`` [time] in ``workdir``; nprocs=None: in-process (serial,
    kicks possible), nprocs=K: ``mpiexec -n K`` on the wheel's binary."""
    workdir = Path(workdir).resolve()
    inputs = (Path(inputs) if inputs is not None else lammps_env.input_dir()).resolve()
    for p in (workdir, inputs):
        if any(c.isspace() for c in str(p)):
            raise ValueError(f"path {str(p)!r} contains whitespace, which LAMMPS variables "
                             f"cannot carry; use another directory")
    workdir.mkdir(parents=True, exist_ok=True)
    for name in ("obs.txt", "traj.dump", "profile.txt"):
        (workdir / name).unlink(missing_ok=True)
    write_data(job.state, workdir / "start.data")
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration = {duration}; allowed: a finite number > 0")
    if nprocs is None:
        return _run_inprocess(job, duration, workdir, inputs)
    if job.driving == "kicks":
        raise ValueError("evmd's kicks are applied from Python between chunks and need the "
                         "in-process runner (nprocs=None); under mpiexec use driving='langevin'")
    return _run_mpi(job, duration, workdir, inputs, int(nprocs))


def _run_inprocess(job, duration, workdir, inputs):
    chunk = int(job.chunk_steps)
    n_chunks = int(math.ceil(job.contact.steps(duration) / chunk))
    nsteps = n_chunks * chunk
    lmp = lammps_env.new_lammps(_cmdargs(job.variables(workdir)) +
                                ["-log", str(workdir / "log.lammps")])
    n_kicks = 0
    try:
        try:
            lmp.file(str(inputs / "disks.in"))
            lmp.command("run 0 post no")
            rng = np.random.default_rng(np.random.SeedSequence(int(job.seed)))
            tau = chunk * job.contact.dt
            kicking = job.driving == "kicks" and job.kicks.kind != "none"
            t0 = _time.perf_counter()
            for _ in range(n_chunks):
                lmp.command(f"run {chunk} pre no post no")
                if kicking:
                    n_kicks += _kick(lmp, job, tau, rng)
            wall = _time.perf_counter() - t0
        except Exception as exc:  # the lammps module raises bare Exception
            raise LammpsRunError(f"LAMMPS failed in {workdir}: {exc}") from None
    finally:
        lmp.close()
    obs = read_observables(workdir / "obs.txt", job.contact.dt, job.state.time)
    return LammpsResult(obs, workdir, nsteps, wall, "inprocess", 1, job.contact, n_kicks)


def _kick(lmp, job, tau, rng) -> int:
    """Apply one chunk's kicks to LAMMPS's velocities (views into its memory)."""
    ids = lmp.numpy.extract_atom("id")
    order = ids - 1
    v = lmp.numpy.extract_atom("v")
    m = lmp.numpy.extract_atom("rmass")
    st = job.state
    if job.kicks.kind == "pair":
        pos = np.empty((st.n, 2))
        pos[order] = lmp.numpy.extract_atom("x")[:, :2]
        # LAMMPS keeps periodic coordinates in the box, as evmd does
        dp, n = job.kicks.impulses(tau, pos, st.radii, st.box, rng)
    else:
        dp, n = job.kicks.impulses(tau, None, st.radii, st.box, rng)
    v[:, :2] += dp[order] / m[:, None]
    return n


def _run_mpi(job, duration, workdir, inputs, nprocs):
    nsteps = job.contact.steps(duration)
    variables = job.variables(workdir)
    variables.update(nsteps=nsteps, inputs=inputs)
    argv = lammps_env.mpi_command(nprocs, "-nocite", "-in", inputs / "run.in",
                                  "-log", workdir / "log.lammps", "-screen", "none",
                                  *_cmdargs(variables))
    t0 = _time.perf_counter()
    proc = subprocess.run(argv, cwd=workdir, env=lammps_env.subprocess_env(),
                          capture_output=True, text=True)
    wall = _time.perf_counter() - t0
    if proc.returncode != 0:
        log = (workdir / "log.lammps")
        tail = log.read_text().splitlines()[-5:] if log.exists() else []
        raise LammpsRunError(f"mpiexec LAMMPS failed (exit {proc.returncode}) in {workdir}: "
                             + " | ".join(tail + proc.stderr.splitlines()[-3:]))
    obs = read_observables(workdir / "obs.txt", job.contact.dt, job.state.time)
    return LammpsResult(obs, workdir, nsteps, wall, "mpi", nprocs, job.contact, 0,
                        {"loop_seconds": _loop_time(workdir / "log.lammps")})


def _loop_time(log: Path) -> float:
    for line in log.read_text().splitlines():
        if line.startswith("Loop time of"):
            return float(line.split()[3])
    return float("nan")
