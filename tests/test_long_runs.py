"""Long, large runs checked for overlaps by an independent neighbour search (validation).

The CI suite's overlap checks run N = 2000 for t <= 60; the naive references see N <= 60. Missed
collisions of the kind fixed in bc5c3dd (a disk entering the intruder's cell window by its own
crossing) and 67a5915 (large particles meeting through a periodic edge) showed up only in larger
boxes or after long times. These runs cover what those checks do not: N = 20000 and 40000
(prefetch levels 1 and 2: other code paths), t up to 4000, a dense driven fluid with the pulled
intruder (on the cells under the exact force, and on the neighbour lists under force kicks), a
dense elastic fluid on the lists, a dilute elastic one with a force-free intruder, walls
everywhere with the collapse guard at work.

The reference is scipy's cKDTree over the synchronised positions at every sample, not the
engine's own cell-based min_gap. Threshold -1e-10 relative gap: contacts are resolved to
round-off (~1e-15 relative); a missed collision shows up as a gap of order -1e-3 to -1 (the
bugs above gave -0.0034 to -0.77).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from evmd import Simulation


class OverlapCheck:
    """Operation: smallest relative gap (r_ij - sigma_ij)/sigma_ij over all pairs, by a k-d tree
    over periodic images (independent of the engine's cells), every ``interval`` [time]."""

    def __init__(self, interval: float):
        self.interval = float(interval)
        self.gaps: list[float] = []
        self.intruder_gaps: list[float] = []

    def __call__(self, sim):
        pos = np.array(sim.positions, dtype=float)
        radii = np.array(sim.radii, dtype=float)
        lx, lz = sim.prm.lx, sim.prm.lz
        periodic = (bool(sim.prm.periodic_x), bool(sim.prm.periodic_z))
        box = np.empty(2)
        for a, (length, per) in enumerate(zip((lx, lz), periodic)):
            if per:
                pos[:, a] %= length
                box[a] = length
            else:  # no wrap along a walled axis: a box three times as long never wraps a pair
                box[a] = 3.0 * length
                pos[:, a] += length
        tree = cKDTree(pos, boxsize=box)
        pairs = tree.query_pairs(2.0 * radii.max() + 1e-6, output_type="ndarray")
        i, j = pairs[:, 0], pairs[:, 1]
        d = pos[i] - pos[j]
        for a in range(2):
            d[:, a] -= box[a] * np.round(d[:, a] / box[a])
        sigma = radii[i] + radii[j]
        gap = (np.hypot(d[:, 0], d[:, 1]) - sigma) / sigma
        self.gaps.append(float(gap.min()) if len(gap) else np.inf)
        big = np.flatnonzero(radii > 1.25 + 1e-12)
        if len(big):
            at = np.isin(i, big) | np.isin(j, big)
            self.intruder_gaps.append(float(gap[at].min()) if at.any() else np.inf)


def kinetic_energy(sim):
    v2 = np.sum(np.asarray(sim.velocities) ** 2, axis=1)
    return 0.5 * float(np.sum(np.asarray(sim.masses) * v2))


CASES = {
    # the bug class of bc5c3dd: undriven elastic fluid, force-free intruder, mostly free flight
    "dilute-force-free-intruder": dict(
        cfg={"system": {"n": 20000, "packing_fraction": 0.1},
             "dynamics": {"restitution": 1.0, "friction": 0.0}, "driving": {"kind": "none"},
             "intruder": {"enabled": True, "force": 0.0}},
        until=4000.0, interval=4.0, prefetch=1, min_collisions=6e6),
    # the paper's setting, dense: kicks, friction, the pulled intruder, walls in z
    "dense-driven-pulled-intruder": dict(
        cfg={"system": {"n": 40000, "packing_fraction": 0.8, "boundary": "periodic-x",
                        "aspect_ratio": 0.5},
             "dynamics": {"restitution": 0.9, "friction": 1.0},
             "intruder": {"enabled": True, "force": 20.0}},
        until=150.0, interval=0.5, prefetch=2, min_collisions=6e7),
    # the same on the neighbour lists (run.neighbour_search): the paper's force kicks, which
    # "auto" puts on the lists at eta >= 0.75, with the intruder's own list; prefetch: the
    # host's choice (None: not checked)
    "dense-driven-kicks-lists": dict(
        cfg={"system": {"n": 20000, "packing_fraction": 0.8, "boundary": "periodic-x",
                        "aspect_ratio": 0.5},
             "dynamics": {"restitution": 0.9, "friction": 1.0},
             "intruder": {"enabled": True, "force": 20.0, "force_model": "kicks"}},
        until=80.0, interval=0.25, prefetch=None, min_collisions=2e7, lists=True),
    # an elastic dense fluid on the lists over a long time (list expiries and rebuilds)
    "dense-elastic-lists": dict(
        cfg={"system": {"n": 20000, "packing_fraction": 0.7},
             "dynamics": {"restitution": 1.0, "friction": 0.0}, "driving": {"kind": "none"}},
        until=400.0, interval=2.0, prefetch=None, min_collisions=3e7, lists=True),
    # walls everywhere, strong dissipation: the collapse guard acts, clusters form at the walls
    "walls-inelastic-guarded": dict(
        cfg={"system": {"n": 20000, "packing_fraction": 0.5, "boundary": "walls"},
             "dynamics": {"restitution": 0.5, "friction": 1.0, "wall_restitution": 0.5,
                          "collapse_guard": "both"}},
        until=2000.0, interval=2.0, prefetch=1, min_collisions=4e7),
}


@pytest.mark.validation
@pytest.mark.parametrize("name", list(CASES))
def test_long_large_run_has_no_overlaps(name):
    case = CASES[name]
    sim = Simulation({**case["cfg"], "run": {"seed": 11}})
    e0 = kinetic_energy(sim)
    if case["prefetch"] is not None:  # the code path this case is meant to cover
        assert sim.prm.prefetch == case["prefetch"]
    assert sim.loop.lists == case.get("lists", False)
    check = sim.add_operation(OverlapCheck(case["interval"]))
    sim.run(until=case["until"])
    gaps = np.array(check.gaps)
    worst = int(np.argmin(gaps))
    assert gaps.min() > -1e-10, f"overlap {gaps.min():.3g} at t = {worst * case['interval']}"
    if check.intruder_gaps:
        assert min(check.intruder_gaps) > -1e-10
    assert len(gaps) >= case["until"] / case["interval"]
    assert sim.counters["collisions"] > case["min_collisions"]
    if name in ("dilute-force-free-intruder", "dense-elastic-lists"):
        # elastic, frictionless, undriven: energy conserved to round-off over ~1e7 collisions
        assert abs(kinetic_energy(sim) / e0 - 1.0) < 1e-9
