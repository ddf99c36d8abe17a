"""Fixed-seed runs whose outputs must not change under refactoring (tests/test_bitwise.py).

``digests(tmp_dir)`` runs every case of CASES through the public API (``evmd.run`` into a run
directory, and ``evmd.Simulation`` in memory) and returns, per case, SHA-256 digests of the
sampled observables, the final state and the trajectory frames. The same file runs on older
evmd versions (only top-level names are used, plus the trajectory reader, imported from where
that version keeps it), so the reference digests in tests/data/golden_digests.json were made
by the code before a refactoring:

    git worktree add /tmp/old <commit> && cp tests/golden_cases.py /tmp/old/tests/ &&
    (cd /tmp/old && PYTHONPATH=/tmp/old python tests/golden_cases.py > golden_digests.json)
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

import evmd

CASES = {
    # the main job's physics, scaled down: frictional single kicks, pulled intruder, periodic-x
    "intruder": {"system": {"n": 300, "packing_fraction": 0.6, "boundary": "periodic-x",
                            "aspect_ratio": 0.5},
                 "dynamics": {"restitution": 0.9, "friction": 1.0},
                 "intruder": {"enabled": True, "force": 5.0},
                 "run": {"duration": 3.0, "sample_interval": 0.1, "seed": 3},
                 "output": {"trajectory_interval": 0.5}},
    # frictionless inelastic fluid, momentum-conserving pair kicks, fully periodic
    "pair": {"system": {"n": 300, "packing_fraction": 0.5},
             "dynamics": {"restitution": 0.8},
             "run": {"duration": 3.0, "sample_interval": 0.1, "seed": 5},
             "output": {"trajectory_interval": 0.5}},
    # walls everywhere, inelastic walls, friction and single kicks
    "walls": {"system": {"n": 250, "packing_fraction": 0.4, "boundary": "walls"},
              "dynamics": {"restitution": 0.7, "friction": 0.5, "wall_restitution": 0.9},
              "run": {"duration": 3.0, "sample_interval": 0.1, "seed": 7}},
    # a dense start state: Lubachevsky-Stillinger compression and equilibration, elastic
    "dense": {"system": {"n": 200, "packing_fraction": 0.76},
              "run": {"duration": 2.0, "sample_interval": 0.1, "seed": 11}},
    # a larger compression, long enough in each epoch that the last bits of the growth's stored
    # event times show (the "dense" case above missed such a change; reference made at ba71039)
    "dense_large": {"system": {"n": 1000, "packing_fraction": 0.8},
                    "run": {"duration": 0.5, "sample_interval": 0.1, "seed": 13}},
    # the cases above run on the cell lists (_cells_search); these on the neighbour lists
    # (reference digests made by the commit that made the lists the default at eta >= 0.6)
    "dense_lists": {"system": {"n": 1000, "packing_fraction": 0.8},
                    "run": {"duration": 0.5, "sample_interval": 0.1, "seed": 13,
                            "neighbour_search": "lists"}},
    "intruder_lists": {"system": {"n": 300, "packing_fraction": 0.6, "boundary": "periodic-x",
                                  "aspect_ratio": 0.5},
                       "dynamics": {"restitution": 0.9, "friction": 1.0},
                       "intruder": {"enabled": True, "force": 5.0},
                       "run": {"duration": 3.0, "sample_interval": 0.1, "seed": 3,
                               "neighbour_search": "lists"},
                       "output": {"trajectory_interval": 0.5}},
}


def _cells_search(cfg: dict) -> dict:
    """Pin the cell lists where this evmd knows other neighbour searches and the case names
    none (the reference digests of those cases were made on the cells)."""
    if "neighbour_search" in evmd.Config().to_dict()["run"] and \
            "neighbour_search" not in cfg.get("run", {}):
        cfg = json.loads(json.dumps(cfg))
        cfg.setdefault("run", {})["neighbour_search"] = "cells"
    return cfg


def _kick_force_model(cfg: dict) -> dict:
    """Pin the paper's force kicks where this evmd knows other force models (the reference
    digests were made with force kicks)."""
    if "force_model" in evmd.Config().to_dict()["intruder"] and cfg.get("intruder"):
        cfg = json.loads(json.dumps(cfg))
        cfg["intruder"]["force_model"] = "kicks"
    return cfg


def _digest(arrays: dict) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _frames(run_dir) -> dict:
    """Every stored frame's position, image and velocity (H5MD /particles/all)."""
    import h5py

    with h5py.File(Path(run_dir) / "run.h5", "r") as h5:
        part = h5["particles/all"]
        return {name: part[f"{name}/value"][()] for name in ("position", "image", "velocity")}


def _state_arrays(st) -> dict:
    return {k: getattr(st, k) for k in ("positions", "velocities", "radii", "masses",
                                        "species", "image")}


def digests(tmp: Path) -> dict:
    out = {}
    for name, cfg in CASES.items():
        cfg = _cells_search(_kick_force_model(cfg))
        d = Path(tmp) / name
        evmd.run(cfg, d)
        run = evmd.RunData(d)
        rec = {"observables": _digest(run.observables),
               "final_state": _digest(_state_arrays(run.final_state)),
               "final_time": repr(float(run.final_state.time))}
        if cfg.get("output", {}).get("trajectory_interval"):
            frames = _frames(d)
            rec["trajectory"] = _digest(frames)
            rec["n_frames"] = len(frames["position"])
        # the same run in memory through the Simulation API
        sim = evmd.Simulation(cfg)
        sampler = sim.add_operation(evmd.ObservableRecorder(cfg["run"]["sample_interval"]))
        sim.run(duration=cfg["run"]["duration"])
        rec["memory_observables"] = _digest(sampler.arrays())
        rec["memory_state"] = _digest(_state_arrays(sim.state))
        out[name] = rec
    return out


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        json.dump(digests(Path(tmp)), sys.stdout, indent=1, sort_keys=True)
        print()
