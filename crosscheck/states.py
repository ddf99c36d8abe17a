"""Start states for the comparisons: evmd's own, equilibrated by evmd, then given to both codes.

* ``evmd.Simulation(cfg, seed).state``: random placement, melted lattice up to 0.70, and
  Lubachevsky-Stillinger compression beyond (evmd.init.packing, issue 4); ``initial`` hands a
  prepared ensemble file (`evmd prepare`) to evmd as ``[system] initial`` (replica r takes
  ``member = r``).
* if evmd cannot build a dense state (compression failed), NeedsDenseState: the cases report
  the point as skipped with the reason.
"""

from __future__ import annotations

import evmd
from evmd.config import ConfigError
from evmd.init.placement import LATTICE_LIMIT
from evmd.model.state import State


class NeedsDenseState(RuntimeError):
    """evmd could not compress a start state for this (dense) state point."""


def start_simulation(cfg, seed: int, initial=None, member: int = 0) -> "evmd.Simulation":
    """An evmd Simulation at t = 0 for ``cfg`` built from evmd's start state (see module doc);
    ``initial``/``member``: a prepared packing file and which of its states to take."""
    cfg = evmd.Config.from_dict(cfg) if isinstance(cfg, dict) else cfg
    if initial is not None:
        cfg = cfg.replace(system={"initial": str(initial), "member": int(member)})
    try:
        return evmd.Simulation(cfg, seed=seed)
    except ConfigError as exc:
        if cfg.system.packing_fraction <= LATTICE_LIMIT or cfg.system.initial:
            raise  # a genuine configuration error, not a missing dense state
        raise NeedsDenseState(
            f"packing fraction {cfg.system.packing_fraction}: evmd could not compress a start "
            f"state; pass a prepared one (initial=FILE, CLI --initial) ({exc})") from None


def equilibrated_state(cfg, seed: int, duration: float, initial=None, member: int = 0) -> State:
    """evmd's start state run for ``duration`` [time] under ``cfg`` (force on the intruder
    off), returned with time reset to 0: the common start of both codes."""
    cfg = evmd.Config.from_dict(cfg) if isinstance(cfg, dict) else cfg
    quiet = cfg.replace(intruder={"force": 0.0})
    sim = start_simulation(quiet, seed, initial, member)
    if duration > 0:
        sim.run(duration=duration)
    st = sim.state
    st.time = 0.0
    st.image[:] = 0
    st.meta = dict(sim.start_meta, equilibrated=float(duration), seed=int(seed))
    return st
