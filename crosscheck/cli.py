"""`crosscheck run CASE --out DIR [--quick]`: evmd against LAMMPS soft disks.

Errors in the input (unknown case, existing output, bad values) and a missing crosscheck
extra (LAMMPS, MDAnalysis: pip install 'evmd[crosscheck]') end with one line on stderr and
exit status 2.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Optional

import typer

from crosscheck.cases import CASES, RUNNERS
from crosscheck.lammps_env import LammpsUnavailable, missing_extra
from crosscheck.runner import LammpsRunError
from evmd.config import ConfigError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Cross-check evmd (hard disks) against LAMMPS soft granular disks.")


def _fail(msg) -> None:
    typer.echo(f"crosscheck: error: {msg}", err=True)
    raise typer.Exit(2)


@app.command()
def run(case: str = typer.Argument(..., help=f"one of: {', '.join(CASES)}"),
        out: Path = typer.Option(..., "--out", "-o", help="output directory"),
        quick: bool = typer.Option(False, help="small N and short runs (minutes)"),
        seed: int = typer.Option(1, help="root seed"),
        nprocs: Optional[int] = typer.Option(None, help="run the Langevin variants under "
                                             "mpiexec -n NPROCS (default: in-process)"),
        initial: Optional[Path] = typer.Option(None, help="prepared ensemble file from `evmd "
                                               "prepare` (default: evmd builds start states)"),
        inputs: Optional[Path] = typer.Option(None, help="directory of the LAMMPS inputs "
                                              "(default: the repository's lammps_inputs/)"),
        overwrite: bool = typer.Option(False, help="replace an existing report in --out")):
    """Run one comparison and write OUT/report.json, OUT/report.md and plots."""
    from crosscheck import report

    if case not in CASES:
        _fail(f"case {case!r} unknown; allowed: {', '.join(CASES)}")
    if missing_extra():
        _fail(missing_extra())
    if (out / "report.json").exists() and not overwrite:
        _fail(f"{out}/report.json exists; use --overwrite or another --out")
    if nprocs is not None and nprocs < 1:
        _fail(f"--nprocs {nprocs} is not allowed; allowed: an integer >= 1")
    spec_cls, fn = RUNNERS[case]
    spec = spec_cls.quick() if quick else spec_cls()
    command = "crosscheck " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    try:
        res = fn(spec, out, seed=seed, nprocs=nprocs, initial=initial, inputs=inputs,
                 log=lambda m: typer.echo(m, err=True))
    except (ConfigError, LammpsUnavailable, LammpsRunError, FileNotFoundError, ValueError) as exc:
        _fail(exc)
    path = report.write(res, out, command, seed, quick)
    typer.echo((out / "report.md").read_text())
    typer.echo(f"wrote {path}", err=True)


@app.command()
def info():
    """Show where LAMMPS, its binary and the inputs are."""
    from crosscheck import lammps_env as le

    if missing_extra():
        _fail(missing_extra())
    try:
        lmp = le.new_lammps()
        typer.echo(f"LAMMPS {lmp.version()} in-process OK")
        lmp.close()
        typer.echo(f"binary: {le.lammps_binary()}\nmpiexec: {le.mpiexec()}\n"
                   f"inputs: {le.input_dir()}")
    except (LammpsUnavailable, FileNotFoundError) as exc:
        _fail(exc)


def main(argv=None):
    """Console-script entry point."""
    try:
        app(args=argv, prog_name="crosscheck", standalone_mode=True)
    except SystemExit as exc:
        if exc.code not in (0, None) and argv is not None:
            raise
        sys.exit(exc.code)
