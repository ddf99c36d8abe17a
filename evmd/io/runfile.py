"""HDF5 output of a run: ``DIR/run.h5`` (and ``DIR/trajectory/`` with trajectory frames).

Layout of run.h5
----------------
/ (attrs)            format = "evmd-run", version, config (JSON of the resolved config), seed,
                     derived (JSON: box, omega_E, p_dr, cells ...), created, complete (bool),
                     time (simulated time the file reaches) [time], target (end time of the
                     run) [time], wall_seconds, counters (JSON), start_method
/h5md                H5MD 1.1 metadata with the units module (evmd.io.h5md)
/observables/<name>/ H5MD time-dependent elements {step, time, value}, one entry per sample
                     (see evmd.operations.sampler and evmd.io.h5md)
/checkpoint/         everything needed to continue the run bitwise (see evmd.checkpoint)
/final_state/        (complete runs) positions, velocities, radii, masses, species, image,
                     attrs time, lx, lz, boundary
/particles/all/      (with output.trajectory_interval > 0) H5MD trajectory, see evmd.io.trajectory

DIR/run_prev.h5 is the run.h5 the last write replaced (evmd.io.integrity): `evmd resume`
continues from it when run.h5 is damaged. The checkpoint's meta holds the SHA-256 of the
observables, the final state and each trajectory segment; RunData verifies the first two.

Why the file is only ever replaced, never modified: HDF5 files written in place can be left
unreadable by a process killed mid-write (the library's metadata cache is in memory). So the
observables live in memory during a run and at every checkpoint a complete new run.h5 --
observables, checkpoint and the trajectory's index -- is written next to the old one, fsynced
and renamed over it (evmd.io.checkpoint.atomic_h5). At any moment run.h5 is a complete file
whose observables end exactly at its checkpoint; resuming continues from there and appends,
so nothing has to be cut back in the file itself. The cost per checkpoint is writing the
state (~0.3 kB per particle) and the observables so far (~0.2 kB per sample); trajectory
frames are written once, to segment files.
"""

from __future__ import annotations

import datetime
import json
from pathlib import Path

import h5py
import numpy as np

from evmd import __version__
from evmd.config import Config, ConfigError
from evmd.io.checkpoint import (
    CheckpointError,
    atomic_h5,
    check_layout,
    read_checkpoint,
    write_checkpoint,
)
from evmd.io.h5md import read_observables, write_metadata, write_observables
from evmd.io.states import RUN_FILE, RUN_FORMAT, read_state, write_state
from evmd.io.integrity import (
    PREV_FILE,
    DamagedRunError,
    arrays_sha256,
    keep_previous,
    state_arrays,
    verify_segments,
)

FORMAT = RUN_FORMAT


class RunFileError(ValueError):
    """A file is not a readable evmd run (truncated, foreign or missing)."""


class DamagedRunFileError(RunFileError, DamagedRunError):
    """run.h5 (or run_prev.h5) is damaged: truncated, unreadable, or a checksum does not
    match (`evmd resume` then continues from run_prev.h5)."""


def _json(obj):
    return json.dumps(obj, sort_keys=True, default=float)


def _now():
    return datetime.datetime.now(datetime.timezone.utc).isoformat()


class RunFile:
    """Writer of ``DIR/run.h5``: each ``write`` replaces the file atomically by a complete one
    holding the observables so far, a checkpoint and (with a trajectory) its H5MD index."""

    def __init__(self, out_dir, target: float, created: str | None = None,
                 start_method: str = "given", start_time: float = 0.0, history=(),
                 segments=()):
        self.dir = Path(out_dir)
        self.path = self.dir / RUN_FILE
        self.target = float(target)
        self.start_time = float(start_time)
        self.created = created or _now()
        self.start_method = start_method
        self.history = list(history)
        self.segments = [dict(x) for x in segments]  # those the run.h5 on disk refers to
        self.writes = 0

    def write(self, sim, sampler, traj=None, running=None, complete=False):
        """Checkpoint ``sim`` (see Simulation.checkpoint for ``running``) into a new run.h5."""
        segments = traj.seal() if traj is not None else []
        ckpt = sim.checkpoint(running=running)
        arrays = sampler.arrays()
        extra = {"n_samples": sampler.n, "n_frames": traj.n_frames if traj is not None else 0,
                 "segments": segments, "target": self.target, "start_time": self.start_time,
                 "history": self.history, "observables_sha256": arrays_sha256(arrays)}
        final = sim.state if complete else None
        if complete:
            extra["final_state_sha256"] = arrays_sha256(state_arrays(final))
        with atomic_h5(self.path) as h5:
            a = h5.attrs
            a["format"] = FORMAT
            a["version"] = __version__
            a["config"] = sim.config.to_json()
            a["seed"] = sim.seed
            a["spawn_key"] = json.dumps(list(sim.spawn_key))
            a["derived"] = _json(sim.derived.to_dict())
            a["created"] = self.created
            a["written"] = _now()
            a["complete"] = bool(complete)
            a["time"] = sim.time
            a["target"] = self.target
            a["start_method"] = self.start_method
            a["history"] = _json(self.history)
            a["counters"] = _json(sim.counters)
            a["wall_seconds"] = sim.wall_seconds
            write_metadata(h5)
            write_observables(h5.create_group("observables"), arrays, sampler.interval)
            write_checkpoint(h5.create_group("checkpoint"), ckpt, extra)
            if traj is not None:
                traj.write_h5md(h5, sim)
            if complete:
                write_state(h5.create_group("final_state"), final)
            keep_previous(self.path)  # the file replaced below becomes run_prev.h5
        self.segments = segments
        if traj is not None:
            traj.drop_unreferenced()
        self.writes += 1


STOPPED_FILE = "stopped.h5"
"""DIR/stopped.h5: the observables of a run that the dynamics stopped (watchdog, NaN)"""


def write_stopped(out_dir, sim, sampler, error: str) -> Path:
    """Write ``DIR/stopped.h5`` atomically: the observables sampled up to the stop (H5MD
    elements, as in run.h5), the error, the counters and the config. No state: at such a stop
    the particles are not synchronised, and run.h5 keeps the last checkpoint."""
    path = Path(out_dir) / STOPPED_FILE
    arrays = sampler.arrays()
    with atomic_h5(path) as h5:
        a = h5.attrs
        a["format"] = "evmd-stopped"
        a["version"] = __version__
        a["config"] = sim.config.to_json()
        a["error"] = str(error)
        a["counters"] = _json(sim.counters)
        a["written"] = _now()
        write_metadata(h5)
        write_observables(h5.create_group("observables"), arrays, sampler.interval)
    return path


def read_stopped(path) -> tuple[dict, dict]:
    """(observables, attrs) of a stopped.h5 (write_stopped); ``path``: the file or its run
    directory."""
    p = Path(path)
    if p.is_dir():
        p = p / STOPPED_FILE
    with h5py.File(p, "r") as h5:
        return read_observables(h5["observables"]), {k: v for k, v in h5.attrs.items()}


def run_path(path) -> Path:
    """``DIR/run.h5`` for a run directory, the path itself for a file."""
    p = Path(path)
    return p / RUN_FILE if p.is_dir() else p


def _open_error(p, exc):
    return DamagedRunFileError(f"{p} cannot be read as an evmd run ({exc}); the file is "
                               f"truncated or not HDF5{_prev_hint(p)}")


def _prev_hint(p) -> str:
    prev = Path(p).with_name(PREV_FILE)
    return (f" (`evmd resume {Path(p).parent}` continues from the previous checkpoint "
            f"{prev})" if prev.exists() and Path(p).name != PREV_FILE else "")


def _checkpoint_extra(h5, p) -> dict:
    """The run-level values of the checkpoint's meta (segments, checksums), unverified."""
    try:
        meta = h5["checkpoint"].attrs["meta"]
        return json.loads(meta.decode() if isinstance(meta, bytes) else meta).get("extra", {})
    except (KeyError, OSError, ValueError, AttributeError) as exc:
        raise DamagedRunFileError(f"{p}: /checkpoint is damaged ({exc}){_prev_hint(p)}") from None


def _verify(p, part, arrays, want):
    if want is not None and arrays_sha256(arrays) != want:
        raise DamagedRunFileError(f"{p}: {part} is damaged (its SHA-256 does not match the "
                                  f"checkpoint's){_prev_hint(p)}")


def referenced_segments(run_dir) -> list[dict]:
    """Segments run.h5 or run_prev.h5 of ``run_dir`` refer to (unreadable files: none)."""
    out = []
    for name in (RUN_FILE, PREV_FILE):
        try:
            with h5py.File(Path(run_dir) / name, "r") as h5:
                out += list(_checkpoint_extra(h5, name).get("segments", ()))
        except (OSError, RunFileError):
            pass
    return out


class RunData:
    """A run read back from ``DIR/run.h5`` (or a path to the file). Works on runs in progress
    too (their data end at the last checkpoint; ``complete`` is False).

    Attributes:
        observables: dict of 1-D float64 arrays, one value per sample (``time`` [time],
            ``temperature`` [m_s R_s^2/time^2], ``momentum_x`` [m_s R_s/time], ``collisions``,
            ``min_gap``, ``intruder_x`` [R_s], ...; evmd.operations.sampler lists them all)
        config: the resolved Config of the run (its provenance, with the seed)
        derived: dict of the quantities derived from it (``enskog_frequency`` [1/time],
            ``kick_amplitude`` [m_s R_s/time], ``n_particles``, ...)
        counters: dict of event counts at the end (or the last checkpoint)
        final_state: the State at the end, None while the run is incomplete
        complete: whether the run reached its end time; time, target: where it is, where it
            goes [time]
        wall_seconds: [s] inside the event loop; n_frames: trajectory frames stored
        attrs: every attribute of the file's root (version, seed, creation time, ...)
    """

    def __init__(self, path: str | Path):
        p = run_path(path)
        if not p.exists():
            raise RunFileError(f"{p} does not exist")
        try:
            with h5py.File(p, "r") as h5:
                if h5.attrs.get("format") != FORMAT:
                    raise RunFileError(f"{p} is not an evmd run file (format attribute "
                                       f"{h5.attrs.get('format')!r})")
                self.attrs = dict(h5.attrs)
                self.observables = read_observables(h5["observables"])
                self.final_state = read_state(h5["final_state"]) if "final_state" in h5 else None
                self.has_checkpoint = "checkpoint" in h5
                extra = _checkpoint_extra(h5, p) if self.has_checkpoint else {}
                self.segments = list(extra.get("segments", ()))
                self.n_frames = (h5["particles/all/position/value"].shape[0]
                                 if "particles/all/position/value" in h5 else 0)
        except RunFileError:
            raise
        except (OSError, KeyError) as exc:
            raise _open_error(p, exc) from None
        _verify(p, "/observables", self.observables, extra.get("observables_sha256"))
        if self.final_state is not None:
            _verify(p, "/final_state", state_arrays(self.final_state),
                    extra.get("final_state_sha256"))
        self.path = p
        try:
            self.config = Config.from_dict(json.loads(self.attrs["config"]), stored=True)
        except (KeyError, ConfigError, json.JSONDecodeError) as exc:
            raise RunFileError(f"{p}: stored config is unreadable ({exc})") from None
        self.derived = json.loads(self.attrs.get("derived", "{}"))
        self.counters = json.loads(self.attrs.get("counters", "{}"))
        self.wall_seconds = float(self.attrs.get("wall_seconds", np.nan))
        self.complete = bool(self.attrs.get("complete", False))
        self.time = float(self.attrs.get("time", np.nan))
        self.target = float(self.attrs.get("target", np.nan))


def read_resume_point(path) -> tuple[dict, dict, RunData]:
    """(checkpoint dict, observables at the checkpoint, RunData) of ``DIR/run.h5``."""
    run = RunData(path)
    if not run.has_checkpoint:
        raise RunFileError(f"{run.path} holds no checkpoint; it cannot be resumed")
    try:
        with h5py.File(run.path, "r") as h5:
            ckpt = read_checkpoint(h5["checkpoint"])
    except CheckpointError as exc:
        raise DamagedRunFileError(f"{exc}{_prev_hint(run.path)}") from None
    except OSError as exc:
        raise _open_error(run.path, exc) from None
    try:
        check_layout(ckpt)  # before anything in the run directory is touched
    except CheckpointError as exc:
        raise RunFileError(str(exc)) from None
    n = ckpt["extra"]["n_samples"]
    if any(len(v) != n for v in run.observables.values()):
        raise DamagedRunFileError(f"{run.path}: observables do not end at the checkpoint's "
                                  f"sample {n}")
    verify_segments(run.path.parent, ckpt["extra"].get("segments", ()))
    return ckpt, run.observables, run
