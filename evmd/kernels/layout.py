"""Flat-array layout shared by the Python side and the numba kernels.

Per-particle data are rows of two C-contiguous arrays (array of structs, so that one
neighbour test touches one cache line): ``pf`` (N, 16) float64 and ``pi`` (N, 16) int64,
columns named below. The kernels receive them inside one namedtuple ``World`` of arrays plus
a namedtuple ``Params`` of scalars (no jitclass).

Velocities in ``pf[:, UX:UZ+1]`` are *scaled* velocities u = v exp(gamma t) of the current
epoch (see dynamics.py); at an epoch boundary (all clocks 0) they are the true velocities.
"""

from collections import namedtuple

# --- pf columns (float64). The first 8 are read for every neighbour: keep them together.
X = 0          # [R_s] position at the particle's clock
Z = 1
UX = 2         # [R_s/time] scaled velocity
UZ = 3
SCLOCK = 4     # rescaled time of the last update (delayed states)
RADIUS = 5     # [R_s]
MASS = 6       # [m_s]
INV_MASS = 7   # [1/m_s]
LAST_COLL = 8  # rescaled time of the last collision (-inf: none in reach of the TC guard)
COLL_S = 9     # next pair or wall collision (rescaled time)
CROSS_S = 10   # next cell-boundary crossing
KICK_T = 11    # [time] next stochastic kick, real time since the epoch start
KICK_S = 12    # the same in rescaled time
FORCE_T = 13   # [time] next force kick (inf for unforced particles)
FORCE_S = 14
NF = 16

# --- pi columns (int64)
COUNT = 0      # velocity changes so far (lazy invalidation of partners' events)
NXT = 1        # cell list links
PRV = 2
CELL = 3       # cell index cx + ncx * cz
PARTNER = 4    # collision partner, or a WALL_* code (< 0), or NO_PARTNER
PCOUNT = 5     # partner's COUNT when the collision was predicted
CROSS_DIR = 6  # 0:-x 1:+x 2:-z 3:+z
SPECIES = 7    # 0 small, 1 big, 2 intruder
IMAGE_X = 8    # periodic image counters: unwrapped = x + IMAGE_X * lx
IMAGE_Z = 9
LARGE = 10     # 1: too large for the cell grid (the intruder); kept out of the cell lists
KICKABLE = 11  # 1: takes part in the stochastic kicks
NI = 16

World = namedtuple(
    "World",
    [
        "pf",         # (N, NF) float64 per-particle floats
        "pi",         # (N, NI) int64 per-particle integers
        "tkey",       # (2P,) float64 tournament tree keys (calendar.py); leaf P+i: particle i
        "tree",       # (2P,) int64 tournament tree winners
        "head",       # (ncx*ncz,) int64 first particle of each cell, -1 if empty
        "large_ids",  # (K,) int64 indices of the large particles
        "force",      # (N, 2) float64 [m_s R_s/time^2] constant pulling force (Eq. 3)
        "counters",   # (N_COUNTERS,) int64, see C_*
        "accum",      # (N_ACCUMULATORS,) float64, see F_*
        "pairs",      # (N_SPECIES, N_SPECIES) int64 collisions per species pair (a <= b)
    ],
)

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
    ],
)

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
