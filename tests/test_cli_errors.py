"""Bad input through the command line: every item ends with exit status 2 and one message
line naming the parameter, the value and the allowed range, before any output file is touched
(the output directory is not created; an existing run is left byte for byte as it was)."""

import math

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from evmd import Config
from evmd.cli import app
from evmd.init.start import start_state
from evmd.io.states import write_states
from evmd.model.state import State

SMALL = {"system": {"n": 40, "packing_fraction": 0.3}, "run": {"duration": 0.2,
                                                               "sample_interval": 0.1}}


def toml(d: dict) -> str:
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, float) and math.isnan(v):
            return "nan"
        if isinstance(v, float) and math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    return "\n".join(f"[{sec}]\n" + "\n".join(f"{k} = {val(v)}" for k, v in keys.items())
                     for sec, keys in d.items()) + "\n"


def merged(extra: dict) -> dict:
    out = {sec: dict(keys) for sec, keys in SMALL.items()}
    for sec, keys in extra.items():
        out.setdefault(sec, {}).update(keys)
    return out


def invoke(args):
    return CliRunner().invoke(app, [str(a) for a in args])


def assert_user_error(res, *needles):
    assert res.exit_code == 2, (res.exit_code, res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("evmd: error: "), res.stderr
    assert "Traceback" not in res.stderr + res.stdout
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def run_bad(tmp_path, cfg: dict, *needles):
    path = tmp_path / "bad.toml"
    path.write_text(toml(cfg))
    out = tmp_path / "out"
    res = invoke(["run", path, "--out", out, "-q"])
    msg = assert_user_error(res, *needles)
    assert not out.exists(), "an output directory was created for a bad input"
    return msg


@pytest.mark.parametrize("eps", [0.0, -0.5, 1.5, float("nan")])
def test_restitution_outside_range(tmp_path, eps):
    run_bad(tmp_path, merged({"dynamics": {"restitution": eps}}), "dynamics.restitution",
            "0 < restitution <= 1", repr(eps))


@pytest.mark.parametrize("gamma", [-1.0, float("nan"), float("inf")])
def test_friction_negative_or_not_finite(tmp_path, gamma):
    run_bad(tmp_path, merged({"dynamics": {"friction": gamma}}), "dynamics.friction", ">= 0",
            repr(gamma))


@pytest.mark.parametrize("eta", [0.0, -0.1, 0.95])
def test_packing_fraction_outside_range(tmp_path, eta):
    run_bad(tmp_path, merged({"system": {"packing_fraction": eta}}), "system.packing_fraction",
            "0 < packing_fraction < 0.9069", repr(eta))


def test_packing_fraction_beyond_start_protocol(tmp_path):
    # 0.88 is a valid packing fraction (< 0.9069), but the compression jams before it: the
    # message names the reachable packing fraction and what to do
    run_bad(tmp_path, merged({"system": {"packing_fraction": 0.88}}), "system.packing_fraction",
            "0.88", "cannot be reached", "jammed", "growth_rate")


def test_unknown_boundary(tmp_path):
    run_bad(tmp_path, merged({"system": {"boundary": "periodic-z"}}), "system.boundary",
            "'periodic-z'", "periodic | periodic-x | walls")


def test_unknown_driving_kind(tmp_path):
    run_bad(tmp_path, merged({"driving": {"kind": "vibrating"}}), "driving.kind", "'vibrating'",
            "auto | single | pair | none")


def test_unknown_key_did_you_mean(tmp_path):
    run_bad(tmp_path, merged({"dynamics": {"restitutoin": 0.9}}), "'restitutoin'",
            "[dynamics]", "did you mean 'restitution'")


def test_unknown_section_did_you_mean(tmp_path):
    run_bad(tmp_path, merged({"dynamic": {"restitution": 0.9}}), "[dynamic]",
            "did you mean 'dynamics'")


# ----------------------------------------------------------------------------- start states
def good_state(seed=0) -> State:
    return start_state(Config.from_dict(SMALL), np.random.default_rng(seed))


def run_with_initial(tmp_path, state):
    f = write_states(tmp_path / "start.h5", [state])
    return merged({"system": {"initial": str(f)}})


def test_start_state_file_is_used(tmp_path):
    """The good case, so that the failures below are failures of the check alone."""
    st = good_state()
    path = tmp_path / "ok.toml"
    path.write_text(toml(run_with_initial(tmp_path, st)))
    res = invoke(["run", path, "--out", tmp_path / "out", "-q", "--no-summary"])
    assert res.exit_code == 0, res.stderr
    with h5py.File(tmp_path / "out" / "run.h5") as h5:
        assert h5.attrs["start_method"].startswith("file:")


def test_start_state_with_overlap(tmp_path):
    st = good_state()
    st.positions[7] = st.positions[3] + np.array([0.5, 0.0])  # closer than any sigma >= 2
    st.positions[7] %= [st.box.lx, st.box.lz]
    sigma = st.radii[3] + st.radii[7]
    msg = run_bad(tmp_path, run_with_initial(tmp_path, st), "particles 3 and 7 overlap",
                  "distance 0.5", f"sigma {sigma:.12g}")
    assert "start state" in msg


def test_start_state_outside_box(tmp_path):
    st = good_state()
    st.positions[5, 0] = -3.0
    run_bad(tmp_path, run_with_initial(tmp_path, st), "particle 5", "x = -3", "outside the box")


def test_start_state_nan_velocity(tmp_path):
    st = good_state()
    st.velocities[11, 1] = np.nan
    run_bad(tmp_path, run_with_initial(tmp_path, st), "particle 11", "non-finite velocities",
            "nan")


def test_start_state_wrong_particle_count(tmp_path):
    st = good_state()
    cfg = run_with_initial(tmp_path, st)
    cfg["system"]["n"] = 41
    run_bad(tmp_path, cfg, "system.initial", "40 particles", "system.n = 41")


def test_start_state_truncated_file(tmp_path):
    f = write_states(tmp_path / "start.h5", [good_state()])
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])
    run_bad(tmp_path, merged({"system": {"initial": str(f)}}), "system.initial",
            "cannot be read", "truncated")


def test_start_state_foreign_hdf5(tmp_path):
    f = tmp_path / "foreign.h5"
    with h5py.File(f, "w") as h5:
        h5["positions"] = np.zeros((40, 2))
    run_bad(tmp_path, merged({"system": {"initial": str(f)}}), "system.initial",
            "not an evmd state or run file")


# ----------------------------------------------------------------------------- run files
@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    cfg = d / "small.toml"
    cfg.write_text(toml(merged({"output": {"trajectory_interval": 0.1}})))
    out = d / "run"
    res = invoke(["run", cfg, "--out", out, "-q", "--no-summary"])
    assert res.exit_code == 0, res.stderr
    return cfg, out


@pytest.mark.parametrize("command", [["summary"], ["resume"], ["plot"],
                                     ["export", "--to", "lammps-dump"]])
def test_truncated_run_file(tmp_path, finished_run, command):
    data = (finished_run[1] / "run.h5").read_bytes()
    d = tmp_path / "trunc"
    d.mkdir()
    (d / "run.h5").write_bytes(data[: len(data) // 3])
    res = invoke([command[0], d, *command[1:]])
    assert_user_error(res, "run.h5", "cannot be read", "truncated")


@pytest.mark.parametrize("command", [["summary"], ["resume"], ["plot"], ["export"]])
def test_foreign_hdf5_run_file(tmp_path, command):
    d = tmp_path / "foreign"
    d.mkdir()
    with h5py.File(d / "run.h5", "w") as h5:
        h5.attrs["format"] = "something-else"
    res = invoke([command[0], d, *command[1:]])
    assert_user_error(res, "is not an evmd run file", "something-else")


def test_not_hdf5_at_all(tmp_path):
    d = tmp_path / "text"
    d.mkdir()
    (d / "run.h5").write_text("this is not HDF5\n")
    assert_user_error(invoke(["summary", d]), "cannot be read", "not HDF5")


def test_missing_run(tmp_path):
    assert_user_error(invoke(["resume", tmp_path / "nothing"]), "does not exist")


def test_output_dir_holds_a_run(tmp_path, finished_run):
    cfg, out = finished_run
    before = (out / "run.h5").read_bytes()
    assert_user_error(invoke(["run", cfg, "--out", out, "-q"]), "already holds a run",
                      "--overwrite")
    assert (out / "run.h5").read_bytes() == before


def test_overwrite_with_bad_input_keeps_old_run(tmp_path, finished_run):
    _, out = finished_run
    before = (out / "run.h5").read_bytes()
    bad = tmp_path / "bad.toml"
    bad.write_text(toml(merged({"dynamics": {"restitution": 2.0}})))
    assert_user_error(invoke(["run", bad, "--out", out, "--overwrite", "-q"]),
                      "dynamics.restitution")
    assert (out / "run.h5").read_bytes() == before


def test_overwrite_replaces_run(tmp_path, finished_run):
    cfg, out = finished_run
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "run.h5").write_bytes((out / "run.h5").read_bytes())
    (copy / "trajectory").mkdir()
    (copy / "trajectory" / "frames-000000000-000000099.h5").write_bytes(b"old segment")
    (copy / "notes.txt").write_text("user file")
    res = invoke(["run", cfg, "--out", copy, "--overwrite", "-q", "--no-summary"])
    assert res.exit_code == 0, res.stderr
    assert not (copy / "trajectory" / "frames-000000000-000000099.h5").exists()
    assert (copy / "notes.txt").read_text() == "user file"


def test_incomplete_run_suggests_resume(tmp_path, finished_run):
    cfg, out = finished_run
    d = tmp_path / "inc"
    d.mkdir()
    with h5py.File(out / "run.h5") as src, h5py.File(d / "run.h5", "w") as dst:
        for k, v in src.attrs.items():
            dst.attrs[k] = v
        dst.attrs["complete"] = False
        dst.create_group("observables")
    assert_user_error(invoke(["run", cfg, "--out", d, "-q"]), f"evmd resume {d}")


def test_resume_until_before_checkpoint(finished_run):
    assert_user_error(invoke(["resume", finished_run[1], "--until", "0.05"]), "--until = 0.05",
                      "allowed: a time >= the checkpoint's time 0.2")


def test_export_unknown_format(finished_run):
    assert_user_error(invoke(["export", finished_run[1], "--to", "xyz"]), "--to = 'xyz'",
                      "lammps-dump")


def test_second_writer_is_refused(tmp_path, finished_run):
    import fcntl
    import os
    cfg, out = finished_run
    fd = os.open(out / ".evmd.lock", os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as a running `evmd resume` holds it
        assert_user_error(invoke(["resume", out, "--until", "0.4"]),
                          "is being written by another evmd process")
        assert_user_error(invoke(["run", cfg, "--out", out, "--overwrite", "-q"]),
                          "is being written by another evmd process")
    finally:
        os.close(fd)


def test_write_failure_is_one_message_and_resumable(tmp_path, finished_run, monkeypatch):
    """A failing write (disk full) mid-run: one line, the last checkpoint stays readable and
    `evmd resume` finishes the run."""
    import evmd.io.runfile
    cfg_path, _ = finished_run
    real, calls = evmd.io.runfile.atomic_h5, []

    def flaky(path):
        calls.append(path)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real(path)

    monkeypatch.setattr(evmd.io.runfile, "atomic_h5", flaky)
    cfg = tmp_path / "c.toml"
    cfg.write_text(toml(merged({"run": {"duration": 0.6}, "output": {"checkpoint_interval": 0.2}})))
    out = tmp_path / "out"
    assert_user_error(invoke(["run", cfg, "--out", out, "-q"]), "No space left on device",
                      "run.h5 holds the last checkpoint", f"evmd resume {out}")
    monkeypatch.setattr(evmd.io.runfile, "atomic_h5", real)
    with h5py.File(out / "run.h5", "r") as h5:
        assert h5.attrs["time"] == 0.0 and not h5.attrs["complete"]
    res = invoke(["resume", out, "--no-summary", "-q"])
    assert res.exit_code == 0, res.stderr
    with h5py.File(out / "run.h5", "r") as h5:
        assert h5.attrs["complete"] and len(h5["observables/temperature/time"]) == 7
