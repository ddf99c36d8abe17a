"""Run a configuration into an output directory (`evmd run`) and continue one (`evmd resume`).

Operations of a run, in this order (the order matters at common times: the checkpoint is
taken last, after every other operation has acted):
1. TrajectoryWriter (if output.trajectory_interval > 0), frames into DIR/trajectory/;
2. Sampler of the observables at run.sample_interval;
3. Checkpointer at the same times: it writes a checkpoint at the first sample at or after
   each multiple of output.checkpoint_interval (0: none by simulated time), and at the first
   sample after output.checkpoint_wall_seconds of wall time since the last one (0: none by
   wall time).
A checkpoint is also written at the start, at the end, and at the stop of the event loop that
follows SIGINT/SIGTERM/SIGHUP/SIGUSR1/SIGUSR2/SIGXCPU (Simulation.run(graceful=True)).

Checkpoints are taken only at sample times, which are stops of the event loop in any case:
taking one adds no epoch boundary (run() rebases at every stop, which rounds), so a run with
checkpoints is bitwise the run without them, and resuming at a checkpoint replays the same
stops. See docs/robustness.md.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import math
import os
import shutil
import sys
from pathlib import Path

from evmd import __version__
from evmd.config import Config, ConfigError, as_config, check_run_plan
from evmd.interrupt import Interrupted
from evmd.io.checkpoint import (
    check_writable_dir,
    os_error_text,
    remove_stale_tmp,
    replace_atomically,
)
from evmd.io.integrity import DAMAGED_SUFFIX, PREV_FILE, DamagedRunError
from evmd.io.runfile import (RUN_FILE, STOPPED_FILE, DamagedRunFileError, RunData, RunFile,
                              RunFileError, read_resume_point, referenced_segments,
                              write_stopped)
from evmd.io.trajectory import TRAJ_DIR, TrajectoryWriter, clean_segments, is_segment_file
from evmd.operations.checkpointer import Checkpointer
from evmd.operations.progress import ProgressReporter
from evmd.operations.sampler import Sampler
from evmd.operations.sampler import observables as sample_observables
from evmd.simulation import Simulation, SimulationError


class RunExistsError(FileExistsError):
    """The output directory already holds a run."""


class RunBusyError(RuntimeError):
    """Another evmd process is writing the run directory."""


class RunWriteError(OSError):
    """Writing the run's files failed (disk full, ...); the last checkpoint is intact."""


LOCK_FILE = ".evmd.lock"


@contextlib.contextmanager
def _locked(out: Path):
    """Hold an exclusive lock on ``out`` while writing it: two processes appending to one run
    would interleave its files. flock is released by the kernel when a process dies, so a
    killed run never leaves a stale lock."""
    fd = os.open(out / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RunBusyError(f"{out} is being written by another evmd process; wait for it "
                               f"or stop it first") from None
        except OSError as exc:  # a file system without locks (some network file systems)
            print(f"evmd: note: cannot lock {out} ({exc}); make sure only one evmd process "
                  f"writes it", file=sys.stderr)
        yield
    finally:
        os.close(fd)


def end_time(start: float, cfg: Config) -> float:
    """start + equilibration + duration [time], snapped to the sample grid k * sample_interval
    when within 1e-9 of it: 28 * 0.05 = 1.4000000000000001 > 1.4, and a run should end on its
    last sample (which makes extending it with `evmd resume --until` bitwise, too)."""
    t = start + cfg.run.equilibration + cfg.run.duration
    dt = cfg.run.sample_interval
    k = round(t / dt)
    return k * dt if abs(k * dt - t) <= 1e-9 * max(abs(t), dt) else t


def _check_out_dir(out: Path, overwrite: bool):
    path = out / RUN_FILE
    if out.exists() and not out.is_dir():
        raise RunExistsError(f"{out} exists and is not a directory")
    if not path.exists() and (out / PREV_FILE).exists():
        path = out / PREV_FILE  # run.h5 gone: its previous checkpoint is still a run
    if path.exists() and not overwrite:
        hint = "use --overwrite to replace it"
        try:
            if not RunData(path).complete:
                hint = f"continue it with `evmd resume {out}` or use --overwrite to replace it"
        except RunFileError:
            pass
        raise RunExistsError(f"{out} already holds a run ({path}); {hint}")
    traj = out / TRAJ_DIR
    if not overwrite and traj.is_dir():  # segments of an earlier run whose run.h5 is gone
        old = sorted(p.name for p in traj.iterdir() if is_segment_file(p.name))
        if old:
            raise RunExistsError(f"{traj} holds {len(old)} trajectory file(s) of an earlier run "
                                 f"({old[0]} ...) but no run.h5; move them away or use "
                                 f"--overwrite to delete them")


def _clear_run(out: Path):
    """Remove a previous run's files (only ours) from ``out``."""
    for name in (RUN_FILE, PREV_FILE, STOPPED_FILE):
        (out / name).unlink(missing_ok=True)
        remove_stale_tmp(out, name)
    clean_segments(out, keep=())
    with contextlib.suppress(OSError):  # left alone if it holds anything else
        (out / TRAJ_DIR).rmdir()


def _operations(cfg: Config, out: Path, runfile: RunFile, t_now: float, extra=None,
                observables=None):
    """(operations in their order, the checkpointer) of a run writing ``out``; ``extra``
    and ``observables``: what a checkpoint stored (a resumed run)."""
    traj = None
    ops = []
    if cfg.output.trajectory_interval > 0:
        extra = extra or {}
        traj = TrajectoryWriter(cfg.output.trajectory_interval, out, extra.get("segments", ()),
                                extra.get("n_frames", 0), prev_segments=referenced_segments(out))
        ops.append(traj)
    sampler = Sampler(cfg.run.sample_interval, arrays=observables)
    checkpointer = Checkpointer(runfile, sampler, cfg.run.sample_interval,
                                cfg.output.checkpoint_interval,
                                cfg.output.checkpoint_wall_seconds, t_now, traj)
    return ops + [sampler, checkpointer], checkpointer


def _drive(sim, checkpointer, quiet, progress_interval, stream, first_write=False):
    runfile, traj = checkpointer.runfile, checkpointer.trajectory
    try:
        if first_write:
            checkpointer.write(sim)
        # percentages of the whole run, also when resumed: t = 10.1 / 20 is 50.5%
        with ProgressReporter(runfile.start_time, runfile.target, quiet=quiet,
                              interval=progress_interval, stream=stream,
                              t_now=sim.time) as progress:
            try:
                sim.run(until=runfile.target, progress=progress, graceful=True)
            except Interrupted as exc:  # SIGINT, SIGTERM, SIGUSR1 ...: stopped at a stop
                if exc.at_stop:  # all clocks agree: a checkpoint here adds no epoch boundary
                    checkpointer.write(sim)
                    exc.checkpoint_time = sim.time
                raise
        checkpointer.write(sim, complete=True)
    except BaseException as exc:
        if traj is not None:  # no orphans: segments sealed or merged after the last run.h5
            with contextlib.suppress(OSError):
                traj.abort()
            with contextlib.suppress(OSError):
                clean_segments(runfile.dir, referenced_segments(runfile.dir))
        if isinstance(exc, SimulationError):  # what led to it is what one wants to see
            try:
                where = write_stopped(runfile.dir, sim, checkpointer.sampler, str(exc))
            except OSError:
                raise exc from None
            raise SimulationError(f"{exc}; the observables up to the stop are in {where} "
                                  f"(evmd.io.runfile.read_stopped), run.h5 holds the last "
                                  f"checkpoint") from None
        if isinstance(exc, OSError):
            raise RunWriteError(f"writing {runfile.dir} failed ({os_error_text(exc)}"
                                f"{_space_needed(exc, sim, runfile, traj)}); run.h5 holds the "
                                f"last checkpoint: fix the cause and continue with "
                                f"`evmd resume {runfile.dir}`") from None
        raise
    return runfile.path


def _space_needed(exc: OSError, sim, runfile, traj) -> str:
    """For a full disk: what the rest of the run needs (its trajectory frames from the last
    checkpoint on, and run.h5 twice: the new file and the previous one it replaces)."""
    if exc.errno not in (errno.ENOSPC, errno.EDQUOT):
        return ""
    try:
        run_h5 = runfile.path.stat().st_size
    except OSError:
        run_h5 = 0
    try:
        t_from = RunData(runfile.path).time if run_h5 else runfile.start_time
    except (RunFileError, DamagedRunError):
        t_from = runfile.start_time
    frames = 0
    if traj is not None:
        frames = (math.floor(runfile.target / traj.interval + 1e-9)
                  - math.ceil(t_from / traj.interval - 1e-9) + 1) * (48 * sim.n + 16)
    need = frames + 2 * max(run_h5, 1 << 20)
    return (f"; the rest of the run needs about {need / 1e6:.3g} MB in {runfile.dir} "
            f"(trajectory {frames / 1e6:.3g} MB, run.h5 2 x {max(run_h5, 1 << 20) / 1e6:.3g} MB)")


def run(config, out_dir, seed: int | None = None, overwrite: bool = False,
        quiet: bool = True, progress_interval: float = 30.0, stream=None) -> Path:
    """Simulate ``config`` for run.equilibration + run.duration and write ``out_dir/run.h5``.

    config: a Config, a dict in the TOML layout, or the path of a TOML file.
    out_dir: the run directory (made if missing; run.h5, checkpoints and a lock file go there).
    seed: overrides run.seed (the run is a pure function of config and seed).
    overwrite: replace a run already in out_dir (else RunExistsError).
    quiet: no progress output; progress_interval [s]: wall time between status lines when
    not on a terminal; stream: where progress goes (default stderr).

    Everything is validated and the start state built before any file is touched. Returns the
    path of the run file; read it with ``RunData(out_dir)``.
    """
    cfg = as_config(config)
    check_run_plan(cfg)
    _check_progress_interval(progress_interval)
    out = Path(out_dir)
    _check_out_dir(out, overwrite)
    check_writable_dir(out, "--out")
    sim = Simulation(cfg, seed=seed)  # the start state, [system] initial included, is checked here
    made = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        return _run_locked(out, cfg, sim, overwrite, quiet, progress_interval, stream)
    except BaseException:
        if made and not (out / RUN_FILE).exists():  # nothing of the run was written: no trace
            with contextlib.suppress(OSError):
                (out / LOCK_FILE).unlink(missing_ok=True)
                out.rmdir()
        raise


def _check_progress_interval(value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ConfigError(f"--progress-every = {value!r} is not allowed; allowed: a number of "
                          f"seconds >= 0")


def _run_locked(out, cfg, sim, overwrite, quiet, progress_interval, stream):
    with _locked(out):
        _check_out_dir(out, overwrite)  # again, now that no other process can write here
        _clear_run(out)  # only an old run's files, and only with --overwrite (or leftovers)
        t_end = end_time(sim.time, cfg)
        runfile = RunFile(out, t_end, start_method=sim.start_meta.get("start", "given"),
                          start_time=sim.time)
        ops, checkpointer = _operations(cfg, out, runfile, sim.time)
        for op in ops:
            sim.add_operation(op)
        return _drive(sim, checkpointer, quiet, progress_interval, stream, first_write=True)


def resume(out_dir, until: float | None = None, quiet: bool = True,
           progress_interval: float = 30.0, stream=None) -> Path:
    """Continue the run in ``out_dir`` from its checkpoint to its end time, or to ``until``
    [time] (a longer run: run.duration is raised accordingly). The result equals, bitwise, the
    run made without interruption (see docs/robustness.md for the one exception: extending a
    finished run whose end is not a sample time)."""
    _check_progress_interval(progress_interval)
    out = Path(out_dir)
    try:
        RunData(out)  # a clear error for a missing or foreign run, before creating the lock
    except DamagedRunError:
        if not (out / PREV_FILE).exists():
            raise
    check_writable_dir(out, "run directory")
    with _locked(out):
        return _resume_locked(out, until, quiet, progress_interval, stream)


def _resume_point(out: Path):
    """read_resume_point of run.h5, or, when run.h5 is damaged (truncated, a checksum, a
    segment it needs), of run_prev.h5: then run_prev.h5 becomes run.h5 (the damaged file is
    kept as run.h5.damaged) and a warning says so."""
    try:
        return read_resume_point(out)
    except DamagedRunError as exc:
        prev = out / PREV_FILE
        if not prev.exists():
            raise
        try:
            ckpt, _, _ = read_resume_point(prev)
        except (DamagedRunError, RunFileError) as exc2:
            raise DamagedRunFileError(f"{exc}; the previous checkpoint is damaged too "
                                      f"({exc2})") from None
        damaged = out / (RUN_FILE + DAMAGED_SUFFIX)
        if (out / RUN_FILE).exists():
            os.replace(out / RUN_FILE, damaged)
        tmp = out / f".{RUN_FILE}.{os.getpid()}.tmp"
        shutil.copyfile(prev, tmp)  # a copy: run_prev.h5 stays as it is
        replace_atomically(tmp, out / RUN_FILE)
        print(f"evmd: warning: {exc}; continuing from the previous checkpoint {prev} at "
              f"t = {float(ckpt['time']):.6g}" + (f" (the damaged file is kept as {damaged})"
                                                   if damaged.exists() else ""),
              file=sys.stderr)
        return read_resume_point(out)


def _upgrade_operations(stored: list) -> list:
    """The operations of a checkpoint in today's terms: evmd before 0.2 stored one
    ObservableLog that also wrote the checkpoints; its schedule is that of a Sampler followed
    by a Checkpointer."""
    out = []
    for rec in stored:
        if rec["type"] == "ObservableLog":
            out += [dict(rec, type="Sampler"), dict(rec, type="Checkpointer")]
        else:
            out.append(rec)
    return out


def _resume_locked(out, until, quiet, progress_interval, stream):
    ckpt, observables, old = _resume_point(out)
    ckpt["operations"] = _upgrade_operations(ckpt["operations"])
    extra = ckpt["extra"]
    cfg = Config.from_dict(json.loads(ckpt["config"]), stored=True)
    t_ckpt = float(ckpt["time"])
    start = float(extra["start_time"])
    target = float(extra["target"])
    if until is not None:
        until = float(until)
        if not (math.isfinite(until) and until >= t_ckpt):
            raise ConfigError(f"--until = {until} is not allowed; allowed: a time >= the "
                              f"checkpoint's time {t_ckpt:.12g}")
        cfg = cfg.replace(run={"duration": until - start - cfg.run.equilibration})
        target = end_time(start, cfg)
    if ckpt["version"] != __version__:
        print(f"evmd: warning: checkpoint written by evmd {ckpt['version']}, this is evmd "
              f"{__version__}; bitwise continuation is not guaranteed", file=sys.stderr)
    if old.complete and target <= t_ckpt:
        return old.path
    t_obs = observables.get("time", ())
    if old.complete and not (len(t_obs) and t_obs[-1] == t_ckpt):
        print(f"evmd: warning: the run ended at t = {t_ckpt:.12g}, between two samples; the "
              f"extension continues it exactly but is not bitwise the run made to "
              f"{target:.12g} at once (one more epoch boundary)", file=sys.stderr)
    remove_stale_tmp(out, RUN_FILE)
    remove_stale_tmp(out, PREV_FILE)
    clean_segments(out, referenced_segments(out))  # run_prev.h5's segments are kept too
    history = list(extra.get("history", ())) + [{"resumed_at_time": t_ckpt,
                                                  "target": target, "version": __version__}]
    runfile = RunFile(out, target, created=old.attrs.get("created"),
                      start_method=str(old.attrs.get("start_method", "given")),
                      start_time=start, history=history, segments=extra["segments"])
    ops, checkpointer = _operations(cfg, out, runfile, t_ckpt, extra, observables)
    sim = Simulation.from_checkpoint(ckpt, operations=ops, config=cfg)
    fields = set(sample_observables(sim))  # sampling only reads the state
    if observables and fields != set(observables):
        raise RunFileError(f"{old.path}: the stored observables ({', '.join(sorted(observables))}) "
                           f"are not the ones this evmd samples ({', '.join(sorted(fields))}); "
                           f"the run was written by another evmd version")
    return _drive(sim, checkpointer, quiet, progress_interval, stream)
