"""evmd State -> LAMMPS data file (atom_style sphere) and the matching -var settings.

Mapping: evmd (x, z) -> LAMMPS (x, y), box [0, lx) x [0, lz) -> xlo xhi / ylo yhi, z slab
[-0.5, 0.5]; atom id = evmd index + 1; atom type = species + 1 (1 small, 2 big, 3 intruder).
Columns of the Atoms section: id type diameter density x y z. The density column uses LAMMPS's
data-file convention (mass = 4/3 pi r^3 density, also in 2D), so the file alone reproduces the
masses; disks.in sets them again per type with ``density/disc``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evmd.model.state import State

N_TYPES = 3
BOUNDARY_FLAGS = {"periodic": ("p", "p"), "periodic-x": ("p", "f"), "walls": ("f", "f")}


def type_table(state: State) -> dict:
    """Per-type radius and mass [R_s, m_s] of a state: {type: (radius, mass)}; raises
    ValueError if one species has several radii or masses (disks.in sets masses per type)."""
    out = {}
    for sp in np.unique(state.species):
        sel = state.species == sp
        r = np.unique(state.radii[sel])
        m = np.unique(state.masses[sel])
        if len(r) != 1 or len(m) != 1:
            raise ValueError(f"species {sp} has {len(r)} radii and {len(m)} masses; the LAMMPS "
                             f"inputs need one radius and one mass per species")
        out[int(sp) + 1] = (float(r[0]), float(m[0]))
    return out


def write_data(state: State, path: str | Path, title: str = "evmd state") -> Path:
    """Write ``state`` as a LAMMPS data file (positions, diameters, masses, velocities) with
    17 significant digits, so the round trip is exact to double precision."""
    path = Path(path)
    n = state.n
    ids = np.arange(1, n + 1)
    types = state.species + 1
    diam = 2.0 * state.radii
    dens = state.masses / (4.0 / 3.0 * np.pi * state.radii**3)
    x, z = state.positions[:, 0], state.positions[:, 1]
    lines = [f"# {title} (t = {float(state.time)!r}, boundary {state.box.boundary})", "",
             f"{n} atoms", f"{N_TYPES} atom types", "",
             f"0.0 {float(state.box.lx)!r} xlo xhi", f"0.0 {float(state.box.lz)!r} ylo yhi",
             "-0.5 0.5 zlo zhi", "", "Atoms # sphere", ""]
    fmt = "{:d} {:d} {!r} {!r} {!r} {!r} 0.0 {:d} {:d} 0"
    img = state.image if state.image is not None else np.zeros((n, 2), dtype=int)
    for k in range(n):
        lines.append(fmt.format(int(ids[k]), int(types[k]), float(diam[k]), float(dens[k]),
                                float(x[k]), float(z[k]), int(img[k, 0]), int(img[k, 1])))
    lines += ["", "Velocities", ""]
    for k in range(n):
        lines.append(f"{ids[k]:d} {float(state.velocities[k, 0])!r} "
                     f"{float(state.velocities[k, 1])!r} 0.0 0.0 0.0 0.0")
    path.write_text("\n".join(lines) + "\n")
    return path


def state_variables(state: State) -> dict:
    """disks.in variables that describe the state: per-type radii/masses and the boundary."""
    table = type_table(state)
    out = {}
    for t in range(1, N_TYPES + 1):
        # absent types keep the paper's values (they only enter fixes acting on empty groups)
        r, m = table.get(t, ((1.0, 1.0), (1.25, 1.5625), (2.0, 4.0))[t - 1])
        out[f"r{t}"] = r
        out[f"m{t}"] = m
    out["xb"], out["yb"] = BOUNDARY_FLAGS[state.box.boundary]
    return out
