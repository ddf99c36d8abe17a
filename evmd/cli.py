"""Command line: `evmd run`, `evmd resume`, `evmd summary`, `evmd plot`, `evmd export` (and the
commands other modules add).

Every user error (bad config value, unknown key, existing output, unreadable file, a run that
stops because the dynamics went wrong) ends with one line on stderr and exit status 2; no
traceback.
"""

from __future__ import annotations

import json
import math
import os
import sys
import warnings
from pathlib import Path
from typing import Optional

import typer

from evmd.analysis.summary import KEYS as SUMMARY_KEYS
from evmd.analysis.summary import format_table, sem_key, summarize
from evmd.config import Config, ConfigError, clip, load_config, to_toml
from evmd.interrupt import Interrupted, raise_on_signals
from evmd.io.checkpoint import CheckpointError, os_error_text
from evmd.io.integrity import DamagedRunError
from evmd.io.runfile import RunData, RunFileError
from evmd.jobs.run import RunBusyError, RunExistsError, RunWriteError
from evmd.jobs.run import resume as resume_run
from evmd.jobs.run import run as run_config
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


def _example(name: str) -> Path:
    path = EXAMPLES / f"{name}.toml"
    if not path.exists():
        names = ", ".join(sorted(p.stem for p in EXAMPLES.glob("*.toml")))
        raise ConfigError(f"--example {name!r} unknown; available: {names}")
    return path


@app.command()
def run(config: Optional[Path] = typer.Argument(
            None, help="TOML config; omitted: the built-in main job (examples/intruder.toml)"),
        example: Optional[str] = typer.Option(None, help="run a built-in example config by name"),
        out: Path = typer.Option(Path("evmd-run"), "--out", "-o", help="output directory"),
        seed: Optional[int] = typer.Option(None, help="root seed (default: run.seed)"),
        overwrite: bool = typer.Option(False, help="replace a run already in --out"),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress output"),
        summary: bool = typer.Option(True, help="print the summary table at the end"),
        progress_every: float = typer.Option(30.0, help="seconds between status lines when "
                                                        "stderr is not a terminal")):
    """Run a simulation and write OUT/run.h5."""
    def job():
        nonlocal config
        if config is not None and example is not None:
            raise ConfigError(f"CONFIG = {config} and --example = {example!r} given; allowed: "
                              f"one of them")
        if config is None:
            config = _example(example or MAIN_JOB)
            if not quiet:
                typer.echo(f"evmd: running the built-in config {config}", err=True)
        return run_config(load_config(config), out, seed=seed, overwrite=overwrite, quiet=quiet,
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
def config_cmd(config: Optional[Path] = typer.Argument(None, help="TOML config to resolve"),
               as_json: bool = typer.Option(False, "--json", help="JSON, without comments")):
    """Print the resolved configuration (defaults filled in) as TOML, each key with its unit,
    meaning and range as a comment: `evmd config > my.toml` is a config to edit."""
    try:
        cfg = load_config(config) if config is not None else Config()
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
                quiet: bool = typer.Option(False, "--quiet", "-q", help="no per-member lines")):
    """Compress and equilibrate K start states into OUT/prepared.h5 ([packing] settings)."""
    from evmd.jobs.prepare import PreparedExistsError, prepare

    def report(k, info):
        c = info["compression"]
        if not quiet:
            typer.echo(f"member {k}: packing fraction {c['packing_fraction']:.12g}, "
                       f"{c['collisions']} collisions, compression {c['wall_seconds']:.1f} s, "
                       f"equilibration {info['equilibration']['wall_seconds']:.1f} s", err=True)

    try:
        path = prepare(load_config(config), out, members=members, root_seed=seed,
                       overwrite=overwrite, progress=report)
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
    _simulate(lambda: resume_run(run_dir, until=until, quiet=quiet,
                                 progress_interval=progress_every), run_dir, summary)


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
               to: str = typer.Option("lammps-dump", "--to", help="format: lammps-dump"),
               out: Optional[Path] = typer.Option(None, "--out", "-o", help="output file"),
               unwrapped: bool = typer.Option(False, help="write unwrapped xu yu zu instead of "
                                                          "wrapped x y z with images ix iy iz")):
    """Export the trajectory (or the final state) for OVITO, VMD, MDAnalysis."""
    from evmd.io.export import FORMATS, lammps_dump
    try:
        if to not in FORMATS:
            raise ConfigError(f"--to = {to!r} is not allowed; allowed: {' | '.join(FORMATS)}")
        path, n = lammps_dump(run_dir, out, unwrapped=unwrapped)
    except USER_ERRORS as exc:
        _fail(exc)
    typer.echo(f"{path}: {n} frame(s)")


def _grid_value(text: str):
    """A --grid value: JSON where it is JSON (1e-3, true, null, [1,2]), a number where Python
    reads one (.5), else the string itself (tc, none, walls: the config's own strings)."""
    try:
        return json.loads(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def _split_values(text: str) -> list[str]:
    """Split v1,v2,... at the commas outside brackets, so that [1,2] stays one value."""
    parts, depth, cur = [], 0, ""
    for ch in text:
        depth += (ch in "[{") - (ch in "]}")
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    return parts + [cur]


def _parse_grid(items):
    grid = {}
    for item in items:
        if "=" not in item or item.split("=", 1)[0].count(".") != 1:
            raise ConfigError(f"--grid {item!r}: expected section.key=v1,v2,...")
        key, values = item.split("=", 1)
        grid[key] = [_grid_value(v.strip()) for v in _split_values(values)]
    return grid


def _check_observables(observables) -> None:
    """Each --observable must be a summary key (summary.KEYS) or the sem of one, checked
    before any member runs."""
    sems = {sem_key(k) for k in SUMMARY_KEYS}
    for obs in observables:
        if obs not in SUMMARY_KEYS and obs not in sems:
            raise ConfigError(f"--observable = {obs!r} is not a summary key; allowed: "
                              f"{', '.join(SUMMARY_KEYS)} (and their *_sem)")


def _check_sweep_out(out: Path) -> None:
    """--out must be writable before the members run (they may take hours). A missing
    directory is created, as `evmd run --out` and `evmd prepare --out` do."""
    if out.is_dir():
        raise ConfigError(f"--out = {out} is a directory; allowed: a JSON file path")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out = {out}: cannot create {out.parent} ({exc.strerror}); "
                          f"allowed: a file in a writable directory") from None
    if not os.access(out.parent, os.W_OK) or (out.exists() and not os.access(out, os.W_OK)):
        raise ConfigError(f"--out = {out} is not writable; allowed: a file in a writable "
                          f"directory")


def _cell(mean: float, sem: float) -> str:
    if not math.isfinite(mean):  # no member has a number (None or absent: Z with walls)
        return "-"
    return f"{mean:.5g} +- {sem:.2g}" if math.isfinite(sem) else f"{mean:.5g}"


@app.command("sweep")
def sweep_cmd(config: Optional[Path] = typer.Argument(None, help="base TOML config"),
              grid: list[str] = typer.Option([], "--grid", "-g",
                                             help="section.key=v1,v2,... (repeatable)"),
              members: int = typer.Option(4, help="ensemble members per grid point"),
              root_seed: int = typer.Option(0, help="root seed of the ensemble"),
              observable: list[str] = typer.Option(["temperature_mean"], "--observable",
                                                   help="summary key to tabulate (repeatable)"),
              workers: int = typer.Option(1, help="local worker processes"),
              out: Optional[Path] = typer.Option(None, help="write all member summaries (JSON)")):
    """Ensemble over a parameter grid; prints a markdown table of ensemble means +- sem."""
    from concurrent.futures import ProcessPoolExecutor

    from evmd.jobs.ensemble import grid_configs, sweep, table
    try:
        base = load_config(config).to_dict() if config is not None else Config().to_dict()
        g = _parse_grid(grid)
        if members < 1:
            raise ConfigError(f"--members = {members} must be >= 1")
        _check_observables(observable)
        grid_configs(base, g)  # every grid point valid before --out is touched
        if out is not None:
            _check_sweep_out(out)
        if workers > 1:
            with ProcessPoolExecutor(workers) as ex:
                recs = sweep(base, g, members, root_seed, map_fn=ex.map)
        else:
            recs = sweep(base, g, members, root_seed)
    except USER_ERRORS as exc:
        _fail(exc)
    save_error = None
    if out is not None:
        try:
            out.write_text(json.dumps(recs, indent=1))
        except OSError as exc:  # reported after the table, which then still shows the results
            save_error = f"--out = {out}: writing failed ({exc.strerror})"
    keys = list(g)
    for obs in observable:
        rows = table(recs, keys, obs)
        typer.echo("| " + " | ".join(keys + [obs, "members"]) + " |")
        typer.echo("|" + "---|" * (len(keys) + 2))
        for r in rows:
            val = _cell(r[obs], r[obs + "_sem"])
            typer.echo("| " + " | ".join([str(r[k]) for k in keys] + [val, str(r["members"])])
                       + " |")
        typer.echo("")
    if save_error:
        _fail(save_error)


def main(argv=None):
    """Console-script entry point."""
    try:
        app(args=argv, prog_name="evmd", standalone_mode=True)
    except SystemExit as exc:
        if exc.code not in (0, None) and argv is not None:
            raise
        sys.exit(exc.code)
