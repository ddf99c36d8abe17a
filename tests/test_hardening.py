"""Faults and bad input a real user hits (issue 19): each ends cleanly (one line on stderr,
exit status 2, or a note and exit status 0 where the command can still do its job), and no
data is lost or silently wrong. Each test says in its docstring what it guards."""

import json
import os
import signal
import subprocess
import sys

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

import evmd
from evmd.cli import app
from evmd.io.runfile import ObservableLog, RunData, RunFile

EVMD = [sys.executable, "-m", "evmd"]
SMALL = {"system": {"n": 40, "packing_fraction": 0.3},
         "dynamics": {"restitution": 0.9, "friction": 1.0},
         "run": {"duration": 0.4, "sample_interval": 0.1}}


def invoke(args):
    return CliRunner().invoke(app, [str(a) for a in args])


def one_error_line(res, *needles):
    assert res.exit_code == 2, (res.exit_code, res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("evmd: error: "), res.stderr
    assert "Traceback" not in res.stderr + res.stdout
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def run_with_samples(out, n_samples: int):
    """A run directory as a run in progress (or stopped) leaves it: run.h5 written at its
    first checkpoint (t = 0, before any sample) or after ``n_samples`` samples."""
    sim = evmd.Simulation(SMALL, seed=1)
    log = ObservableLog(0.1)
    if n_samples:
        sim.add_operation(log)
        sim.run(until=0.1 * (n_samples - 1))
    out.mkdir()
    RunFile(out, 0.4).write(sim, log)
    return out


# ----------------------------------------------------------------------------- item 1
@pytest.mark.parametrize("n_samples", [0, 1, 2])
def test_summary_and_plot_of_a_run_without_samples(tmp_path, n_samples):
    """Guards issue 19 item 1: `evmd summary` and `evmd plot` on a run in progress or stopped
    before its first (or second) sample crashed with KeyError 'time'. They must work and say
    what is there: the table says the run is incomplete, where its data end and how many
    samples it holds; plot writes what it can and says so when there is nothing."""
    out = run_with_samples(tmp_path / "r", n_samples)
    res = invoke(["summary", out])
    assert res.exit_code == 0, res.stderr + repr(res.exception)
    rows = dict(line.split(None, 1) for line in res.stdout.splitlines())
    assert rows["complete"].strip() == "False" and rows["samples"].strip() == str(n_samples)
    assert f"{n_samples} sample(s)" in rows["note"] and "incomplete run" in rows["note"]
    js = json.loads(invoke(["summary", out, "--json"]).stdout)
    assert js["samples"] == n_samples and js["complete"] is False
    assert (js["time"] is None) == (n_samples == 0)
    res = invoke(["plot", out])
    assert res.exit_code == 0, res.stderr + repr(res.exception)
    if n_samples == 0:
        assert "holds no samples yet" in res.stderr and not (out / "plots").exists()
    else:
        assert (out / "plots" / "temperature.png").stat().st_size > 0
