"""The mobility of a v(F) campaign on fixed force windows against the window the analysis
picks (evmd.paper.figures.linear_fit: the largest set of smallest forces that passes the
linearity test), per packing fraction; with two campaigns of the same grid and members (e.g.
the paper's kicks and the exact force) also the difference on each window in combined sem.

    python docs/scripts/mobility_windows.py evmd-paper/medium/fig3/campaign \\
        [evmd-paper/medium-exact/fig3/campaign] [--windows 3.162278 10 31.622777]

Members are read from their directories (member.json, summary.json), so a campaign made by
another evmd is read too. docs/paper.md ("The window is a systematic error") has the result.
"""

import argparse
import json
from pathlib import Path

import numpy as np

from evmd.analysis import response as RS
from evmd.paper import figures as FIG
from evmd.paper import records as REC


def state_points(campaign: Path) -> dict:
    """{eta: StatePoint} of a campaign's finished members."""
    pairs = []
    for mj in sorted((campaign / "members").glob("*/member.json")):
        if (mj.parent / "summary.json").exists():
            pairs.append((json.loads(mj.read_text())["point"], mj.parent))
    recs = REC.from_members(pairs)
    etas = sorted({r["system.packing_fraction"] for r in recs})
    return {eta: FIG.state_point([r for r in recs if r["system.packing_fraction"] == eta])
            for eta in etas}


def on_window(sp, f_max):
    keep = sp.f <= f_max * (1 + 1e-9)
    return RS.member_mobility(sp.f[keep], sp.members[:, keep], sp.sem_model[keep], f_max)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("campaigns", type=Path, nargs="+", help="one or two campaign directories")
    ap.add_argument("--windows", type=float, nargs="+", default=[3.162278, 10.0, 31.622777])
    a = ap.parse_args()
    sps = [state_points(c) for c in a.campaigns[:2]]
    for eta in sps[0]:
        cols = []
        autos = [FIG.linear_fit(s[eta])[0] for s in sps if eta in s]
        cols.append("auto " + " / ".join(f"F <= {lf.f_max:g}: {lf.mobility.mean:.4f} +- "
                                         f"{lf.mobility.sem:.4f}" for lf in autos))
        for fm in a.windows:
            ms = [on_window(s[eta], fm) for s in sps if eta in s]
            text = " / ".join(f"{m.mean:.4f} +- {m.sem:.4f}" for m in ms)
            if len(ms) == 2:
                text += f" ({(ms[0].mean - ms[1].mean) / np.hypot(ms[0].sem, ms[1].sem):+.1f})"
            cols.append(f"F <= {fm:.3g}: {text}")
        print(f"eta {eta:g}: " + " | ".join(cols))


if __name__ == "__main__":
    main()
