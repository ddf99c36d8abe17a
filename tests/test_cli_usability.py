"""Usability of the command line and the sweep API, as a new user meets it: grid values,
sweep checks before any member runs, sweep as a campaign, CONFIG with --example, the ETA on a
cold start, progress of a resumed run, brackets in --help."""

import inspect
import io
import re
import time

import pytest
from typer.testing import CliRunner

import evmd
import evmd.jobs.ensemble
from evmd.campaign.cli import _parse_grid
from evmd.cli import app
from evmd.config import ConfigError
from evmd.jobs.ensemble import sweep

TINY = {"system": {"n": 100, "packing_fraction": 0.3},
        "run": {"duration": 0.5, "sample_interval": 0.1}}
LINE = re.compile(r"^evmd: t = ([0-9.e+-]+) / ([0-9.e+-]+) \(([0-9.]+)%\), \d+ events, "
                  r"\S+ events/s, (ETA (\d+|-) s|done in [0-9.]+ s)$")


def invoke(args):
    return CliRunner().invoke(app, [str(a) for a in args], terminal_width=200)


def assert_user_error(res, *needles):
    assert res.exit_code == 2, (res.exit_code, res.stdout, res.stderr, res.exception)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("evmd: error: "), res.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])


@pytest.fixture
def tiny_toml(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text("[system]\nn = 100\npacking_fraction = 0.3\n"
                    "[run]\nduration = 0.5\nsample_interval = 0.1\n")
    return path


@pytest.fixture
def no_members(monkeypatch):
    """The member task replaced by a recorder: tests of checks made before any member runs."""
    import evmd.campaign.core
    calls = []
    monkeypatch.setattr(evmd.campaign.core, "run_member", lambda *a, **k: calls.append(a) or {})
    return calls


# ----------------------------------------------------------------------------- 1 grid values
def test_grid_values_json_where_json_else_string():
    g = _parse_grid(["dynamics.collapse_guard=tc,none", "driving.kind=none,single",
                     "system.boundary=walls,periodic-x", "a.b=true,false,null,1e-3,[1,2],.5,-2"])
    assert g["dynamics.collapse_guard"] == ["tc", "none"]
    assert g["driving.kind"] == ["none", "single"]
    assert g["system.boundary"] == ["walls", "periodic-x"]
    assert g["a.b"] == [True, False, None, 1e-3, [1, 2], 0.5, -2]
    g = _parse_grid(["dynamics.collapse_guard=tc, none", "intruder.position=[1, 2], center"])
    assert g == {"dynamics.collapse_guard": ["tc", "none"],  # spaces after commas are ignored
                 "intruder.position": [[1, 2], "center"]}


def test_sweep_over_string_values(tiny_toml, tmp_path):
    """`evmd sweep` is a campaign (in --out) plus a table; a rerun reads the members."""
    out = tmp_path / "camp"
    args = ["sweep", tiny_toml, "-g", "dynamics.collapse_guard=tc,none", "--members", 1,
            "--workers", 1, "--out", out, "-q"]
    res = invoke(args)
    assert res.exit_code == 0, (res.stderr, res.exception)
    rows = [line.split(" | ")[0].lstrip("| ") for line in res.stdout.splitlines()[2:4]]
    assert sorted(rows) == ["none", "tc"]
    assert (out / "campaign.toml").exists() and len(list((out / "members").iterdir())) == 2
    again = invoke(args)
    assert again.exit_code == 0 and again.stdout == res.stdout
    assert "2 already done" in again.stderr


# ----------------------------------------------------------------------------- 2 sweep checks
def test_unknown_observable_before_any_member(tiny_toml, tmp_path, no_members):
    assert_user_error(invoke(["sweep", tiny_toml, "--members", 1, "--observable", "temp_mean",
                              "--out", tmp_path / "c"]),
                      "--observable = 'temp_mean'", "allowed:", "temperature_mean")
    assert no_members == [] and not (tmp_path / "c").exists()


def test_every_summary_key_is_an_allowed_observable():
    from evmd.campaign.cli import _check_observables
    cfg = {"system": {"n": 100, "packing_fraction": 0.3},
           "dynamics": {"restitution": 0.9, "friction": 1.0},
           "intruder": {"enabled": True, "force": 2.0},
           "run": {"duration": 0.5, "sample_interval": 0.1}}
    rec = evmd.jobs.ensemble.run_member(cfg, 0, 0)
    keys = [k for k, v in rec.items() if isinstance(v, (int, float)) and not isinstance(v, bool)
            and k not in ("root_seed", "member")]
    assert "mobility" in keys and "temperature_sem" in keys
    _check_observables(keys)  # no ConfigError


def test_sweep_out_must_be_a_campaign_directory(tiny_toml, tmp_path, no_members):
    (tmp_path / "afile").write_text("")
    assert_user_error(invoke(["sweep", tiny_toml, "--out", tmp_path / "afile"]),
                      "--out = ", "afile", "not a directory")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    assert_user_error(invoke(["sweep", tiny_toml, "--out", tmp_path / "full"]),
                      "holds no campaign")
    assert no_members == []


# ----------------------------------------------------------------------------- 3 run.seed
def test_run_seed_is_not_a_grid_key(tiny_toml, tmp_path, no_members):
    assert_user_error(invoke(["sweep", tiny_toml, "-g", "run.seed=1,2", "--out",
                              tmp_path / "c"]), "run.seed", "[1, 2]", "--root-seed")
    with pytest.raises(ConfigError, match="root_seed"):
        sweep(TINY, {"run.seed": [1, 2]}, members=1, out=tmp_path / "c")
    assert no_members == [] and not (tmp_path / "c").exists()


def test_unknown_grid_key_did_you_mean(tiny_toml, tmp_path, no_members):
    assert_user_error(invoke(["sweep", tiny_toml, "-g", "dynamics.restitutoin=0.8",
                              "--out", tmp_path / "c"]),
                      "dynamics.restitutoin", "did you mean 'dynamics.restitution'")
    assert no_members == []


# ----------------------------------------------------------------------------- 4 the API
def test_sweep_returns_the_member_summaries(tmp_path):
    """sweep() is a campaign: member summaries grid point by grid point; its members are
    the in-memory run_member's runs (same seeds, same trajectories)."""
    recs = sweep(TINY, {"dynamics.restitution": [0.8, 0.9]}, members=1, workers=1,
                 out=tmp_path / "c")
    assert [type(r) for r in recs] == [dict, dict]
    assert [r["config"]["dynamics"]["restitution"] for r in recs] == [0.8, 0.9]
    mem = [evmd.jobs.ensemble.run_member({**TINY, "dynamics": {"restitution": e}}, 0, 0)
           for e in (0.8, 0.9)]
    for r, m in zip(recs, mem):
        for key in ("temperature_mean", "collisions", "events", "min_gap"):
            assert r[key] == m[key], key


# ----------------------------------------------------------------------------- 5 --example
def test_run_config_and_example_refused(tiny_toml, tmp_path):
    out = tmp_path / "out"
    assert_user_error(invoke(["run", tiny_toml, "--example", "front", "--out", out, "-q"]),
                      "CONFIG = ", "--example = 'front'", "allowed: one of them")
    assert not out.exists()


# ----------------------------------------------------------------------------- 6, 7 progress
def progress_lines(text):
    parsed = [LINE.match(line) for line in text.splitlines()]
    assert parsed and all(parsed), text
    return [(float(m[1]), float(m[2]), float(m[3]), m[5]) for m in parsed]


def test_eta_does_not_count_compilation(tmp_path, monkeypatch):
    """A 1 s compilation before the event loop first returns (a cold numba cache): the ETA is
    measured from the first return on, not from the start (which printed ETA 9 s and more
    for a run of milliseconds)."""
    real = evmd.Simulation.compile

    def slow_compile(sim):
        time.sleep(1.0)
        real(sim)

    monkeypatch.setattr(evmd.Simulation, "compile", slow_compile)
    buf = io.StringIO()
    evmd.jobs.run.run(dict(TINY, run={"duration": 1.0, "sample_interval": 0.1}), tmp_path / "r",
                    quiet=False, progress_interval=0.0, stream=buf)
    lines = progress_lines(buf.getvalue())
    assert lines[0][3] == "-"  # not measured yet
    etas = [int(eta) for *_, eta in lines[1:-1]]
    assert len(etas) >= 5 and max(etas) <= 1, buf.getvalue()


def test_resumed_progress_is_of_the_whole_run(tmp_path):
    d = tmp_path / "r"
    evmd.jobs.run.run(dict(TINY, run={"duration": 1.0, "sample_interval": 0.1}), d)
    buf = io.StringIO()
    evmd.jobs.run.resume(d, until=2.0, quiet=False, progress_interval=0.0, stream=buf)
    lines = progress_lines(buf.getvalue())
    assert len(lines) >= 10 and lines[0][0] >= 1.0 and lines[-1][:3] == (2.0, 2.0, 100.0)
    for t, t_end, pct, _ in lines:
        assert pct == pytest.approx(100 * t / t_end, abs=0.06), (t, pct)


# ----------------------------------------------------------------------------- 8 --help
def bracketed(text):
    return re.findall(r"\[[^\]\s]+\]", text or "")


def test_help_shows_bracketed_text():
    root = invoke(["--help"])
    assert root.exit_code == 0 and "([packing] settings)" in root.stdout
    checked = 0
    for cmd in app.registered_commands:
        name = cmd.name or cmd.callback.__name__
        texts = [cmd.callback.__doc__] + [getattr(p.default, "help", None) for p in
                                          inspect.signature(cmd.callback).parameters.values()]
        res = invoke([name, "--help"])
        assert res.exit_code == 0, res.stdout
        flat = " ".join(res.stdout.split())
        for token in (tok for text in texts for tok in bracketed(text)):
            assert token in flat, (name, token, res.stdout)
            checked += 1
    assert checked >= 2  # [packing] (prepare) and [time] (resume --until) at least
