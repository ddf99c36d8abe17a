"""Trajectory frames in H5MD layout (https://www.nongnu.org/h5md/h5md.html, version 1.1).

Frames (float64 positions wrapped into the box, int64 periodic images, float64 velocities)
are taken every ``output.trajectory_interval`` by the ``TrajectoryWriter`` operation. They go
to segment files ``DIR/trajectory/frames-<first>-<last>.h5``: the current segment is written
in place as ``*.partial`` and at each checkpoint it is closed, fsynced and renamed; a sealed
segment never changes again. ``DIR/run.h5`` (replaced atomically at every checkpoint, see
evmd.io.runfile) presents the sealed segments as one H5MD trajectory through HDF5 virtual datasets
(source paths relative to run.h5, so the directory can be moved):

    /h5md                        metadata and units module (evmd.io.h5md)
    /particles/all/box           attrs dimension = 2, boundary = [x, z] ("periodic" | "none",
                                 fixed-length strings); edges = [lx, lz] [R_s]
    /particles/all/position/     value (F, N, 2) [R_s] in [0, L) on periodic axes; step (F,)
                                 int64 = k for a frame at time k * trajectory_interval; time (F,)
    /particles/all/image/        value (F, N, 2) int64: unwrapped = position + image * edges
    /particles/all/velocity/     value (F, N, 2) [R_s/time]
    /particles/all/species, mass, radius, id   (N,), time independent

Every dataset with a dimension carries the units module's ``unit`` attribute ("R_s",
"R_s time-1", "m_s", "time"; evmd.io.h5md).

``step`` and ``time`` are one pair of datasets hard-linked into each element (H5MD allows
sharing). The plane of the simulation is (x, z); H5MD's two axes are (x, z) in that order.
A killed run leaves at most a ``*.partial`` segment that no run.h5 refers to; ``evmd resume``
deletes it and every segment past the checkpoint, then writes those frames again.
"""

from __future__ import annotations

import re
from pathlib import Path

import h5py
import numpy as np

from evmd.io.checkpoint import fsync_path, replace_atomically
from evmd.io.h5md import LENGTH, MASS, VELOCITY, fixed_strings, set_unit
from evmd.operations.sampler import frame

TRAJ_DIR = "trajectory"
_SEG_RE = re.compile(r"^frames-(\d{9})-(\d{9})\.h5$")
FRAME_FIELDS = {"position": np.float64, "image": np.int64, "velocity": np.float64}
UNITS = {"position": LENGTH, "velocity": VELOCITY, "time": "time"}  # image: none
MERGE_BYTES = 64 * 2**20  # segments are merged up to this size (frames of 48 N + 16 bytes)


def segment_name(first: int, count: int) -> str:
    return f"frames-{first:09d}-{first + count - 1:09d}.h5"


class TrajectoryWriter:
    """Operation: one frame every ``interval`` [time] into segment files under
    ``out_dir/trajectory``. ``segments`` / ``n_frames``: the sealed state to continue from."""

    def __init__(self, interval: float, out_dir, segments=(), n_frames: int = 0):
        self.interval = float(interval)
        self.dir = Path(out_dir) / TRAJ_DIR
        self.segments = [dict(s) for s in segments]
        self.n_frames = int(n_frames)
        self._h5 = None
        self._first = self.n_frames
        self._count = 0
        self._obsolete = []

    def attach(self, sim):
        self.n = sim.n
        self.box = sim.box

    # -- writing
    def _partial_path(self):
        return self.dir / (segment_name(self._first, 1) + ".partial")

    def __call__(self, sim):
        if self._h5 is None:
            self.dir.mkdir(parents=True, exist_ok=True)
            self._first = self.n_frames
            self._count = 0
            self._h5 = h5py.File(self._partial_path(), "w")
            for name in ("step", "time"):
                self._h5.create_dataset(name, shape=(0,), maxshape=(None,),
                                        dtype=np.int64 if name == "step" else np.float64,
                                        chunks=(1024,))
            for name, dt in FRAME_FIELDS.items():
                self._h5.create_dataset(name, shape=(0, self.n, 2), maxshape=(None, self.n, 2),
                                        dtype=dt, chunks=(1, self.n, 2))
        k = self._count
        fr = frame(sim)
        data = {"step": round(fr["time"] / self.interval), "time": fr["time"],
                "position": fr["positions"], "image": fr["image"], "velocity": fr["velocities"]}
        for name, value in data.items():
            ds = self._h5[name]
            ds.resize(k + 1, axis=0)
            ds[k] = value
        self._count += 1
        self.n_frames += 1

    def seal(self) -> list[dict]:
        """Close the current segment, make it durable and give it its final name; returns the
        list of sealed segments (what a checkpoint refers to). Small segments are merged (see
        ``_merge``) so that their number, and the cost of run.h5's index, stays small."""
        if self._h5 is not None:
            partial = self._partial_path()
            self._h5.close()
            self._h5 = None
            name = segment_name(self._first, self._count)
            replace_atomically(partial, self.dir / name)
            self.segments.append({"file": f"{TRAJ_DIR}/{name}", "start": self._first,
                                  "count": self._count})
            self._merge()
        return [dict(s) for s in self.segments]

    def _merge(self):
        """Binary-counter merging: while the last segment is at least as long as the one before
        and both together stay below MERGE_BYTES, copy them into one new segment. There are then
        O(log F) small segments, and each frame is copied O(log(MERGE_BYTES/frame)) times.
        The sources are deleted only after a run.h5 that no longer needs them is on disk
        (``drop_unreferenced``)."""
        frame_bytes = 48 * self.n + 16
        while len(self.segments) >= 2:
            a, b = self.segments[-2], self.segments[-1]
            if a["count"] > b["count"] or (a["count"] + b["count"]) * frame_bytes > MERGE_BYTES:
                break
            name = segment_name(a["start"], a["count"] + b["count"])
            target = self.dir / name
            tmp = target.with_name(target.name + ".partial")
            with h5py.File(tmp, "w") as out:
                srcs = [h5py.File(self.dir.parent / s["file"], "r") for s in (a, b)]
                try:
                    for key in ("step", "time", *FRAME_FIELDS):
                        data = np.concatenate([f[key][()] for f in srcs])
                        out.create_dataset(key, data=data,
                                           chunks=(1, self.n, 2) if data.ndim == 3 else None)
                finally:
                    for f in srcs:
                        f.close()
            replace_atomically(tmp, target)
            self._obsolete += [a["file"], b["file"]]
            self.segments[-2:] = [{"file": f"{TRAJ_DIR}/{name}", "start": a["start"],
                                   "count": a["count"] + b["count"]}]

    def drop_unreferenced(self):
        """Delete merged-away segments (call once a run.h5 without them is durable)."""
        for f in self._obsolete:
            (self.dir.parent / f).unlink(missing_ok=True)
        self._obsolete = []

    def abort(self):
        """Drop the unsealed segment (after an error; resume rewrites those frames)."""
        if self._h5 is not None:
            path = Path(self._h5.filename)
            self._h5.close()
            self._h5 = None
            path.unlink(missing_ok=True)

    def finish(self, sim):
        self.seal()

    # -- the H5MD view in run.h5
    def write_h5md(self, h5, sim):
        """Write /particles/all into an open run file (segments must be sealed)."""
        write_h5md(h5, sim, self.segments)


def write_h5md(h5, sim, segments):
    """/particles/all into an open run file whose /h5md group is written
    (evmd.io.h5md.write_metadata)."""
    part = h5.create_group("particles/all")
    box = part.create_group("box")
    box.attrs["dimension"] = np.int32(2)
    box.attrs["boundary"] = fixed_strings(
        ["periodic" if sim.box.periodic_x else "none",
         "periodic" if sim.box.periodic_z else "none"], size=8)
    set_unit(box.create_dataset("edges", data=np.array([sim.box.lx, sim.box.lz])), LENGTH)
    n = sim.n
    part.create_dataset("species", data=np.asarray(sim.species, dtype=np.int64))
    set_unit(part.create_dataset("mass", data=np.array(sim.masses)), MASS)
    set_unit(part.create_dataset("radius", data=np.array(sim.radii)), LENGTH)
    part.create_dataset("id", data=np.arange(n, dtype=np.int64))
    n_frames = sum(s["count"] for s in segments)
    shared = {}
    for name, dt, tail in (("step", np.int64, ()), ("time", np.float64, ())):
        shared[name] = _virtual(part, f"position/{name}", name, segments, n_frames, tail, dt)
    for name, dt in FRAME_FIELDS.items():
        if name != "position":
            part.create_group(name)
            for s in ("step", "time"):
                part[f"{name}/{s}"] = shared[s]  # hard link (H5MD: shared step/time)
        ds = _virtual(part, f"{name}/value", name, segments, n_frames, (n, 2), dt)
        set_unit(ds, UNITS.get(name))
    set_unit(shared["time"], UNITS["time"])


def _virtual(parent, path, src_name, segments, n_frames, tail, dtype):
    shape = (n_frames,) + tuple(tail)
    if n_frames == 0:
        return parent.create_dataset(path, shape=shape, dtype=dtype)
    layout = h5py.VirtualLayout(shape=shape, dtype=dtype)
    for s in segments:
        src = h5py.VirtualSource(s["file"], src_name, shape=(s["count"],) + tuple(tail))
        layout[s["start"]:s["start"] + s["count"]] = src
    fill = np.nan if np.issubdtype(dtype, np.floating) else -(2 ** 62)
    return parent.create_virtual_dataset(path, layout, fillvalue=fill)


def clean_segments(out_dir, keep) -> list[Path]:
    """Delete files under ``out_dir/trajectory`` that no checkpoint refers to (partial
    segments, segments sealed after the last checkpoint). ``keep``: the checkpoint's
    segment list. Returns what was deleted."""
    d = Path(out_dir) / TRAJ_DIR
    if not d.is_dir():
        return []
    wanted = {Path(s["file"]).name for s in keep}
    gone = []
    for p in d.iterdir():
        if p.name not in wanted and (_SEG_RE.match(p.name) or p.name.endswith(".partial")):
            p.unlink()
            gone.append(p)
    if gone:
        fsync_path(d)
    return gone


class Trajectory:
    """Frames of a run file read back (H5MD layout above); ``len(traj)``, ``traj.frame(k)``
    -> dict(step, time, position, image, velocity). Keep it inside ``with``."""

    def __init__(self, h5):
        if "particles/all/position/value" not in h5:
            raise KeyError("no trajectory (particles/all/position) in this run")
        self.h5 = h5
        p = h5["particles/all"]
        self.part = p
        self.edges = p["box/edges"][()]
        self.boundary = [b.decode() if isinstance(b, bytes) else str(b)
                         for b in p["box"].attrs["boundary"]]
        self.species = p["species"][()]
        self.mass = p["mass"][()]
        self.radius = p["radius"][()]
        self.n = len(self.species)

    def __len__(self):
        return self.part["position/value"].shape[0]

    def frame(self, k: int) -> dict:
        p = self.part
        return {"step": int(p["position/step"][k]), "time": float(p["position/time"][k]),
                "position": p["position/value"][k], "image": p["image/value"][k],
                "velocity": p["velocity/value"][k]}
