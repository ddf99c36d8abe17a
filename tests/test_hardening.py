"""Faults and bad input a real user hits (issue 19): each ends cleanly (one line on stderr,
exit status 2, or a note and exit status 0 where the command can still do its job), and no
data is lost or silently wrong. Each test says in its docstring what it guards."""

import contextlib
import json
import os
import signal
import subprocess
import sys

import h5py
import numpy as np
import pytest

import evmd
from evmd.io.runfile import RunData, RunFile
from evmd.operations.sampler import Sampler
from tests.test_cli_errors import assert_user_error as one_error_line, invoke

EVMD = [sys.executable, "-m", "evmd"]
SMALL = {"system": {"n": 40, "packing_fraction": 0.3},
         "dynamics": {"restitution": 0.9, "friction": 1.0},
         "run": {"duration": 0.4, "sample_interval": 0.1}}


def run_with_samples(out, n_samples: int):
    """A run directory as a run in progress (or stopped) leaves it: run.h5 written at its
    first checkpoint (t = 0, before any sample) or after ``n_samples`` samples."""
    sim = evmd.Simulation(SMALL, seed=1)
    log = Sampler(0.1)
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


# ----------------------------------------------------------------------------- items 3, 4, 5
@contextlib.contextmanager
def mounted(path, *options):
    """A tmpfs (options "size=3m") or a read-only bind mount (options "bind", source) at
    ``path``; skips the test where mounting is not allowed (not root, no CAP_SYS_ADMIN)."""
    path.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0:
        pytest.skip("mounting a file system needs root")
    if options[0] == "bind":
        cmds = [["mount", "--bind", str(options[1]), str(path)],
                ["mount", "-o", "remount,bind,ro", str(path)]]
    else:
        cmds = [["mount", "-t", "tmpfs", "-o", options[0], "tmpfs", str(path)]]
    for k, cmd in enumerate(cmds):
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            if k:
                subprocess.run(["umount", str(path)])
            pytest.skip(f"cannot mount here: {res.stderr.strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=True)


FULL = {"system": {"n": 2000, "packing_fraction": 0.5},
        "dynamics": {"restitution": 0.9, "friction": 1.0},
        "run": {"duration": 2.0, "sample_interval": 0.05, "seed": 3},
        "output": {"trajectory_interval": 0.05, "checkpoint_interval": 0.5}}  # ~96 kB a frame


def referenced_only(out):
    """Every file in DIR/trajectory is a segment the checkpoint of run.h5 (or of run_prev.h5,
    the previous one) refers to, and no temporary file is left: nothing orphaned keeps the
    disk full."""
    from evmd.io.runfile import referenced_segments

    wanted = {os.path.basename(s["file"]) for s in referenced_segments(out)}
    present = set(os.listdir(out / "trajectory")) if (out / "trajectory").exists() else set()
    assert present <= wanted, present - wanted
    assert not [p for p in os.listdir(out) if p.endswith(".tmp")]


def assert_disk_full_line(stderr, out):
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr[:3000]
    assert "Exception ignored" not in stderr and "Traceback" not in stderr
    line = lines[0]
    assert line.startswith("evmd: error: writing ") and "No space left on device" in line
    assert "MB free" in line and "the rest of the run needs about" in line, line
    assert f"evmd resume {out}" in line


def test_disk_full_on_a_small_tmpfs_is_one_line_and_resumable(tmp_path):
    """Guards issue 19 item 3 on a real full disk (a 3 MB tmpfs): the run flooded stderr with
    h5py "Exception ignored" tracebacks and segfaulted, and an orphaned segment kept the disk
    full so that resume crashed again. Now: one line naming the path and the space needed,
    exit 2, no orphaned files, and `evmd resume` finishes the run once space is freed; the
    result is bitwise the uninterrupted run."""
    from tests.test_checkpoint import assert_bitwise, snapshot

    (tmp_path / "c.toml").write_text(toml_of(FULL))
    with mounted(tmp_path / "disk", "size=3m") as disk:
        out = disk / "r"
        res = subprocess.run([*EVMD, "run", tmp_path / "c.toml", "--out", out, "-q"],
                             capture_output=True, text=True)
        assert res.returncode == 2, res.stderr[:3000]
        assert_disk_full_line(res.stderr, out)
        referenced_only(out)
        assert not RunData(out).complete
        res = subprocess.run([*EVMD, "resume", out, "-q"], capture_output=True, text=True)
        assert res.returncode == 2  # still full: the same clean line, nothing more orphaned
        assert_disk_full_line(res.stderr, out)
        referenced_only(out)
        subprocess.run(["mount", "-o", "remount,size=64m", str(disk)], check=True)
        res = subprocess.run([*EVMD, "resume", out, "-q", "--no-summary"],
                             capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
        evmd.run(FULL, tmp_path / "ref")
        assert_bitwise(snapshot(tmp_path / "ref"), snapshot(out))


def test_disk_full_before_a_frame_is_one_line_and_resumable(tmp_path, monkeypatch):
    """Guards issue 19 item 3 where no tmpfs can be mounted (CI without root): the free space
    the file system reports is made small (evmd.io.checkpoint.free_bytes), which is what a
    full disk looks like to the check made before HDF5 writes into a trajectory segment and to
    the message. Same assertions as on the tmpfs, in process."""
    import evmd.io.checkpoint as ck

    real = ck.free_bytes
    cfg = {**SMALL, "run": {"duration": 1.0, "sample_interval": 0.05},
           "output": {"trajectory_interval": 0.05, "checkpoint_interval": 0.2}}
    (tmp_path / "c.toml").write_text(toml_of(cfg))
    out = tmp_path / "r"
    calls = []

    def free(directory):
        calls.append(directory)
        return 1000 if len(calls) > 8 else real(directory)

    monkeypatch.setattr(ck, "free_bytes", free)
    res = invoke(["run", tmp_path / "c.toml", "--out", out, "-q"])
    assert res.exit_code == 2, res.stderr
    assert_disk_full_line(res.stderr, out)
    referenced_only(out)
    monkeypatch.setattr(ck, "free_bytes", real)
    res = invoke(["resume", out, "-q", "--no-summary"])
    assert res.exit_code == 0, res.stderr
    assert RunData(out).complete and RunData(out).n_frames == 21


def test_read_only_file_system_is_one_line(tmp_path):
    """Guards issue 19 item 4: run, resume, plot and export on a read-only file system (a
    read-only bind mount: as root a chmod'ed directory is still writable) gave tracebacks;
    now one line each naming the path, exit 2, and nothing changed."""
    src = tmp_path / "src"
    src.mkdir()
    cfg = {**SMALL, "output": {"trajectory_interval": 0.1}}
    (tmp_path / "c.toml").write_text(toml_of(cfg))
    evmd.run(cfg, src / "done")
    evmd.run(cfg, src / "part")
    with h5py.File(src / "part" / "run.h5", "r+") as h5:
        h5.attrs["complete"] = False
    before = {p: p.read_bytes() for p in src.rglob("*") if p.is_file()}
    with mounted(tmp_path / "ro", "bind", src) as ro:
        for args in (["run", tmp_path / "c.toml", "--out", ro / "new", "-q"],
                     ["run", tmp_path / "c.toml", "--out", ro / "done", "--overwrite", "-q"],
                     ["resume", ro / "part", "-q"], ["resume", ro / "done", "--until", 1.0],
                     ["plot", ro / "done"], ["export", ro / "done"]):
            res = subprocess.run([*EVMD, *map(str, args)], capture_output=True, text=True)
            assert res.returncode == 2, (args, res.stderr)
            line = one_error_line(_Res(res))
            assert "read-only file system" in line.lower() and str(ro) in line, line
    assert {p: p.read_bytes() for p in src.rglob("*") if p.is_file()} == before


class _Res:
    """A subprocess result seen as a CliRunner result (exit_code, stdout, stderr)."""

    def __init__(self, res):
        self.exit_code, self.stdout, self.stderr = res.returncode, res.stdout, res.stderr


def test_run_without_overwrite_keeps_segments_of_an_earlier_run(tmp_path):
    """Guards issue 19 item 5: `evmd run` without --overwrite deleted the trajectory segments
    of an earlier run whose run.h5 was gone. It now refuses by name; --overwrite deletes."""
    cfg = {**SMALL, "output": {"trajectory_interval": 0.1}}
    (tmp_path / "c.toml").write_text(toml_of(cfg))
    out = tmp_path / "r"
    evmd.run(cfg, out)
    (out / "run.h5").unlink()
    (out / "run_prev.h5").unlink()
    before = {p.name: p.read_bytes() for p in (out / "trajectory").iterdir()}
    assert before
    one_error_line(invoke(["run", tmp_path / "c.toml", "--out", out, "-q"]),
                   f"{out / 'trajectory'} holds", "but no run.h5", "--overwrite")
    assert {p.name: p.read_bytes() for p in (out / "trajectory").iterdir()} == before
    res = invoke(["run", tmp_path / "c.toml", "--out", out, "-q", "--overwrite"])
    assert res.exit_code == 0, res.stderr


# ----------------------------------------------------------------------------- small ones
def write(path, data: bytes):
    path.write_bytes(data)
    return path


BASE_TOML = b"[system]\nn = 40\npacking_fraction = 0.3\n[run]\nduration = 0.2\nsample_interval = 0.1\n"


def test_non_utf8_config_is_one_line(tmp_path):
    """Guards: a Latin-1 config gave a UnicodeDecodeError traceback."""
    cfg = write(tmp_path / "c.toml", BASE_TOML + "# caf\u00e9\n".encode("latin-1"))
    one_error_line(invoke(["run", cfg, "--out", tmp_path / "o", "-q"]), "is not UTF-8 text",
                   "byte 0xe9 on line 7")
    assert not (tmp_path / "o").exists()


def test_utf8_bom_config_is_read(tmp_path):
    """Guards: a config saved with a UTF-8 byte-order mark was rejected as "Invalid
    statement"; it reads as the same config without it."""
    with_bom = write(tmp_path / "bom.toml", b"\xef\xbb\xbf" + BASE_TOML)
    plain = write(tmp_path / "plain.toml", BASE_TOML)
    assert evmd.load_config(with_bom) == evmd.load_config(plain)


def test_empty_config_warns(tmp_path):
    """Guards: an empty TOML ran the library defaults silently."""
    res = invoke(["config", write(tmp_path / "e.toml", b"")])
    assert res.exit_code == 0
    assert "evmd: warning: config file" in res.stderr and "sets nothing" in res.stderr


def test_out_through_a_file_is_one_line(tmp_path):
    """Guards: `--out afile/sub` gave a NotADirectoryError traceback (after the start state
    was built)."""
    cfg = write(tmp_path / "c.toml", BASE_TOML)
    (tmp_path / "afile").write_text("x")
    one_error_line(invoke(["run", cfg, "--out", tmp_path / "afile" / "sub", "-q"]),
                   "--out = ", "is a file, not a directory")


def test_seed_beyond_64_bits_is_refused_before_any_file(tmp_path):
    """Guards: --seed 18446744073709551616 gave an HDF5 TypeError and left an empty
    directory."""
    cfg = write(tmp_path / "c.toml", BASE_TOML)
    one_error_line(invoke(["run", cfg, "--out", tmp_path / "o", "-q", "--seed",
                           "18446744073709551616"]), "seed = 18446744073709551616",
                   "0 <= seed < 2**63")
    assert not (tmp_path / "o").exists()
    with pytest.raises(evmd.ConfigError, match="run.seed"):
        evmd.Config.from_dict({"run": {"seed": 2**63}})


def test_failed_run_leaves_no_empty_directory(tmp_path, monkeypatch):
    """Guards: a run that fails before its first run.h5 (here the first write) leaves no
    empty output directory behind."""
    import evmd.io.runfile

    def failing(path):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(evmd.io.runfile, "atomic_h5", failing)
    one_error_line(invoke(["run", write(tmp_path / "c.toml", BASE_TOML), "--out",
                           tmp_path / "o", "-q"]), "No space left on device")
    assert not (tmp_path / "o").exists()


def test_very_long_initial_path_is_one_short_line(tmp_path):
    """Guards: a 5000-character [system] initial gave an ENAMETOOLONG traceback; the message
    also cuts the value instead of echoing it whole."""
    cfg = write(tmp_path / "c.toml", BASE_TOML.replace(
        b"[system]\n", f'[system]\ninitial = "{"x" * 5000}"\n'.encode()))
    line = one_error_line(invoke(["run", cfg, "--out", tmp_path / "o", "-q"]),
                          "system.initial = ", "File name too long", "characters cut")
    assert len(line) < 500


def test_huge_value_is_cut_in_the_message():
    """Guards: a 2-million-element value gave a 10 MB "one-line" error."""
    with pytest.raises(evmd.ConfigError) as err:
        evmd.Config.from_dict({"system": {"n": list(range(2_000_000))}})
    assert len(str(err.value)) < 400 and "length 2000000" in str(err.value)


def test_negative_progress_every_is_refused(tmp_path):
    """Guards: `--progress-every -1` was accepted."""
    cfg = write(tmp_path / "c.toml", BASE_TOML)
    one_error_line(invoke(["run", cfg, "--out", tmp_path / "o", "-q", "--progress-every",
                           "-1"]), "--progress-every = -1", "seconds >= 0")
    assert not (tmp_path / "o").exists()


def test_prepared_and_run_files_have_the_same_permissions(tmp_path):
    """Guards: prepared.h5 was written 0600 (mkstemp) while run.h5 is 0644: both go through
    evmd.io.checkpoint.atomic_h5 and get 0666 & ~umask."""
    from evmd.jobs.prepare import prepare

    cfg = {"system": {"n": 40, "packing_fraction": 0.3}}
    old = os.umask(0o022)
    try:
        p = prepare(cfg, tmp_path / "p", members=1)
        evmd.run({**cfg, "run": {"duration": 0.2, "sample_interval": 0.1}}, tmp_path / "r")
    finally:
        os.umask(old)
    assert oct(p.stat().st_mode & 0o777) == oct((tmp_path / "r" / "run.h5").stat().st_mode
                                                & 0o777) == "0o644"


# ----------------------------------------------------------------------------- items 6, 7
def flip_bit(path, offset_in_dataset, dataset):
    """Flip one bit of a dataset's stored bytes in place (as bit rot or a bad copy would),
    without HDF5 noticing: the file stays readable."""
    with h5py.File(path, "r") as h5:
        ds = h5[dataset]
        off = ds.id.get_offset() if ds.chunks is None else ds.id.get_chunk_info(0).byte_offset
    with open(path, "r+b") as fh:
        fh.seek(off + offset_in_dataset)
        b = fh.read(1)
        fh.seek(off + offset_in_dataset)
        fh.write(bytes([b[0] ^ 0x10]))


def traj_run(tmp_path, duration=1.0):
    cfg = {**DRIVEN, "run": {"duration": duration, "sample_interval": 0.05, "seed": 11},
           "output": {"trajectory_interval": 0.1, "checkpoint_interval": 0.3}}
    return cfg


def test_flipped_bit_in_observables_is_named_by_summary_resume_export(tmp_path):
    """Guards issue 19 item 6: the checksum covered only the checkpoint; a flipped bit in
    /observables flowed into summaries, resumes and exports. Now each names the damaged
    part (exit 2, one line)."""
    cfg = traj_run(tmp_path)
    out = tmp_path / "r"
    evmd.run(cfg, out)
    flip_bit(out / "run.h5", 8 * 5 + 3, "observables/temperature/value")
    for args in (["summary", out], ["plot", out], ["export", out]):
        one_error_line(invoke(args), "/observables is damaged")
    (out / "run_prev.h5").unlink()  # else resume continues from it (next test)
    one_error_line(invoke(["resume", out, "--until", 2.0, "-q"]), "/observables is damaged")


def test_flipped_bit_in_a_segment_is_named_by_resume_and_export(tmp_path):
    """Guards issue 19 item 6 for trajectory segments: each sealed segment's SHA-256 is in the
    checkpoint; resume and export verify it and name the damaged file and its frames."""
    cfg = traj_run(tmp_path)
    out = tmp_path / "r"
    evmd.run(cfg, out)
    seg = sorted((out / "trajectory").glob("frames-*.h5"))[0]
    flip_bit(seg, 17, "position")
    one_error_line(invoke(["export", out]), f"trajectory segment {seg} is damaged", "frames 0 to")
    for name in ("run.h5", "run_prev.h5"):
        with h5py.File(out / name, "r+") as h5:
            h5.attrs["complete"] = False  # as a run in progress
    res = invoke(["resume", out, "-q", "--no-summary"])
    assert res.exit_code == 2 and f"trajectory segment {seg} is damaged" in res.stderr


def test_resume_falls_back_to_the_previous_checkpoint(tmp_path):
    """Guards issue 19 item 7: with one copy of run.h5, a truncated file meant starting over.
    run_prev.h5 keeps the previous checkpoint; when run.h5 is damaged (here truncated),
    `evmd resume` continues from it, says so, keeps the damaged file, and the result is
    bitwise the uninterrupted run."""
    from tests.test_checkpoint import assert_bitwise, snapshot

    cfg = traj_run(tmp_path, duration=2.0)
    evmd.run(cfg, tmp_path / "ref")
    half = {**cfg, "run": {**cfg["run"], "duration": 1.0}}
    out = tmp_path / "r"
    evmd.run(half, out)
    with h5py.File(out / "run_prev.h5", "r") as h5:
        t_prev = float(h5.attrs["time"])
    assert 0 < t_prev < 1.0  # the checkpoint before the last one (0.9)
    data = (out / "run.h5").read_bytes()
    (out / "run.h5").write_bytes(data[:len(data) // 2])  # truncated
    one_error_line(invoke(["summary", out]), "truncated", "continues from the previous checkpoint")
    res = invoke(["resume", out, "--until", 2.0, "-q", "--no-summary"])
    assert res.exit_code == 0, res.stderr
    assert "continuing from the previous checkpoint" in res.stderr and f"t = {t_prev:.6g}" in res.stderr
    assert (out / "run.h5.damaged").read_bytes() == data[:len(data) // 2]
    assert_bitwise(snapshot(tmp_path / "ref"), snapshot(out))


# ----------------------------------------------------------------------------- item 8
def test_run_that_cannot_fit_is_refused_up_front(tmp_path):
    """Guards issue 19 item 8: n = 100000000 allocated for 30 s and died with a MemoryError
    traceback. The estimate (evmd.model.memory) refuses it by name before anything is allocated
    and before the output directory is made."""
    from evmd.model.memory import estimate_bytes

    cfg = write(tmp_path / "c.toml", b"[system]\nn = 100000000\npacking_fraction = 0.3\n")
    line = one_error_line(invoke(["run", cfg, "--out", tmp_path / "o", "-q"]),
                          "system.n = 100000000 needs about", "GiB of memory", "available")
    assert not (tmp_path / "o").exists()
    need = estimate_bytes(evmd.load_config(cfg))
    assert f"{need / 2**30:.3g} GiB" in line
    # an ordinary run is far below the limit
    assert estimate_bytes(evmd.Config()) < 2**30


@pytest.mark.parametrize("eta", [0.05, 0.3, 0.6, 0.8])
def test_cell_grid_unchanged_at_ordinary_densities(eta):
    """Guards issue 19 item 8's constraint: the grid rule changes only oversized grids, so
    runs at ordinary densities keep their cells (and stay bitwise what they were)."""
    from evmd.model.setup import cells_along as _cells_along

    cfg = {"system": {"n": 500, "packing_fraction": eta}, "run": {"neighbour_search": "cells"}}
    sim = evmd.Simulation(cfg)
    w = 2.0 * sim.radii.max()
    assert (sim.derived.ncx, sim.derived.ncz) == (_cells_along(sim.box.lx, w),
                                                 _cells_along(sim.box.lz, w))


def test_dilute_box_gets_a_grid_sized_by_the_disks():
    """Guards issue 19 item 8: memory followed the box area (packing_fraction 1e-6 with
    n = 200 took 3.2 GB, 1e-7 failed): the grid holds at most memory.cell_cap(n) cells, in
    the engine and in the random placement."""
    from evmd.model.memory import cell_cap

    for eta in (1e-6, 1e-7):
        sim = evmd.Simulation({"system": {"n": 200, "packing_fraction": eta}})
        assert sim.derived.ncx * sim.derived.ncz <= cell_cap(200)
        assert sim.w.head.nbytes <= 8 * cell_cap(200)
        assert sim.derived.cell_width_x >= 2 * sim.radii.max()


def test_placement_does_not_depend_on_the_cell_width():
    """The cells of the random placement only filter its exact overlap test: wider cells
    give the same positions, bit for bit (so capping the grid changes no start state)."""
    from evmd.kernels.placement import random_sequential_placement

    rng_a, rng_b = np.random.default_rng(5), np.random.default_rng(5)
    n, lx, lz = 300, 80.0, 60.0
    radii = np.where(np.arange(n) % 2, 1.25, 1.0)
    order = np.argsort(-radii, kind="stable").astype(np.int64)
    out = []
    for rng, w in ((rng_a, 2.5), (rng_b, 13.0)):
        pos = np.zeros((n, 2))
        ncx, ncz = max(1, int(lx / w)), max(1, int(lz / w))
        head, nxt = np.full(ncx * ncz, -1, np.int64), np.full(n, -1, np.int64)
        assert random_sequential_placement(pos, radii, order, np.zeros(n, np.bool_), head, nxt,
                                           ncx, ncz, lx, lz, True, False, rng, 10**6) == n
        out.append(pos)
    assert out[0].tobytes() == out[1].tobytes()


def test_wide_cells_give_the_same_dynamics():
    """A dilute driven run with the grid capped (cells 1.42 x wider than the contact distance)
    against the same run with cells one contact distance wide: the same collisions, the same
    positions to 1e-9 (cell crossings are not physical events; they only round differently)."""
    import evmd.model.memory

    cfg = {"system": {"n": 2000, "packing_fraction": 0.005},
           "dynamics": {"restitution": 0.9, "friction": 1.0}, "run": {"seed": 2}}
    capped = evmd.Simulation(cfg)
    capped.run(until=20.0)
    old = evmd.model.memory.MAX_CELLS_PER_DISK
    evmd.model.memory.MAX_CELLS_PER_DISK = 10**6
    try:
        fine = evmd.Simulation(cfg)
    finally:
        evmd.model.memory.MAX_CELLS_PER_DISK = old
    fine.run(until=20.0)
    assert capped.derived.cell_width_x > 1.4 * fine.derived.cell_width_x
    assert capped.counters["collisions"] == fine.counters["collisions"] > 20
    np.testing.assert_allclose(capped.positions, fine.positions, rtol=0, atol=1e-9)


# ----------------------------------------------------------------------------- CPU use
def test_a_run_makes_no_blas_call(monkeypatch):
    """The Python side of a run (the watchdog's temperature between kernel calls, samplers)
    makes no BLAS call: OpenBLAS runs np.dot of more than ~10^4 elements on a second thread,
    which then spins for ~0.1 s after each call beside the event loop. That cost 16% of the
    CPU time at N = 20000 (the referee's collisions per CPU-second, docs/performance.md) and
    takes a core from a campaign's other worker. Here every BLAS entry point of numpy
    raises, and a driven run with an intruder, pulled, and a sampler must still go through."""
    def refuse(*args, **kwargs):
        raise AssertionError("a BLAS call in the run path")

    for name in ("dot", "inner", "vdot", "matmul", "einsum", "tensordot", "outer"):
        monkeypatch.setattr(np, name, refuse)
    cfg = {"system": {"n": 60, "packing_fraction": 0.5},
           "dynamics": {"restitution": 0.9, "friction": 1.0},
           "intruder": {"enabled": True, "force": 5.0}}
    sim = evmd.Simulation(cfg, seed=2)
    sim.add_operation(Sampler(0.1))
    sim.run(duration=0.5)
    assert sim.counters["collisions"] > 0


def test_the_run_path_has_no_matrix_product():
    """What the test above cannot patch: ``a @ b``, ``a.dot(b)`` and numpy.linalg (whose norm
    calls dot) in the modules a run goes through between kernel calls (the event loop, the
    Simulation, its operations), found in their syntax trees."""
    import ast
    from pathlib import Path

    root = Path(evmd.__file__).parent
    files = [root / "simulation.py", root / "model" / "eventloop.py",
             *sorted((root / "operations").glob("*.py"))]
    found = []
    for path in files:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.BinOp, ast.AugAssign)) and isinstance(node.op, ast.MatMult):
                found.append(f"{path.name}:{node.lineno} @")
            elif isinstance(node, ast.Attribute) and node.attr in ("dot", "linalg", "matmul"):
                found.append(f"{path.name}:{node.lineno} .{node.attr}")
    assert not found, found
