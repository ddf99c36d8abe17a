"""Pressed contacts under the exact force (intruder.pressed_contacts = "impulses", docs/driving.md).

An intruder the force presses against a wall or a disk would, under a force acting without
pause, re-collide ever faster (a ball bouncing under gravity: inelastic collapse at a finite
time). With "impulses" such a contact takes the force as kicks F Delta t and the force's
impulse stays F t exactly. References: the momentum balance of the pressed body (closed
forms: the wall takes F, a pressed pair moves as one body of mass m0 + m1 with
P(t) = F (1 - e^(-gamma t))/gamma); "bounce" (the force continuous there too) as the control
that collapses.
"""

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import evmd
from evmd import Box, SimulationError, State
from evmd.campaign.core import member_seed
from evmd.kernels import layout as L
from evmd.operations.sampler import ObservableRecorder
from tests.conftest import make_sim

FORCE, M0, DT = 10.0, 4.0, 1e-3


def pressed_on_wall(mode, gamma, guard="none"):
    """A lone intruder (R = 2, m = 4) at rest 1 R_s from the x wall of a walled box, pulled
    into it; wall restitution 0.8, no driving."""
    st = State([[97.0, 50.0]], [[0.0, 0.0]], [2.0], [M0], [2], Box(100.0, 100.0, "walls"))
    return make_sim(st, friction=gamma, wall_restitution=0.8,
                    dynamics={"collapse_guard": guard},
                    intruder={"enabled": True, "force": FORCE, "pressed_contacts": mode,
                              "kick_interval": DT})


@pytest.mark.parametrize("gamma", [0.0, 1.0])
def test_intruder_pressed_on_a_wall_rests_and_the_wall_takes_the_force(gamma):
    """Once resting, the wall's impulse over [10, 20] is the momentum balance of the intruder,
    J = F 10 - gamma m dx - m dv, to round-off (the force's impulse is exactly F t through the
    pressed contact: kicks, the completing impulse at the end, the epoch ends), and J/10 = F
    to 1e-3 (the rest of the bounce, ~F Delta t); the intruder stays within a/2 Delta t^2 of
    the wall's contact and makes ~2 events per Delta t (a kick and a wall collision)."""
    sim = pressed_on_wall("impulses", gamma)
    sim.run(until=10.0)
    x0, v0 = sim.positions[0, 0], sim.velocities[0, 0]
    j0, c0 = sim.w.accum[L.F_WALL_IMPULSE], dict(sim.counters)
    sim.run(until=20.0)
    x1, v1 = sim.positions[0, 0], sim.velocities[0, 0]
    wall = sim.w.accum[L.F_WALL_IMPULSE] - j0
    assert wall == pytest.approx(FORCE * 10.0 - gamma * M0 * (x1 - x0) - M0 * (v1 - v0),
                                 rel=1e-11)
    assert wall / 10.0 == pytest.approx(FORCE, rel=1e-3)
    assert 98.0 - x1 < 0.5 * FORCE / M0 * DT**2 + 1e-9
    events = sim.counters["events"] - c0["events"]
    kicks = sim.counters["pressed_kicks"] - c0["pressed_kicks"]
    assert 0.9 * 10.0 / DT < kicks <= 10.0 / DT + 1
    assert events < 2.1 * 10.0 / DT
    assert sim.counters["force_kicks"] == 0  # the paper's kicks model stays off


@pytest.mark.parametrize("guard", ["none", "tc"])
def test_without_the_treatment_the_pressed_intruder_collapses(guard):
    """Control: with the force continuous in the contact ("bounce") the bounce on the wall
    accumulates collisions without end (no guard: inelastic collapse; TC guard: elastic
    bounces whose flights friction shortens) and the watchdog stops the run."""
    sim = pressed_on_wall("bounce", 1.0, guard)
    with pytest.raises(SimulationError, match="watchdog"):
        sim.run(until=20.0)
    assert sim.counters["pressed_contacts"] == 0


@pytest.mark.parametrize("gamma", [0.0, 1.0])
def test_a_pressed_pair_moves_as_one_body(gamma):
    """The intruder pulled onto a free big disk 0.5 R_s straight ahead (eps = 0.8, periodic
    box, no driving, no guard; the bounces die out by t ~ 5): the pair's momentum is
    F (1 - e^(-gamma t))/gamma (F t at gamma = 0) at every sample (every 0.0731, no common
    multiple with Delta t or the epochs): at gamma = 0 to round-off (the impulse is F t
    exactly at every sample); with friction within the timing error of the impulses: each
    sync completes the last kick interval with an impulse of up to F Delta t/2 given up to
    Delta t/2 later than the force would have acted, so |P - F E| <= F gamma Delta t^2/4 per
    sync, decaying as e^(-gamma t) after it. Once pressed the two move together: relative
    velocity below 2 (F/m0) Delta t, gap below (F/m0) Delta t^2."""
    radii, masses = [2.0, 1.25], [M0, 1.5625]
    st = State([[20.0, 50.0], [23.75, 50.0]], [[0.0, 0.0], [0.0, 0.0]], radii, masses, [2, 1],
               Box(100.0, 100.0, "periodic"))
    sim = make_sim(st, restitution=0.8, friction=gamma, dynamics={"collapse_guard": "none"},
                   intruder={"enabled": True, "force": FORCE, "kick_interval": DT})
    rec = sim.add_operation(ObservableRecorder(0.0731))
    sim.run(until=10.0)
    a = rec.arrays()
    t = a["time"]
    e = t if gamma == 0 else -np.expm1(-gamma * t) / gamma
    if gamma == 0:
        np.testing.assert_allclose(a["momentum_x"], FORCE * e, rtol=1e-12, atol=1e-12)
    else:  # syncs: the samples and the epoch ends (every 1/gamma)
        syncs = np.concatenate([t, np.arange(1.0, t[-1], 1.0 / gamma)])
        bound = np.array([np.exp(-gamma * (ti - syncs[syncs <= ti])).sum() for ti in t])
        bound *= 0.25 * FORCE * gamma * DT**2
        err = np.abs(a["momentum_x"] - FORCE * e)
        np.testing.assert_array_less(err, bound + 1e-12)
        assert err.max() > 1e-3 * bound.max()  # the kicks' timing shows: not continuous
    assert sim.counters["pressed_contacts"] >= 1 and sim.counters["pressed_kicks"] > 1000
    v = sim.velocities
    assert abs(v[0, 0] - v[1, 0]) < 2 * FORCE / M0 * DT
    gap = np.linalg.norm(sim.positions[0] - sim.positions[1]) - sum(radii)
    assert -1e-10 < gap < FORCE / M0 * DT**2
    sim_b = make_sim(st, restitution=0.8, friction=gamma, dynamics={"collapse_guard": "none"},
                     intruder={"enabled": True, "force": FORCE, "kick_interval": DT,
                               "pressed_contacts": "bounce"})
    with pytest.raises(SimulationError, match="watchdog"):
        sim_b.run(until=10.0)


def test_the_chattering_medium_member_now_runs_through(tmp_path):
    """The medium drag member that chattered under the continuous exact force (eta 0.3,
    F = 31.6, eps 0.7; docs/configs/exact_force_chatter.toml; it stopped at the watchdog,
    more than 6e6 events per unit time near t = 34.04) runs to its end with pressed contacts
    taking impulses, at the fluid's own event rate."""
    cfg = tomllib.loads((Path(__file__).parents[1] / "docs" / "configs" /
                         "exact_force_chatter.toml").read_text())
    cfg["intruder"]["pressed_contacts"] = "impulses"
    out = evmd.run(cfg, tmp_path / "run", seed=member_seed(0, 1))
    run = evmd.RunData(out)
    c = run.counters
    assert c["pressed_contacts"] > 0 and c["pressed_kicks"] > 0
    duration = cfg["run"]["duration"]
    assert c["events"] / duration < 2e4  # the fluid alone makes ~4e3 per unit time
    summary = evmd.summarize(run)
    assert summary["intruder_pressed_interval"] == pytest.approx(run.derived["pressed_interval"])
    assert math.isfinite(summary["mobility"])
