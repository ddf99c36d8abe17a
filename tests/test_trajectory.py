"""Trajectories: H5MD layout in run.h5, consistency with the observables, and the LAMMPS dump
export read back by MDAnalysis."""

import shutil
import warnings

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

import evmd
from evmd.cli import app
from evmd.io.trajectory import Trajectory

CFG = {"system": {"n": 60, "packing_fraction": 0.35, "boundary": "periodic-x"},
       "dynamics": {"restitution": 0.9, "friction": 1.0},
       "intruder": {"enabled": True, "force": 20.0, "position": [24.0, 13.0]},  # lx = 26.9
       "run": {"duration": 3.0, "sample_interval": 0.05, "seed": 4},
       "output": {"trajectory_interval": 0.25, "checkpoint_interval": 0.5}}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("traj") / "run"
    evmd.run(CFG, d)
    return d


def test_h5md_layout(run_dir):
    """The elements and attributes H5MD 1.1 requires, with the shapes and types it asks for."""
    with h5py.File(run_dir / "run.h5", "r") as h5:
        assert list(h5["h5md"].attrs["version"]) == [1, 1]
        assert h5["h5md/author"].attrs["name"]
        assert h5["h5md/creator"].attrs["name"] == b"evmd"  # fixed-length strings: bytes
        assert h5["h5md/creator"].attrs["version"] == evmd.__version__.encode()
        box = h5["particles/all/box"]
        assert box.attrs["dimension"] == 2
        assert [b.decode() for b in box.attrs["boundary"]] == ["periodic", "none"]
        assert np.array_equal(box["edges"][()], [evmd.RunData(run_dir).derived["lx"],
                                                 evmd.RunData(run_dir).derived["lz"]])
        n = 61
        frames = 13  # t = 0, 0.25, ..., 3.0
        for el, dtype in (("position", "f8"), ("velocity", "f8"), ("image", "i8")):
            g = h5[f"particles/all/{el}"]
            assert g["value"].shape == (frames, n, 2) and g["value"].dtype == dtype
            assert g["step"].shape == g["time"].shape == (frames,)
            # step and time are one shared pair (hard links), as H5MD allows
            assert g["step"] == h5["particles/all/position/step"]
            assert g["time"] == h5["particles/all/position/time"]
        assert np.array_equal(h5["particles/all/position/step"][()], np.arange(frames))
        assert np.array_equal(h5["particles/all/position/time"][()], np.arange(frames) * 0.25)
        assert h5["particles/all/position/value"].attrs["unit"] == b"R_s"
        assert h5["particles/all/species"].shape == (n,)
        assert set(h5["particles/all/species"][()]) == {0, 1, 2}


def test_frames_agree_with_the_observables(run_dir):
    """Frames are the states the observables were sampled from: the intruder's unwrapped x and
    the total momentum from the frames equal the sampled values (same floats, same sums)."""
    obs = evmd.RunData(run_dir).observables
    with h5py.File(run_dir / "run.h5", "r") as h5:
        tr = Trajectory(h5)
        assert len(tr) == 13
        (q,) = np.flatnonzero(tr.species == 2)  # the intruder (start states are spatially ordered)
        for k in range(len(tr)):
            fr = tr.frame(k)
            j = int(np.flatnonzero(obs["time"] == fr["time"])[0])
            pos, img, vel = fr["position"], fr["image"], fr["velocity"]
            assert pos[q, 0] + img[q, 0] * tr.edges[0] == obs["intruder_x"][j]
            assert vel[q, 0] == obs["intruder_vx"][j]
            assert np.sum(tr.mass * vel[:, 0]) == obs["momentum_x"][j]
            # wrapped into [0, lx) on the periodic axis, inside the walls on the other
            assert (pos[:, 0] >= 0).all() and (pos[:, 0] < tr.edges[0]).all()
            assert (pos[:, 1] >= tr.radius - 1e-9).all()
            assert (pos[:, 1] <= tr.edges[1] - tr.radius + 1e-9).all()
            assert (img[:, 1] == 0).all()
        # the intruder is pulled along +x (F/(m0 gamma) = 5 when free) and wraps around
        assert tr.frame(len(tr) - 1)["image"][q, 0] >= 1


def test_run_directory_can_be_moved(run_dir, tmp_path):
    moved = tmp_path / "elsewhere"
    shutil.copytree(run_dir, moved)
    with h5py.File(run_dir / "run.h5", "r") as a, h5py.File(moved / "run.h5", "r") as b:
        va, vb = a["particles/all/position/value"][()], b["particles/all/position/value"][()]
    assert np.isfinite(vb).all() and np.array_equal(va, vb)


def mda_universe(path, **kw):
    mda = pytest.importorskip("MDAnalysis")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # MDAnalysis warns about guessed masses/elements
        return mda.Universe(str(path), format="LAMMPSDUMP", **kw)


def test_lammps_dump_read_by_mdanalysis(run_dir, tmp_path):
    """MDAnalysis keeps float32 coordinates: they agree with the float64 frames to
    2^-24 relative (6e-8), inside the 1e-6 asked for; the file itself has 12 digits."""
    out = tmp_path / "t.lammpstrj"
    res = CliRunner().invoke(app, ["export", str(run_dir), "--to", "lammps-dump", "--out",
                                   str(out)])
    assert res.exit_code == 0, res.stderr
    assert "13 frame(s)" in res.stdout
    u = mda_universe(out, additional_columns=["radius"], dt=0.25)
    uu = mda_universe(out, unwrap_images=True, dt=0.25)
    with h5py.File(run_dir / "run.h5", "r") as h5:
        tr = Trajectory(h5)
        assert len(u.trajectory) == len(tr) == 13
        for k, (ts, tsu) in enumerate(zip(u.trajectory, uu.trajectory)):
            fr = tr.frame(k)
            assert ts.data["step"] == fr["step"] and ts.time == pytest.approx(fr["time"])
            np.testing.assert_allclose(ts.positions[:, :2], fr["position"], rtol=1e-6, atol=1e-6)
            assert (ts.positions[:, 2] == 0.5).all()  # z = 0, shifted to the box origin -0.5
            np.testing.assert_allclose(ts.velocities[:, :2], fr["velocity"], rtol=1e-6,
                                       atol=1e-6)
            assert (ts.velocities[:, 2] == 0).all()
            np.testing.assert_allclose(ts.data["radius"], tr.radius, rtol=1e-12)
            np.testing.assert_allclose(ts.dimensions[:2], tr.edges, rtol=1e-6)  # float32 too
            unwrapped = fr["position"] + fr["image"] * tr.edges
            np.testing.assert_allclose(tsu.positions[:, :2], unwrapped, rtol=1e-6, atol=1e-6)
    head = out.read_text().splitlines()[:9]
    assert head[4] == "ITEM: BOX BOUNDS pp ff pp"
    assert head[8] == "ITEM: ATOMS id type x y z ix iy iz vx vy vz radius mass"


def test_lammps_dump_unwrapped_columns(run_dir, tmp_path):
    out = tmp_path / "u.lammpstrj"
    res = CliRunner().invoke(app, ["export", str(run_dir), "--out", str(out), "--unwrapped"])
    assert res.exit_code == 0, res.stderr
    u = mda_universe(out, dt=0.25)  # picks the xu yu zu columns
    with h5py.File(run_dir / "run.h5", "r") as h5:
        fr = Trajectory(h5).frame(12)
        edges = h5["particles/all/box/edges"][()]
    u.trajectory[12]
    np.testing.assert_allclose(u.atoms.positions[:, :2], fr["position"] + fr["image"] * edges,
                               rtol=1e-6, atol=1e-6)


def test_export_without_trajectory_writes_final_state(tmp_path):
    cfg = {k: dict(v) for k, v in CFG.items()}
    cfg["output"] = {"trajectory_interval": 0.0}
    cfg["run"]["duration"] = 0.5
    evmd.run(cfg, tmp_path / "r")
    res = CliRunner().invoke(app, ["export", str(tmp_path / "r")])
    assert res.exit_code == 0, res.stderr
    u = mda_universe(tmp_path / "r" / "trajectory.lammpstrj", dt=1.0)
    st = evmd.RunData(tmp_path / "r").final_state
    assert len(u.trajectory) == 1
    np.testing.assert_allclose(u.atoms.positions[:, :2], st.positions, rtol=1e-6, atol=1e-6)
