"""Instructions, cache misses and mispredicted branches per event and kernel, under valgrind.

    python benchmarks/instruction_counts.py N ETA [--fraction F] [--kernel NAME [--top K]]

Counts instead of times: on a host whose speed drifts by +-15% within minutes (this machine
type; docs/performance.md) a change of a few percent cannot be timed, but callgrind counts
the instructions each kernel runs exactly, the same in every run, and simulates the caches
(L1 48 KiB; "LL" set to a 1 MiB L2) and a branch predictor. It runs evmd on the referee's
cached state (``~/.cache/harddisks-anchor/state_N_ETA.pkl``, made by one run of
../shared/anchors/harddisks/compare.py) over F times compare.py's span, and prints per event:
instructions (Ir), L1 and L2 data read misses (D1mr, LLmr) and mispredicted conditional
branches (Bcm) of every kernel; with ``--kernel`` also the kernel's hottest instructions.

valgrind does not know AVX-512, so the kernels are compiled for a Haswell-like CPU
(NUMBA_CPU_NAME/NUMBA_CPU_FEATURES) into their own cache (first run: a minute of
compilation outside valgrind); the code differs from the host's (16 vector registers, not
32), the counts are a model, not the host's cycles. numba's JIT code has no symbols for
valgrind: the run writes a map of the kernels' addresses from the object code in numba's
cache (as profile_engine.py does for perf). Needs valgrind and binutils (nm, objdump).
A run of N = 2000 with F = 0.25 (1.4e6 events) takes about two minutes.
"""

from __future__ import annotations

import argparse
import ast
import bisect
import collections
import glob
import os
import pickle
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from _host import cpu_model
from profile_engine import _pretty

HERE = Path(__file__).resolve().parent
ANCHOR = HERE.parents[1] / "shared" / "anchors" / "harddisks"
CACHE = Path(os.path.expanduser("~/.cache/harddisks-anchor"))
ENV = {"NUMBA_CPU_NAME": "haswell",
       "NUMBA_CPU_FEATURES": "+64bit,+avx,+avx2,+bmi,+bmi2,+cmov,+cx16,+cx8,+f16c,+fma,+fxsr,"
                             "+lzcnt,+mmx,+movbe,+pclmul,+popcnt,+sahf,+sse,+sse2,+sse3,+sse4.1,"
                             "+sse4.2,+ssse3,+xsave",
       "EVMD_PREFETCH": "0"}
CACHE_SIM = ["--cache-sim=yes", "--branch-sim=yes", "--D1=49152,12,64", "--LL=1048576,16,64"]


def _child(n, eta, fraction, map_path):
    """Run the case, then write the kernels' symbol map (address, size, name)."""
    sys.path.insert(0, str(ANCHOR))
    import compare

    from evmd import Simulation
    from evmd.kernels import nlist

    with open(CACHE / f"state_{n}_{eta}.pkl", "rb") as fh:
        d = pickle.load(fh)
    sim = Simulation(compare.config(n, eta), state=d["state"])
    sim.run(duration=1e-4)
    c0 = dict(sim.counters)
    sim.run(duration=fraction * 2.0 * 4e6 / (n * d["f"]))
    print("EVENTS", {k: sim.counters[k] - c0[k] for k in ("events", "collisions",
                                                          "stale_events", "list_expiries",
                                                          "cell_crossings")})
    engine = None
    for mod in (nlist, nlist.engine):
        for cres in mod.advance.overloads.values():
            engine = cres.library._codegen._engine
    syms = set()
    for f in glob.glob(os.path.join(os.environ["NUMBA_CACHE_DIR"], "*", "*.nbc")):
        try:
            obj = pickle.loads(Path(f).read_bytes())[0][2][0]  # the library's object code
        except Exception:
            continue
        with tempfile.NamedTemporaryFile(suffix=".o") as t:
            t.write(obj)
            t.flush()
            nm = subprocess.run(["nm", "-S", "--defined-only", t.name], capture_output=True,
                                text=True).stdout
        for line in nm.splitlines():
            p = line.split()
            if len(p) == 4 and p[2] in "tT" and (a := engine.get_function_address(p[3])):
                syms.add((a, int(p[1], 16), p[3], f))
    with open(map_path, "w") as fh:
        for a, size, name, f in sorted(syms):
            fh.write(f"{a:x} {size:x} {name} {f}\n")


def _costs(cg_path):
    """Self cost per instruction address (callgrind --dump-instr, uncompressed positions)."""
    events, costs, skip = None, collections.defaultdict(lambda: None), False
    for line in open(cg_path):
        if line.startswith("events:"):
            events = line.split()[1:]
        elif line.startswith("calls="):
            skip = True  # the next line is the call's inclusive cost
        elif line.startswith("0x"):
            if skip:
                skip = False
                continue
            p = line.split()
            v = [int(x) for x in p[2:]] + [0] * (len(events) - len(p) + 2)
            a = int(p[0], 16)
            c = costs[a]
            costs[a] = v if c is None else [x + y for x, y in zip(c, v)]
    return events, costs


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", type=int)
    ap.add_argument("eta", type=float)
    ap.add_argument("--fraction", type=float, default=0.25, help="of compare.py's span")
    ap.add_argument("--kernel", help="also list this kernel's hottest instructions")
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        return _child(a.n, a.eta, a.fraction, a.child[1])
    if not (CACHE / f"state_{a.n}_{a.eta}.pkl").exists():
        sys.exit(f"no cached state for N = {a.n}, eta = {a.eta}: run compare.py {a.n} {a.eta}")
    env = dict(os.environ, **ENV)
    env.setdefault("NUMBA_CACHE_DIR", str(Path(tempfile.gettempdir()) / "evmd-numba-haswell"))
    with tempfile.TemporaryDirectory(prefix="evmd-counts-") as d:  # callgrind's file: ~60 MB
        _count(a, env, Path(d))


def _count(a, env, tmp):
    """Run the case under callgrind in ``tmp`` and print the tables."""
    me = [sys.executable, str(Path(__file__).resolve()), str(a.n), str(a.eta)]
    # compile (or load) outside valgrind, where it is 50x faster
    subprocess.run(me + ["--fraction", "0.001", "--child", "x", str(tmp / "warm.map")],
                   env=env, check=True, stdout=subprocess.DEVNULL)
    out = subprocess.run(["valgrind", "--tool=callgrind", "--dump-instr=yes",
                          "--compress-pos=no", "--compress-strings=no", *CACHE_SIM,
                          f"--callgrind-out-file={tmp / 'cg.out'}"] + me +
                         ["--fraction", str(a.fraction), "--child", "x", str(tmp / "map")],
                         env=env, capture_output=True, text=True)
    m = re.search(r"^EVENTS (.*)$", out.stdout, re.M)
    if out.returncode or not m:
        sys.exit(out.stderr[-3000:])
    counts = ast.literal_eval(m.group(1))  # the dict the child printed
    n_ev = counts["events"]
    syms = []
    for line in open(tmp / "map"):
        addr, size, name, obj = line.split(maxsplit=3)
        syms.append((int(addr, 16), int(size, 16), name, obj.strip()))
    starts = [s[0] for s in syms]
    events, costs = _costs(tmp / "cg.out")
    cols = ["Ir", "D1mr", "DLmr", "Bcm"]
    ix = [events.index(c) for c in cols]
    per = collections.defaultdict(lambda: [0] * len(cols))
    for addr, v in costs.items():
        k = bisect.bisect_right(starts, addr) - 1
        if k >= 0 and addr < syms[k][0] + syms[k][1]:
            t = per[_pretty(syms[k][2])]
            for q, i in enumerate(ix):
                t[q] += v[i]
    print(f"# {cpu_model()} (valgrind model: Haswell code, L1 48 KiB, LL 1 MiB); "
          f"N = {a.n}, eta = {a.eta}: {counts}")
    print(f"{'kernel':30s} {'Ir':>9s} {'D1mr':>7s} {'LLmr':>7s} {'Bcm':>7s}   per event")
    total = [0] * len(cols)
    for name, v in sorted(per.items(), key=lambda kv: -kv[1][0]):
        if v[0] >= 0.05 * n_ev:
            print(f"{name:30s} " + " ".join(f"{x / n_ev:{w}.1f}" for x, w in zip(v, (9, 7, 7, 7))))
        total = [x + y for x, y in zip(total, v)]
    print(f"{'all kernels':30s} " + " ".join(f"{x / n_ev:{w}.1f}" for x, w in zip(total, (9, 7, 7, 7))))
    if a.kernel:
        hit = [s for s in syms if _pretty(s[2]) == a.kernel or _pretty(s[2]).endswith("." + a.kernel)]
        if not hit:
            sys.exit(f"no kernel {a.kernel!r} in the map")
        a0, size, name, nbc = hit[0]
        obj = tmp / "k.o"
        obj.write_bytes(pickle.loads(Path(nbc).read_bytes())[0][2][0])
        nm = subprocess.run(["nm", "-S", "--defined-only", str(obj)], capture_output=True,
                            text=True).stdout
        val = int(next(l.split()[0] for l in nm.splitlines() if l.split()[-1] == name), 16)
        dis = subprocess.run(["objdump", "-d", "--no-show-raw-insn", f"--start-address={val}",
                              f"--stop-address={val + size}", str(obj)], capture_output=True,
                             text=True).stdout
        rows = []
        for line in dis.splitlines():
            mm = re.match(r"\s*([0-9a-f]+):\s+(.*)", line)
            if mm:
                off = int(mm.group(1), 16) - val
                v = costs.get(a0 + off) or [0] * len(events)
                rows.append((v[ix[0]] / n_ev, off, v[ix[1]] / n_ev, v[ix[3]] / n_ev,
                             re.sub(r"\s*<.*", "", mm.group(2))))
        print(f"\nhottest instructions of {_pretty(name)} (per event: Ir, D1mr, Bcm)")
        for ir, off, d1, bcm, ins in sorted(rows, reverse=True)[:a.top]:
            print(f"{off:6x} {ir:7.2f} {d1:6.2f} {bcm:6.2f}  {ins}")


if __name__ == "__main__":
    main()
