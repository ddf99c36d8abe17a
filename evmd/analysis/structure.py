"""Structure of a configuration: the bond-orientational order parameter psi_6.

    op = BondOrientationalOrder(k=6).compute(state)
    op.results.psi_global, op.results.psi_local, op.results.psi   # per-disk complex psi_6

psi_6 of disk i is (1/k) sum over its k nearest neighbours j of exp(6 i theta_ij), theta_ij the
angle of r_j - r_i (minimum image on periodic axes). A perfect triangular crystal has
|psi_6| = 1 for every disk; an amorphous packing has psi_local = <|psi_6|> well below 1 and
psi_global = |<psi_6>| of order 1/sqrt(N) (no orientational order across the box).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from evmd.model.state import State


@dataclass
class BondOrderResults:
    psi: np.ndarray
    """(N,) complex psi_k of every disk"""
    psi_global: float
    """|<psi_k>| over all disks"""
    psi_local: float
    """<|psi_k|> over all disks"""


class BondOrientationalOrder:
    """psi_k bond-orientational order with the k nearest neighbours (k = 6: hexatic order)."""

    def __init__(self, k: int = 6, order: int = 6):
        if k < 1:
            raise ValueError(f"k = {k} neighbours is not allowed; allowed: an integer >= 1")
        self.k = int(k)
        self.order = int(order)
        self.results: BondOrderResults | None = None

    def compute(self, state: State) -> "BondOrientationalOrder":
        box = state.box
        far = 1e6 * (box.lx + box.lz)  # a wall axis as a period nothing reaches across
        period = np.array([box.lx if box.periodic_x else far, box.lz if box.periodic_z else far])
        pos = np.mod(state.positions, period)
        tree = cKDTree(pos, boxsize=period)
        _, nb = tree.query(pos, k=self.k + 1)
        d = pos[nb[:, 1:]] - pos[:, None, :]
        d -= period * np.round(d / period)
        bonds = np.exp(1j * self.order * np.arctan2(d[..., 1], d[..., 0]))
        psi = bonds.mean(axis=1)
        self.results = BondOrderResults(psi=psi, psi_global=float(abs(psi.mean())),
                                        psi_local=float(np.abs(psi).mean()))
        return self
