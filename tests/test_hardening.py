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


# ----------------------------------------------------------------------------- items 9, 10
def toml_of(d: dict) -> str:
    return "".join(f"[{sec}]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in keys.items())
                   for sec, keys in d.items())


def test_guarded_fraction_is_in_every_table_and_warned_once(tmp_path):
    """Guards issue 19 item 9: the collapse guard made collisions elastic without saying so.
    guarded_fraction is a row of every summary table (also when it is 0), and above
    summary.GUARD_WARN_FRACTION the run and `evmd summary` warn once on stderr, and the
    summary carries the warning as a field."""
    from evmd.analysis.summary import GUARD_WARN_FRACTION

    heavy = {"system": {"n": 100, "packing_fraction": 0.6},  # about 35% guarded
             "dynamics": {"restitution": 0.5, "friction": 1.0, "tc_time": 0.05},
             "run": {"duration": 1.0, "sample_interval": 0.1}}
    (tmp_path / "heavy.toml").write_text(toml_of(heavy))
    (tmp_path / "light.toml").write_text(toml_of(SMALL))
    res = invoke(["run", tmp_path / "heavy.toml", "--out", tmp_path / "h", "-q"])
    assert res.exit_code == 0, res.stderr
    assert res.stderr.count("evmd: warning: guarded_fraction = ") == 1, res.stderr
    row = next(r for r in res.stdout.splitlines() if r.startswith("guarded_fraction"))
    assert float(row.split()[1]) > GUARD_WARN_FRACTION
    res = invoke(["summary", tmp_path / "h", "--json"])
    assert res.stderr.count("evmd: warning: guarded_fraction") == 1
    assert "collapse guard" in json.loads(res.stdout)["warning"]
    res = invoke(["run", tmp_path / "light.toml", "--out", tmp_path / "l", "-q"])
    assert res.exit_code == 0 and "warning" not in res.stderr, res.stderr
    row = next(r for r in res.stdout.splitlines() if r.startswith("guarded_fraction"))
    assert float(row.split()[1]) <= GUARD_WARN_FRACTION
    assert "warning" not in json.loads(invoke(["summary", tmp_path / "l", "--json"]).stdout)


@pytest.mark.parametrize("guard, advice", [
    ("tc", 'dynamics.collapse_guard = "tc" is on: use a larger dynamics.tc_time (now 1e-05)'),
    ("none", 'use dynamics.collapse_guard = "tc"'),
    ("velocity", 'use dynamics.collapse_guard = "both" or a larger dynamics.guard_velocity')])
def test_watchdog_advice_fits_the_guard_in_use(guard, advice):
    """Guards issue 19 item 10: the watchdog recommended collapse_guard = "tc" when it was
    already on; the advice names what to change given the guard in use."""
    sim = evmd.Simulation({"system": {"n": 200, "packing_fraction": 0.3},
                           "dynamics": {"restitution": 0.9, "collapse_guard": guard}})
    sim.derived.expected_event_rate = 1e-3  # trips the watchdog at once
    with pytest.raises(evmd.SimulationError) as err:
        sim.run(duration=2000.0)
    assert advice in str(err.value)
    if guard == "tc":
        assert 'use dynamics.collapse_guard = "tc"' not in str(err.value)


# ----------------------------------------------------------------------------- item 2
DRIVEN = {"system": {"n": 120, "packing_fraction": 0.5, "boundary": "periodic-x"},
          "dynamics": {"restitution": 0.9, "friction": 1.0},
          "driving": {"kind": "single"},
          "intruder": {"enabled": True, "force": 5.0}}


def driven(duration, **output):
    return {**DRIVEN, "run": {"duration": duration, "sample_interval": 0.05, "seed": 11},
            "output": {"trajectory_interval": 0.1, **output}}


def _default_signals():
    """In the child before exec: signals as at a terminal (a test suite started in the
    background inherits SIGINT ignored, and so would evmd)."""
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGUSR1):
        signal.signal(s, signal.SIG_DFL)


def start_and_wait_for_event_loop(args, lines=3):
    """Start `evmd ...` with status lines on stderr and return once ``lines`` of them came:
    the run is then inside its event loop, however long start-up took (cold numba cache,
    loaded machine): nothing here depends on timing."""
    proc = subprocess.Popen([*EVMD, *map(str, args), "--no-summary", "--progress-every", "0"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_signals)
    for _ in range(lines):
        line = proc.stderr.readline()
        assert line.startswith("evmd: t = "), line + proc.stderr.read()
    return proc


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGUSR1])
def test_signal_writes_a_checkpoint_at_the_current_time(tmp_path, sig):
    """Guards issue 19 item 2: Ctrl-C and SIGTERM saved no checkpoint (the resume point was
    the last periodic one: t = 0 in the first 10 minutes) and SIGTERM exited silently. On
    SIGINT/SIGTERM/SIGUSR1 `evmd run` writes a checkpoint at the next stop of the event loop
    (within one sample interval of the signal), exits with 128 + the signal number and one
    line naming the run directory and `evmd resume`; the resumed run is bitwise the
    uninterrupted one (compared with tests/test_checkpoint.py's snapshot)."""
    from tests.test_checkpoint import assert_bitwise, files_open, snapshot

    (tmp_path / "c.toml").write_text(toml_of(driven(1000.0)))  # never ends by itself here
    out = tmp_path / "r"
    proc = start_and_wait_for_event_loop(["run", tmp_path / "c.toml", "--out", out])
    proc.send_signal(sig)
    rest = proc.stderr.read()
    assert proc.wait() == 128 + sig, rest
    lines = rest.strip().splitlines()
    assert len(lines) >= 1 and "Traceback" not in rest, rest
    msg = lines[-1]
    assert msg.startswith(f"evmd: interrupted by {signal.Signals(sig).name}; checkpoint at t = ")
    assert str(out) in msg and f"evmd resume {out}" in msg
    data = files_open(out)
    assert data.time > 0 and not data.complete  # not the start checkpoint: t = 0
    assert data.observables["time"][-1] == data.time or data.time % 1.0 == 0.0
    until = data.time + 0.5
    res = subprocess.run([*EVMD, "resume", out, "--until", str(until), "-q", "--no-summary"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    evmd.run({**driven(until)}, tmp_path / "ref")
    assert_bitwise(snapshot(tmp_path / "ref"), snapshot(out), min_samples=5)
