"""PNG figures of a run's observables (`evmd plot DIR`), drawn with matplotlib's Agg canvas
(no pyplot, no global backend state).

* temperature.png: T, T_small, T_big against time, with the driving's target temperature;
* momentum.png: total momentum sum m v (x and z) against time, with the mean of Eq. (11),
  sum m v_x = P0 e^{-gamma t} + (F/gamma)(1 - e^{-gamma t}) (P0 + F t for gamma = 0), where the
  x axis is periodic (walls exchange momentum);
* intruder.png (with an intruder): unwrapped x position and x velocity against time, with the
  free terminal velocity F/(m_0 gamma).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from evmd.io.runfile import RunData


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def plot_run(run_dir, out_dir=None) -> list[Path]:
    """Write the figures of the run in ``run_dir`` to ``out_dir`` (default DIR/plots);
    returns their paths. Runs in progress and stopped runs are drawn up to their last
    checkpoint; a run with no stored sample yet gives no figure (an empty list)."""
    run = RunData(run_dir)
    obs, cfg = run.observables, run.config
    if not len(obs.get("time", ())):
        return []
    out = Path(out_dir) if out_dir is not None else run.path.parent / "plots"
    out.mkdir(parents=True, exist_ok=True)
    t = obs["time"]
    gamma = cfg.dynamics.friction
    force = cfg.intruder.force if cfg.intruder.enabled else 0.0
    title = (f"N = {run.derived.get('n_particles')}, eta = {cfg.system.packing_fraction}, "
             f"eps = {cfg.dynamics.restitution}, gamma = {gamma}, F = {force}")
    paths = []

    fig = Figure(figsize=(7, 4))
    ax = fig.add_subplot()
    ax.plot(t, obs["temperature"], label="T (all)")
    for sp in ("small", "big"):
        if np.isfinite(obs[f"temperature_{sp}"]).any():
            ax.plot(t, obs[f"temperature_{sp}"], lw=0.8, label=f"T {sp}")
    if run.derived.get("kick_kind", "none") != "none":
        ax.axhline(cfg.driving.temperature, color="k", ls="--", lw=0.8, label="target (Eq. 7)")
    ax.set(xlabel="time", ylabel="T = sum m v^2 / (2N)", title=title)
    ax.legend()
    paths.append(_save(fig, out / "temperature.png"))

    fig = Figure(figsize=(7, 4))
    ax = fig.add_subplot()
    ax.plot(t, obs["momentum_x"], label="sum m v_x")
    ax.plot(t, obs["momentum_z"], label="sum m v_z")
    if cfg.system.boundary in ("periodic", "periodic-x") and len(t):
        p0, dt = obs["momentum_x"][0], t - t[0]
        mean = (p0 * np.exp(-gamma * dt) - force * np.expm1(-gamma * dt) / gamma
                if gamma > 0 else p0 + force * dt)
        ax.plot(t, mean, "k--", lw=0.8, label="Eq. (11) mean")
    ax.set(xlabel="time", ylabel="total momentum [m_s R_s/time]", title=title)
    ax.legend()
    paths.append(_save(fig, out / "momentum.png"))

    if "intruder_x" in obs:
        fig = Figure(figsize=(7, 6))
        ax1, ax2 = fig.subplots(2, 1, sharex=True)
        ax1.plot(t, obs["intruder_x"])
        ax1.set(ylabel="intruder x (unwrapped) [R_s]", title=title)
        ax2.plot(t, obs["intruder_vx"], lw=0.8, label="v_x")
        if gamma > 0 and force:
            ax2.axhline(force / (cfg.intruder.mass * gamma), color="k", ls="--", lw=0.8,
                        label="free: F/(m_0 gamma)")
        ax2.set(xlabel="time", ylabel="intruder v_x [R_s/time]")
        ax2.legend()
        paths.append(_save(fig, out / "intruder.png"))
    return paths
