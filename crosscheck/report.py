"""Writing a case's results: DIR/report.json, DIR/report.md, DIR/*.png."""

from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

import numpy as np

import evmd


def _fmt(v):
    if isinstance(v, (list, tuple)) and len(v) == 2:
        m, s = v
        return f"{m:.4g}" if not s else f"{m:.4g} ± {s:.2g}"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def markdown(res, command: str) -> str:
    cols = []
    for row in res.table.values():
        for k in row:
            if k not in cols:
                cols.append(k)
    lines = [f"## {res.name}", "", f"Command: `{command}`", ""]
    if res.table:
        lines += ["| observable | " + " | ".join(cols) + " |",
                  "|---|" + "---|" * len(cols)]
        for key, row in res.table.items():
            lines.append(f"| {key} | " + " | ".join(_fmt(row.get(c, "")) for c in cols) + " |")
    for key, why in res.skipped.items():
        lines.append(f"\nSkipped {key}: {why}")
    for s in res.series.get("stiffness", []):
        lines += ["", f"Stiffness series at {s['point']} (evmd {_fmt(s['evmd'])}):", "",
                  "| kn | dt | LAMMPS | LAMMPS - evmd |", "|---|---|---|---|"]
        for run in s["runs"]:
            d = run["value"][0] - s["evmd"][0]
            e = float(np.hypot(run["value"][1], s["evmd"][1]))
            lines.append(f"| {run['kn']:.0e} | {run['dt']:.3g} | {_fmt(run['value'])} | "
                         f"{d:+.4g} ± {e:.2g} |")
    if res.cost:
        lines += ["", "Cost (wall seconds for the same physical time and state point):", "",
                  "| point | code | N | physical time | wall [s] |", "|---|---|---|---|---|"]
        for c in res.cost:
            lines.append(f"| {c['point']} | {c['code']} | {c['n']} | {c['physical_time']:.3g} | "
                         f"{c['wall_seconds']:.3g} |")
    return "\n".join(lines) + "\n"


def provenance(command: str, seed: int, quick: bool) -> dict:
    from importlib.metadata import PackageNotFoundError, version

    try:
        lammps_version = version("lammps")  # the wheel's version, without loading LAMMPS
    except PackageNotFoundError:
        lammps_version = None
    return {"command": command, "seed": seed, "quick": quick, "evmd_version": evmd.__version__,
            "lammps_version": lammps_version, "python": sys.version.split()[0],
            "machine": platform.machine()}


def write(res, out: Path, command: str, seed: int, quick: bool) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    data = {res.name: res.table, "skipped": res.skipped, "cost": res.cost,
            "settings": {k: (list(v) if isinstance(v, tuple) else v)
                         for k, v in res.settings.items()},
            "provenance": provenance(command, seed, quick)}
    if "stiffness" in res.series:
        data["stiffness_series"] = res.series["stiffness"]
    path = out / "report.json"
    path.write_text(json.dumps(data, indent=1, default=float))
    (out / "report.md").write_text(markdown(res, command))
    plot(res, out)
    return path


def plot(res, out: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if res.name == "temperature" and res.series.get("points"):
        fig, ax = plt.subplots(figsize=(5, 3.6))
        for k, eps in enumerate(sorted({p["eps"] for p in res.series["points"]})):
            pts = [p for p in res.series["points"] if p["eps"] == eps]
            eta = np.array([p["eta"] for p in pts])
            for code, mk, dx in (("evmd", "o", -0.004), ("lammps", "s", 0.0),
                                 ("lammps_langevin", "^", 0.004)):
                if code in pts[0]:
                    y = np.array([p[code] for p in pts])
                    ax.errorbar(eta + dx, y[:, 0], y[:, 1], fmt=mk, color=f"C{k}",
                                mfc="none" if code != "evmd" else None,
                                label=f"{code}, eps={eps}")
        ax.axhline(1.0, color="k", lw=0.8, label="Eq. 7 target")
        ax.set_xlabel("packing fraction eta")
        ax.set_ylabel("T")
        ax.legend(fontsize=6)
        fig.tight_layout()
        fig.savefig(out / "temperature.png", dpi=120)
        plt.close(fig)
    series = res.series.get("stiffness", [])
    if series:
        fig, axs = plt.subplots(1, len(series), figsize=(4.5 * len(series), 3.4), squeeze=False)
        for ax, s in zip(axs[0], series):
            kn = np.array([r["kn"] for r in s["runs"]])
            v = np.array([r["value"] for r in s["runs"]])
            ax.errorbar(kn, v[:, 0], v[:, 1], fmt="s-", label="LAMMPS")
            ax.axhspan(s["evmd"][0] - s["evmd"][1], s["evmd"][0] + s["evmd"][1], color="C1",
                       alpha=0.3, label="evmd (hard disks)")
            ax.set_xscale("log")
            ax.set_xlabel("kn")
            ax.set_title(s["point"], fontsize=8)
            ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / "stiffness.png", dpi=120)
        plt.close(fig)
    if res.name == "mobility" and res.series.get("points"):
        fig, ax = plt.subplots(figsize=(4.5, 3.4))
        pts = res.series["points"]
        eta = np.array([p["eta"] for p in pts])
        for code, mk in (("evmd", "o"), ("lammps", "s")):
            y = np.array([p[code] for p in pts])
            ax.errorbar(eta, y[:, 0], y[:, 1], fmt=mk, mfc="none", label=code)
        ax.set_xlabel("packing fraction eta")
        ax.set_ylabel("mobility v/F")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "mobility.png", dpi=120)
        plt.close(fig)
    if res.name == "front":
        for tag, s in res.series.get("fronts", {}).items():
            fig, axs = plt.subplots(1, 2, figsize=(9, 3.4))
            te, tl = s["tracks"]["evmd"][0], s["tracks"]["lammps"][0]
            for j, frac in enumerate((0.3, 0.6, 1.0)):
                t = frac * s["window"][1]
                for tr, ls, code in ((te, "-", "evmd"), (tl, "--", "lammps")):
                    i = int(np.argmin(np.abs(tr.time - t)))
                    axs[0].plot(tr.centres, tr.profiles[i], ls, color=f"C{j}",
                                label=f"{code} t={tr.time[i]:.2f}")
            axs[0].set_xlabel("x")
            axs[0].set_ylabel("P_x per bin")
            axs[0].legend(fontsize=6)
            for code, mk in (("evmd", "-"), ("lammps", "--")):
                for tr in s["tracks"][code]:
                    axs[1].plot(tr.time, tr.centre, mk, color="C0", lw=0.8)
                    axs[1].plot(tr.time, tr.width, mk, color="C3", lw=0.8)
            axs[1].axvspan(*s["window"], color="0.9")
            axs[1].set_xlabel("t")
            axs[1].set_ylabel("x_cm (blue), width (red)")
            axs[1].set_title("evmd solid, LAMMPS dashed; fit window grey", fontsize=8)
            fig.suptitle(f"momentum front, {tag}", fontsize=9)
            fig.tight_layout()
            fig.savefig(out / f"front_{tag.replace('=', '')}.png", dpi=120)
            plt.close(fig)
