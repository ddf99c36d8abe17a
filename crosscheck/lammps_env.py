"""Loading LAMMPS from the PyPI wheel (the only module that does).

The wheel's ``liblammps.so`` links against ``libmpi.so.12`` from mpich, which pip installs into
``<sys.prefix>/lib`` where the dynamic loader does not look. We preload it with ctypes
(RTLD_GLOBAL) before ``from lammps import lammps``, so a user never sets LD_LIBRARY_PATH. For the
standalone binary run under ``mpiexec`` the library path is set in that child process's
environment only (``subprocess_env``).
"""

from __future__ import annotations

import ctypes
import functools
import os
import shutil
import sys
from pathlib import Path


class LammpsUnavailable(RuntimeError):
    """The LAMMPS wheel (or its MPI library) cannot be loaded."""


INSTALL_HINT = ("pip install 'evmd[crosscheck]' (in a source tree: pip install '.[crosscheck]'; "
                "the test extra '.[test]' includes it)")


def missing_extra() -> str | None:
    """None if LAMMPS and MDAnalysis (evmd's crosscheck extra) are installed, else one line
    naming what is missing and how to install it."""
    import importlib.util

    missing = []
    for name in ("lammps", "MDAnalysis"):
        try:
            found = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            missing.append(name)
    if not missing:
        return None
    return (f"crosscheck needs {' and '.join(missing)}, which evmd installs only with its "
            f"crosscheck extra: {INSTALL_HINT}")


def require_extra() -> None:
    """Raise LammpsUnavailable (one line, with the install command) if the crosscheck extra
    is not installed."""
    msg = missing_extra()
    if msg is not None:
        raise LammpsUnavailable(msg)


def mpi_library() -> Path:
    """Path of the mpich library the wheel's liblammps.so needs."""
    return Path(sys.prefix) / "lib" / "libmpi.so.12"


@functools.cache
def _preload_mpi() -> None:
    lib = mpi_library()
    if not lib.exists():
        raise LammpsUnavailable(
            f"{lib} is missing: install the LAMMPS wheel with its MPI extra into this "
            f"environment: {INSTALL_HINT}")
    ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)


def lammps_class():
    """The ``lammps.lammps`` class, with libmpi preloaded."""
    require_extra()
    _preload_mpi()
    try:
        from lammps import lammps
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise LammpsUnavailable(f"cannot import the lammps module ({exc}); {INSTALL_HINT}") from None
    return lammps


def new_lammps(cmdargs=()):
    """An in-process LAMMPS instance (serial) with screen output and log off unless
    ``cmdargs`` says otherwise."""
    args = ["-nocite", "-log", "none", "-screen", "none", *map(str, cmdargs)]
    return lammps_class()(cmdargs=args)


def lammps_binary() -> Path:
    """The wheel's real ``lmp`` executable (the one in bin/ is a Python wrapper)."""
    import importlib.util

    spec = importlib.util.find_spec("lammps")
    if spec is None or not spec.submodule_search_locations:
        raise LammpsUnavailable(f"the lammps Python package is not installed: {INSTALL_HINT}")
    exe = Path(list(spec.submodule_search_locations)[0]) / "lmp"
    if not exe.exists():
        raise LammpsUnavailable(f"{exe} does not exist (unexpected layout of the lammps wheel)")
    return exe


def mpiexec() -> Path:
    """mpich's mpiexec from this environment (falls back to one on PATH)."""
    exe = Path(sys.prefix) / "bin" / "mpiexec"
    if exe.exists():
        return exe
    found = shutil.which("mpiexec")
    if found is None:
        raise LammpsUnavailable("mpiexec not found (pip install 'lammps[mpi]' brings mpich)")
    return Path(found)


def subprocess_env() -> dict:
    """Environment for an ``mpiexec -n K lmp`` child process: the current one plus the
    wheel's library directory on LD_LIBRARY_PATH (for the child only)."""
    env = dict(os.environ)
    libdir = str(Path(sys.prefix) / "lib")
    old = env.get("LD_LIBRARY_PATH", "")
    env["LD_LIBRARY_PATH"] = libdir + (os.pathsep + old if old else "")
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


def mpi_command(nprocs: int, *lmp_args) -> list[str]:
    """argv for ``mpiexec -n nprocs <wheel lmp> lmp_args...``."""
    if int(nprocs) < 1:
        raise ValueError(f"nprocs = {nprocs} is not allowed; allowed: an integer >= 1")
    return [str(mpiexec()), "-n", str(int(nprocs)), str(lammps_binary()), *map(str, lmp_args)]


def input_dir() -> Path:
    """Directory of the parameterised LAMMPS inputs (lammps_inputs/): the installed package
    ``lammps_inputs`` (package data), else the source tree next to this package."""
    import importlib.util

    here = Path(__file__).resolve().parent
    cands = [here.parent / "lammps_inputs"]
    spec = importlib.util.find_spec("lammps_inputs")
    if spec is not None and spec.origin:
        cands.insert(0, Path(spec.origin).parent)
    for cand in cands:
        if (cand / "disks.in").exists():
            return cand
    raise FileNotFoundError(
        f"lammps_inputs/disks.in not found next to {here}; pass inputs=DIR (CLI: --inputs DIR) "
        f"pointing to the repository's lammps_inputs/")
