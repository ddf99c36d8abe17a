"""Ensembles of dense start states: `evmd prepare` writes them, `[system] initial` reads them.

    path = evmd.jobs.prepare.prepare(cfg, "ens/", members=8, root_seed=42)   # ens/prepared.h5
    cfg2 = cfg.replace(system={"initial": str(path), "member": 3})
    sim = evmd.Simulation(cfg2)                                         # starts from member 3

Member k is compressed and equilibrated (evmd.init.packing.prepare_state) with the generator
default_rng(SeedSequence(root_seed).spawn(K)[k]) (= SeedSequence(root_seed, spawn_key=(k,)),
whatever K), so every member is a pure function of
(config, root seed, k) and the file is reproducible bitwise in its arrays.

File layout (HDF5)
------------------
/ (attrs)         format = "evmd-prepared", version (evmd), config (JSON of the resolved
                  config), root_seed, members (members in the file), members_requested
                  (the largest K asked for), protocol, protocol_parameters (JSON of
                  [packing]), created
/members/<k>/     positions, velocities, radii, masses, species, image (evmd.io.states.write_state,
                  float64/int64), attrs time, lx, lz, boundary, member, seed_entropy (str),
                  spawn_key (JSON), packing_fraction, compression (JSON, incl. wall_seconds),
                  equilibration (JSON), version

Members are written one by one, each atomically (the file is copied, the member added, and
the copy renamed over prepared.h5), so an interrupted `evmd prepare` keeps every member it
finished and a rerun with the same config and root seed continues with the next one (also to
a larger K: member k does not depend on K). Another config or root seed in the directory is
refused (naming the first differing key); --overwrite builds a new set under a temporary
name and replaces the old one only when it is complete. With a Dask client the members are
made in parallel and written as they complete.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import shutil
import uuid
from pathlib import Path

import h5py
import numpy as np

from evmd import __version__
from evmd.config import ConfigError, as_config
from evmd.init.packing import prepare_state
from evmd.io.checkpoint import replace_atomically
from evmd.io.states import PREPARED_FORMAT, write_state

FORMAT = PREPARED_FORMAT
PREPARED_FILE = "prepared.h5"


class PreparedExistsError(FileExistsError):
    """The output directory already holds a prepared ensemble."""


def member_seeds(root_seed: int, members: int) -> list[np.random.SeedSequence]:
    """The seed sequences of members 0..members-1: SeedSequence(root_seed).spawn(members)."""
    return np.random.SeedSequence(int(root_seed)).spawn(int(members))


def _member_state(config: dict, root: int, k: int):
    """(k, state, info) of member k: the task run on a worker."""
    from evmd.config import Config

    seq = np.random.SeedSequence(int(root), spawn_key=(int(k),))
    state, info = prepare_state(Config.from_dict(config), np.random.default_rng(seq))
    return k, state, info


def _init_file(h5, cfg, root, members) -> None:
    a = h5.attrs
    a["format"] = FORMAT
    a["version"] = __version__
    a["config"] = cfg.to_json()
    a["root_seed"] = root
    a["members"] = 0
    a["members_requested"] = int(members)
    a["protocol"] = cfg.packing.protocol
    a["protocol_parameters"] = json.dumps(dataclasses.asdict(cfg.packing), sort_keys=True)
    a["created"] = datetime.datetime.now(datetime.timezone.utc).isoformat()
    h5.create_group("members")


def _add_member(h5, k, state, info, requested) -> None:
    seq = np.random.SeedSequence(int(h5.attrs["root_seed"]), spawn_key=(int(k),))
    g = h5["members"].create_group(str(k))
    write_state(g, state)
    g.attrs["member"] = k
    g.attrs["seed_entropy"] = str(seq.entropy)
    g.attrs["spawn_key"] = json.dumps(list(seq.spawn_key))
    g.attrs["packing_fraction"] = state.packing_fraction
    g.attrs["compression"] = json.dumps(info["compression"], sort_keys=True)
    g.attrs["equilibration"] = json.dumps(info["equilibration"], sort_keys=True)
    g.attrs["version"] = __version__
    h5.attrs["members"] = len(h5["members"])
    h5.attrs["members_requested"] = max(int(requested), int(h5.attrs["members_requested"]))


def _append(path: Path, tmp: Path, write) -> None:
    """Atomically replace ``path`` by a copy of it (or a new file) changed by ``write(h5)``."""
    try:
        if path.exists():
            shutil.copyfile(path, tmp)
        with h5py.File(tmp, "a") as h5:
            write(h5)
        replace_atomically(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _existing(path: Path, cfg, root: int) -> set[int]:
    """Members already in ``path``; PreparedExistsError if it holds another ensemble."""
    try:
        with h5py.File(path, "r") as h5:
            stored = json.loads(h5.attrs["config"])
            stored_root = int(h5.attrs["root_seed"])
            present = {int(k) for k in h5["members"]}
    except (OSError, KeyError, ValueError) as exc:
        raise PreparedExistsError(f"{path} cannot be read as a prepared ensemble ({exc}); use "
                                  f"--overwrite to replace it") from None
    mine = cfg.to_dict()
    diff = [f"{sec}.{k}" for sec, vals in mine.items() for k, v in vals.items()
            if stored.get(sec, {}).get(k) != v]
    if diff or stored_root != root:
        what = (f"{diff[0]} = {stored.get(diff[0].split('.')[0], {}).get(diff[0].split('.')[1])!r}"
                f" there, {mine[diff[0].split('.')[0]][diff[0].split('.')[1]]!r} here" if diff
                else f"root seed {stored_root} there, {root} here")
        raise PreparedExistsError(f"{path.parent} already holds an ensemble of another config "
                                  f"or root seed ({what}); use --overwrite to replace it, or "
                                  f"another --out")
    return present


def prepare(config, out_dir, members: int = 1, root_seed: int | None = None,
            overwrite: bool = False, progress=None, client=None) -> Path:
    """Compress and equilibrate ``members`` start states of ``config`` into
    ``out_dir/prepared.h5``, one member at a time, each written atomically; members already
    in the file (same config and root seed) are kept and not made again. ``root_seed``
    defaults to run.seed; ``progress`` is an optional callable(k, info) called after each new
    member; ``client``: a dask.distributed Client to make the members in parallel. Returns
    the file path."""
    from evmd.jobs.run import LOCK_FILE, _locked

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
    present = set()
    if path.exists() and not overwrite:
        present = _existing(path, cfg, root)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    target = path
    try:
        with _locked(out):
            if overwrite and path.exists():  # a new set beside the old one, swapped at the end
                target = out / f".{PREPARED_FILE}.new.{os.getpid()}.tmp"
                target.unlink(missing_ok=True)
            elif path.exists():
                present = _existing(path, cfg, root)  # again, under the lock
            tmp = out / f".{PREPARED_FILE}.{os.getpid()}.tmp"
            todo = [k for k in range(int(members)) if k not in present]

            def write(h5, k, state, info):
                if "members" not in h5:  # the file is made with its first member
                    _init_file(h5, cfg, root, members)
                _add_member(h5, k, state, info, members)

            def store(k, state, info):
                _append(target, tmp, lambda h5: write(h5, k, state, info))
                if progress is not None:
                    progress(k, info)

            if client is None:
                for k in todo:
                    store(*_member_state(cfg.to_dict(), root, k))
            else:
                from distributed import as_completed
                futs = [client.submit(_member_state, cfg.to_dict(), root, k, pure=False,
                                      key=f"evmd-prepare-{k}-{uuid.uuid4().hex[:8]}")
                        for k in todo]
                for f in as_completed(futs):
                    store(*f.result())
            if target != path:
                replace_atomically(target, path)
    except BaseException:
        if target != path:
            target.unlink(missing_ok=True)
        if created and not path.exists() and all(p.name == LOCK_FILE for p in out.iterdir()):
            shutil.rmtree(out, ignore_errors=True)  # made here and nothing finished in it
        raise
    return path
