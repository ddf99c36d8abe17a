"""`evmd campaign run | status | collect | run-member` (a typer sub-app registered in
evmd.cli), and `evmd sweep`, its short front (a campaign plus a table).

Exit status: 0 all done; 1 some members failed (their table is printed); 2 a user error
(one line on stderr); 75 run-member found the member locked by another process; 130 Ctrl-C.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional

import typer

from evmd.config import ConfigError, load_config

app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode=None,
                  help="Resumable ensembles over a parameter grid on Dask (one machine or a "
                       "cluster).")


def _errors():
    from evmd.io.checkpoint import CheckpointError
    from evmd.io.runfile import RunFileError
    from evmd.jobs.run import RunBusyError, RunWriteError
    return (ConfigError, RunFileError, FileNotFoundError, PermissionError, RunBusyError,
            RunWriteError, CheckpointError)


def _fail(exc) -> None:
    typer.echo(f"evmd: error: {exc}", err=True)
    raise typer.Exit(2)


# ----------------------------------------------------------------------------- grid values
def _grid_value(text: str):
    """A --grid value: JSON where it is JSON (1e-3, true, [1,2]), a number where Python reads
    one (.5), else the string itself (tc, none, walls: the config's own strings)."""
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


def _parse_grid(items) -> dict:
    """--grid section.key=v1,v2,... (repeatable) as {"section.key": [values]}."""
    grid = {}
    for item in items:
        if "=" not in item or item.split("=", 1)[0].strip().count(".") != 1:
            raise ConfigError(f"--grid {item!r}: expected section.key=v1,v2,...")
        key, values = item.split("=", 1)
        key = key.strip()
        if key in grid:
            raise ConfigError(f"--grid {key} given twice; allowed: each key once, with all its "
                              f"values (section.key=v1,v2,...)")
        grid[key] = [_grid_value(v.strip()) for v in _split_values(values)]
    return grid


def _parse_where(items) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--where {item!r}: expected section.key=value")
        k, v = item.split("=", 1)
        out[k.strip()] = _grid_value(v.strip())
    return out


def _cell(mean, sem) -> str:
    if mean is None or not math.isfinite(mean):
        return "-"
    return f"{mean:.5g} +- {sem:.2g}" if sem is not None and math.isfinite(sem) else f"{mean:.5g}"


def markdown(rows, keys, observable) -> str:
    """A markdown table of ``observable`` (summary key) per grid point."""
    lines = ["| " + " | ".join(list(keys) + [observable, "members"]) + " |",
             "|" + "---|" * (len(keys) + 2)]
    for r in rows:
        val = _cell(r.get(f"{observable}_mean"), r.get(f"{observable}_sem"))
        lines.append("| " + " | ".join([str(r[k]) for k in keys] + [val, str(r["members"])])
                     + " |")
    return "\n".join(lines)


def _check_observables(observables) -> None:
    """Each --observable must be a summary key (summary.KEYS) or the sem of one."""
    from evmd.analysis.summary import KEYS, sem_key
    sems = {sem_key(k) for k in KEYS}
    for obs in observables:
        if obs not in KEYS and obs not in sems:
            raise ConfigError(f"--observable = {obs!r} is not a summary key; allowed: "
                              f"{', '.join(KEYS)} (and their *_sem)")


def _failures_table(failures) -> str:
    lines = ["| id | grid point | member | error |", "|---|---|---|---|"]
    for f in failures:
        where = ", ".join(f"{k} = {v}" for k, v in (f["point"] or {}).items()) or "-"
        err = str(f["error"]).replace("\n", " ")
        lines.append(f"| {f['id']} | {where} | {f['member']} | {err[:200]} |")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- commands
def _open(out, config, grid, members, root_seed, prepared):
    from evmd.campaign.campaign import Campaign

    cfg = load_config(config) if config is not None else None
    g = _parse_grid(grid) if grid else None
    return Campaign(out, cfg, grid=g, members=members, root_seed=root_seed, prepared=prepared)


def _run(camp, workers, scheduler, scheduler_file, cluster, quiet, progress_every) -> None:
    try:
        report = camp.run(workers=workers, scheduler=scheduler, scheduler_file=scheduler_file,
                          cluster=cluster, progress=not quiet,
                          progress_interval=progress_every)
    except _errors() as exc:
        _fail(exc)
    except KeyboardInterrupt:
        typer.echo(f"evmd: interrupted; finished members are kept and the others hold their "
                   f"last checkpoint: continue with `evmd campaign run --out {camp.dir}`",
                   err=True)
        raise typer.Exit(130)
    c, a = report.counts, report.actions
    typer.echo(f"evmd campaign {camp.dir}: {c['done']}/{c['total']} done ({a.get('run', 0)} "
               f"run, {a.get('resume', 0)} resumed, {a.get('read', 0)} already done), "
               f"{c['failed']} failed, {c['pending']} pending", err=True)
    if report.failures:
        typer.echo(_failures_table(report.failures))
        typer.echo(f"evmd: {len(report.failures)} member(s) failed (error.json in their "
                   f"directories); fix the cause and run again to retry them", err=True)
        raise typer.Exit(1)
    if c["pending"] or c["running"]:
        raise typer.Exit(1)


@app.command("run")
def run_cmd(config: Optional[Path] = typer.Argument(
                None, help="base TOML config (omitted: the defaults, or the campaign's own)"),
            grid: list[str] = typer.Option([], "--grid", "-g",
                                           help="section.key=v1,v2,... (repeatable)"),
            members: Optional[int] = typer.Option(None, "--members", "-k",
                                                  help="ensemble members K per grid point"),
            root_seed: Optional[int] = typer.Option(None, help="root seed: member k runs with "
                                                               "child k of it (default 0)"),
            prepared: Optional[Path] = typer.Option(None, help="prepared set (`evmd prepare`): "
                                                               "member k starts from state k"),
            out: Path = typer.Option(..., "--out", "-o", help="campaign directory"),
            workers: Optional[int] = typer.Option(None, help="worker processes of the embedded "
                                                             "cluster (default: one per core); "
                                                             "with --cluster: most jobs"),
            scheduler: Optional[str] = typer.Option(None, help="address of a running Dask "
                                                               "scheduler, tcp://HOST:PORT"),
            scheduler_file: Optional[Path] = typer.Option(None, help="scheduler file of a "
                                                                     "running Dask cluster"),
            cluster: Optional[str] = typer.Option(None, help="slurm | pbs: workers as batch "
                                                             "jobs (dask-jobqueue, evmd[cluster])"),
            create_only: bool = typer.Option(False, help="write the campaign directory and "
                                                         "exit (for run-member in job arrays)"),
            quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress output"),
            progress_every: float = typer.Option(30.0, help="seconds between status lines "
                                                            "when stderr is not a terminal")):
    """Make or continue a campaign: K members at every grid point, each an `evmd run`
    directory under OUT/members/; rerun (same arguments, or just --out) to continue."""
    try:
        camp = _open(out, config, grid, members, root_seed, prepared)
        if create_only:
            camp.create()
            typer.echo(f"{camp.dir}: {len(camp.members)} members "
                       f"(`evmd campaign run-member {camp.dir} I`, 0 <= I < "
                       f"{len(camp.members)})")
            return
    except _errors() as exc:
        _fail(exc)
    _run(camp, workers, scheduler, scheduler_file, cluster, quiet, progress_every)


@app.command("status")
def status_cmd(campaign: Path = typer.Argument(..., help="campaign directory"),
               as_json: bool = typer.Option(False, "--json", help="print one JSON object")):
    """Counts of done, running, failed and pending members, read from the files only."""
    from evmd.campaign.campaign import Campaign
    try:
        st = Campaign.open(campaign).status()
    except _errors() as exc:
        _fail(exc)
    if as_json:
        typer.echo(json.dumps(st))
        return
    typer.echo(f"{campaign}: {st['total']} members ({st['points']} grid points x "
               f"{st['members_per_point']}): {st['done']} done, {st['running']} running, "
               f"{st['failed']} failed, {st['pending']} pending ({st['resumable']} with a "
               f"checkpoint)")
    if st["failures"]:
        typer.echo(_failures_table(st["failures"]))


@app.command("collect")
def collect_cmd(campaign: Path = typer.Argument(..., help="campaign directory"),
                as_json: bool = typer.Option(False, "--json", help="print the records as JSON"),
                out: Optional[Path] = typer.Option(None, "--out", "-o", help="directory for "
                                                   "results.json/.csv (default: CAMPAIGN)"),
                observable: list[str] = typer.Option(["temperature_mean"], "--observable",
                                                     help="summary key of the printed table "
                                                          "(repeatable)"),
                plot: Optional[str] = typer.Option(None, help="summary key to plot"),
                x: Optional[str] = typer.Option(None, "--x", help="grid axis of the plot's "
                                                                  "abscissa"),
                curves: Optional[str] = typer.Option(None, help="grid axis: one curve per "
                                                                "value"),
                where: list[str] = typer.Option([], help="section.key=value fixing another "
                                                         "grid axis of the plot (repeatable)"),
                logx: bool = typer.Option(False, help="logarithmic abscissa"),
                logy: bool = typer.Option(False, help="logarithmic ordinate"),
                plot_file: Optional[Path] = typer.Option(None, help="PNG path of the plot")):
    """Ensemble means +- sem per grid point for every summary key: writes results.json and
    results.csv, prints a table (or --json), and plots --plot against --x on request."""
    from evmd.campaign.campaign import Campaign
    from evmd.campaign.results import plot as plot_fn
    try:
        _check_observables(observable)
        camp = Campaign.open(campaign)
        rows = camp.collect(out=out)
        png = None
        if plot is not None:
            axes = list(camp.spec.grid)
            xa = x or (axes[0] if axes else None)
            if xa is None:
                raise ConfigError("--plot needs a grid axis (--x); this campaign has no grid")
            png = plot_fn(camp, rows, plot, xa, curves, _parse_where(where), logx, logy,
                          plot_file)
    except _errors() as exc:
        _fail(exc)
    if as_json:
        typer.echo(json.dumps(rows))
    else:
        for obs in observable:
            typer.echo(markdown(rows, list(camp.spec.grid), obs))
            typer.echo("")
    d = out or camp.dir
    typer.echo(f"evmd: wrote {d / 'results.json'}, {d / 'results.csv'}"
               f"{', ' + str(png) if png else ''}", err=True)


@app.command("run-member")
def run_member_cmd(campaign: Path = typer.Argument(..., help="campaign directory"),
                   member: str = typer.Argument(..., help="member id, or its index 0, 1, ... "
                                                          "(e.g. $SLURM_ARRAY_TASK_ID)"),
                   quiet: bool = typer.Option(False, "--quiet", "-q",
                                              help="no progress output")):
    """Run one member in this process (for SLURM arrays, Snakemake): complete -> nothing,
    checkpoint -> resume, else run. Exit 0 done, 1 failed, 75 busy elsewhere."""
    from evmd.campaign.campaign import Campaign
    try:
        res = Campaign.open(campaign).run_member(member, quiet=quiet)
    except _errors() as exc:
        _fail(exc)
    except KeyboardInterrupt:
        typer.echo("evmd: interrupted; the member holds its last checkpoint", err=True)
        raise typer.Exit(130)
    typer.echo(f"{res['id']}: {res['status']}"
               f"{' (' + res['action'] + ')' if res['status'] == 'done' else ''}"
               f"{': ' + res['error'] if 'error' in res else ''}")
    if res["status"] == "failed":
        raise typer.Exit(1)
    if res["status"] == "busy":
        raise typer.Exit(75)


# ----------------------------------------------------------------------------- evmd sweep
def sweep_cmd(config: Optional[Path] = typer.Argument(None, help="base TOML config"),
              grid: list[str] = typer.Option([], "--grid", "-g",
                                             help="section.key=v1,v2,... (repeatable)"),
              members: int = typer.Option(4, help="ensemble members per grid point"),
              root_seed: int = typer.Option(0, help="root seed of the ensemble"),
              observable: list[str] = typer.Option(["temperature_mean"], "--observable",
                                                   help="summary key to tabulate (repeatable)"),
              workers: Optional[int] = typer.Option(None, help="local worker processes "
                                                               "(default: one per core)"),
              out: Path = typer.Option(Path("evmd-sweep"), "--out", "-o",
                                       help="campaign directory (rerun to continue)"),
              quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress output")):
    """Short for `evmd campaign run` + `collect`: a campaign in OUT, then a markdown table of
    ensemble means +- sem per grid point."""
    try:
        _check_observables(observable)
        camp = _open(out, config, grid, members, root_seed, None)
    except _errors() as exc:
        _fail(exc)
    code = 0
    try:
        _run(camp, workers, None, None, None, quiet, 30.0)
    except typer.Exit as exc:
        if exc.exit_code != 1:
            raise
        code = 1
    rows = camp.collect()
    for obs in observable:
        typer.echo(markdown(rows, list(camp.spec.grid), obs))
        typer.echo("")
    if code:
        raise typer.Exit(code)
