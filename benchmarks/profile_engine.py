"""Where the event loop spends its time: a sampling profile of the numba kernels with `perf`.

    python benchmarks/profile_engine.py                       # N = 20000, eta = 0.7, elastic
    python benchmarks/profile_engine.py --n 200000 --eta 0.7 --duration 1.5
    python benchmarks/profile_engine.py --function predict --top 25
    python benchmarks/profile_engine.py --n 2000 --eta 0.8 --friction 1 --restitution 0.9 \
        --force 1e5 --force-model exact --duration 0.5    # the pulled intruder

Hardware counters are not available on this machine type, but the kernel's software clock is:
`perf record -e cpu-clock` samples the instruction pointer. numba's JIT code has no symbols
for perf, so the run compiles into a fresh numba cache (the object code is then at hand),
writes /tmp/perf-<pid>.map (perf's JIT symbol map) and the object files, and this script
prints (1) the share of samples per kernel and (2) the hottest instructions of one kernel
(default ``predict``), from `objdump`. A load that misses the cache shows up as the samples
on the instruction after it. Needs `perf` and `objdump` (binutils).
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from _host import cpu_model


SAMPLE_HZ = 4000  # perf record -F: samples per CPU-second


def _child(args, out: Path):
    """Run the case, then dump symbols of every compiled kernel (addresses and object files)."""
    import importlib
    import pkgutil

    import numba
    import numpy as np

    import evmd
    import evmd.kernels as K

    cfg = {"system": {"n": args.n, "packing_fraction": args.eta}, "run": {"seed": 1},
           "dynamics": {"restitution": args.restitution, "friction": args.friction}}
    if args.force:  # the drag setting of bench_exact_force.py
        cfg["system"].update(boundary="periodic-x", aspect_ratio=0.5)
        cfg["intruder"] = {"enabled": True, "force": args.force,
                           "force_model": args.force_model}
    if args.state:  # a pickled {"state": State} (the referee script's cache): periodic, elastic
        import pickle
        with open(args.state, "rb") as fh:
            state = pickle.load(fh)["state"]
        cfg["system"].update(n=state.n, boundary="periodic")
        cfg["system"]["packing_fraction"] = float(
            np.sum(np.pi * state.radii ** 2) / (state.box.lx * state.box.lz))
        cfg["driving"] = {"kind": "none"}
        sim = evmd.Simulation(cfg, state=state)
    else:
        sim = evmd.Simulation(cfg)
    sim.run(duration=args.duration)
    c = sim.counters
    (out / "events.txt").write_text(str(c["events"]))
    print(f"{c['collisions']} collisions, {c['events']} events in {sim.wall_seconds:.2f} s "
          f"({c['collisions'] / sim.wall_seconds:.3g} collisions/s, profiling included)")
    syms = []
    for m in pkgutil.iter_modules(K.__path__):
        mod = importlib.import_module("evmd.kernels." + m.name)
        for name, obj in vars(mod).items():
            if not isinstance(obj, numba.core.registry.CPUDispatcher):
                continue
            for k, cres in enumerate(obj.overloads.values()):
                lib = cres.library
                try:
                    blob = lib._get_compiled_object()  # private numba API; fresh compiles only
                except Exception:
                    continue
                path = out / f"{m.name}.{name}.{k}.o"
                path.write_bytes(blob)
                nm = subprocess.run(["nm", "-S", "--defined-only", str(path)],
                                    capture_output=True, text=True).stdout
                for line in nm.splitlines():
                    p = line.split()
                    if len(p) == 4 and p[2] in "tT":
                        addr = lib._codegen._engine.get_function_address(p[3])
                        if addr:
                            syms.append((addr, int(p[1], 16), p[3], str(path)))
    with open(f"/tmp/perf-{os.getpid()}.map", "w") as f:
        for addr, size, name, _ in sorted(syms):
            f.write(f"{addr:x} {size:x} {name}\n")
    with open(out / "symbols.txt", "w") as f:
        for addr, size, name, path in sorted(syms):
            f.write(f"{addr:x} {size:x} {name} {path}\n")


def _pretty(mangled: str) -> str:
    m = re.search(r"evmd7kernels(\d+)", mangled)
    if not m:
        return mangled[:60]
    rest = mangled[m.end() - len(m.group(1)):]
    parts = []
    while rest and rest[0].isdigit():
        k = re.match(r"\d+", rest).group()
        parts.append(rest[len(k):len(k) + int(k)])
        rest = rest[len(k) + int(k):]
    return ".".join(parts)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--eta", type=float, default=0.7)
    ap.add_argument("--restitution", type=float, default=1.0)
    ap.add_argument("--friction", type=float, default=0.0)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated time [time]")
    ap.add_argument("--force", type=float, default=0.0, help="pull an intruder with this force "
                    "(periodic-x, aspect ratio 1:2)")
    ap.add_argument("--force-model", default="exact", choices=("exact", "kicks"))
    ap.add_argument("--function", default="predict",
                    help="kernel to annotate: a name (the one with most samples) or module.name")
    ap.add_argument("--top", type=int, default=15, help="instructions to show")
    ap.add_argument("--context", type=int, default=0,
                    help="also show this many instructions before each of the 3 hottest")
    ap.add_argument("--annotate", metavar="FILE",
                    help="write the function's whole disassembly with each instruction's share")
    ap.add_argument("--state", metavar="PKL",
                    help="start from this pickled {'state': State} (e.g. the referee's "
                         "~/.cache/harddisks-anchor/state_N_ETA.pkl), periodic and elastic; "
                         "--n, --eta are then the state's")
    ap.add_argument("--_child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args._child:
        _child(args, Path(args._child))
        return
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp / "numba"))
        data = tmp / "perf.data"
        cmd = ["perf", "record", "-q", "-e", "cpu-clock", "-F", str(SAMPLE_HZ), "-o", str(data),
               sys.executable, __file__, "--_child", str(tmp)] + sys.argv[1:]
        subprocess.run(cmd, env=env, check=True)
        syms = []
        for line in (tmp / "symbols.txt").read_text().splitlines():
            a, s, name, path = line.split()
            if not name.startswith(("_ZN7cpython", "cfunc.")):
                syms.append((int(a, 16), int(s, 16), name, path))
        ips = [int(x, 16) for x in subprocess.run(
            ["perf", "script", "-i", str(data), "-F", "ip"], capture_output=True,
            text=True).stdout.split()]
        per = collections.Counter()
        hits = collections.defaultdict(collections.Counter)
        for ip in ips:
            for a, s, name, _ in syms:
                if a <= ip < a + s:
                    per[name] += 1
                    hits[name][ip - a] += 1
                    break
        total = sum(per.values())
        print(f"\n{total} samples in evmd kernels ({len(ips)} in all, compilation included)"
              f"; CPU {cpu_model()}")
        events = int((tmp / "events.txt").read_text())
        print("  share   ns/event  kernel   (ns per event of the run: compare N side by side)")
        for name, k in per.most_common(10):
            ns = 1e9 * k / SAMPLE_HZ / events
            print(f"  {100 * k / total:5.1f}%  {ns:8.1f}  {_pretty(name)}")
        target = [t for t in syms if _pretty(t[2]) == args.function
                  or _pretty(t[2]).endswith("." + args.function)]
        if not target:
            return
        a, s, name, path = max(target, key=lambda t: per[t[2]])
        dis = subprocess.run(["objdump", "-dr", "--no-show-raw-insn", path],
                             capture_output=True, text=True).stdout
        insn, inside, last = {}, False, None
        for line in dis.splitlines():
            if line.endswith(">:"):
                inside = f"<{name}>:" in line
            elif inside and ":" in line:
                off, _, text = line.strip().partition(":")
                text = text.strip()
                if text.startswith("R_X86_64") and last is not None:  # a relocation: the
                    insn[last] += "  <" + _pretty(text.split()[-1])[:60] + ">"  # callee
                    continue
                try:
                    last = int(off, 16)
                    insn[last] = re.sub(r"<[^>]*>", "", text)[:70]
                except ValueError:
                    pass
        n = sum(hits[name].values())
        print(f"\nhottest instructions of {_pretty(name)} ({n} samples; a cache miss shows on "
              f"the instruction after the load)")
        for off, k in hits[name].most_common(args.top):
            print(f"  {off:6x} {100 * k / n:5.1f}%  {insn.get(off, '?')}")
        offs = sorted(insn)
        if args.annotate:
            with open(args.annotate, "w") as fh:
                for o in offs:
                    fh.write(f"{o:6x} {100 * hits[name][o] / n:5.1f}%  {insn[o]}\n")
        for off, k in hits[name].most_common(3 if args.context else 0):
            at = offs.index(off) if off in insn else 0
            print(f"\ncontext of {off:x}:")
            for o in offs[max(at - args.context, 0):at + 2]:
                print(f"  {o:6x} {100 * hits[name][o] / n:5.1f}%  {insn[o]}")


if __name__ == "__main__":
    main()
