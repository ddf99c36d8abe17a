"""`evmd paper FIGURE --scale quick|medium|paper --out DIR [--force-model kicks|exact]`: a
figure of the paper, end to end (evmd.paper.pipeline). FIGURE: fig1 .. fig6 or all.

Exit status: 0 done; 1 members failed (the others are kept; run again to retry them);
2 a user error (one line on stderr); 130 Ctrl-C (run again to continue).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from evmd.paper.experiments import FIGURES, FORCE_MODELS, SCALES


def paper_cmd(figure: str = typer.Argument(..., help=f"{' | '.join(FIGURES)} | all"),
              scale: str = typer.Option("quick", help=f"{' | '.join(SCALES)}: quick runs in "
                                                      f"about a minute per figure, medium in "
                                                      f"hours, paper is the paper's protocol"),
              out: Path = typer.Option(Path("evmd-paper"), "--out", "-o",
                                       help="output directory (one folder per figure)"),
              force_model: str = typer.Option("kicks", help=f"{' | '.join(FORCE_MODELS)}: "
                                              "the paper's force kicks, or evmd's exact "
                                              "constant force (into DIR/SCALE-exact)"),
              workers: Optional[int] = typer.Option(None, help="local worker processes "
                                                               "(default: one per core)"),
              scheduler: Optional[str] = typer.Option(None, help="address of a running Dask "
                                                                 "scheduler"),
              scheduler_file: Optional[Path] = typer.Option(None, help="Dask scheduler file"),
              cluster: Optional[str] = typer.Option(None, help="slurm | pbs (dask-jobqueue)"),
              quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress output")):
    """Reproduce a figure of the paper: its campaign, analysis, PNG and CSV."""
    from evmd.campaign.cli import _errors, _fail
    from evmd.paper.pipeline import PaperRunError, figures_of, make

    try:
        if scale not in SCALES:
            from evmd.config import ConfigError

            raise ConfigError(f"--scale = {scale!r} unknown; allowed: {' | '.join(SCALES)}")
        if force_model not in FORCE_MODELS:
            from evmd.config import ConfigError

            raise ConfigError(f"--force-model = {force_model!r} unknown; allowed: "
                              f"{' | '.join(FORCE_MODELS)}")
        names = figures_of(figure)
        for name in names:
            res = make(name, scale, out, force_model, workers=workers, scheduler=scheduler,
                       scheduler_file=scheduler_file, cluster=cluster, progress=not quiet)
            c = res["cost"]
            typer.echo(f"{res['png']}: {c['runs']} run(s), {c['cpu_seconds']:.0f} CPU-s in "
                       f"the event loop, {c['wall_seconds_this_command']:.0f} s wall")
    except PaperRunError as exc:
        typer.echo(f"evmd: {exc}", err=True)
        raise typer.Exit(1)
    except _errors() as exc:
        _fail(exc)
    except KeyboardInterrupt:
        again = "" if force_model == "kicks" else f" --force-model {force_model}"
        typer.echo(f"evmd: interrupted; finished members are kept: continue with the same "
                   f"command (`evmd paper {figure} --scale {scale} --out {out}{again}`)",
                   err=True)
        raise typer.Exit(130)
