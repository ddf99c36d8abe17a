"""Ensembles of dense start states: `evmd prepare` writes them, `[system] initial` reads them.

    path = evmd.prepare.prepare(cfg, "ens/", members=8, root_seed=42)   # ens/prepared.h5
    cfg2 = cfg.replace(system={"initial": str(path), "member": 3})
    sim = evmd.Simulation(cfg2)                                         # starts from member 3

Member k is compressed and equilibrated (evmd.packing.prepare_state) with the generator
default_rng(SeedSequence(root_seed).spawn(K)[k]), so every member is a pure function of
(config, root seed, k) and the file is reproducible bitwise in its arrays.

File layout (HDF5)
------------------
/ (attrs)         format = "evmd-prepared", version (evmd), config (JSON of the resolved
                  config), root_seed, members (K), protocol, protocol_parameters (JSON of
                  [packing]), created
/members/<k>/     positions, velocities, radii, masses, species, image (evmd.io.write_state,
                  float64/int64), attrs time, lx, lz, boundary, member, seed_entropy (str),
                  spawn_key (JSON), packing_fraction, compression (JSON, incl. wall_seconds),
                  equilibration (JSON), version

The file is written under a temporary name in the output directory and renamed into place
(os.replace) only when every member is in it: a crash never leaves a partial prepared.h5.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import math
import os
import tempfile
from pathlib import Path

import h5py
import numpy as np

from . import __version__
from .config import Config, ConfigError, as_config
from .io import read_state, write_state
from .packing import prepare_state
from .state import State, composition, make_box

FORMAT = "evmd-prepared"
PREPARED_FILE = "prepared.h5"


class PreparedExistsError(FileExistsError):
    """The output directory already holds a prepared ensemble."""


def member_seeds(root_seed: int, members: int) -> list[np.random.SeedSequence]:
    """The seed sequences of members 0..members-1: SeedSequence(root_seed).spawn(members)."""
    return np.random.SeedSequence(int(root_seed)).spawn(int(members))


def prepare(config, out_dir, members: int = 1, root_seed: int | None = None,
            overwrite: bool = False, progress=None) -> Path:
    """Compress and equilibrate ``members`` start states of ``config`` and write them to
    ``out_dir/prepared.h5`` (atomically). ``root_seed`` defaults to run.seed; ``progress``
    is an optional callable(k, info) called after each member. Returns the file path."""
    cfg = as_config(config)
    if isinstance(members, bool) or not isinstance(members, (int, np.integer)) or members < 1:
        raise ConfigError(f"members = {members!r} is not allowed; allowed: an integer >= 1")
    root = int(cfg.run.seed if root_seed is None else root_seed)
    if root < 0:
        raise ConfigError(f"root seed = {root} is not allowed; allowed: an integer >= 0")
    out = Path(out_dir)
    path = out / PREPARED_FILE
    if out.exists() and not out.is_dir():
        raise PreparedExistsError(f"{out} exists and is not a directory")
    if path.exists() and not overwrite:
        raise PreparedExistsError(f"{out} already holds an ensemble ({path}); use --overwrite "
                                  f"to replace it")
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{PREPARED_FILE}.", suffix=".tmp", dir=out)
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as h5:
            a = h5.attrs
            a["format"] = FORMAT
            a["version"] = __version__
            a["config"] = cfg.to_json()
            a["root_seed"] = root
            a["members"] = int(members)
            a["protocol"] = cfg.packing.protocol
            a["protocol_parameters"] = json.dumps(dataclasses.asdict(cfg.packing), sort_keys=True)
            a["created"] = datetime.datetime.now(datetime.timezone.utc).isoformat()
            grp = h5.create_group("members")
            for k, seq in enumerate(member_seeds(root, members)):
                state, info = prepare_state(cfg, np.random.default_rng(seq))
                g = grp.create_group(str(k))
                write_state(g, state)
                g.attrs["member"] = k
                g.attrs["seed_entropy"] = str(seq.entropy)
                g.attrs["spawn_key"] = json.dumps(list(seq.spawn_key))
                g.attrs["packing_fraction"] = state.packing_fraction
                g.attrs["compression"] = json.dumps(info["compression"], sort_keys=True)
                g.attrs["equilibration"] = json.dumps(info["equilibration"], sort_keys=True)
                g.attrs["version"] = __version__
                h5.flush()
                if progress is not None:
                    progress(k, info)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if created and not any(out.iterdir()):
            out.rmdir()
        raise
    return path


def _open(path):
    p = Path(path)
    if p.is_dir():
        p = p / PREPARED_FILE
    if not p.exists():
        raise ConfigError(f"system.initial = {str(path)!r}: the file does not exist")
    try:
        h5 = h5py.File(p, "r")
    except OSError as exc:
        raise ConfigError(f"system.initial = {str(path)!r} is not a readable HDF5 file "
                          f"({exc})") from None
    if h5.attrs.get("format") != FORMAT:
        fmt = h5.attrs.get("format")
        h5.close()
        raise ConfigError(f"system.initial = {str(path)!r} is not an evmd prepared ensemble "
                          f"(format attribute {fmt!r}; make one with `evmd prepare`)")
    return h5


def read_member(path, member: int = 0) -> tuple[State, dict]:
    """Member ``member`` of a prepared file (or directory) as stored, and its attributes."""
    with _open(path) as h5:
        k = int(h5.attrs["members"])
        if isinstance(member, bool) or not 0 <= int(member) < k:
            raise ConfigError(f"system.member = {member!r} is not allowed; allowed: 0 <= member "
                              f"< {k} (members in {str(path)!r})")
        g = h5["members"][str(int(member))]
        state = read_state(g)
        attrs = dict(g.attrs)
        attrs["file_config"] = h5.attrs["config"]
    return state, attrs


def load_member(path, member: int, cfg: Config) -> State:
    """The start state of a run from member ``member`` of a prepared file: checked against
    ``cfg`` (composition, box, boundary) and with velocities rescaled to driving.temperature.
    Raises ConfigError naming the first mismatch."""
    state, attrs = read_member(path, member)
    where = f"system.initial = {str(path)!r} (member {member})"
    radii, masses, species = composition(cfg)
    fc = json.loads(attrs["file_config"])
    if state.n != len(radii):
        raise ConfigError(f"{where} holds {state.n} particles, the config {len(radii)} "
                          f"(system.n = {cfg.system.n}, intruder.enabled = "
                          f"{cfg.intruder.enabled}); the file was made with system.n = "
                          f"{fc['system']['n']}, intruder.enabled = {fc['intruder']['enabled']}")
    for name, want, have in (("species", species, state.species), ("radii", radii, state.radii),
                             ("masses", masses, state.masses)):
        if not np.array_equal(want, have):
            raise ConfigError(
                f"{where}: particle {name} differ from the config's composition (check "
                f"system.small_fraction, small/big radius and mass, intruder radius/mass)")
    if state.box.boundary != cfg.system.boundary:
        raise ConfigError(f"{where} has boundary {state.box.boundary!r}, the config "
                          f"system.boundary = {cfg.system.boundary!r}")
    box = make_box(cfg, radii)
    for name, want, have in (("Lx", box.lx, state.box.lx), ("Lz", box.lz, state.box.lz)):
        if not math.isclose(want, have, rel_tol=1e-12):
            raise ConfigError(
                f"{where} has box {name} = {have:.12g}, the config gives {want:.12g} "
                f"(file: packing_fraction = {fc['system']['packing_fraction']}, aspect_ratio = "
                f"{fc['system']['aspect_ratio']}; config: {cfg.system.packing_fraction}, "
                f"{cfg.system.aspect_ratio})")
    t_now = state.temperature()
    if t_now > 0:
        state.velocities *= math.sqrt(cfg.driving.temperature / t_now)
    state.image[:] = 0
    state.time = 0.0
    state.meta = {"start": "file", "initial": str(path), "member": int(member)}
    return state
