"""HDF5 output of a run: ``DIR/run.h5``.

Layout
------
/ (attrs)            format = "evmd-run", version, config (JSON of the resolved config), seed,
                     derived (JSON: box, omega_E, p_dr, cells ...), created, complete (bool),
                     wall_seconds, counters (JSON), start_method
/observables/<name>  1-D float64, one entry per sample (see evmd.observables)
/final_state/        positions, velocities, radii, masses, species, image (float64/int64),
                     attrs time, lx, lz, boundary
"""

from __future__ import annotations

import datetime
import json
import time as _time
from pathlib import Path

import h5py
import numpy as np

from . import __version__
from .config import Config, ConfigError
from .state import Box, State

FORMAT = "evmd-run"
RUN_FILE = "run.h5"


class RunFileError(ValueError):
    """A file is not a readable evmd run (truncated, foreign or missing)."""


def _json(obj):
    return json.dumps(obj, sort_keys=True, default=float)


class RunWriter:
    """Writes observables as they are sampled (``on_sample``) and the final state at the end.
    Data are flushed to disk at least every ``flush_seconds`` of wall time."""

    def __init__(self, path: str | Path, sim, flush_seconds: float = 10.0):
        self.path = Path(path)
        self.sim = sim
        self.flush_seconds = flush_seconds
        self._last_flush = _time.monotonic()
        self.h5 = h5py.File(self.path, "w")
        a = self.h5.attrs
        a["format"] = FORMAT
        a["version"] = __version__
        a["config"] = sim.config.to_json()
        a["seed"] = sim.seed
        a["spawn_key"] = json.dumps(list(sim.spawn_key))
        a["derived"] = _json(sim.derived.to_dict())
        a["created"] = datetime.datetime.now(datetime.timezone.utc).isoformat()
        a["complete"] = False
        a["start_method"] = sim.start_meta.get("start", "given")
        self.obs = self.h5.create_group("observables")
        self.h5.flush()

    def on_sample(self, rec: dict):
        for k, v in rec.items():
            if k not in self.obs:
                self.obs.create_dataset(k, shape=(0,), maxshape=(None,), dtype="f8",
                                        chunks=(1024,))
            ds = self.obs[k]
            n = ds.shape[0]
            ds.resize((n + 1,))
            ds[n] = v
        now = _time.monotonic()
        if now - self._last_flush > self.flush_seconds:
            self.flush()
            self._last_flush = now

    def flush(self):
        self.h5.attrs["counters"] = _json(self.sim.counters)
        self.h5.attrs["wall_seconds"] = self.sim.wall_seconds
        self.h5.flush()

    def close(self, complete=True):
        if self.h5 is None:
            return
        st = self.sim.state
        if "final_state" in self.h5:
            del self.h5["final_state"]
        g = self.h5.create_group("final_state")
        write_state(g, st)
        self.h5.attrs["complete"] = bool(complete)
        self.flush()
        self.h5.close()
        self.h5 = None


def write_state(group, st: State):
    """Store a State (full float64) in an HDF5 group."""
    for name in ("positions", "velocities", "radii", "masses", "species", "image"):
        group.create_dataset(name, data=getattr(st, name))
    group.attrs["time"] = st.time
    group.attrs["lx"] = st.box.lx
    group.attrs["lz"] = st.box.lz
    group.attrs["boundary"] = st.box.boundary


def read_state(group) -> State:
    """Inverse of write_state."""
    box = Box(float(group.attrs["lx"]), float(group.attrs["lz"]), str(group.attrs["boundary"]))
    return State(group["positions"][()], group["velocities"][()], group["radii"][()],
                 group["masses"][()], group["species"][()], box, group["image"][()],
                 float(group.attrs["time"]))


class RunData:
    """A run read back from ``DIR/run.h5`` (or a path to the file)."""

    def __init__(self, path: str | Path):
        p = Path(path)
        if p.is_dir():
            p = p / RUN_FILE
        if not p.exists():
            raise RunFileError(f"{p} does not exist")
        try:
            with h5py.File(p, "r") as h5:
                if h5.attrs.get("format") != FORMAT:
                    raise RunFileError(f"{p} is not an evmd run file (format attribute "
                                       f"{h5.attrs.get('format')!r})")
                self.attrs = dict(h5.attrs)
                self.observables = {k: h5["observables"][k][()] for k in h5["observables"]}
                self.final_state = read_state(h5["final_state"]) if "final_state" in h5 else None
        except RunFileError:
            raise
        except (OSError, KeyError) as exc:
            raise RunFileError(f"{p} cannot be read as an evmd run ({exc})") from None
        self.path = p
        try:
            self.config = Config.from_dict(json.loads(self.attrs["config"]))
        except (KeyError, ConfigError, json.JSONDecodeError) as exc:
            raise RunFileError(f"{p}: stored config is unreadable ({exc})") from None
        self.derived = json.loads(self.attrs.get("derived", "{}"))
        self.counters = json.loads(self.attrs.get("counters", "{}"))
        self.wall_seconds = float(self.attrs.get("wall_seconds", np.nan))
        self.complete = bool(self.attrs.get("complete", False))
