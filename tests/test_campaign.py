"""Campaigns (evmd.campaign, `evmd campaign`) on real Dask clusters of this machine: a killed
worker and a killed driver cost only the work since the last checkpoint (and the resumed
member is bitwise the serial run), a failing member is reported while the others finish, an
external `dask scheduler` + `dask worker` is used through --scheduler, `collect` equals the
ensemble means of the member summaries computed here, and bad input is refused up front.

No test depends on timing: kills wait for a member's checkpoint to appear on disk (generous
timeouts for a loaded machine)."""

from __future__ import annotations

import csv
import fcntl
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

import evmd
from evmd.campaign import Campaign, CampaignError, member_seed, point_config
from evmd.campaign.core import SUMMARY_FILE, member_dir
from evmd.cli import app

ROOT = Path(__file__).resolve().parents[1]
TINY = {"system": {"n": 60, "packing_fraction": 0.3},
        "run": {"duration": 1.0, "sample_interval": 0.1}}
# a member of a few seconds with a checkpoint every 2 time units: long enough to be killed
# in the middle (the kill waits for the first checkpoint after t = 0), short for the suite
LONG = {"system": {"n": 400, "packing_fraction": 0.7}, "dynamics": {"restitution": 0.9},
        "run": {"duration": 80.0, "sample_interval": 0.5},
        "output": {"checkpoint_interval": 2.0}}
TIMEOUT = 300.0  # [s] waits for files on a loaded machine; they normally take seconds


def env():
    e = dict(os.environ)
    e["PYTHONPATH"] = str(ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    return e


def evmd_cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "evmd", *map(str, args)], env=env(),
                          capture_output=True, text=True, timeout=600, **kw)


def invoke(args):
    return CliRunner().invoke(app, [str(a) for a in args], terminal_width=200)


def wait_for(cond, what, timeout=TIMEOUT):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        v = cond()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def run_attrs(d: Path) -> dict:
    try:
        with h5py.File(d / "run.h5", "r") as h5:
            return dict(h5.attrs)
    except (OSError, KeyError):
        return {}


def mid_checkpoint(d: Path) -> bool:
    """run.h5 holds a checkpoint after t = 0 and the run is not complete."""
    a = run_attrs(d)
    return bool(a) and float(a.get("time", 0.0)) > 0 and not bool(a.get("complete"))


def lock_free(d: Path) -> bool:
    fd = os.open(d / ".evmd.lock", os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return True
    except BlockingIOError:
        return False
    finally:
        os.close(fd)


def assert_bitwise(a: Path, b: Path) -> None:
    """Observables and final state arrays of two run directories, bit for bit."""
    ra, rb = evmd.RunData(a), evmd.RunData(b)
    assert ra.complete and rb.complete
    assert ra.observables.keys() == rb.observables.keys()
    for k in ra.observables:
        assert ra.observables[k].tobytes() == rb.observables[k].tobytes(), k
    for name in ("positions", "velocities", "image"):
        x, y = getattr(ra.final_state, name), getattr(rb.final_state, name)
        assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), name
    assert ra.counters == rb.counters


def history(d: Path) -> list:
    return json.loads(run_attrs(d).get("history", "[]"))


@pytest.fixture(scope="module")
def client():
    """A LocalCluster with two single-threaded worker processes, as the engine makes it."""
    from distributed import Client, LocalCluster
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=":0", host="127.0.0.1")
    c = Client(cluster)
    yield c
    cluster.close()
    c.close()


# ----------------------------------------------------------------------------- engine
def test_killed_worker_member_resumes_bitwise(tmp_path, client):
    """SIGKILL the worker process running member 0 (its pid from the client) once its run.h5
    holds a checkpoint after t = 0: the scheduler gives the task to a (restarted) worker, the
    member resumes from the checkpoint, and its run.h5 equals the uninterrupted serial run."""
    camp = Campaign(tmp_path / "c", LONG, members=2, root_seed=5)
    ids = [m.id for m in camp.members]
    box = {}
    th = threading.Thread(target=lambda: box.update(report=camp.run(client=client,
                                                                    progress=False)))
    th.start()
    d0 = member_dir(camp.dir, ids[0])
    wait_for(lambda: mid_checkpoint(d0), "a checkpoint of member 0")

    def worker_of_member():
        for addr, keys in client.processing().items():
            if any(str(k).startswith(f"evmd-member-{ids[0]}") for k in keys):
                return addr
        return None
    addr = wait_for(worker_of_member, "the worker of member 0")
    pid = client.run(os.getpid, workers=[addr])[addr]
    t_ckpt = float(run_attrs(d0)["time"])
    os.kill(pid, signal.SIGKILL)
    th.join(TIMEOUT)
    assert not th.is_alive()
    report = box["report"]
    assert report.ok and report.counts["done"] == 2, report
    resumed = history(d0)
    assert resumed and resumed[0]["resumed_at_time"] >= t_ckpt > 0  # resumed, not rerun
    serial = tmp_path / "serial"
    evmd.run(point_config(camp.spec.config, {}), serial, seed=member_seed(5, 0))
    assert_bitwise(d0, serial)


def test_killed_driver_rerun_keeps_finished_members_and_resumes_the_rest(tmp_path):
    """SIGKILL `evmd campaign run` while one member is done and another is between
    checkpoints; the embedded workers end with it; running it again reads the finished
    member (its files untouched: same inode and mtime) and resumes the other."""
    cfg = tmp_path / "long.toml"
    cfg.write_text(evmd.config.to_toml(evmd.Config.from_dict(LONG)))
    out = tmp_path / "camp"
    args = ["campaign", "run", cfg, "--members", 2, "--workers", 1, "--out", out]
    proc = subprocess.Popen([sys.executable, "-m", "evmd", *map(str, args)], env=env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        def state():
            if not (out / "members").is_dir():
                return None
            dirs = list((out / "members").iterdir())
            done = [d for d in dirs if (d / SUMMARY_FILE).exists()]
            mid = [d for d in dirs if mid_checkpoint(d)]
            return (done, mid) if done and mid else None
        done, mid = wait_for(state, "one member done and one between checkpoints")
        proc.send_signal(signal.SIGKILL)
        proc.wait(60)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
    # the orphaned workers notice their parent is gone and exit, releasing the run locks
    for d in mid:
        wait_for(lambda d=d: lock_free(d), f"the lock of {d.name} to be released", 120)
    st = json.loads(invoke(["campaign", "status", out, "--json"]).stdout)
    assert st["running"] == 0 and st["done"] >= 1 and st["resumable"] >= 1
    assert st["done"] + st["pending"] + st["failed"] == 2
    kept = {(d, name): os.stat(d / name) for d in done for name in ("run.h5", SUMMARY_FILE)}
    res = invoke(args)  # in this process: its embedded cluster is made here
    assert res.exit_code == 0, (res.stdout, res.stderr)
    for (d, name), s in kept.items():
        now = os.stat(d / name)
        assert (now.st_ino, now.st_mtime_ns) == (s.st_ino, s.st_mtime_ns), (d, name)
    for d in mid:
        assert history(d), d  # resumed from its checkpoint
    st = json.loads(invoke(["campaign", "status", out, "--json"]).stdout)
    assert (st["done"], st["running"], st["failed"], st["pending"]) == (2, 0, 0, 0)
    assert "1 resumed" in res.stderr and f"{len(done)} already done" in res.stderr


def test_failing_member_error_json_others_complete_nonzero_exit(tmp_path, client):
    """A member whose run.h5 is damaged fails with error.json (message, traceback, grid
    point); every other member completes; the command prints the failure and exits 1. The
    damaged file is not deleted."""
    out = tmp_path / "c"
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(evmd.config.to_toml(evmd.Config.from_dict(TINY)))
    res = invoke(["campaign", "run", cfg, "-g", "dynamics.restitution=0.8,0.9", "--members", 2,
                  "--out", out, "--create-only"])
    assert res.exit_code == 0, res.output
    camp = Campaign(out)
    bad = camp.members[2]  # restitution 0.9, member 0
    (member_dir(out, bad.id) / "run.h5").write_text("not an HDF5 file")
    res = invoke(["campaign", "run", "--out", out, "--scheduler", client.scheduler.address,
                  "-q"])
    assert res.exit_code == 1, (res.stdout, res.stderr)
    assert bad.id in res.stdout and "RunFileError" in res.stdout
    err = json.loads((member_dir(out, bad.id) / "error.json").read_text())
    assert err["point"] == {"dynamics.restitution": 0.9} and err["member"] == 0
    # a file that is not HDF5 is a damaged run (evmd.io.runfile.DamagedRunFileError, a
    # RunFileError whose message points to run_prev.h5 where there is one)
    assert err["type"] == "DamagedRunFileError" and "Traceback" in err["traceback"]
    assert (member_dir(out, bad.id) / "run.h5").read_text() == "not an HDF5 file"
    st = json.loads(invoke(["campaign", "status", out, "--json"]).stdout)
    assert (st["done"], st["failed"], st["pending"], st["running"]) == (3, 1, 0, 0)
    assert st["failures"][0]["id"] == bad.id


def test_external_scheduler_and_worker(tmp_path):
    """`dask scheduler` and `dask worker` started here on 127.0.0.1; the campaign runs on them
    through --scheduler; status and results are read from the files."""
    sched_file = tmp_path / "scheduler.json"
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    procs = [subprocess.Popen(dask + ["--host", "127.0.0.1", "--port", "0",
                                      "--scheduler-file", str(sched_file),
                                      "--dashboard-address", ":0"],
                              env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        wait_for(lambda: sched_file.exists() and sched_file.stat().st_size > 0,
                 "the scheduler file", 120)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
             "--nworkers", "1", "--no-dashboard"], env=env(), stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL))
        cfg = tmp_path / "tiny.toml"
        cfg.write_text(evmd.config.to_toml(evmd.Config.from_dict(TINY)))
        out = tmp_path / "c"
        res = invoke(["campaign", "run", cfg, "-g", "dynamics.restitution=0.8,0.9",
                      "--members", 1, "--scheduler", address, "--out", out])
        assert res.exit_code == 0, res.stderr
        st = json.loads(invoke(["campaign", "status", out, "--json"]).stdout)
        assert (st["done"], st["failed"], st["pending"]) == (2, 0, 0)
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()


def test_members_made_under_another_resolved_config_are_named_not_lost(tmp_path, client,
                                                                       capsys):
    """Member ids hash the resolved config, so an evmd with a new config key gives every
    member a new id. Opening a campaign whose member directories were made by such an evmd
    (simulated: the key removed from their member.json, the directories under other ids)
    warns once, naming the key, and keeps the directories; the members run anew."""
    camp = Campaign(tmp_path / "c", TINY, members=2, root_seed=4)
    assert camp.run(client=client, progress=False).ok
    for m in camp.members:
        d = member_dir(camp.dir, m.id)
        rec = json.loads((d / "member.json").read_text())
        del rec["config"]["intruder"]["pressed_contacts"]  # what an older evmd resolved
        (d / "member.json").write_text(json.dumps(rec))
        d.rename(d.with_name(m.id[::-1]))
    capsys.readouterr()
    again = Campaign.open(camp.dir)
    err = capsys.readouterr().err
    assert "holds 2 member directories that are not members of this campaign" in err
    assert "intruder.pressed_contacts: absent there, 'impulses' here" in err
    assert again.status()["done"] == 0
    assert sorted(p.name for p in (camp.dir / "members").iterdir()) == \
        sorted(m.id[::-1] for m in camp.members)


def test_collect_equals_ensemble_means_of_member_summaries(tmp_path, client):
    """collect --json: one record per grid point with the grid key as given, members, and
    K_mean, K_sem equal to mean and std(ddof=1)/sqrt(n) of evmd.summarize over its members'
    run directories (computed here, independently); more members reuse the old ones."""
    grid = {"dynamics.restitution": [0.8, 0.95]}
    camp = Campaign(tmp_path / "c", TINY, grid=grid, members=3, root_seed=2)
    assert camp.run(client=client, progress=False).ok
    res = invoke(["campaign", "collect", camp.dir, "--json"])
    assert res.exit_code == 0, res.stderr
    rows = json.loads(res.stdout)
    assert [r["dynamics.restitution"] for r in rows] == [0.8, 0.95]
    for r, eps in zip(rows, grid["dynamics.restitution"]):
        sums = [evmd.summarize(evmd.RunData(member_dir(camp.dir, m.id))) for m in camp.members
                if m.point["dynamics.restitution"] == eps]
        assert r["members"] == len(sums) == 3
        for key in ("temperature_mean", "collision_frequency", "compressibility_factor",
                    "events", "temperature_sem"):
            v = np.array([s[key] for s in sums], dtype=float)
            assert r[f"{key}_mean"] == pytest.approx(v.mean(), rel=1e-12)
            assert r[f"{key}_sem"] == pytest.approx(v.std(ddof=1) / np.sqrt(3), rel=1e-9)
    assert json.loads((camp.dir / "results.json").read_text()) == rows
    header = (camp.dir / "results.csv").read_text().splitlines()[0].split(",")
    assert header[:2] == ["dynamics.restitution", "members"] and "temperature_mean_sem" in header
    # members.csv: one row per member, its own summary values (the same numbers as above)
    with open(camp.dir / "members.csv") as fh:
        mrows = list(csv.DictReader(fh))
    assert len(mrows) == 6 and list(mrows[0])[:3] == ["dynamics.restitution", "member", "id"]
    by_id = {m.id: m for m in camp.members}
    for r in mrows:
        m = by_id[r["id"]]
        assert (float(r["dynamics.restitution"]), int(r["member"])) == \
            (m.point["dynamics.restitution"], m.member)
        s = evmd.summarize(evmd.RunData(member_dir(camp.dir, m.id)))
        assert float(r["temperature_mean"]) == s["temperature_mean"]
        assert int(r["events"]) == s["events"]
    # more members (and a new grid value): the finished members keep their ids and files
    stats = {m.id: os.stat(member_dir(camp.dir, m.id) / "run.h5") for m in camp.members}
    more = Campaign(camp.dir, TINY, grid={"dynamics.restitution": [0.8, 0.95, 1.0]},
                    members=4, root_seed=2)
    assert set(stats) < {m.id for m in more.members} and len(more.members) == 12
    assert more.run(client=client, progress=False).actions["read"] == 6
    for mid, s in stats.items():
        assert os.stat(member_dir(camp.dir, mid) / "run.h5").st_mtime_ns == s.st_mtime_ns
    png = tmp_path / "t.png"
    res = invoke(["campaign", "collect", camp.dir, "--plot", "temperature_mean", "--x",
                  "dynamics.restitution", "--plot-file", png])
    assert res.exit_code == 0, res.stderr
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_prepared_set_member_k_starts_from_state_k(tmp_path, client):
    from evmd.io.states import write_states
    states = [evmd.Simulation(TINY, seed=s).state for s in range(3)]
    path = write_states(tmp_path / "states.h5", states)
    camp = Campaign(tmp_path / "c", TINY, grid={"dynamics.restitution": [0.9]}, members=3,
                    prepared=path)
    assert camp.run(client=client, progress=False).ok
    for m in camp.members:
        a = run_attrs(member_dir(camp.dir, m.id))
        assert str(a["start_method"]).endswith(f"#{m.member}")
    with pytest.raises(CampaignError, match=r"holds 3 members; the campaign needs members = 4"):
        Campaign(tmp_path / "c2", TINY, members=4, prepared=path)
    with pytest.raises(CampaignError, match=r"does not fit the campaign.*holds 60 particles"):
        Campaign(tmp_path / "c3", {**TINY, "system": {"n": 80, "packing_fraction": 0.3}},
                 members=2, prepared=path)
    assert not (tmp_path / "c2").exists() and not (tmp_path / "c3").exists()


def test_prepare_on_the_engine_equals_serial_and_feeds_a_campaign(tmp_path, client):
    """`prepare(..., client=)` makes the members on the workers, written as they complete:
    the same arrays as the serial prepare; a campaign takes the set (through [system]
    initial) and member k starts from state k."""
    from evmd.jobs import prepare
    cfg = {"system": {"n": 60, "packing_fraction": 0.75}, "packing": {"equilibration": 0.1},
           "run": {"duration": 0.5, "sample_interval": 0.1}}
    par = prepare.prepare(cfg, tmp_path / "par", members=2, root_seed=3, client=client)
    ser = prepare.prepare(cfg, tmp_path / "ser", members=2, root_seed=3)
    with h5py.File(par, "r") as a, h5py.File(ser, "r") as b:
        for k in ("0", "1"):
            for name in ("positions", "velocities"):
                assert a["members"][k][name][()].tobytes() == b["members"][k][name][()].tobytes()
    camp = Campaign(tmp_path / "c", {**cfg, "system": {**cfg["system"], "initial": str(par)}},
                    members=2)
    assert camp.spec.prepared == str(par)
    assert camp.run(client=client, progress=False).ok
    for m in camp.members:
        d = member_dir(camp.dir, m.id)
        assert str(run_attrs(d)["start_method"]).endswith(f"prepared.h5#{m.member}")
        assert evmd.RunData(d).config.system.member == m.member


def test_run_member_for_job_arrays(tmp_path):
    """--create-only writes the directory; run-member I runs member I in this process (no
    engine), then only reads it; status sees it."""
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(evmd.config.to_toml(evmd.Config.from_dict(TINY)))
    out = tmp_path / "c"
    res = invoke(["campaign", "run", cfg, "--members", 2, "--out", out, "--create-only"])
    assert res.exit_code == 0 and "2 members" in res.stdout
    res = invoke(["campaign", "run-member", out, "1", "-q"])
    assert res.exit_code == 0 and res.stdout.strip().endswith("done (run)"), res.output
    res = invoke(["campaign", "run-member", out, "1", "-q"])
    assert res.exit_code == 0 and res.stdout.strip().endswith("done (read)")
    st = json.loads(invoke(["campaign", "status", out, "--json"]).stdout)
    assert (st["done"], st["pending"]) == (1, 1)
    mid = Campaign(out).members[1].id
    assert st["members"][mid] == "done"
    rec = json.loads((member_dir(out, mid) / "member.json").read_text())
    assert rec["member"] == 1 and rec["seed"]["spawn_key"] == [1]


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("grid,match", [
    ({"dynamics.restitutoin": [0.8]}, "did you mean 'dynamics.restitution'"),
    ({"dynamics.restitution": []}, "non-empty list"),
    ({"dynamics.restitution": [0.8, ""]}, "empty value"),
    ({"dynamics.restitution": [0.8, 0.8]}, "holds 0.8 twice"),
    ({"run.seed": [1, 2]}, "root_seed"),
    ({"dynamics.restitution": [0.8, 1.5]}, r"grid point dynamics.restitution = 1.5: "
                                            r".*dynamics.restitution"),
])
def test_bad_grids_are_refused_before_anything_is_written(tmp_path, grid, match):
    with pytest.raises(CampaignError, match=match):
        Campaign(tmp_path / "c", TINY, grid=grid, members=1)
    assert not (tmp_path / "c").exists()


def test_cli_grid_errors_are_one_line(tmp_path):
    res = invoke(["campaign", "run", "-g", "dynamics.restitution=0.8,,0.9", "--members", 1,
                  "--out", tmp_path / "c"])
    assert res.exit_code == 2 and res.stderr.count("\n") == 1
    assert "empty value" in res.stderr and "Traceback" not in res.stderr
    res = invoke(["campaign", "run", "-g", "dynamics.restitution=0.8", "-g",
                  "dynamics.restitution=0.9", "--members", 1, "--out", tmp_path / "c"])
    assert res.exit_code == 2 and "given twice" in res.stderr
    assert not (tmp_path / "c").exists()


def test_another_campaign_in_the_directory_is_refused_naming_the_key(tmp_path, capsys):
    c = Campaign(tmp_path / "c", TINY, grid={"dynamics.restitution": [0.8, 0.9]}, members=2)
    c.create()
    before = (tmp_path / "c" / "campaign.toml").read_text()
    cases = [
        ({"config": {**TINY, "dynamics": {"friction": 1.0}}}, "config dynamics.friction = 1.0 "
                                                              "here, 0.0 in the campaign"),
        ({"root_seed": 3}, "root_seed = 3 here, 0"),
        ({"grid": {"dynamics.restitution": [0.8]}}, r"grid dynamics.restitution = \[0.8\] "
                                                    r"here, \[0.8, 0.9\] in the campaign"),
        ({"grid": {"system.packing_fraction": [0.3]}}, "grid keys"),
        ({"members": 1}, "members = 1 here, 2"),
    ]
    for kw, match in cases:
        args = {"config": TINY, "grid": {"dynamics.restitution": [0.8, 0.9]}, "members": 2,
                **kw}
        with pytest.raises(CampaignError, match="holds a different campaign: " + match):
            Campaign(tmp_path / "c", **args)
    assert (tmp_path / "c" / "campaign.toml").read_text() == before
    same = Campaign(tmp_path / "c")  # just the directory: continues it
    assert [m.id for m in same.members] == [m.id for m in c.members]
    # another evmd version: a warning naming both
    spec = tmp_path / "c" / "campaign.toml"
    spec.write_text(before.replace(f'evmd_version = "{evmd.__version__}"',
                                   'evmd_version = "0.0.9"'))
    capsys.readouterr()
    Campaign(tmp_path / "c")
    err = capsys.readouterr().err
    assert "evmd 0.0.9" in err and f"evmd {evmd.__version__}" in err
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "x.txt").write_text("")
    with pytest.raises(CampaignError, match="holds no campaign"):
        Campaign(tmp_path / "other", TINY, members=1)


def test_unreachable_scheduler_is_a_clear_error_within_ten_seconds(tmp_path):
    import socket
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    res = invoke(["campaign", "run", "--members", 1, "--out", tmp_path / "c", "--scheduler",
                  f"tcp://127.0.0.1:{port}", "-q"])
    elapsed = time.monotonic() - t0
    assert res.exit_code == 2, (res.stdout, res.stderr)
    assert "no Dask scheduler answered within 10 s" in res.stderr, res.stderr
    assert elapsed < 30  # 10 s of connection attempts plus start-up on a loaded machine
    res = invoke(["campaign", "run", "--members", 1, "--out", tmp_path / "c",
                  "--scheduler-file", tmp_path / "nope.json"])
    assert res.exit_code == 2 and "does not exist" in res.stderr
    res = invoke(["campaign", "run", "--members", 1, "--out", tmp_path / "c",
                  "--scheduler", "localhost"])
    assert res.exit_code == 2 and "tcp://HOST:8786" in res.stderr


def test_lifetimes_shorter_than_the_walltime():
    from evmd.campaign.engine import lifetime_options
    opts = lifetime_options("01:00:00")
    life = int(opts[opts.index("--lifetime") + 1].rstrip("s"))
    assert 0 < life < 3600 - 60
    assert lifetime_options("2-00:00:00")[1] == f"{int(0.9 * 172800 - 120)}s"
    assert lifetime_options(None) == []
