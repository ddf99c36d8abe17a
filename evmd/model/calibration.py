"""Self-consistent driving amplitude: the stationary energy balance, measured.

Eq. (7) balances the energy the kicks inject against friction and inelastic collisions,
f_dr p_dr^2 / (2 m_eff) = 2 gamma T + (1 - eps^2) omega_E T / 2 per particle, with the
collision frequency omega_E of Enskog theory (Jenkins-Mancini contact values) and a
dissipation of (1 - eps^2) T per collision (molecular chaos). In a dense inelastic fluid
neither holds: at packing fraction 0.6 the measured collision frequency is 14% above
omega_E, yet with eps = 0.7, gamma = 0.1 the stationary temperature is 1.08, not 1 (colliding
pairs are slower than in a Maxwellian), and at 0.8 it is 0.86 (docs/driving.md). Eq. (7)
with the measured collision frequency alone moves T further from its target (1.13 in that
case), so the calibration measures the dissipation itself.

``driving.amplitude = "measured"``: a calibration run from the start state (intruder force
off, as the paper equilibrates; its own random stream, child 2 of the run's SeedSequence, so
the run stays a pure function of (config, seed)) goes through ``driving.calibration_rounds``
rounds of ``driving.calibration_time``. In the second half of each it measures the mean
temperature T_m and its drift dT/dt; the kicks inject I = f_dr p_dr^2 <1/m> per particle
(the expectation: each kick adds p_dr^2/m on average; the measured kick energy is far
noisier, through the term v . dp), friction dissipates 2 gamma T_m, so collisions dissipate
C = I - 2 gamma T_m - dT/dt. Hard
disks at fixed structure dissipate in collisions as T^(3/2) (time scales as 1/sqrt(T)), so at
the target T_0 the kicks must inject 2 gamma T_0 + C (T_0 / T_m)^(3/2), and p_dr^2 scales by
that over I. The next round continues with the new p_dr; the run itself starts from the start
state with the last one.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from evmd.config import Config
from evmd.kernels import layout as L
from evmd.model import theory
from evmd.model.setup import Derived, build_loop


def driving_amplitude(cfg: Config, state, der: Derived, seq: np.random.SeedSequence) -> Derived:
    """``der`` with the p_dr that ``driving.amplitude`` asks for: unchanged for "enskog" and a
    number (``derive`` sets those), calibrated (``calibrate``) for "measured"."""
    if cfg.driving.amplitude != "measured" or der.kick_kind == "none":
        return der
    p_dr, rounds = calibrate(cfg, state, der, seq)
    return dataclasses.replace(der, kick_amplitude=p_dr, calibration=rounds)


def calibrate(cfg: Config, state, der: Derived, seq: np.random.SeedSequence):
    """(p_dr [m_s R_s/time], rounds) for ``driving.amplitude = "measured"`` (module
    docstring); ``rounds``: one dict per round with its kick_amplitude, the measured
    temperature, injected power and collisional dissipation per particle, and the
    next_kick_amplitude it gives."""
    dr = cfg.driving
    gamma = cfg.dynamics.friction
    t0 = dr.temperature
    p_dr = der.kick_amplitude
    trial = dataclasses.replace(der, force_interval=math.inf)
    loop, _ = build_loop(cfg.replace(intruder={"force": 0.0}), state, seq, der=trial)
    kickable = loop.world.pi[:, L.KICKABLE] != 0
    inv_mass = float(np.sum(1.0 / state.masses[kickable])) / state.n  # <1/m> x kicked share
    half = 0.5 * dr.calibration_time
    rounds = []
    for k in range(dr.calibration_rounds):
        loop.params = loop.params._replace(kick_amplitude=float(p_dr))
        loop.advance(loop.time + half)
        temps = [loop.state().temperature()]
        for _ in range(20):  # T at 21 times over the measured half
            loop.advance(loop.time + half / 20)
            temps.append(loop.state().temperature())
        power = der.kick_frequency * p_dr**2 * inv_mass
        t_m = float(np.mean(temps))
        collisional = max(power - 2.0 * gamma * t_m - (temps[-1] - temps[0]) / half, 0.0)
        wanted = 2.0 * gamma * t0 + collisional * (t0 / t_m) ** 1.5
        new = p_dr * math.sqrt(wanted / power) if power > 0 else p_dr
        rounds.append({"round": k, "kick_amplitude": float(p_dr), "temperature": t_m,
                       "injected_power": power, "collisional_dissipation": collisional,
                       "next_kick_amplitude": float(new)})
        p_dr = new
    return float(p_dr), rounds
