"""State files: a State stored in an HDF5 group, ensembles of start states, and reading the
start state named by ``[system] initial``.

Formats (root attribute ``format``): ``evmd-state`` (``write_states``: /states/<k>/),
``evmd-prepared`` (`evmd prepare`, evmd.jobs.prepare: /members/<k>/) and ``evmd-run`` (a
finished run's /final_state/). Every state group holds positions [R_s], velocities
[R_s/time], radii [R_s], masses [m_s], species and image (full float64/int64), with
attributes time [time], lx, lz [R_s] and boundary.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py

from evmd import __version__
from evmd.config import ConfigError
from evmd.io.checkpoint import atomic_h5
from evmd.model.state import Box, State

RUN_FORMAT = "evmd-run"
STATE_FORMAT = "evmd-state"
PREPARED_FORMAT = "evmd-prepared"  # written by `evmd prepare` (evmd.jobs.prepare)
RUN_FILE = "run.h5"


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


def write_states(path, states) -> Path:
    """Write start states (an ensemble) to an ``evmd-state`` file: /states/<member>/ in the
    write_state layout; ``[system] initial`` (with ``member``) reads it."""
    path = Path(path)
    with atomic_h5(path) as h5:
        h5.attrs["format"] = STATE_FORMAT
        h5.attrs["version"] = __version__
        for k, st in enumerate(states):
            write_state(h5.create_group(f"states/{k}"), st)
    return path


START_KINDS = {PREPARED_FORMAT: "members", STATE_FORMAT: "states", RUN_FORMAT: "final_state"}


def read_start_state(path, member: int = 0) -> tuple[State, dict]:
    """The start state named by ``[system] initial``: member ``member`` of a prepared ensemble
    (`evmd prepare`, /members/<k>), of an evmd-state file (write_states, /states/<k>), or the
    final state of a complete evmd run (member 0). Returns (state, info) with info["format"]
    and, for prepared files, the config they were made with. Raises ConfigError."""
    p = Path(path)
    if p.is_dir():
        p = p / ("prepared.h5" if (p / "prepared.h5").exists() else RUN_FILE)
    where = f"system.initial = {str(path)!r}"
    if not p.exists():
        raise ConfigError(f"{where}: the file does not exist")
    try:
        h5 = h5py.File(p, "r")
    except OSError as exc:
        raise ConfigError(f"{where} cannot be read: not a readable HDF5 file ({exc}); truncated "
                          f"or not an evmd file?") from None
    with h5:
        fmt = h5.attrs.get("format")
        if fmt not in START_KINDS:
            raise ConfigError(f"{where} is not an evmd state or run file (format attribute "
                              f"{fmt!r}; make one with `evmd prepare`)")
        if isinstance(member, bool) or int(member) < 0:
            raise ConfigError(f"system.member = {member!r} is not allowed; allowed: an integer >= 0")
        try:
            if fmt == RUN_FORMAT:
                if "final_state" not in h5:
                    raise ConfigError(f"{where} is a run that has not finished (no final state)")
                if member != 0:
                    raise ConfigError(f"system.member = {member} is not allowed; allowed: 0 (a "
                                      f"run file holds one state)")
                group = h5["final_state"]
            else:
                members = h5[START_KINDS[fmt]]
                if str(int(member)) not in members:
                    raise ConfigError(f"system.member = {member!r} is not allowed; allowed: 0 <= "
                                      f"member < {len(members)} (members in {str(path)!r})")
                group = members[str(int(member))]
            state = read_state(group)
            info = {"format": fmt, "where": f"{where} (member {member})"}
            if "config" in h5.attrs:
                info["file_config"] = json.loads(h5.attrs["config"])
        except (OSError, KeyError, ValueError) as exc:
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(f"{where} cannot be read ({exc}); truncated or not an evmd "
                              f"file?") from None
    state.meta = {"start": f"file:{p}#{member}", "initial": str(path), "member": int(member)}
    return state, info
