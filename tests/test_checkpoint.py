"""Checkpoints and resume: a resumed run is bitwise the uninterrupted run.

Compared exactly (np.array_equal, no tolerance): every observable, the final positions and
velocities, all engine arrays of the last checkpoint (particle clocks, event calendar, cell
lists, counters), the PCG64 state, and every trajectory frame. Exactness is the claim:
the continuation restores every bit the event loop reads, and stops at the same epoch
boundaries, so any difference is a bug.
"""

import json
import os
import signal
import subprocess
import sys

import h5py
import numpy as np
import pytest

import evmd
from evmd.io.checkpoint import CheckpointError, read_checkpoint, write_checkpoint
from evmd.io.runfile import RunData
from evmd.operations.sampler import ObservableRecorder

EVMD = [sys.executable, "-m", "evmd"]
DRIVEN = {  # kicks and an intruder with force kicks on, in each case (their events load the
    # event loop, which the progress and kill tests rely on)
    "single-periodic-x": {
        "system": {"n": 120, "packing_fraction": 0.5, "boundary": "periodic-x"},
        "dynamics": {"restitution": 0.9, "friction": 1.0},
        "driving": {"kind": "single"},
        "intruder": {"enabled": True, "force": 5.0, "force_model": "kicks"}},
    "single-periodic-x-lists": {  # the same on the neighbour lists (kernels/nlist.py)
        "system": {"n": 120, "packing_fraction": 0.5, "boundary": "periodic-x"},
        "dynamics": {"restitution": 0.9, "friction": 1.0},
        "driving": {"kind": "single"},
        "intruder": {"enabled": True, "force": 5.0, "force_model": "kicks"},
        "run": {"neighbour_search": "lists", "neighbour_shell": 0.8}},
    "pair-walls": {
        "system": {"n": 120, "packing_fraction": 0.5, "boundary": "walls"},
        "dynamics": {"restitution": 0.9, "friction": 0.0},
        "driving": {"kind": "pair"},
        "intruder": {"enabled": True, "force": 5.0, "force_model": "kicks"}},
    "pair-periodic-x-long-samples": {  # sample interval > 1/gamma: epochs split at 1/gamma
        "system": {"n": 120, "packing_fraction": 0.4, "boundary": "periodic-x"},
        "dynamics": {"restitution": 0.8, "friction": 2.0},
        "driving": {"kind": "pair"},
        "intruder": {"enabled": True, "force": 2.0, "position": "left",
                     "force_model": "kicks"}},
}


def with_run(cfg, duration, sample=0.05, traj=0.1, ckpt=0.0, **output):
    d = json.loads(json.dumps(cfg))
    d["run"] = {**d.get("run", {}), "duration": duration, "sample_interval": sample, "seed": 11}
    d["output"] = {"trajectory_interval": traj, "checkpoint_interval": ckpt, **output}
    return evmd.Config.from_dict(d)


def snapshot(run_dir) -> dict:
    """Everything that must agree bitwise between two runs."""
    out = {}
    with h5py.File(os.path.join(run_dir, "run.h5"), "r") as h5:
        for g in ("observables", "final_state", "checkpoint/world"):
            def add(name, obj, g=g):  # every dataset (observables: {step, time, value} groups)
                if isinstance(obj, h5py.Dataset):
                    out[f"{g}/{name}"] = obj[()]
            h5[g].visititems(add)
        for el in ("position", "velocity", "image"):
            for k in ("value", "step", "time"):
                out[f"traj/{el}/{k}"] = h5[f"particles/all/{el}/{k}"][()]
        out["rng"] = json.loads(h5["checkpoint"].attrs["meta"])["rng_state"]
        out["config"] = h5.attrs["config"]
        out["time"] = h5.attrs["time"]
    return out


def same_bytes(a: np.ndarray, b: np.ndarray) -> bool:
    """Bit for bit (not ==: pf's link column holds int32 pairs that read as subnormal or NaN
    doubles, which a float comparison could pass or fail by the CPU's denormal mode)."""
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def assert_bitwise(a: dict, b: dict, min_samples=10):
    assert a.keys() == b.keys()
    differ = [k for k in a if not (same_bytes(a[k], b[k]) if isinstance(a[k], np.ndarray)
                                   else a[k] == b[k])]
    assert not differ, f"not bitwise equal: {differ}"
    assert len(a["observables/temperature/value"]) >= min_samples
    assert len(a["traj/position/value"]) >= 5


def toml_text(cfg: evmd.Config) -> str:
    """TOML of a config (finite numbers, strings, bools: JSON spells them as TOML does)."""
    return "".join(f"[{sec}]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in keys.items())
                   for sec, keys in cfg.to_dict().items())


def cli(*args, **kw):
    return subprocess.run([*EVMD, *map(str, args)], capture_output=True, text=True, **kw)


@pytest.mark.parametrize("name", sorted(DRIVEN))
def test_resume_in_new_process_is_bitwise(tmp_path, name):
    """run 0 -> T  ==  run 0 -> T/2 (checkpoint at its end), new process, resume -> T."""
    cfg = DRIVEN[name]
    long_samples = name.endswith("long-samples")
    t_end, sample = (4.0, 1.0) if long_samples else (2.0, 0.05)
    evmd.run(with_run(cfg, t_end, sample=sample, traj=sample), tmp_path / "full")
    evmd.run(with_run(cfg, t_end / 2, sample=sample, traj=sample), tmp_path / "half")
    res = cli("resume", tmp_path / "half", "--until", t_end, "-q", "--no-summary")
    assert res.returncode == 0, res.stderr
    assert_bitwise(snapshot(tmp_path / "full"), snapshot(tmp_path / "half"),
                   min_samples=5 if long_samples else 40)
    assert RunData(tmp_path / "half").complete


def test_checkpoints_do_not_perturb_the_run(tmp_path):
    """Checkpoints at every sample (and by wall time at every sample) give the same run as
    none: they are taken at stops the event loop makes anyway."""
    cfg = DRIVEN["single-periodic-x"]
    evmd.run(with_run(cfg, 1.4, ckpt=0.0, checkpoint_wall_seconds=0.0), tmp_path / "none")
    evmd.run(with_run(cfg, 1.4, ckpt=0.05, checkpoint_wall_seconds=1e-9), tmp_path / "many")
    a, b = snapshot(tmp_path / "none"), snapshot(tmp_path / "many")
    assert a.pop("config") != b.pop("config")  # only the [output] checkpoint keys differ
    assert_bitwise(a, b)
    # 15 frames, each sealed on its own, merged binary-counter style: 8 + 4 + 2 + 1
    segments = sorted(os.listdir(tmp_path / "many" / "trajectory"))
    assert segments == ["frames-000000000-000000007.h5", "frames-000000008-000000011.h5",
                        "frames-000000012-000000013.h5", "frames-000000014-000000014.h5"]


def test_python_api_checkpoint_roundtrip(tmp_path):
    """Simulation.checkpoint -> HDF5 -> from_checkpoint continues bitwise (in one process)."""
    cfg = with_run(DRIVEN["pair-walls"], 1.0)
    a = evmd.Simulation(cfg, seed=3)
    ra = a.add_operation(ObservableRecorder(0.05))
    a.run(until=1.0)
    b = evmd.Simulation(cfg, seed=3)
    rb = b.add_operation(ObservableRecorder(0.05))
    b.run(until=0.5)
    with h5py.File(tmp_path / "c.h5", "w") as h5:
        write_checkpoint(h5.create_group("checkpoint"), b.checkpoint(), {"note": 1})
    with h5py.File(tmp_path / "c.h5", "r") as h5:
        ckpt = read_checkpoint(h5["checkpoint"])
    assert ckpt["extra"] == {"note": 1}
    rc = ObservableRecorder(0.05)
    assert "link" not in ckpt["world"]  # a view of pf, rebuilt on reading
    c = evmd.Simulation.from_checkpoint(ckpt, operations=[rc])
    # the restored link must be a view of the restored pf: a copy would run on unchanged but
    # leave pf's link column (what the next checkpoint stores) behind
    assert np.shares_memory(c.w.link, c.w.pf)
    c.run(until=1.0)
    for f in a.w._fields:
        assert same_bytes(getattr(a.w, f), getattr(c.w, f)), f
    assert a.rng.bit_generator.state == c.rng.bit_generator.state
    ref, got = ra.arrays(), {k: np.concatenate([rb.arrays()[k], rc.arrays()[k]])
                             for k in ra.arrays()}
    assert all(np.array_equal(ref[k], got[k]) for k in ref)
    with pytest.raises(ValueError, match="operations"):
        evmd.Simulation.from_checkpoint(ckpt, operations=[])
    # a checkpoint of another array layout (older evmd: no "layout" entry) is refused by name
    old = {k: v for k, v in ckpt.items() if k != "layout"}
    from evmd.kernels.layout import LAYOUT_VERSION

    with pytest.raises(CheckpointError,
                       match=rf"checkpoint layout = 1 .* this evmd uses layout {LAYOUT_VERSION}"):
        evmd.Simulation.from_checkpoint(old, operations=[rc])
    # from_checkpoint bypasses __init__: it must set every attribute __init__ sets
    assert set(vars(c)) == set(vars(a))


def test_checkpoint_refused_inside_an_epoch():
    sim = evmd.Simulation(with_run(DRIVEN["pair-walls"], 1.0), seed=1)
    seen = []

    def progress(s, n):
        with pytest.raises(RuntimeError, match="synchronised"):
            s.checkpoint()
        seen.append(n)

    sim.run(until=0.2, progress=progress, events_per_call=500)
    assert len(seen) > 2


def test_damaged_checkpoint_is_refused(tmp_path):
    """Without a previous checkpoint to fall back on (run_prev.h5 removed; the fallback is
    tests/test_hardening.py::test_resume_falls_back_to_the_previous_checkpoint)."""
    evmd.run(with_run(DRIVEN["pair-walls"], 0.2, traj=0.0), tmp_path / "r")
    (tmp_path / "r" / "run_prev.h5").unlink()
    with h5py.File(tmp_path / "r" / "run.h5", "r+") as h5:
        h5["checkpoint/world/pf"][3, 0] += 1e-12
    with pytest.raises(evmd.RunFileError, match="damaged"):
        evmd.resume(tmp_path / "r", until=0.4)
    with h5py.File(tmp_path / "r" / "run.h5", "r") as h5, pytest.raises(CheckpointError):
        read_checkpoint(h5["checkpoint"])


def test_resume_of_another_layout_is_refused_in_one_line(tmp_path):
    """`evmd resume` of a run whose checkpoint has another array layout (an older evmd): exit
    status 2, one line naming both layouts, the run directory untouched."""
    from evmd.kernels.layout import LAYOUT_VERSION

    evmd.run(with_run(DRIVEN["pair-walls"], 0.2, traj=0.05), tmp_path / "r")
    run_h5 = tmp_path / "r" / "run.h5"
    with h5py.File(run_h5, "r+") as h5:
        ckpt = read_checkpoint(h5["checkpoint"])
        extra = ckpt.pop("extra")
        ckpt["layout"] = LAYOUT_VERSION - 1
        del h5["checkpoint"]
        write_checkpoint(h5.create_group("checkpoint"), ckpt, extra)
    before = {p.name: p.read_bytes() for p in (tmp_path / "r").rglob("*") if p.is_file()}
    res = cli("resume", tmp_path / "r", "--until", 0.4, "-q", "--no-summary")
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    assert (f"checkpoint layout = {LAYOUT_VERSION - 1}" in res.stderr
            and f"this evmd uses layout {LAYOUT_VERSION}" in res.stderr), res.stderr
    assert {p.name: p.read_bytes() for p in (tmp_path / "r").rglob("*") if p.is_file()} == before


def test_resume_of_complete_run_is_a_no_op(tmp_path):
    evmd.run(with_run(DRIVEN["pair-walls"], 0.2, traj=0.0), tmp_path / "r")
    before = (tmp_path / "r" / "run.h5").read_bytes()
    evmd.resume(tmp_path / "r")
    assert (tmp_path / "r" / "run.h5").read_bytes() == before


def test_extension_from_between_samples_warns(tmp_path):
    evmd.run(with_run(DRIVEN["pair-walls"], 0.23, traj=0.0), tmp_path / "r")
    res = cli("resume", tmp_path / "r", "--until", 0.4, "-q", "--no-summary")
    assert res.returncode == 0 and "between two samples" in res.stderr, res.stderr


# ----------------------------------------------------------------------------- SIGKILL
def files_open(run_dir):
    """run.h5 opens, its observables end at its checkpoint and every trajectory frame it
    indexes is present (a missing segment would read as NaN fill)."""
    data = RunData(run_dir)
    n = json.loads(h5py.File(data.path, "r")["checkpoint"].attrs["meta"])["extra"]["n_samples"]
    assert all(len(v) == n for v in data.observables.values())
    with h5py.File(data.path, "r") as h5:
        for el in ("position", "velocity"):
            assert np.isfinite(h5[f"particles/all/{el}/value"][()]).all()
        assert (h5["particles/all/image/value"][()] > -(2 ** 61)).all()
    return data


def kill_experiment(cfg_file, out, rng, max_kills, max_late):
    """Launch `evmd run`, then `evmd resume` again and again, SIGKILLing each at a random
    moment, until ``max_kills`` kills of which ``max_late`` came after the killed process
    had made progress (past start-up), or the run is complete; then resume to the end.
    Returns (kills of processes still running, late kills). Robust to slow start-up: a
    kill before run.h5 exists leads to `evmd run` again, not to a resume of nothing, and
    kills that keep landing before any progress lengthen the waits (nothing depends on how
    fast the machine is; the kills stay at random moments)."""
    kills = late = launches = stalls = 0
    scale = 1.0  # grows when kills keep landing before any progress (slow start-up under load)
    while kills < max_kills or late < max_late:
        launches += 1
        assert launches < 100
        fresh = not (out / "run.h5").exists()
        t_before = -1.0 if fresh else RunData(out).time
        args = (["run", cfg_file, "--out", out] if fresh else ["resume", out]) + ["-q",
                                                                                  "--no-summary"]
        proc = subprocess.Popen([*EVMD, *map(str, args)], stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        killed = False
        try:
            proc.wait(timeout=scale * rng.uniform(0.3, 3.0))
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            kills += 1
            killed = True
        else:
            assert proc.returncode == 0, proc.stderr.read()
        proc.stderr.close()
        progressed = False
        if (out / "run.h5").exists():
            data = files_open(out)
            if data.complete:
                break
            progressed = data.time > t_before
        late += killed and progressed
        # kills landing before any progress (also before run.h5 exists: a cold numba cache
        # or a loaded machine) lengthen the waits, so the next kills reach the event loop
        stalls = 0 if progressed else stalls + 1
        if stalls >= 3:
            scale, stalls = scale * 1.5, 0
    # every kill may have landed in start-up: then there is no run to resume yet
    last = ["resume", out] if (out / "run.h5").exists() else ["run", cfg_file, "--out", out]
    res = cli(*last, "-q", "--no-summary", timeout=600)
    assert res.returncode == 0, res.stderr
    assert RunData(out).complete
    leftovers = [p for p in (out / "trajectory").iterdir() if p.suffix != ".h5"]
    assert not leftovers and not list(out.glob(".run.h5.*"))
    return kills, late


def test_sigkill_at_random_moments_then_resume_is_bitwise(tmp_path):
    """>= 10 SIGKILLs of `evmd run` / `evmd resume` at random moments (checkpoints at every
    second sample, trajectory frames on, so kills land in start-up, the event loop, sampling
    and checkpoint writes); after every kill the files open and `evmd resume` goes on; the
    final result equals the uninterrupted run bitwise. At least 5 of the kills come after the
    killed process made progress (so they cannot all land in a slow start-up: a cold numba
    cache, a loaded machine). On a fast machine the run may finish before that: then it is
    checked and the experiment repeated in a new directory."""
    cfg = with_run(DRIVEN["single-periodic-x"], 24.0, sample=0.05, traj=0.1, ckpt=0.1)
    cfg_file = tmp_path / "fault.toml"
    cfg_file.write_text(toml_text(cfg))
    evmd.run(evmd.load_config(cfg_file), tmp_path / "ref")
    reference = snapshot(tmp_path / "ref")
    rng = np.random.default_rng(20240605)
    kills = late = 0
    for attempt in range(5):
        out = tmp_path / f"killed{attempt}"
        k, k_late = kill_experiment(cfg_file, out, rng, 10 - kills, 5 - late)
        kills, late = kills + k, late + k_late
        assert_bitwise(reference, snapshot(out))
        if kills >= 10 and late >= 5:
            break
    assert kills >= 10 and late >= 5


def _sigint_default():
    """In the child before exec: SIGINT as at a terminal. A test suite started in the
    background (`nohup`, `cmd &` in a script) inherits SIGINT ignored, and so would evmd."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_leaves_a_resumable_run(tmp_path):
    """SIGINT (Ctrl-C) ends `evmd run` with one line and status 130; resume is bitwise."""
    # The status lines are read from a pipe, behind the run: on a loaded machine the run could
    # end before the signal arrives (status 0, or 130 from the final write with the run
    # complete). Then the run is made 10x longer.
    for duration in (3.0, 30.0):
        work = tmp_path / f"t{duration:g}"
        work.mkdir()
        cfg = with_run(DRIVEN["pair-walls"], duration, sample=0.05, traj=0.1, ckpt=0.5)
        (work / "c.toml").write_text(toml_text(cfg))
        proc = subprocess.Popen([*EVMD, "run", str(work / "c.toml"), "--out", str(work / "r"),
                                 "--no-summary", "--progress-every", "0"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                preexec_fn=_sigint_default)
        for _ in range(3):  # a few status lines: the run is inside the event loop by then
            assert proc.stderr.readline().startswith("evmd: t = ")
        proc.send_signal(signal.SIGINT)
        rest = proc.stderr.read()
        if proc.wait() != 0 and not RunData(work / "r").complete:
            break
    assert proc.returncode == 130, rest
    assert "interrupted" in rest and f"evmd resume {work / 'r'}" in rest
    assert "Traceback" not in rest
    files_open(work / "r")
    assert not RunData(work / "r").complete
    res = cli("resume", work / "r", "-q", "--no-summary")
    assert res.returncode == 0, res.stderr
    evmd.run(evmd.load_config(work / "c.toml"), work / "ref")
    assert_bitwise(snapshot(work / "ref"), snapshot(work / "r"))


def _sigint_inside_a_weakref_callback():
    """Send SIGINT so that its Python handler runs inside a weakref callback, where Python
    drops a KeyboardInterrupt ("Exception ignored in: <function ...callback ...>")."""
    import weakref

    class Thing:
        pass

    def callback(ref):
        signal.raise_signal(signal.SIGINT)
        for _ in range(1000):  # the handler runs here, inside the callback
            pass

    thing = Thing()
    ref = weakref.ref(thing, callback)
    del thing
    assert ref() is None


def test_ctrl_c_inside_a_weakref_callback_is_not_lost():
    """Python drops a KeyboardInterrupt raised inside a weakref callback (this let a run go
    on to its end after Ctrl-C, on a loaded machine). The guard of Simulation.run records the
    signal wherever it lands and raises it between calls of the event loop; a second Ctrl-C
    raises at once (in Python code); afterwards Python's own handler is back."""
    from evmd.interrupt import InterruptGuard

    # as at a terminal, also when the suite runs in the background (SIGINT ignored)
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with InterruptGuard() as guard:
            _sigint_inside_a_weakref_callback()
            assert guard.hit
            with pytest.raises(KeyboardInterrupt):
                guard.check()
            with pytest.raises(KeyboardInterrupt):
                signal.raise_signal(signal.SIGINT)
                for _ in range(1000):
                    pass
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, before)


def test_resume_refuses_other_observables(tmp_path):
    """A run whose stored observables differ from what this evmd samples (another version)
    is refused before anything runs, instead of mixing columns."""
    evmd.run(with_run(DRIVEN["pair-walls"], 0.2, traj=0.0), tmp_path / "r")
    from evmd.io.h5md import read_observables
    from evmd.io.integrity import arrays_sha256

    with h5py.File(tmp_path / "r" / "run.h5", "r+") as h5:
        old = h5.create_group("observables/old_field")
        for k in ("step", "time"):
            old[k] = h5[f"observables/temperature/{k}"]
        old["value"] = h5["observables/temperature/value"][()]
        # as that version would have written it: its checksum covers its own observables
        ckpt = read_checkpoint(h5["checkpoint"])
        extra = ckpt.pop("extra")
        extra["observables_sha256"] = arrays_sha256(read_observables(h5["observables"]))
        del h5["checkpoint"]
        write_checkpoint(h5.create_group("checkpoint"), ckpt, extra)
    before = (tmp_path / "r" / "run.h5").read_bytes()
    with pytest.raises(evmd.RunFileError, match="another evmd version"):
        evmd.resume(tmp_path / "r", until=0.4)
    assert (tmp_path / "r" / "run.h5").read_bytes() == before


def test_simulation_run_stops_on_ctrl_c_dropped_in_a_weakref_callback():
    """End to end: an operation whose weakref callback receives SIGINT (where Python would
    drop the KeyboardInterrupt) stops Simulation.run with KeyboardInterrupt at the next call
    of the event loop, and the simulation can go on afterwards."""

    class Trap:
        interval = 0.5
        fired = False

        def __call__(self, sim):
            if sim.time >= 1.0 and not self.fired:
                self.fired = True
                _sigint_inside_a_weakref_callback()

    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        sim = evmd.Simulation({"system": {"n": 300, "packing_fraction": 0.5}})
        sim.add_operation(Trap())
        with pytest.raises(KeyboardInterrupt):
            sim.run(until=3.0)
        assert 1.0 <= sim.time < 3.0
        sim.run(until=3.0)
        assert sim.time == 3.0
    finally:
        signal.signal(signal.SIGINT, before)
