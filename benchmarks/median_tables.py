"""Per-case medians of several full tables of `bench_engine.py` (the host is noisy: identical
runs a minute apart differ by up to 30%, docs/performance.md).

    for k in 1 2 3 4 5; do python benchmarks/bench_engine.py --events 4e6 > t$k.txt; done
    python benchmarks/median_tables.py t?.txt            # plain table
    python benchmarks/median_tables.py --markdown t?.txt # the table of docs/performance.md

events/s, collisions/s and ns/collision are medians over the files, with the range of
collisions/s; the event mix (percentages) and bytes/particle do not depend on the run and are
taken from the first file. "vs N = 2000" is the median cost per collision over that of the same
case at N = 2000.
"""

import argparse
import statistics

COLS = ["N", "eta", "events/s", "coll/s", "ns/coll", "coll%", "cross%", "stale%", "kick%",
        "force%", "wall%", "B/part", "vs N=2k"]


def read_tables(paths):
    """{(case, N, eta): [row dict per file]}, in the order of the first file."""
    rows = {}
    for path in paths:
        with open(path) as f:
            for line in f:
                p = line.split()
                if line.startswith("#") or len(p) <= len(COLS) or p[0] == "case":
                    continue
                vals, case = p[-len(COLS):], " ".join(p[:-len(COLS)])
                rows.setdefault((case, int(vals[0]), vals[1]), []).append(dict(zip(COLS, vals)))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tables", nargs="+", help="outputs of bench_engine.py's full table")
    ap.add_argument("--markdown", action="store_true", help="print a markdown table")
    args = ap.parse_args(argv)
    rows = read_tables(args.tables)
    base = {}
    out = []
    for (case, n, eta), runs in rows.items():
        ev = statistics.median(float(r["events/s"]) for r in runs)
        co = [float(r["coll/s"]) for r in runs]
        med = statistics.median(co)
        if n == 2000:
            base[(case, eta)] = med
        vs = f"{base[(case, eta)] / med:.2f}" if (case, eta) in base else ""
        first = runs[0]
        out.append([case, str(n), eta, f"{ev:.3g}", f"{med:.3g}",
                    f"{min(co):.3g}-{max(co):.3g}", f"{1e9 / med:.0f}",
                    *(first[k] + "%" for k in ("coll%", "cross%", "stale%", "kick%", "force%")),
                    first["B/part"], vs, str(len(runs))])
    head = ["case", "N", "eta", "events/s", "collisions/s", "range", "ns/collision",
            "collisions", "crossings", "stale", "kicks", "force kicks", "bytes/particle",
            "cost/collision vs N = 2000", "runs"]
    if args.markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for r in out:
            print("| " + " | ".join(r) + " |")
    else:
        w = [max(len(h), *(len(r[i]) for r in out)) for i, h in enumerate(head)]
        for r in [head, *out]:
            print("  ".join(c.rjust(w[i]) for i, c in enumerate(r)))


if __name__ == "__main__":
    main()
