"""Checkpoints: storing ``Simulation.checkpoint()`` in HDF5, and atomic file replacement.

A checkpoint is the group ``/checkpoint`` of ``DIR/run.h5`` (see evmd.io.runfile for why it lives in
the run file): the World arrays as datasets ``world/<name>`` with their exact dtypes (all but
the views of other arrays, layout.DERIVED_ARRAYS, which are rebuilt on reading), and every
scalar (time, rng state, Params, Derived, operations' next trigger indices, config, seed,
version, wall_seconds, the run's sample and frame counts) as one JSON attribute ``meta``.
JSON keeps Python ints exactly (the 128-bit PCG64 state) and floats exactly (repr round-trip,
inf as Infinity). A SHA-256 ``digest`` over meta and the array bytes is checked on reading,
so a damaged checkpoint is refused instead of continuing from wrong numbers.

``atomic_h5(path)`` writes a file as a whole: built in memory, written to a temporary file in
the same directory, fsynced, then ``os.replace``d over ``path`` and the directory fsynced. A
reader (or a run killed at any moment) sees either the old complete file or the new complete
one; a full disk is one OSError (ENOSPC) naming the path and the space needed.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
from pathlib import Path

import h5py
import numpy as np

TMP_PREFIX = "."
TMP_SUFFIX = ".tmp"


class CheckpointError(ValueError):
    """A checkpoint is missing, damaged or does not fit the run."""


def check_layout(ckpt: dict) -> None:
    """Refuse a checkpoint (dict of read_checkpoint / Simulation.checkpoint) whose engine
    arrays have another layout than this evmd's (kernels/layout.py LAYOUT_VERSION): its
    columns would be read as the wrong quantities. Raises CheckpointError."""
    from evmd.kernels.layout import LAYOUT_VERSION

    layout = int(ckpt.get("layout", 1))  # checkpoints before layout 2 carry no entry
    if layout != LAYOUT_VERSION:
        raise CheckpointError(
            f"checkpoint layout = {layout} (written by evmd {ckpt.get('version', '?')}), this "
            f"evmd uses layout {LAYOUT_VERSION}: its engine arrays are stored in another "
            f"order. Resume it with an evmd whose LAYOUT_VERSION (evmd/kernels/layout.py) is "
            f"{layout}, or run it again from its config")


# ----------------------------------------------------------------------------- atomic files
def fsync_path(path) -> None:
    """Flush a file's (or directory's) data to stable storage."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def tmp_name(path: Path) -> Path:
    return path.with_name(f"{TMP_PREFIX}{path.name}.{os.getpid()}{TMP_SUFFIX}")


def free_bytes(directory) -> int:
    """Bytes available to this user on the file system of ``directory``."""
    st = os.statvfs(directory)
    return st.f_bavail * st.f_frsize


def disk_full(path, need: int) -> OSError:
    """The ENOSPC error for writing ``need`` bytes to ``path``: names the path, the space
    needed and the space free."""
    path = Path(path)
    try:
        free = free_bytes(path.parent)
    except OSError:
        free = -1
    return OSError(errno.ENOSPC, f"No space left on device: writing {path} needs "
                                 f"{_mb(need)} free, {_mb(free)} free", str(path))


def check_writable_dir(path, what: str) -> None:
    """Refuse, before any work, an output directory that cannot be made or written: a read-only
    file system, no permission, a path through a file, a name too long. ``what`` names the
    parameter ("--out"). Raises OSError with a one-line message."""
    path = Path(path)
    try:
        probe = path
        while not probe.exists():  # the nearest existing ancestor
            if probe.parent == probe:
                break
            probe = probe.parent
        if not probe.is_dir():
            raise OSError(errno.ENOTDIR, f"{what} = {path}: {probe} is a file, not a directory; "
                                         f"allowed: a directory (or a path where one can be made)")
        if not os.access(probe, os.W_OK | os.X_OK):
            ro = bool(os.statvfs(probe).f_flag & os.ST_RDONLY)
            why = "is on a read-only file system" if ro else "is not writable (permission)"
            raise OSError(errno.EROFS if ro else errno.EACCES,
                          f"{what} = {path}: {probe} {why}; allowed: a directory on a writable "
                          f"file system")
    except OSError as exc:
        if exc.errno == errno.ENAMETOOLONG:
            raise OSError(errno.ENAMETOOLONG, f"{what} = {str(path)[:60]}... ({len(str(path))} "
                                              f"characters): file name too long") from None
        raise


def os_error_text(exc: OSError) -> str:
    """One line for an OSError: its message and the path (once)."""
    text = exc.strerror or str(exc)
    name = exc.filename
    return text if not name or str(name) in text else f"{text}: {name}"


def _mb(n: int) -> str:
    return "?" if n < 0 else f"{n / 1e6:.3g} MB"


def ensure_free(path, need: int) -> None:
    """Raise disk_full unless ``need`` bytes (plus 1 MB for the file system's metadata) are
    free where ``path`` goes: the check before HDF5 writes into a file in place (a trajectory
    segment), since HDF5 cannot fail cleanly in the middle of a write."""
    path = Path(path)
    if free_bytes(path.parent) < need + 2**20:
        raise disk_full(path, need + 2**20)


def write_bytes_atomically(path, data: bytes) -> None:
    """Write ``data`` as the file ``path`` (permissions 0666 & ~umask, as any new file):
    under a temporary name in the same directory, fsynced, renamed over ``path``, the
    directory fsynced. On any error (disk full: ENOSPC naming the space needed) the
    temporary file is removed and ``path`` is as it was."""
    path = Path(path)
    tmp = tmp_name(path)
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        try:
            view = memoryview(data)
            while view:
                try:
                    n = os.write(fd, view)
                except OSError as exc:
                    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
                        raise disk_full(path, len(data)) from None
                    raise
                view = view[n:]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
        fsync_path(path.parent)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise


def replace_atomically(tmp: Path, path: Path) -> None:
    """fsync ``tmp``, rename it over ``path``, fsync the directory (the rename is durable)."""
    fsync_path(tmp)
    os.replace(tmp, path)
    fsync_path(path.parent)


@contextlib.contextmanager
def atomic_h5(path):
    """``with atomic_h5(p) as h5:`` -- write a complete new HDF5 file that replaces ``p`` only
    once it is complete and on disk; on any error the old file is left as it was.

    The file is built in memory (HDF5's core driver, no backing store) and written with
    write_bytes_atomically: HDF5 never writes to the disk itself, so a full disk or a
    read-only file system is one clean OSError (HDF5 failing inside a write floods stderr
    with ignored exceptions and can crash the process)."""
    path = Path(path)
    h5 = h5py.File(f"{path}.{os.getpid()}.{id(path)}.mem", "w", driver="core",
                   backing_store=False)
    try:
        yield h5
        h5.flush()
        data = h5.id.get_file_image()
    finally:
        h5.close()
    write_bytes_atomically(path, data)


def remove_stale_tmp(directory: Path, name: str) -> list[Path]:
    """Delete temporary files of ``name`` left by a killed writer (never renamed into place)."""
    gone = []
    for p in Path(directory).glob(f"{TMP_PREFIX}{name}.*{TMP_SUFFIX}"):
        p.unlink(missing_ok=True)
        gone.append(p)
    return gone


# ----------------------------------------------------------------------------- (de)serialise
def _digest(meta_json: str, world: dict) -> str:
    h = hashlib.sha256(meta_json.encode())
    for name in sorted(world):
        a = np.ascontiguousarray(world[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def write_checkpoint(group, ckpt: dict, extra: dict | None = None) -> None:
    """Store a ``Simulation.checkpoint()`` dict (plus run-level ``extra`` values such as the
    sample count) in an HDF5 group."""
    meta = {k: v for k, v in ckpt.items() if k != "world"}
    meta["extra"] = dict(extra or {})
    meta_json = json.dumps(meta, sort_keys=True)
    g = group.create_group("world")
    for name, a in ckpt["world"].items():
        g.create_dataset(name, data=a)
    group.attrs["meta"] = meta_json
    group.attrs["digest"] = _digest(meta_json, ckpt["world"])


def read_checkpoint(group) -> dict:
    """Inverse of write_checkpoint; ``result["extra"]`` holds the run-level values.
    Raises CheckpointError if the group is incomplete or its digest does not match."""
    try:
        meta_json = group.attrs["meta"]
        digest = group.attrs["digest"]
        world = {name: ds[()] for name, ds in group["world"].items()}
    except (KeyError, OSError) as exc:
        raise CheckpointError(f"checkpoint group {group.name} is incomplete ({exc})") from None
    if isinstance(meta_json, bytes):
        meta_json = meta_json.decode()
    if _digest(meta_json, world) != digest:
        raise CheckpointError(f"checkpoint {group.file.filename}:{group.name} is damaged "
                              f"(SHA-256 of its contents does not match)")
    ckpt = json.loads(meta_json)
    ckpt["world"] = world
    return ckpt
