"""Memory a run needs, estimated before anything is allocated, and the refusal of a run that
cannot fit this machine.

Measured (peak resident set of a process that builds a Simulation at packing fraction 0.3
and runs it briefly, minus the interpreter with numpy, numba and the compiled kernels):
450 B per particle at N = 1e5 and 389 B at N = 4e5 (state, engine arrays pf/pe/pi of 192 B,
event calendar, start-state temporaries), plus 8 B per cell head; the interpreter itself
took 217 MB. The estimate uses 600 B per particle (margin for the compression's and the
sampler's temporaries) + 8 B per cell + 300 MB, and refuses a run whose estimate exceeds the
memory available (MemAvailable, or a cgroup / RLIMIT_AS limit if lower).

    python -c "import evmd.model.memory as m; print(m.estimate_bytes(evmd.Config()))"
"""

from __future__ import annotations

import math
import os
import resource

from evmd.config import Config, ConfigError

BYTES_PER_PARTICLE = 600
BYTES_PER_CELL = 8
BASE_BYTES = 300 * 2**20
MAX_CELLS_PER_DISK = 64
"""the cell grid holds at most max(MAX_CELLS_PER_DISK * N, MIN_CELL_CAP) cells (evmd.simulation
.cell_width): at packing fractions above ~0.01 the grid of cells one contact distance wide is
smaller than that and is used as it is; a more dilute box gets wider cells instead of GBs of
empty cell heads"""
MIN_CELL_CAP = 4096


def cell_cap(n: int) -> int:
    """Most cells a grid for ``n`` particles may have."""
    return max(MAX_CELLS_PER_DISK * int(n), MIN_CELL_CAP)


def _config_sizes(cfg: Config) -> tuple[int, int]:
    """(particles, cells) of a config, from its numbers alone (no array is made)."""
    s = cfg.system
    n_small = int(round(s.small_fraction * s.n))
    n_big = s.n - n_small
    area = math.pi * (n_small * s.small_radius ** 2 + n_big * s.big_radius ** 2)
    n = s.n
    if cfg.intruder.enabled:
        area += math.pi * cfg.intruder.radius ** 2
        n += 1
    box_area = area / s.packing_fraction
    r_fluid = max(s.small_radius if n_small else 0.0, s.big_radius if n_big else 0.0)
    w = max(2.0 * r_fluid, s.cell_size)
    cells = min(cell_cap(n), math.ceil(box_area / (w * w)) + 1)
    return n, cells


def estimate_bytes(cfg: Config) -> int:
    """Memory [bytes] a run of ``cfg`` needs at most (see the module docstring)."""
    n, cells = _config_sizes(cfg)
    return BASE_BYTES + BYTES_PER_PARTICLE * n + BYTES_PER_CELL * cells


def available_bytes() -> int | None:
    """Memory this process can still get [bytes]: MemAvailable, lowered by a cgroup memory
    limit and RLIMIT_AS; None where unknown."""
    limits = []
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    limits.append(int(line.split()[1]) * 1024)
    except OSError:
        pass
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(path) as fh:
                text = fh.read().strip()
            if text.isdigit() and int(text) < 2**60:
                limits.append(int(text))
        except OSError:
            pass
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        limits.append(soft)
    if not limits:
        try:
            limits.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError):
            return None
    return min(limits)


def check_memory(cfg: Config) -> None:
    """Refuse, before any allocation, a run whose estimated memory exceeds what is
    available: ConfigError naming system.n, the estimate and the memory available."""
    need = estimate_bytes(cfg)
    have = available_bytes()
    if have is None or need <= have:
        return
    n, cells = _config_sizes(cfg)
    fits = max(0, int((have - BASE_BYTES) / (BYTES_PER_PARTICLE + BYTES_PER_CELL
                                            * MAX_CELLS_PER_DISK)))
    raise ConfigError(
        f"system.n = {cfg.system.n} needs about {need / 2**30:.3g} GiB of memory (estimate: "
        f"{BYTES_PER_PARTICLE} B x {n} particles + {BYTES_PER_CELL} B x {cells} cells + "
        f"{BASE_BYTES / 2**20:.0f} MiB), more than the {have / 2**30:.3g} GiB available; "
        f"allowed: system.n up to about {fits} here")
