"""A campaign on disk: its spec (campaign.toml), its members (one run directory each) and the
one idempotent task that brings a member to its end.

Layout (the durable truth; everything else, index.json included, is rebuilt from it)::

    CAMPAIGN/campaign.toml          base config, grid, members K, root seed, prepared set,
                                    evmd version
    CAMPAIGN/members/<id>/          an ordinary `evmd run` directory (run.h5 with its
                                    checkpoints, lock file) plus
        member.json                 grid point, member index, seed, start state, config
        summary.json                the member's summary, once its run is complete
        error.json                  message, traceback and grid point of the last failure
        running.HOST.PID.json       host, pid and heartbeat while a process runs it
    CAMPAIGN/index.json             cache: one row per member (id, point, member, status)
    CAMPAIGN/results.json, .csv     `evmd campaign collect`

The member id is a hash of (resolved config of the grid point, root seed, member index,
prepared set): extending the grid or the member count gives the old members the same ids,
so they are reused; run.seed (never read by members) and the prepared set's path (only its
identity) do not enter it.

Member k of every grid point runs with the seed SeedSequence(root_seed, spawn_key=(k,))
(common random numbers across the grid) and, with a prepared set, starts from its state k.
"""

from __future__ import annotations

import contextlib
import datetime
import difflib
import hashlib
import itertools
import json
import math
import numbers
import os
import socket
import sys
import threading
import time as _time
import tomllib
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from evmd import __version__
from evmd.config import SECTIONS, Config, ConfigError, check_run_plan

FORMAT = "evmd-campaign"
SPEC_FILE = "campaign.toml"
MEMBERS_DIR = "members"
MEMBER_FILE = "member.json"
SUMMARY_FILE = "summary.json"
ERROR_FILE = "error.json"
RUNNING_GLOB = "running.*.json"
INDEX_FILE = "index.json"
HEARTBEAT_SECONDS = 20.0
STALE_SECONDS = 90.0  # a running.json not refreshed for this long belongs to a dead process


class CampaignError(ConfigError):
    """A campaign cannot be made or continued as asked (bad grid, another campaign in the
    directory, prepared set too small, unreachable scheduler, ...)."""


# ----------------------------------------------------------------------------- small helpers
def member_seed(root_seed: int, member: int) -> np.random.SeedSequence:
    """The SeedSequence of ensemble member k: child k of SeedSequence(root_seed)."""
    return np.random.SeedSequence(int(root_seed), spawn_key=(int(member),))


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def write_json_atomic(path: Path, obj) -> None:
    """Write ``obj`` as JSON to ``path`` through a temporary file and os.replace: a reader
    sees the old file or the new one, never a part."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    with open(tmp, "w") as fh:
        json.dump(obj, fh, indent=1, allow_nan=False, default=_jsonable)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _jsonable(v):
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(f"{type(v).__name__} is not JSON serialisable")


def _clean(v):
    """JSON-safe copy: non-finite floats become None (allow_nan=False elsewhere)."""
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def read_json(path: Path):
    with open(path) as fh:
        return json.load(fh)


def _flat(cfg: dict) -> dict:
    return {f"{sec}.{k}": v for sec, vals in cfg.items() for k, v in vals.items()}


def _set(d: dict, dotted: str, value) -> None:
    sec, key = dotted.split(".")
    d.setdefault(sec, {})[key] = value


def _same(a, b) -> bool:
    """Equal as config values (1 == 1.0, lists element-wise, no bool/int mixing)."""
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b or (isinstance(a, bool) and isinstance(b, bool) and a == b)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b or (
        isinstance(a, numbers.Real) and isinstance(b, numbers.Real)
        and not isinstance(a, str) and float(a) == float(b))


# ----------------------------------------------------------------------------- TOML
def _toml_value(v, where: str) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string (same escapes)
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        v = float(v)
        if math.isnan(v):
            return "nan"
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x, where) for x in v) + "]"
    raise CampaignError(f"{where} = {v!r} is not allowed; allowed: numbers, strings, booleans "
                        f"and lists of them")


def _spec_toml(spec: "Spec") -> str:
    lines = ["# evmd campaign: `evmd campaign run --out DIR` continues it, `evmd campaign "
             "status DIR` and `collect DIR` read it.",
             "# Member ids hash the resolved config of each grid point, the root seed and the "
             "member index: do not edit [config] or [grid] by hand.",
             "[campaign]",
             f"format = {_toml_value(FORMAT, 'format')}",
             f"evmd_version = {_toml_value(spec.evmd_version, 'evmd_version')}",
             f"members = {int(spec.members)}",
             f"root_seed = {int(spec.root_seed)}",
             f"prepared = {_toml_value(spec.prepared, 'prepared')}  # path of the prepared set "
             f"(relative: to this directory); may be edited when the set moves",
             f"prepared_id = {_toml_value(spec.prepared_id, 'prepared_id')}",
             f"created = {_toml_value(spec.created, 'created')}",
             "", "[grid]"]
    for k, vals in spec.grid.items():
        lines.append(f"{json.dumps(k)} = {_toml_value(list(vals), 'grid ' + k)}")
    for sec, vals in spec.config.items():
        lines += ["", f"[config.{sec}]"]
        for k, v in vals.items():
            lines.append(f"{k} = {_toml_value(v, f'{sec}.{k}')}")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- the grid
def check_grid(grid: dict) -> dict:
    """Check a grid {"section.key": [values]} (keys known, values non-empty and distinct,
    run.seed and the start-state keys not among them); returns a copy with lists."""
    if not isinstance(grid, dict):
        raise CampaignError(f"grid = {grid!r} is not allowed; allowed: a dict "
                            f"{{'section.key': [values]}}")
    known = {f"{sec}.{f}" for sec, cls in SECTIONS.items() for f in cls.__dataclass_fields__}
    out = {}
    for key, values in grid.items():
        if not isinstance(key, str) or key.count(".") != 1:
            raise CampaignError(f"grid key {key!r} is not allowed; allowed: section.key")
        if key not in known:
            close = difflib.get_close_matches(key, sorted(known), n=1, cutoff=0.6)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise CampaignError(f"grid key {key!r} is not a config key{hint}; allowed: "
                                f"section.key as in `evmd config`")
        if key == "run.seed":  # members never read it: their seeds are children of root_seed
            raise CampaignError(
                f"grid key run.seed = {values!r} is not allowed (member k runs with child k of "
                f"SeedSequence(root_seed), run.seed is not used); allowed: any other key; for "
                f"other seeds vary root_seed (--root-seed)")
        if key in ("system.initial", "system.member"):
            raise CampaignError(f"grid key {key!r} is not allowed; allowed: any other key (a "
                                f"prepared set is given with --prepared; member k starts from "
                                f"its state k)")
        if not isinstance(values, (list, tuple)) or len(values) == 0:
            raise CampaignError(f"grid {key} = {values!r} is not allowed; allowed: a non-empty "
                                f"list of values")
        for v in values:
            if v is None or (isinstance(v, str) and not v.strip()):
                raise CampaignError(f"grid {key} holds an empty value ({values!r}); allowed: "
                                    f"v1,v2,... with no empty entry")
        for i, j in itertools.combinations(range(len(values)), 2):
            if _same(values[i], values[j]):
                raise CampaignError(f"grid {key} = {list(values)!r} holds {values[i]!r} twice; "
                                    f"allowed: distinct values")
        out[key] = list(values)
    return out


def grid_points(grid: dict) -> list[dict]:
    """All combinations of the grid, the last key varying fastest: [{"key": value}, ...]."""
    keys = list(grid)
    return [dict(zip(keys, vals)) for vals in itertools.product(*(grid[k] for k in keys))]


def point_config(base: dict, point: dict) -> Config:
    """The validated config of one grid point (base with the point's keys set)."""
    d = Config.from_dict(base).to_dict()
    for k, v in point.items():
        _set(d, k, v)
    where = ", ".join(f"{k} = {v!r}" for k, v in point.items())
    try:
        cfg = Config.from_dict(d)
        check_run_plan(cfg)
    except ConfigError as exc:
        raise CampaignError(f"grid point {where}: {exc}" if where else str(exc)) from None
    return cfg


def member_id(config: dict, root_seed: int, member: int, prepared_id: str = "") -> str:
    """Stable id of a member: the first 16 hex digits of SHA-256 over the resolved config
    (without run.seed, system.initial, system.member), root seed, member index and prepared
    set identity."""
    cfg = json.loads(json.dumps(config))
    cfg.get("run", {}).pop("seed", None)
    cfg.get("system", {}).pop("initial", None)
    cfg.get("system", {}).pop("member", None)
    blob = json.dumps({"config": cfg, "root_seed": int(root_seed), "member": int(member),
                       "prepared": prepared_id}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------- prepared sets
def prepared_file(path) -> Path:
    p = Path(path)
    return p / "prepared.h5" if p.is_dir() else p


def prepared_identity(path) -> tuple[str, int, int]:
    """(id, members present from 0 on, particles) of a prepared set: the id hashes the config
    and root seed it was made with and the positions of its state 0, so that it survives a
    move to another path or machine."""
    import h5py

    from evmd.io.states import PREPARED_FORMAT, START_KINDS, STATE_FORMAT

    p = prepared_file(path)
    if not p.exists():
        raise CampaignError(f"prepared set {str(path)!r} does not exist; make one with "
                            f"`evmd prepare CONFIG --members K --out DIR`")
    try:
        with h5py.File(p, "r") as h5:
            fmt = h5.attrs.get("format")
            if fmt not in (PREPARED_FORMAT, STATE_FORMAT):
                raise CampaignError(f"prepared set {str(p)!r} is not a prepared ensemble "
                                    f"(format attribute {fmt!r}); make one with `evmd prepare`")
            grp = h5[START_KINDS[fmt]]
            present = sorted(int(k) for k in grp)
            n_present = next((i for i, k in enumerate(present) if k != i), len(present))
            n = int(grp[str(present[0])]["positions"].shape[0]) if present else 0
            first = (hashlib.sha256(grp[str(present[0])]["positions"][()].tobytes()).hexdigest()
                     if present else "")
            ident = json.dumps({"config": str(h5.attrs.get("config", "")),
                                "root_seed": int(h5.attrs.get("root_seed", -1)),
                                "format": str(fmt), "state0": first}, sort_keys=True)
    except OSError as exc:
        raise CampaignError(f"prepared set {str(p)!r} cannot be read ({exc})") from None
    return hashlib.sha256(ident.encode()).hexdigest()[:16], n_present, n


# ----------------------------------------------------------------------------- the spec
@dataclass
class Spec:
    """What a campaign is: base config (resolved, dict), grid, members, root seed, prepared
    set (path as stored, and its identity)."""

    config: dict
    grid: dict
    members: int
    root_seed: int = 0
    prepared: str = ""
    prepared_id: str = ""
    evmd_version: str = __version__
    created: str = field(default_factory=_now)

    def points(self) -> list[dict]:
        return grid_points(self.grid) if self.grid else [{}]

    def differences(self, other: "Spec") -> list[tuple[str, str]]:
        """(key, description) of what differs from ``other`` (the stored spec), first the
        base config in its key order, then the grid, root seed, prepared set and members."""
        out = []
        a, b = _flat(self.config), _flat(other.config)
        for k in b:
            if k not in a or not _same(a[k], b[k]):
                out.append((k, f"config {k} = {a.get(k)!r} here, {b[k]!r} in the campaign"))
        if list(self.grid) != list(other.grid):
            out.append(("grid", f"grid keys {list(self.grid)} here, {list(other.grid)} in the "
                                f"campaign"))
        else:
            for k in self.grid:
                extended = all(any(_same(v, w) for w in self.grid[k]) for v in other.grid[k])
                if not extended:
                    out.append((f"grid {k}", f"grid {k} = {self.grid[k]!r} here, "
                                             f"{other.grid[k]!r} in the campaign (values may "
                                             f"only be added)"))
        if self.root_seed != other.root_seed:
            out.append(("root_seed", f"root_seed = {self.root_seed} here, {other.root_seed} in "
                                     f"the campaign"))
        if self.prepared_id != other.prepared_id:
            out.append(("prepared", f"prepared set {self.prepared or 'none'!r} here, "
                                    f"{other.prepared or 'none'!r} in the campaign"))
        if self.members < other.members:
            out.append(("members", f"members = {self.members} here, {other.members} in the "
                                   f"campaign (may only grow)"))
        return out


def read_spec(directory) -> Spec:
    path = Path(directory) / SPEC_FILE
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise CampaignError(f"{directory} is not a campaign (no {SPEC_FILE}); make one with "
                            f"`evmd campaign run CONFIG -g section.key=v1,v2 --members K "
                            f"--out {directory}`") from None
    except (tomllib.TOMLDecodeError, OSError) as exc:
        raise CampaignError(f"{path} cannot be read ({exc})") from None
    c = data.get("campaign", {})
    if c.get("format") != FORMAT:
        raise CampaignError(f"{path} is not an evmd campaign (format {c.get('format')!r})")
    return Spec(config=data.get("config", {}), grid=data.get("grid", {}),
                members=int(c["members"]), root_seed=int(c["root_seed"]),
                prepared=c.get("prepared", ""), prepared_id=c.get("prepared_id", ""),
                evmd_version=c.get("evmd_version", "?"), created=c.get("created", ""))


# ----------------------------------------------------------------------------- members
@dataclass(frozen=True)
class Member:
    id: str
    point: dict
    point_index: int
    member: int
    config: dict  # resolved, system.initial blank: the start state is named in member.json

    @property
    def label(self) -> str:
        where = ", ".join(f"{k} = {v!r}" for k, v in self.point.items())
        return f"{where + ', ' if where else ''}member {self.member}"


def members_of(spec: Spec) -> list[Member]:
    """Every member of the campaign, grid point by grid point (in grid order), member index
    fastest. Validates every grid point (ConfigError naming the point)."""
    out = []
    for i, point in enumerate(spec.points()):
        cfg = point_config(spec.config, point).to_dict()
        for k in range(spec.members):
            out.append(Member(member_id(cfg, spec.root_seed, k, spec.prepared_id), point, i, k,
                              cfg))
    return out


def member_dir(campaign, mid: str) -> Path:
    return Path(campaign) / MEMBERS_DIR / mid


def member_record(spec: Spec, m: Member) -> dict:
    seq = member_seed(spec.root_seed, m.member)
    start = ({"prepared": spec.prepared, "prepared_id": spec.prepared_id, "member": m.member}
             if spec.prepared_id else {"generated": True})
    return {"format": "evmd-campaign-member", "id": m.id, "point": m.point,
            "point_index": m.point_index, "member": m.member, "root_seed": spec.root_seed,
            "seed": {"entropy": int(seq.entropy), "spawn_key": list(seq.spawn_key)},
            "start": start, "config": m.config, "evmd_version": __version__,
            "created": _now()}


def resolve_prepared(campaign, stored: str) -> str:
    p = Path(stored).expanduser()
    return str(p if p.is_absolute() else (Path(campaign) / p).resolve())


def _run_config(campaign: Path, rec: dict) -> Config:
    cfg = Config.from_dict(rec["config"])
    start = rec.get("start", {})
    if "prepared" in start:
        spec = read_spec(campaign)  # its path may have been edited after a move
        path = resolve_prepared(campaign, spec.prepared)
        cfg = cfg.replace(system={"initial": str(prepared_file(path)),
                                  "member": int(start["member"])})
    return cfg


# ----------------------------------------------------------------------------- member status
def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` of this host runs (a zombie, dead but not reaped, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except (OSError, IndexError):
        return True


def _running(d: Path) -> bool:
    for p in d.glob(RUNNING_GLOB):
        try:
            info = read_json(p)
            age = _time.time() - p.stat().st_mtime
        except (OSError, ValueError):
            continue
        if age < STALE_SECONDS and (info.get("host") != socket.gethostname()
                                    or _pid_alive(int(info.get("pid", -1)))):
            return True
    return False


def run_complete(d: Path) -> bool:
    """Whether DIR/run.h5 is a complete run (reads only its attributes)."""
    import h5py

    p = d / "run.h5"
    if not p.exists():
        return False
    try:
        with h5py.File(p, "r") as h5:
            return bool(h5.attrs.get("complete", False))
    except OSError:
        return False


def member_status(d: Path) -> str:
    """done | running | failed | pending (resumable or not started), from the files only."""
    if (d / SUMMARY_FILE).exists() or run_complete(d):
        return "done"
    if _running(d):
        return "running"
    if (d / ERROR_FILE).exists():
        return "failed"
    return "pending"


# ----------------------------------------------------------------------------- the task
_WARM = {"done": False}


def warm(config: dict | None = None) -> float:
    """Compile (or load from numba's cache) the event loop in this process, once: a tiny
    system with the campaign's dynamics runs for a moment. Returns the seconds it took."""
    if _WARM["done"]:
        return 0.0
    t0 = _time.perf_counter()
    from evmd.simulation import Simulation
    try:
        cfg = Config.from_dict(config or {})
        small = cfg.replace(system={"n": 40, "packing_fraction": min(cfg.system.packing_fraction,
                                                                     0.3),
                                    "initial": "", "member": 0},
                            run={"duration": 0.01, "equilibration": 0.0})
        sim = Simulation(small, seed=0)
        sim.run(duration=0.01)
    except Exception:  # noqa: BLE001 - warming is an optimisation; the member reports errors
        pass
    _WARM["done"] = True
    return _time.perf_counter() - t0


class _Heartbeat:
    """running.HOST.PID.json in a member directory, refreshed every HEARTBEAT_SECONDS while
    this process works on the member (`evmd campaign status` counts it as running); removed
    at the end. One file per process: a process refused by the run lock removes only its own."""

    def __init__(self, d: Path):
        self.path = d / f"running.{socket.gethostname()}.{os.getpid()}.json"
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, daemon=True)

    def __enter__(self):
        write_json_atomic(self.path, {"host": socket.gethostname(), "pid": os.getpid(),
                                      "started": _now()})
        self._thread.start()
        return self

    def _beat(self):
        while not self._stop.wait(HEARTBEAT_SECONDS):
            with contextlib.suppress(OSError):
                os.utime(self.path)

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(timeout=5)
        with contextlib.suppress(OSError):
            self.path.unlink()


def _summary_of(d: Path) -> dict:
    from evmd.analysis.summary import summarize
    from evmd.io.runfile import RunData

    s = d / SUMMARY_FILE
    if s.exists():
        with contextlib.suppress(OSError, ValueError):
            return read_json(s)["summary"]
    summary = _clean(summarize(RunData(d)))
    write_json_atomic(s, {"summary": summary, "evmd_version": __version__, "written": _now()})
    return summary


def run_member(campaign, mid: str, quiet: bool = True) -> dict:
    """Bring member ``mid`` of the campaign in directory ``campaign`` to its end: complete ->
    its summary; a checkpoint -> resume; else run. Idempotent and safe to call from any
    process or machine that sees the directory (this is what every engine calls).

    Returns {"id", "status": "done" | "failed" | "busy", "summary" or "error", "action"}:
    "busy" when another process holds the member's run lock (it is not started twice). A
    failure writes error.json (message, traceback, grid point) and is returned, not raised."""
    from evmd.io.runfile import RunData
    from evmd.jobs.run import RunBusyError, resume, run

    campaign = Path(campaign)
    d = member_dir(campaign, mid)
    try:
        rec = read_json(d / MEMBER_FILE)
    except (OSError, ValueError) as exc:
        raise CampaignError(f"member {mid!r} of {campaign}: {d / MEMBER_FILE} cannot be read "
                            f"({exc}); is it a member of this campaign?") from None
    action = "read"
    try:
        if (d / SUMMARY_FILE).exists() or run_complete(d):
            return {"id": mid, "status": "done", "action": action, "summary": _summary_of(d)}
        warm(rec["config"])
        with _Heartbeat(d):
            if (d / "run.h5").exists() and RunData(d).has_checkpoint:
                action = "resume"
                resume(d, quiet=quiet)
            else:
                action = "run"
                cfg = _run_config(campaign, rec)
                run(cfg, d, seed=member_seed(rec["root_seed"], rec["member"]), quiet=quiet,
                    overwrite=(d / "run.h5").exists())  # a run.h5 without checkpoint: nothing
        summary = _summary_of(d)
        if (d / ERROR_FILE).exists():  # kept as history, no longer counts as a failure
            os.replace(d / ERROR_FILE, d / f"error.resolved.{int(_time.time())}.json")
        return {"id": mid, "status": "done", "action": action, "summary": summary}
    except RunBusyError as exc:
        return {"id": mid, "status": "busy", "action": action, "error": str(exc)}
    except Exception as exc:  # noqa: BLE001 - reported per member; the others go on
        err = {"id": mid, "point": rec.get("point"), "member": rec.get("member"),
               "action": action, "type": type(exc).__name__, "message": str(exc),
               "traceback": traceback.format_exc(), "host": socket.gethostname(),
               "pid": os.getpid(), "evmd_version": __version__, "time": _now()}
        with contextlib.suppress(OSError):
            write_json_atomic(d / ERROR_FILE, _clean(err))
        return {"id": mid, "status": "failed", "action": action,
                "error": f"{type(exc).__name__}: {exc}"}


def record_failure(campaign, mid: str, message: str) -> None:
    """error.json for a member whose task never returned (its worker died every time)."""
    d = member_dir(campaign, mid)
    rec = {}
    with contextlib.suppress(OSError, ValueError):
        rec = read_json(d / MEMBER_FILE)
    write_json_atomic(d / ERROR_FILE, {"id": mid, "point": rec.get("point"),
                                       "member": rec.get("member"), "type": "WorkerLost",
                                       "message": message, "traceback": "",
                                       "evmd_version": __version__, "time": _now()})


def warn(msg: str) -> None:
    print(f"evmd: warning: {msg}", file=sys.stderr)
