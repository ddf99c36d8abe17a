"""Run a configuration into an output directory (what `evmd run` does)."""

from __future__ import annotations

from pathlib import Path

from .config import as_config
from .io import RUN_FILE, RunWriter
from .observables import ObservableRecorder
from .progress import ProgressReporter
from .simulation import Simulation


class RunExistsError(FileExistsError):
    """The output directory already holds a run."""


def run(config, out_dir, seed: int | None = None, overwrite: bool = False,
        quiet: bool = True) -> Path:
    """Simulate ``config`` for run.equilibration + run.duration and write ``out_dir/run.h5``.

    Everything is validated and the start state built before any file is touched. Returns the
    path of the run file.
    """
    cfg = as_config(config)
    out = Path(out_dir)
    path = out / RUN_FILE
    if path.exists() and not overwrite:
        raise RunExistsError(f"{out} already holds a run ({path}); use --overwrite to replace it")
    if out.exists() and not out.is_dir():
        raise RunExistsError(f"{out} exists and is not a directory")
    sim = Simulation(cfg, seed=seed)
    out.mkdir(parents=True, exist_ok=True)
    writer = RunWriter(path, sim)
    sim.add_operation(ObservableRecorder(cfg.run.sample_interval, on_sample=[writer.on_sample]))
    t_end = sim.time + cfg.run.equilibration + cfg.run.duration
    try:
        with ProgressReporter(sim.time, t_end, quiet=quiet) as progress:
            sim.run(until=t_end, progress=progress)
    except BaseException:
        writer.close(complete=False)
        raise
    writer.close(complete=True)
    return path
