"""What a user meets first through the Python API and the summary: values from numpy grids,
config files next to their data, clear messages for runs that cannot be made, a summary that
says what each number is and why one is missing."""

import json
import math
import warnings

import numpy as np
import pytest

import evmd
from evmd import Config, ConfigError, Simulation, load_config
from evmd.analysis.summary import KEYS, NOT_APPLICABLE, format_table, summarize

SMALL = {"system": {"n": 60, "packing_fraction": 0.3}, "run": {"duration": 0.5,
                                                               "sample_interval": 0.1}}


def test_numpy_scalars_are_accepted_as_the_numbers_they_are():
    """Grids built with np.arange / np.linspace hand numpy scalars to the config."""
    cfg = Config.from_dict({"system": {"n": np.int64(100), "packing_fraction": np.float32(0.5),
                                       "small_fraction": np.float64(0.5)},
                            "intruder": {"enabled": np.bool_(True), "force": np.int32(2),
                                         "position": [np.float32(3.0), np.int64(4)]},
                            "run": {"seed": np.uint8(3)}})
    assert type(cfg.system.n) is int and cfg.system.n == 100
    assert type(cfg.system.packing_fraction) is float
    assert cfg.system.packing_fraction == pytest.approx(0.5)
    assert cfg.intruder.enabled is True and type(cfg.intruder.force) is float
    assert cfg.intruder.position == [3.0, 4.0] and cfg.run.seed == 3
    json.dumps(cfg.to_dict())  # storable as the run's provenance
    with pytest.raises(ConfigError, match=r"system.n must be an integer, got .*2\.5"):
        Config.from_dict({"system": {"n": np.float64(2.5)}})
    with pytest.raises(ConfigError, match="intruder.enabled must be true or false"):
        Config.from_dict({"intruder": {"enabled": np.int64(1)}})


def test_sample_interval_longer_than_the_duration_is_refused(tmp_path):
    """Where a run is planned from run.duration (evmd.run, ensemble members, sweep grids); a
    config alone, or one read back from an older run file, is not refused."""
    bad = {**SMALL, "run": {"duration": 1.0, "sample_interval": 5.0}}
    msg = r"run.sample_interval = 5.0 is longer than run.duration = 1.0.*sample_interval <= duration"
    with pytest.raises(ConfigError, match=msg):
        evmd.run(bad, tmp_path / "r")
    assert not (tmp_path / "r").exists()
    from evmd.jobs.ensemble import grid_configs
    with pytest.raises(ConfigError, match=msg):
        grid_configs(bad, {"dynamics.restitution": [0.9]})
    Config.from_dict(bad)
    evmd.run({**SMALL, "run": {"duration": 0.0, "sample_interval": 5.0}}, tmp_path / "r0")


def test_checkpoint_of_a_config_sampled_more_sparsely_than_its_duration_restores():
    """Run files written before the check (duration 0.05, samples every 0.1) stay resumable."""
    sim = Simulation({**SMALL, "run": {"duration": 0.05, "sample_interval": 0.1}})
    sim.run(until=0.3)
    back = Simulation.from_checkpoint(sim.checkpoint())
    back.run(until=0.6)
    sim.run(until=0.6)
    assert np.array_equal(back.positions, sim.positions)


def test_config_objects_are_coerced_like_dicts():
    c = Config()
    c.system.n = np.int64(50)
    c.intruder.position = np.array([3.0, 4.0])
    c2 = evmd.config.as_config(c)
    assert type(c2.system.n) is int and c2.intruder.position == [3.0, 4.0]


def test_commented_toml_reads_back_for_any_string_and_numpy_values():
    import tomllib

    from evmd.config import to_toml
    c = Config.from_dict({"system": {"initial": 'x\U0001F600 "q" \\ \t\x7f\x01 é.h5'}})
    c.system.packing_fraction = np.float64(0.3)
    back = tomllib.loads(to_toml(c))
    assert back["system"]["initial"] == c.system.initial
    assert back["system"]["packing_fraction"] == 0.3


def test_sweep_table_groups_list_and_mixed_type_values_in_grid_order():
    from evmd.jobs.ensemble import table
    recs = [{"config": {"intruder": {"position": p}, "driving": {"frequency": f}}, "x": x}
            for p, f, x in [([10.0, 10.0], "enskog", 1.0), ([10.0, 10.0], "enskog", 3.0),
                            ([20.0, 10.0], 2.0, 5.0), ("center", 2.0, 7.0)]]
    rows = table(recs, ["intruder.position", "driving.frequency"], "x")
    assert [(r["intruder.position"], r["driving.frequency"], r["x"], r["members"])
            for r in rows] == [([10.0, 10.0], "enskog", 2.0, 2), ([20.0, 10.0], 2.0, 5.0, 1),
                               ("center", 2.0, 7.0, 1)]


def test_force_on_a_disabled_intruder_warns():
    with pytest.warns(UserWarning, match="intruder.force = 5.0 has no effect"):
        Config.from_dict({"intruder": {"force": 5.0}})
    with warnings.catch_warnings():  # not when read back from a run file
        warnings.simplefilter("error")
        Config.from_dict({"intruder": {"force": 5.0}}, stored=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Config.from_dict({"intruder": {"force": 5.0, "enabled": True}})


def test_relative_initial_path_is_relative_to_the_config_file(tmp_path, monkeypatch):
    sub = tmp_path / "study"
    sub.mkdir()
    (sub / "run.toml").write_text('[system]\ninitial = "prep/prepared.h5"\n')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    cfg = load_config("../study/run.toml")
    assert cfg.system.initial == str((sub / "prep" / "prepared.h5").resolve())
    (sub / "abs.toml").write_text(f'[system]\ninitial = "{tmp_path / "x.h5"}"\n')
    assert load_config(sub / "abs.toml").system.initial == str(tmp_path / "x.h5")


def test_load_config_takes_a_dict_or_a_config_too():
    assert load_config({"system": {"n": 50}}).system.n == 50
    assert load_config(Config()).system.n == Config().system.n
    with pytest.raises(ConfigError, match="is a directory"):
        load_config(".")


def test_run_arguments_name_what_is_wrong():
    sim = Simulation(SMALL)
    with pytest.raises(ValueError, match=r"duration = -1.0 must be a finite number >= 0"):
        sim.run(duration=-1.0)
    with pytest.raises(ValueError, match=r"until = nan must be a finite time"):
        sim.run(until=math.nan)
    with pytest.raises(ValueError, match=r"until = -2.0 is before the current time 0.0"):
        sim.run(until=-2.0)


def test_too_few_particles_names_system_n():
    with pytest.raises(ConfigError, match=r"increase system.n \(now 2, at packing fraction"):
        Simulation({"system": {"n": 2, "packing_fraction": 0.3}})
    with pytest.raises(ConfigError, match=r"increase system.n \(now 20, at"):  # intruder excluded
        Simulation({"system": {"n": 20, "packing_fraction": 0.5},
                    "intruder": {"enabled": True, "radius": 10.0}})


@pytest.fixture(scope="module")
def periodic_x_summary(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    evmd.run({"system": {"n": 200, "packing_fraction": 0.4, "boundary": "periodic-x",
                         "aspect_ratio": 0.5},
              "dynamics": {"restitution": 0.9, "friction": 1.0},
              "intruder": {"enabled": True, "force": 5.0},
              "run": {"duration": 2.0, "sample_interval": 0.1}}, out, quiet=True)
    return summarize(evmd.RunData(out))


def test_every_summary_key_has_a_unit_and_a_meaning(periodic_x_summary):
    s = periodic_x_summary
    for k in s:
        assert k.endswith("_sem") or k in KEYS, f"summary key {k} is not described in KEYS"
    assert set(NOT_APPLICABLE) <= set(KEYS)


def test_summary_table_says_why_a_number_is_missing(periodic_x_summary):
    s = periodic_x_summary
    assert s["compressibility_factor"] is None  # periodic boxes only
    table = format_table(s)
    line = next(r for r in table.splitlines() if r.startswith("compressibility_factor"))
    assert "n/a: periodic boxes only" in line
    line = next(r for r in table.splitlines() if r.startswith("wall_seconds"))
    assert "[s] inside the event loop" in line
    line = next(r for r in table.splitlines() if r.startswith("mobility "))
    assert "+-" in line and "[time/m_s]" in line


def test_evmd_config_prints_a_commented_toml_that_reads_back(tmp_path):
    """`evmd config > my.toml` gives a config to edit: every key with its docstring as a
    comment, and read back it is the same Config."""
    import tomllib

    from typer.testing import CliRunner

    from evmd.cli import app
    from evmd.config import field_docs

    src = tmp_path / "in.toml"
    src.write_text('[system]\nn = 123\nboundary = "periodic-x"\n[intruder]\nenabled = true\n'
                   'position = [3.0, 4.5]\n[driving]\nfrequency = 2.5\n')
    res = CliRunner().invoke(app, ["config", str(src)])
    assert res.exit_code == 0, res.stderr
    assert Config.from_dict(tomllib.loads(res.stdout)) == load_config(src)
    docs = field_docs()
    for sec, keys in Config().to_dict().items():
        for key in keys:
            assert f"{sec}.{key}" in docs, f"{sec}.{key} has no docstring in evmd/config.py"
    line = next(r for r in res.stdout.splitlines() if r.startswith("friction ="))
    assert "# [1/time] viscous friction gamma" in line
    js = CliRunner().invoke(app, ["config", str(src), "--json"])
    assert json.loads(js.stdout)["system"]["n"] == 123
