"""Progress output, `evmd summary` (table and --json) and `evmd plot`."""

import io
import json
import re
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

import evmd
from evmd.cli import app
from evmd.operations.progress import ProgressReporter
from evmd.operations.sampler import ObservableRecorder

CFG = {"system": {"n": 80, "packing_fraction": 0.4, "boundary": "periodic-x"},
       "dynamics": {"restitution": 0.9, "friction": 1.0},
       "intruder": {"enabled": True, "force": 4.0, "force_model": "kicks"},  # events
       "run": {"duration": 1.0, "sample_interval": 0.1}}
LINE = re.compile(r"^evmd: t = ([0-9.e+-]+) / 1 \(([0-9.]+)%\), (\d+) events, [0-9.e+-]+ "
                  r"events/s, (ETA (\d+|-) s|done in [0-9.]+ s)$")


class FakeTTY(io.StringIO):
    def isatty(self):
        return True


def run_with(reporter, events_per_call=1 << 21):
    sim = evmd.Simulation(CFG, seed=2)
    sim.add_operation(ObservableRecorder(0.1))  # stops every 0.1
    with reporter:
        sim.run(until=1.0, progress=reporter, events_per_call=events_per_call)
    return sim


def test_plain_status_lines_when_not_a_terminal():
    out = io.StringIO()
    sim = run_with(ProgressReporter(0.0, 1.0, interval=0.0, stream=out))
    lines = out.getvalue().splitlines()
    assert len(lines) >= 10  # one per return of the event loop (>= one per stop) + the last
    parsed = [LINE.match(line) for line in lines]
    assert all(parsed), lines
    t = np.array([float(m.group(1)) for m in parsed])
    assert np.all(np.diff(t) >= 0) and t[-1] == 1.0
    assert parsed[-1].group(4).startswith("done") and int(parsed[-1].group(3)) == \
        sim.counters["events"]
    assert "\x1b[" not in out.getvalue()  # no terminal control codes in batch logs


def test_status_lines_are_rate_limited():
    out = io.StringIO()
    run_with(ProgressReporter(0.0, 1.0, interval=3600.0, stream=out))
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and lines[1].endswith(" s") and "done" in lines[1]


def test_quiet_prints_nothing():
    out = io.StringIO()
    run_with(ProgressReporter(0.0, 1.0, quiet=True, interval=0.0, stream=out))
    assert out.getvalue() == ""


def test_rich_bar_on_a_terminal():
    out = FakeTTY()
    run_with(ProgressReporter(0.0, 1.0, interval=0.0, stream=out))
    text = out.getvalue()
    assert "events/s" in text and "100.0%" in text


def test_progress_moves_inside_an_epoch():
    """A long epoch (one stop at the end): the reporter is called every events_per_call events
    and reads the time reached (sim.reached_time, the next pending event), not the epoch's
    start time."""
    cfg = dict(CFG, run={"duration": 1.0, "sample_interval": 1.0})
    sim = evmd.Simulation(cfg, seed=2)
    seen = []
    sim.run(until=0.9, progress=lambda s, n: seen.append((s.time, s.reached_time)),
            events_per_call=2000)
    inside = [t for t0, t in seen if t0 == 0.0]
    assert len(inside) > 5
    assert np.all(np.diff(inside) >= 0) and 0 < inside[0] < inside[-2] <= 0.9


def test_cli_batch_output(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[system]\nn = 80\npacking_fraction = 0.4\n[run]\nduration = 1.0\n')
    cmd = [sys.executable, "-m", "evmd", "run", str(cfg), "--out", str(tmp_path / "a"),
           "--no-summary", "--progress-every", "0"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) >= 10 and all(LINE.match(line) for line in lines), lines
    quiet = subprocess.run(cmd[:6] + [str(tmp_path / "b"), "--no-summary", "-q"],
                           capture_output=True, text=True)
    assert quiet.returncode == 0 and quiet.stderr == "", quiet.stderr


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("prog") / "run"
    evmd.run(dict(CFG, run={"duration": 2.0, "sample_interval": 0.05}), d)
    return d


def test_summary_table_and_json(run_dir):
    runner = CliRunner()
    js = runner.invoke(app, ["summary", str(run_dir), "--json"])
    assert js.exit_code == 0, js.stderr
    s = json.loads(js.stdout)
    assert s["time"] == 2.0 and s["samples"] == 41
    table = runner.invoke(app, ["summary", str(run_dir)])
    assert table.exit_code == 0
    # key, value, [unit] (and a note), separated by two or more spaces
    rows = {p[0]: p[1:] for p in (re.split(r"\s{2,}", line) for line in table.stdout.splitlines())}
    assert rows["samples"] == ["41"]
    assert rows["temperature_mean"][1] == "[m_s R_s^2/time^2]"
    mean, sem = rows["temperature_mean"][0].split(" +- ")
    assert float(mean) == pytest.approx(s["temperature_mean"], rel=1e-5)
    assert float(sem) == pytest.approx(s["temperature_sem"], rel=0.05)


def test_plot_writes_pngs(run_dir, tmp_path):
    res = CliRunner().invoke(app, ["plot", str(run_dir), "--out", str(tmp_path / "p")])
    assert res.exit_code == 0, res.stderr
    names = sorted(p.name for p in (tmp_path / "p").iterdir())
    assert names == ["intruder.png", "momentum.png", "temperature.png"]
    for name in names:
        data = (tmp_path / "p" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert res.stdout.split() == [str(tmp_path / "p" / n) for n in
                                  ("temperature.png", "momentum.png", "intruder.png")]
