"""Command line: `evmd run`, `evmd resume`, `evmd summary`, `evmd plot`, `evmd export`,
`evmd campaign ...` (evmd/campaign/cli.py) (and the commands other modules add).

Every user error (bad config value, unknown key, existing output, unreadable file, a run that
stops because the dynamics went wrong) ends with one line on stderr and exit status 2; no
traceback.
"""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path
from typing import Optional

import typer

from evmd.analysis.summary import format_table, summarize
from evmd.config import Config, ConfigError, clip, load_config, to_toml
from evmd.interrupt import Interrupted, raise_on_signals
from evmd.io.checkpoint import CheckpointError, os_error_text
from evmd.io.integrity import DamagedRunError
from evmd.io.runfile import RunData, RunFileError
from evmd.jobs.run import RunBusyError, RunExistsError, RunWriteError
from evmd.jobs.run import resume as resume_run
from evmd.jobs.run import run as run_config
from evmd.kernels._jit import announce_compilation
from evmd.simulation import SimulationError

# no rich markup: help texts hold units and sections in brackets ([time], [packing])
app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode=None,
                  help="Event-driven MD of driven granular hard disks (evmd).")

# OSError: a read-only file system, a full disk, a path through a file, a name too long ...
USER_ERRORS = (ConfigError, RunExistsError, RunFileError, SimulationError, RunBusyError,
               RunWriteError, CheckpointError, DamagedRunError, OSError)


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings as one line, as errors are: `evmd: warning: ...`."""
    typer.echo(f"evmd: warning: {clip(str(message))}", err=True)


@app.callback()
def _cli():
    """Event-driven MD of driven granular hard disks (evmd)."""
    warnings.showwarning = _show_warning


def _warn(summary: dict) -> None:
    """The summary's warning (a large guarded fraction), once, on stderr."""
    if summary.get("warning"):
        typer.echo(f"evmd: warning: {summary['warning']}", err=True)


def _fail(exc) -> None:
    text = os_error_text(exc) if isinstance(exc, OSError) else str(exc)
    typer.echo(f"evmd: error: {clip(text, 1200)}", err=True)
    raise typer.Exit(2)


EXAMPLES = Path(__file__).parent / "examples"
MAIN_JOB = "intruder"
EXAMPLE_NAMES = sorted(p.stem for p in EXAMPLES.glob("*.toml"))
_EXAMPLE_HELP = (f"a built-in example config by name: {', '.join(EXAMPLE_NAMES)} "
                 f"({MAIN_JOB} is the main job)")


def _example(name: str) -> Path:
    path = EXAMPLES / f"{name}.toml"
    if name not in EXAMPLE_NAMES or not path.exists():
        raise ConfigError(f"--example = {name!r} is not allowed; allowed: "
                          f"{', '.join(EXAMPLE_NAMES)}")
    return path


def _job_config(config, example):
    """The config file of `evmd run` and `evmd config`: CONFIG, else --example NAME, else
    the main job (examples/intruder.toml)."""
    if config is not None and example is not None:
        raise ConfigError(f"CONFIG = {config} and --example = {example!r} given; allowed: "
                          f"one of them")
    return config if config is not None else _example(example or MAIN_JOB)


@app.command()
def run(config: Optional[Path] = typer.Argument(
            None, help="TOML config; omitted: the built-in main job (examples/intruder.toml)"),
        example: Optional[str] = typer.Option(None, help=_EXAMPLE_HELP),
        out: Path = typer.Option(Path("evmd-run"), "--out", "-o", help="output directory"),
        seed: Optional[int] = typer.Option(None, help="root seed (default: run.seed)"),
        overwrite: bool = typer.Option(False, help="replace a run already in --out"),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress output"),
        summary: bool = typer.Option(True, help="print the summary table at the end"),
        progress_every: float = typer.Option(30.0, help="seconds between status lines when "
                                                        "stderr is not a terminal")):
    """Run a simulation and write OUT/run.h5."""
    def job():
        path = _job_config(config, example)
        if config is None and not quiet:
            typer.echo(f"evmd: running the built-in config {path}", err=True)
        if not quiet:
            announce_compilation()  # once, if the numba cache is cold (40-90 s)
        return run_config(load_config(path), out, seed=seed, overwrite=overwrite, quiet=quiet,
                          progress_interval=progress_every)
    _simulate(job, out, summary)


@app.command("summary")
def summary_cmd(run_dir: Path = typer.Argument(..., help="run directory (or run.h5)"),
                as_json: bool = typer.Option(False, "--json", help="print one JSON object")):
    """Print the summary of a run."""
    try:
        s = summarize(RunData(run_dir))
    except USER_ERRORS as exc:
        _fail(exc)
    _warn(s)
    if as_json:
        typer.echo(json.dumps(s))
    else:
        typer.echo(format_table(s))


@app.command("config")
def config_cmd(config: Optional[Path] = typer.Argument(
                   None, help="TOML config to resolve; omitted: the main job that `evmd run` "
                              "runs (examples/intruder.toml)"),
               example: Optional[str] = typer.Option(None, help=_EXAMPLE_HELP),
               defaults: bool = typer.Option(False, "--defaults",
                                             help="the library defaults (evmd.Config())"),
               as_json: bool = typer.Option(False, "--json", help="JSON, without comments")):
    """Print the resolved configuration (defaults filled in) as TOML, each key with its unit,
    meaning and range as a comment: `evmd config > my.toml` is a config to edit. With no
    argument it is the config `evmd run` (no argument) runs."""
    try:
        if defaults and (config is not None or example is not None):
            raise ConfigError("--defaults is not allowed with CONFIG or --example; allowed: "
                              "one of them")
        cfg = Config() if defaults else load_config(_job_config(config, example))
    except USER_ERRORS as exc:
        _fail(exc)
    typer.echo(json.dumps(cfg.to_dict(), indent=2) if as_json else to_toml(cfg))


@app.command("prepare")
def prepare_cmd(config: Path = typer.Argument(..., help="TOML config of the runs to prepare"),
                members: int = typer.Option(1, "--members", "-k", help="ensemble size K"),
                out: Path = typer.Option(Path("evmd-prepared"), "--out", "-o",
                                         help="output directory (gets prepared.h5)"),
                seed: Optional[int] = typer.Option(None, help="root seed (default: run.seed)"),
                overwrite: bool = typer.Option(False, help="replace an ensemble in --out"),
                quiet: bool = typer.Option(False, "--quiet", "-q", help="no per-member lines"),
                workers: Optional[int] = typer.Option(None, help="make members in parallel on "
                                                                 "N local worker processes"),
                scheduler: Optional[str] = typer.Option(None, help="... or on a running Dask "
                                                                   "scheduler tcp://HOST:PORT")):
    """Compress and equilibrate K start states into OUT/prepared.h5 ([packing] settings);
    members are written one by one: a rerun continues an interrupted set."""
    import contextlib

    from evmd.campaign.engine import connect
    from evmd.jobs.prepare import PreparedExistsError, prepare

    def report(k, info):
        c = info["compression"]
        if not quiet:
            typer.echo(f"member {k}: packing fraction {c['packing_fraction']:.12g}, "
                       f"{c['collisions']} collisions, compression {c['wall_seconds']:.1f} s, "
                       f"equilibration {info['equilibration']['wall_seconds']:.1f} s", err=True)

    try:
        cfg = load_config(config)
        with (connect(workers, scheduler) if workers or scheduler
              else contextlib.nullcontext()) as client:
            path = prepare(cfg, out, members=members, root_seed=seed, overwrite=overwrite,
                           progress=report, client=client)
    except USER_ERRORS + (PreparedExistsError,) as exc:
        _fail(exc)
    typer.echo(str(path))


def _simulate(job, run_dir, summary: bool) -> None:
    """Run ``job()`` (returns the run file), print the summary; user errors and Ctrl-C end
    with one line (the run directory then holds the last checkpoint)."""
    try:
        with raise_on_signals():  # SIGTERM & co. in start-up or writing: one line, not silence
            path = job()
        s = summarize(RunData(path))
        _warn(s)
        if summary:
            typer.echo(format_table(s))
    except USER_ERRORS as exc:
        _fail(exc)
    except KeyboardInterrupt as exc:
        name = exc.name if isinstance(exc, Interrupted) else "SIGINT"
        t = getattr(exc, "checkpoint_time", None)
        if t is not None:
            where = f"checkpoint at t = {t:.6g} written to {run_dir}/run.h5"
        elif (Path(run_dir) / "run.h5").exists():
            where = f"{run_dir}/run.h5 holds the last checkpoint"
        else:
            where = f"before the run started, nothing was written to {run_dir}"
        then = (f"continue with `evmd resume {run_dir}`" if (Path(run_dir) / "run.h5").exists()
                else "start it again")
        typer.echo(f"evmd: interrupted by {name}; {where}; {then}", err=True)
        raise typer.Exit(exc.status if isinstance(exc, Interrupted) else 130)


@app.command("resume")
def resume_cmd(run_dir: Path = typer.Argument(..., help="run directory"),
               until: Optional[float] = typer.Option(None, help="end time [time] (default: the "
                                                                 "run's own end; larger: extend)"),
               quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress output"),
               summary: bool = typer.Option(True, help="print the summary table at the end"),
               progress_every: float = typer.Option(30.0, help="seconds between status lines "
                                                               "when stderr is not a terminal")):
    """Continue a run from its last checkpoint (bitwise the uninterrupted run)."""
    def job():
        if not quiet:
            announce_compilation()  # once, if the numba cache is cold (40-90 s)
        return resume_run(run_dir, until=until, quiet=quiet, progress_interval=progress_every)
    _simulate(job, run_dir, summary)


@app.command("plot")
def plot_cmd(run_dir: Path = typer.Argument(..., help="run directory (or run.h5)"),
             out: Optional[Path] = typer.Option(None, "--out", "-o",
                                                help="directory for the PNGs (default DIR/plots)")):
    """Write PNG figures of temperature, momentum and intruder motion against time."""
    from evmd.analysis.plotting import plot_run
    try:
        paths = plot_run(run_dir, out)
        if not paths:
            run = RunData(run_dir)
            typer.echo(f"evmd: note: {run.path} holds no samples yet ("
                       f"{'complete' if run.complete else 'in progress or stopped'} at "
                       f"t = {run.time:.6g} of {run.target:.6g}); no figures written", err=True)
        for p in paths:
            typer.echo(str(p))
    except USER_ERRORS as exc:
        _fail(exc)


@app.command("export")
def export_cmd(run_dir: Path = typer.Argument(..., help="run directory (or run.h5)"),
               to: str = typer.Option("lammps-dump", "--to",
                                      help="format: lammps-dump (OVITO, VMD, MDAnalysis) | gsd "
                                           "(HOOMD-blue, freud, OVITO)"),
               out: Optional[Path] = typer.Option(None, "--out", "-o", help="output file"),
               dt: Optional[float] = typer.Option(
                   None, help="[time] per step: step = round(t / dt) (default: "
                              "output.trajectory_interval); give readers the same dt"),
               unwrapped: bool = typer.Option(False, help="lammps-dump: write unwrapped xu yu "
                                                          "zu instead of wrapped x y z with "
                                                          "images ix iy iz"),
               time: bool = typer.Option(False, "--time", help="lammps-dump: an ITEM: TIME "
                                                               "line per frame (OVITO reads it; "
                                                               "MDAnalysis cannot)")):
    """Export the trajectory (or the final state) for OVITO, VMD, MDAnalysis, HOOMD-blue,
    freud (evmd.io.export documents the conventions and caveats)."""
    from evmd.io.export import export
    try:
        path, n, used = export(run_dir, to, out, dt=dt, unwrapped=unwrapped, time=time)
    except USER_ERRORS as exc:
        _fail(exc)
    typer.echo(f"{path}: {n} frame(s), step = round(t / dt) with dt = {used!r} (MDAnalysis: "
               f"Universe(..., dt={used!r}))")


# `evmd campaign ...` and `evmd sweep`, its short front (evmd/campaign/cli.py)
from evmd.campaign.cli import sweep_cmd  # noqa: E402
from evmd.campaign.cli import app as campaign_app  # noqa: E402

app.add_typer(campaign_app, name="campaign")
app.command("sweep")(sweep_cmd)

# `evmd paper FIGURE`: the paper's figures end to end (evmd/paper/cli.py)
from evmd.paper.cli import paper_cmd  # noqa: E402

app.command("paper")(paper_cmd)


def main(argv=None):
    """Console-script entry point."""
    try:
        app(args=argv, prog_name="evmd", standalone_mode=True)
    except SystemExit as exc:
        if exc.code not in (0, None) and argv is not None:
            raise
        sys.exit(exc.code)
