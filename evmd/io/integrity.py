"""Checksums of every sealed block of a run, and the previous checkpoint kept beside run.h5.

Sealed blocks and where their SHA-256 is kept (inside the checkpoint's ``meta``, which the
checkpoint's own digest covers, so a damaged checksum is itself detected):

* the observables up to the checkpoint: ``extra["observables_sha256"]`` (names, dtypes,
  shapes and bytes of every ``/observables`` dataset);
* the final state of a complete run: ``extra["final_state_sha256"]``;
* each trajectory segment file: ``sha256`` in its entry of ``extra["segments"]`` (the file's
  bytes; a sealed segment never changes).

They are verified by RunData (observables, final state: every summary, plot, export and
resume), by ``evmd resume`` (segments, before continuing) and by ``evmd export`` (segments,
before writing frames). A mismatch raises DamagedRunError naming the damaged part.

``DIR/run_prev.h5`` is the previous run.h5 (a hard link to the file the last write replaced,
as GROMACS keeps state_prev.cpt): when run.h5 is damaged (truncated, a flipped bit, a
segment it needs damaged), ``evmd resume`` continues from it and says so. The segments it
refers to are kept until a newer file replaces it.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from pathlib import Path

import numpy as np

PREV_FILE = "run_prev.h5"
DAMAGED_SUFFIX = ".damaged"


class DamagedRunError(ValueError):
    """A sealed part of a run (run.h5, its checkpoint, observables, final state, or a
    trajectory segment) does not match its checksum or cannot be read."""


def arrays_sha256(arrays: dict) -> str:
    """SHA-256 over the names, dtypes, shapes and bytes of a dict of arrays."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def state_arrays(st) -> dict:
    return {name: getattr(st, name) for name in
            ("positions", "velocities", "radii", "masses", "species", "image")}


def file_sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 22), b""):
            h.update(block)
    return h.hexdigest()


def verify_segments(run_dir, segments) -> None:
    """Check every trajectory segment a checkpoint refers to: present, and (if the
    checkpoint stored one) matching its SHA-256. Raises DamagedRunError naming the file."""
    run_dir = Path(run_dir)
    for s in segments:
        path = run_dir / s["file"]
        if not path.is_file():
            raise DamagedRunError(f"trajectory segment {path} is missing (frames {s['start']} "
                                  f"to {s['start'] + s['count'] - 1})")
        want = s.get("sha256")
        if want is not None and file_sha256(path) != want:
            raise DamagedRunError(f"trajectory segment {path} is damaged (frames {s['start']} "
                                  f"to {s['start'] + s['count'] - 1}: its SHA-256 does not "
                                  f"match the checkpoint's)")


def keep_previous(path: Path) -> None:
    """Before ``path`` (run.h5) is replaced: make ``run_prev.h5`` the file it is now (a hard
    link, atomically renamed into place; a copy where links are not supported)."""
    path = Path(path)
    if not path.exists():
        return
    prev = path.with_name(PREV_FILE)
    tmp = prev.with_name(f".{PREV_FILE}.{os.getpid()}.tmp")
    with contextlib.suppress(FileNotFoundError):
        tmp.unlink()
    try:
        os.link(path, tmp)
    except OSError:
        import shutil
        shutil.copyfile(path, tmp)
    os.replace(tmp, prev)
