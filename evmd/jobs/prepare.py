"""Ensembles of dense start states: `evmd prepare` writes them, `[system] initial` reads them.

    path = evmd.jobs.prepare.prepare(cfg, "ens/", members=8, root_seed=42)   # ens/prepared.h5
    cfg2 = cfg.replace(system={"initial": str(path), "member": 3})
    sim = evmd.Simulation(cfg2)                                         # starts from member 3

Member k is compressed and equilibrated (evmd.init.packing.prepare_state) with the generator
default_rng(SeedSequence(root_seed).spawn(K)[k]), so every member is a pure function of
(config, root seed, k) and the file is reproducible bitwise in its arrays.

File layout (HDF5)
------------------
/ (attrs)         format = "evmd-prepared", version (evmd), config (JSON of the resolved
                  config), root_seed, members (K), protocol, protocol_parameters (JSON of
                  [packing]), created
/members/<k>/     positions, velocities, radii, masses, species, image (evmd.io.runfile.write_state,
                  float64/int64), attrs time, lx, lz, boundary, member, seed_entropy (str),
                  spawn_key (JSON), packing_fraction, compression (JSON, incl. wall_seconds),
                  equilibration (JSON), version

The file is written with evmd.io.checkpoint.atomic_h5 (built in memory, written under a
temporary name in the output directory, fsynced and renamed into place only when every
member is in it): a crash never leaves a partial prepared.h5.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
from pathlib import Path

import numpy as np

from evmd import __version__
from evmd.config import ConfigError, as_config
from evmd.init.packing import prepare_state
from evmd.io.checkpoint import atomic_h5
from evmd.io.runfile import PREPARED_FORMAT, write_state

FORMAT = PREPARED_FORMAT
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
    if not 0 <= root < 2**63:
        raise ConfigError(f"root seed = {root} is not allowed; allowed: an integer 0 <= seed < 2**63")
    out = Path(out_dir)
    path = out / PREPARED_FILE
    if out.exists() and not out.is_dir():
        raise PreparedExistsError(f"{out} exists and is not a directory")
    if path.exists() and not overwrite:
        raise PreparedExistsError(f"{out} already holds an ensemble ({path}); use --overwrite "
                                  f"to replace it")
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_h5(path) as h5:  # one atomic-write path (fsync, 0666 & ~umask) for all files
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
    except BaseException:
        if created and not any(out.iterdir()):
            out.rmdir()
        raise
    return path
