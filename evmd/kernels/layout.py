"""Flat-array layout shared by the Python side and the numba kernels.

Per-particle data are rows of C-contiguous arrays (array of structs), split by who reads
them, each row one 64-byte cache line:

* ``pf`` (N, 8) float64: position, scaled velocity, clock, radius, the cell-list link and
  collision counter (two int32 in one column, read through the int32 view ``link``), inverse
  mass -- everything a neighbour test and the walk to the next neighbour read, in one line;
* ``pe`` (N, 8) float64 and ``pi`` (N, 16) int32: scheduled events, mass and bookkeeping
  (the cell list's back link among them) -- read only for the particles that take part in
  an event.

At N = 20000 ``pf`` takes 1.3 MB and stays in a 2 MB L2; with everything in one 256-byte row
(layout 1) it did not. Layout 2 kept the links and counters in a 16-byte row of their own
(+35% against layout 1); layout 3 puts them into ``pf``, in place of the mass, so a
neighbour is one line instead of two (+0.5-7% in A/B runs, docs/performance.md). The kernels
receive the arrays inside one namedtuple ``World`` plus a namedtuple ``Params`` of scalars
(no jitclass).

Velocities in ``pf[:, UX:UZ+1]`` are *scaled* velocities u = v exp(gamma t) of the current
epoch (see dynamics.py); at an epoch boundary (all clocks 0) they are the true velocities.
"""

from collections import namedtuple

import numpy as np

# Version of this layout; stored in checkpoints, which only resume under the same layout.
# 4: Params.exact_force_x/z (the exact constant force on the large particles).
# 5: pi PRESSED / PRESSED_HIT and Params.pressed_interval (pressed contacts, exact force).
# 6: neighbour lists (kernels/nlist.py): World.nb, nbl, pi NB_* columns, Params.shell; cal is
#    the block calendar (blocks.py: header, keys, int32 list links), not the tree.
LAYOUT_VERSION = 6

# --- pf columns (float64, 64-byte rows): everything a neighbour test or a collision reads.
# Kept to one cache line per disk so that the hot data of N = 20000 disks (1.3 MB) fits L2.
X = 0          # [R_s] position at the particle's clock
Z = 1
UX = 2         # [R_s/time] scaled velocity
UZ = 3
SCLOCK = 4     # event time of the last update (delayed states): the dynamics' own time,
               # rescaled s in the engine, real t in the LS growth (kernels/scheduler.py)
RADIUS = 5     # [R_s]
LINKS = 6      # two int32: the cell-list link NXT and the collision counter COUNT, read
               # through the int32 view World.link (link_view), so a neighbour is one line
INV_MASS = 7   # [1/m_s]
NF = 8

# --- pe columns (float64, 64-byte rows): the particle's scheduled events, read only for the
# particles taking part in an event. The *_S slots are in the dynamics' event time (SCLOCK).
LAST_COLL = 0  # rescaled time of the last collision (-inf: none in reach of the TC guard)
COLL_S = 1     # next pair or wall collision (rescaled time)
CROSS_S = 2    # next cell-boundary crossing
KICK_T = 3     # [time] next stochastic kick, real time since the epoch start
KICK_S = 4     # the same in rescaled time
FORCE_T = 5    # [time] next force kick (inf for unforced particles)
FORCE_S = 6
MASS = 7       # [m_s] (only event handlers need it)
NE = 8

# --- pi columns (int32, 64-byte rows). Columns 1-2 and 15 are float32 (read through the
# view World.pif) and, like 14, used by the neighbour lists only (kernels/nlist.py)
PRV = 0        # cell-list back link (read only when a disk leaves a cell)
NB_CX = 1      # neighbour lists: float32 centre of the disk's list
NB_CZ = 2
CELL = 3       # cell index cx + ncx * cz
PARTNER = 4    # collision partner, or a WALL_* code (< 0), or NO_PARTNER
PCOUNT = 5     # partner's COUNT when the collision was predicted
CROSS_DIR = 6  # 0:-x 1:+x 2:-z 3:+z (cells); neighbour lists: NB_NXT
NB_NXT = 6     # neighbour lists: next disk in the centre's cell (no cell crossings there)
SPECIES = 7    # 0 small, 1 big, 2 intruder
IMAGE_X = 8    # periodic image counters: unwrapped = x + IMAGE_X * lx
IMAGE_Z = 9
LARGE = 10     # 1: too large for the cell grid (the intruder); kept out of the cell lists
KICKABLE = 11  # 1: takes part in the stochastic kicks
PRESSED = 12   # 1: a forced large particle in a pressed contact: the exact force arrives as
               # impulses every Params.pressed_interval (FORCE_T the next), its path is straight
PRESSED_HIT = 13  # 1: it collided since its last pressed-contact impulse
NB_COUNT = 14  # neighbour lists: entries in World.nb[i]
NB_R = 15      # neighbour lists: float32 radius (a list rebuild reads one row per candidate)
NI = 16

# --- link columns: World.link is an (N, 2) int32 view of pf[:, LINKS] (link_view)
NXT = 0        # cell list link
COUNT = 1      # velocity changes so far (lazy invalidation of partners' events); read
               # when the best partner is stored, next to the NXT just read

World = namedtuple(
    "World",
    [
        "pf",         # (N, NF) float64 per-particle state (positions, velocities, ...)
        "pe",         # (N, NE) float64 per-particle event times and the mass
        "pi",         # (N, NI) int32 per-particle integers (64-byte rows)
        "cal",        # float64 event calendar: header, keys, int32 links and block-list
                      # heads (blocks.py), ~26 bytes per particle
        "head",       # (ncx*ncz,) int64 first particle of each cell, -1 if empty
        "link",       # (N, 2) int32 view of pf[:, LINKS]: cell-list link and collision
                      # counter (link_view; rebuilt from pf, not stored in checkpoints)
        "large_ids",  # (K,) int64 indices of the large particles
        "force",      # (N, 2) float64 [m_s R_s/time^2] constant pulling force (Eq. 3)
        "counters",   # (N_COUNTERS,) int64, see C_*
        "accum",      # (N_ACCUMULATORS,) float64, see F_*
        "pairs",      # (N_SPECIES, N_SPECIES) int64 collisions per species pair (a <= b)
        "nb",         # (N, capacity) int32 neighbour lists (kernels/nlist.py); (N, 0) with
                      # the cell lists
        "nbl",        # (K, 1 + capacity) int32 the large particles' lists, in large_ids'
                      # order: count, then entries (nlist.py); (K, 0) with the cell lists
        "pif",        # (N, NI) float32 view of pi (the lists' centres and radii; not stored)
    ],
)

def rows(n, ncols, dtype, fill=0):
    """(n, ncols) C-contiguous array whose rows start on 64-byte cache-line boundaries
    (numpy only guarantees 16), so a 64-byte row is exactly one cache line."""
    dtype = np.dtype(dtype)
    nbytes = n * ncols * dtype.itemsize
    raw = np.empty(nbytes + 64, dtype=np.uint8)
    off = (-raw.ctypes.data) % 64
    a = raw[off:off + nbytes].view(dtype).reshape(n, ncols)
    a[...] = fill
    return a


def link_view(pf):
    """The (N, 2) int32 view [NXT, COUNT] of pf[:, LINKS]: same memory, so a neighbour's
    link and counter come with its row."""
    return pf.view(np.int32)[:, 2 * LINKS:2 * LINKS + 2]


def new_link(pf):
    """The link view of pf with empty cell-list links (-1) and zero collision counters."""
    link = link_view(pf)
    link[:, NXT] = -1
    link[:, COUNT] = 0
    return link


# dtype of every World array (checkpoints restore them exactly)
WORLD_DTYPES = {
    "pf": np.float64, "pe": np.float64, "pi": np.int32, "cal": np.float64, "head": np.int64,
    "link": np.int32, "large_ids": np.int64, "force": np.float64, "counters": np.int64,
    "accum": np.float64, "pairs": np.int64, "nb": np.int32, "nbl": np.int32, "pif": np.float32,
}

# World arrays a checkpoint does not store, with how to make each from the stored ones:
# views of them, which must be views of the restored arrays (a copy would detach the cell
# links and counters from pf)
DERIVED_ARRAYS = {"link": lambda arrays: link_view(arrays["pf"]),
                  "pif": lambda arrays: arrays["pi"].view(np.float32)}

# Scalars; all floats in simulation units (R_s = 1, m_s = 1, k_B T = 1).
Params = namedtuple(
    "Params",
    [
        "gamma",               # friction [1/time]
        "restitution",         # normal restitution eps in (0, 1]
        "wall_restitution",    # restitution of the hard walls in (0, 1]
        "lx", "lz",            # box lengths [R_s]
        "periodic_x", "periodic_z",  # bool
        "ncx", "ncz",          # cells per axis
        "wx", "wz",            # cell widths [R_s]
        "winx", "winz",        # half-width in cells of the window a large particle scans
        "tc_s",                # TC-model duration t_c in rescaled time of an epoch start; 0 = off
        "guard_velocity",      # relative normal speed below which collisions are elastic; 0 = off
        "kick_mode",           # 0 none, 1 single-particle, 2 momentum-conserving pairs
        "kick_amplitude",      # p_dr [m_s R_s/time]
        "kick_mean_interval",  # mean time between kicks a particle starts [time]
        "kick_range",          # pair kicks: partner gap (r - sigma) below this [R_s]
        "force_interval",      # Delta t between force kicks (Eq. 3) [time]
        "exact_force_x",       # force_model = "exact": the constant force on every large
        "exact_force_z",       # particle [m_s R_s/time^2], integrated exactly between events
                               # (dynamics.forced_*); 0, 0: none or force kicks
        "pressed_interval",    # exact force: Delta t of the impulses F Delta t in a pressed
                               # contact (the pair would meet again within it) [time]; inf:
                               # the force acts continuously there too (pressed_contacts = "bounce")
        "shell",               # neighbour lists' shell [R_s] (kernels/nlist.py); 0: cell lists
        "prefetch",            # cache prefetches (prefetch_level): 0 none, 1 event rows,
                               # the next event's rows (and, once the event is handled,
                               # its partner's) and the calendar rows, 2 also cell blocks
                               # or the partner's list; no effect on results
    ],
)


def cache_bytes(level=2, default=1 << 20):
    """Size of the data (or unified) cache of this level on CPU 0 (Linux sysfs), else default."""
    import glob

    for d in sorted(glob.glob("/sys/devices/system/cpu/cpu0/cache/index*")):
        try:
            with open(d + "/level") as f:
                lev = int(f.read())
            with open(d + "/type") as f:
                kind = f.read().strip()
            with open(d + "/size") as f:
                size = f.read().strip()
        except (OSError, ValueError):
            continue
        if lev == level and kind in ("Data", "Unified"):
            mult = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30}.get(size[-1:], 1)
            try:
                return int(size.rstrip("KMG")) * mult
            except ValueError:
                break
    return default


def prefetch_level(world):
    """Which cache prefetches pay on this machine for this World (Params.prefetch).

    Once the arrays outgrow L2, the rows an event needs come from L3 one after another;
    starting their loads early hides part of that. Measured with `bench_engine.py
    --prefetch-levels` (levels switched between runs of one simulation; docs/performance.md):
    the event disk's, the partner's and the next event's disk's rows and the calendar path
    (level 1) gain 8% at N = 20000 (World 5.7 MB, L2 2 MB) and 36% at 200000, and are within
    noise at N = 2000-10000 (-8% to 0%); the first disk of every scanned cell as well
    (level 2) loses 1-12% up to N = 20000 and gains 13-15% over level 1 at N = 50000 (14 MB)
    and 200000. Hence level 1 above half the L2 size, level 2 above four times it."""
    nbytes = sum(a.nbytes for name, a in zip(getattr(world, '_fields', [''] * len(world)), world)
                 if name not in DERIVED_ARRAYS)
    l2 = cache_bytes(2)
    return 2 if nbytes > 4 * l2 else (1 if 2 * nbytes > l2 else 0)

# Partner codes for wall collisions and "nothing scheduled".
NO_PARTNER = -1
WALL_XLO = -2
WALL_XHI = -3
WALL_ZLO = -4
WALL_ZHI = -5

# Integer counters and float accumulators.
C_EVENTS = 0
C_COLLISIONS = 1
C_WALL = 2
C_CROSSINGS = 3
C_KICKS = 4
C_FORCE_KICKS = 5
C_STALE = 6
C_GUARDED = 7
C_KICK_FALLBACK = 8
C_PRESSED_CONTACTS = 9   # pressed contacts entered (exact force)
C_PRESSED_KICKS = 10     # impulses F Delta t delivered in pressed contacts
C_LIST_EXPIRIES = 11     # neighbour lists: a disk left its shell, its list was rebuilt
C_LIST_SHRINKS = 12      # neighbour lists: a list was full, the shell was made 10% smaller
C_LIST_FULL = 13         # neighbour lists: 1 while a full list waits for the shrink (halt)
N_COUNTERS = 16
COUNTER_NAMES = {
    C_EVENTS: "events",
    C_COLLISIONS: "collisions",
    C_WALL: "wall_collisions",
    C_CROSSINGS: "cell_crossings",
    C_KICKS: "kicks",
    C_FORCE_KICKS: "force_kicks",
    C_STALE: "stale_events",
    C_GUARDED: "guarded_collisions",
    C_KICK_FALLBACK: "pair_kick_fallbacks",
    C_PRESSED_CONTACTS: "pressed_contacts",
    C_PRESSED_KICKS: "pressed_kicks",
    C_LIST_EXPIRIES: "list_expiries",
    C_LIST_SHRINKS: "list_shrinks",
}

F_VIRIAL = 0           # sum over pair collisions of sigma_ij |Delta p_ij| [m_s R_s^2/time]
F_WALL_IMPULSE = 1     # sum over wall collisions of |Delta p| [m_s R_s/time]
F_FORCE_IMPULSE_X = 2  # total impulse delivered by the force kicks
F_FORCE_IMPULSE_Z = 3
F_KICK_ENERGY = 4      # kinetic energy injected by the stochastic kicks [m_s R_s^2/time^2]
N_ACCUMULATORS = 8

N_SPECIES = 3

# Kernel return codes.
ST_DONE = 0       # reached the requested end time
ST_BUDGET = 1     # event budget of this call used up (call again)
ST_WATCHDOG = 2   # events per unit time exploded (inelastic collapse or a bug)
ST_NAN = 3        # a non-finite event time appeared
ST_HALT = 4       # the dynamics' own stop condition held (growth: kinetic energy above its limit)
