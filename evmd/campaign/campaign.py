"""``Campaign``: make or continue a campaign directory, run its members on a Dask cluster,
report its status and collect its results.

    from evmd.campaign import Campaign
    c = Campaign("camp/", "base.toml", grid={"dynamics.restitution": [0.8, 0.9]}, members=8)
    report = c.run()                  # embedded LocalCluster, one worker per core
    report = c.run(client=my_client)  # or any dask.distributed Client
    rows = c.collect()                # ensemble means +- sem per grid point
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

from evmd import __version__
from evmd.campaign import core
from evmd.campaign.core import CampaignError, Spec
from evmd.config import Config, as_config


@dataclass
class Report:
    """What one ``Campaign.run`` did: counts (done, running, failed, pending) at the end,
    members run / resumed / read in this session, and the failures (id, point, member,
    error)."""

    counts: dict
    actions: dict = field(default_factory=dict)
    failures: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures and self.counts.get("pending", 0) == 0


def _config_differences(old: dict, new: dict) -> list[str]:
    """"section.key: A there, B here" for every key that enters the member id and resolves
    differently in two config dicts (absent: a key the other evmd did not have)."""
    a, b = core._flat(old), core._flat(new)
    out = []
    for k in sorted(set(a) | set(b)):
        if k in ("run.seed", "system.initial", "system.member"):
            continue  # not in the member id
        if k not in a or k not in b or not core._same(a[k], b[k]):
            out.append(f"{k}: {repr(a[k]) if k in a else 'absent'} there, "
                       f"{repr(b[k]) if k in b else 'absent'} here")
    return out


class Campaign:
    """A campaign in directory ``out``.

    out: the campaign directory (made if missing).
    config: base config (Config, dict or TOML path); grid: {"section.key": [values]};
    members: K members per grid point; root_seed: member k runs with
    SeedSequence(root_seed, spawn_key=(k,)); prepared: a prepared set (`evmd prepare`) whose
    state k member k starts from (also taken from the base config's [system] initial).

    With only ``out``, an existing campaign is opened. With arguments and an existing
    campaign, they must describe the same campaign (grid values and members may be added:
    the old members keep their ids and are reused); else CampaignError names the first
    difference. A campaign made by another evmd version gives a warning naming both."""

    def __init__(self, out, config=None, grid: dict | None = None, members: int | None = None,
                 root_seed: int | None = None, prepared=None):
        self.dir = Path(out)
        stored = None
        if (self.dir / core.SPEC_FILE).exists():
            stored = core.read_spec(self.dir)
        elif self.dir.exists() and not self.dir.is_dir():
            raise CampaignError(f"--out = {self.dir} exists and is not a directory")
        elif self.dir.is_dir() and any(self.dir.iterdir()):
            raise CampaignError(f"--out = {self.dir} is a directory that holds no campaign "
                                f"(no {core.SPEC_FILE}) but other files; allowed: a new or "
                                f"empty directory, or a campaign directory")
        given = any(x is not None for x in (config, grid, members, root_seed, prepared))
        if stored is None:
            if members is None:
                raise CampaignError("members is required to make a campaign (--members K)")
            self.spec = self._make_spec(config, grid or {}, members, root_seed or 0, prepared)
            self._new = True
        else:
            if stored.evmd_version != __version__:
                core.warn(f"{self.dir} was made by evmd {stored.evmd_version}, this is evmd "
                          f"{__version__}; its members continue with this version")
            self._check_prepared(stored)
            self._new = False
            self.spec = stored
            if given:
                spec = self._make_spec(
                    stored.config if config is None else config,
                    stored.grid if grid is None else grid,
                    stored.members if members is None else members,
                    stored.root_seed if root_seed is None else root_seed,
                    (core.resolve_prepared(self.dir, stored.prepared) if stored.prepared
                     else None) if prepared is None else prepared)
                diff = spec.differences(stored)
                if diff:
                    raise CampaignError(
                        f"{self.dir} holds a different campaign: {diff[0][1]}; allowed: the "
                        f"same config, root seed and prepared set (grid values and members may "
                        f"be added), or another --out")
                spec.created = stored.created
                spec.prepared = stored.prepared  # as stored (it may have been edited)
                spec.evmd_version = stored.evmd_version
                self._extended = (spec.members > stored.members or any(
                    len(spec.grid[k]) > len(stored.grid[k]) for k in spec.grid))
                if self._extended:
                    self.spec = spec
        self.members = core.members_of(self.spec)
        self._by_id = {m.id: m for m in self.members}
        if stored is not None:
            self._note_foreign_members()

    def _note_foreign_members(self) -> None:
        """Warn of member directories that are not members of this campaign as this evmd
        resolves it: a member id hashes the resolved config, so an evmd with a new config
        key (or another default) gives every member a new id, and the members made before
        are not reused. Says which keys resolve differently, from one of them."""
        mdir = self.dir / core.MEMBERS_DIR
        if not mdir.is_dir():
            return
        foreign = sorted(p for p in mdir.iterdir() if p.is_dir() and p.name not in self._by_id)
        if not foreign:
            return
        what, made = "", "?"
        try:
            rec = core.read_json(foreign[0] / core.MEMBER_FILE)
            made = rec.get("evmd_version", "?")
            ours = next((m for m in self.members if m.point == rec.get("point")
                         and m.member == rec.get("member")), None)
            diff = _config_differences(rec.get("config", {}), ours.config) if ours else []
            if diff:
                what = (f"; their configs resolve differently here: {'; '.join(diff[:3])}"
                        f"{'; ...' if len(diff) > 3 else ''}")
        except (OSError, ValueError, AttributeError):
            pass
        n = len(foreign)
        core.warn(f"{mdir} holds {n} member {'directory' if n == 1 else 'directories'} that "
                  f"are not members of this campaign under this evmd (made by evmd {made})"
                  f"{what}; they are kept, not reused: those members run anew")

    @classmethod
    def open(cls, out) -> "Campaign":
        """An existing campaign (CampaignError if ``out`` holds none)."""
        core.read_spec(out)
        return cls(out)

    # ------------------------------------------------------------------ making
    def _make_spec(self, config, grid, members, root_seed, prepared) -> Spec:
        if isinstance(members, bool) or not isinstance(members, int) or members < 1:
            raise CampaignError(f"members = {members!r} is not allowed; allowed: an integer >= 1")
        if isinstance(root_seed, bool) or not isinstance(root_seed, int) or root_seed < 0:
            raise CampaignError(f"root_seed = {root_seed!r} is not allowed; allowed: an integer "
                                f">= 0")
        grid = core.check_grid(grid)
        cfg = as_config(config).to_dict()
        initial = cfg["system"]["initial"]
        if initial:
            if prepared is not None and Path(core.prepared_file(prepared)).resolve() != \
                    Path(core.prepared_file(initial)).resolve():
                raise CampaignError(f"prepared = {str(prepared)!r} and [system] initial = "
                                    f"{initial!r} given; allowed: one of them")
            prepared = initial
        cfg["system"]["initial"], cfg["system"]["member"] = "", 0
        stored, pid = "", ""
        if prepared is not None:
            pid, present, n = core.prepared_identity(prepared)
            if present < members:
                raise CampaignError(f"prepared set {str(prepared)!r} holds {present} members; "
                                    f"the campaign needs members = {members} (member k starts "
                                    f"from state k): prepare more (`evmd prepare ... --members "
                                    f"{members}` continues the set) or use fewer members")
            path = Path(core.prepared_file(prepared)).resolve()
            for point in (core.grid_points(grid) if grid else [{}]):
                pc = core.point_config(cfg, point)
                self._check_start(pc, path, point)
            try:  # inside the campaign: stored relative, so the campaign moves in one piece
                stored = str(path.relative_to(self.dir.resolve()))
            except ValueError:
                stored = str(path)
        spec = Spec(config=cfg, grid=grid, members=members, root_seed=root_seed,
                    prepared=stored, prepared_id=pid)
        core.members_of(spec)  # every grid point valid before anything is written
        return spec

    @staticmethod
    def _check_start(cfg: Config, path: Path, point: dict) -> None:
        from evmd.init.start import load_start_state

        try:
            load_start_state(cfg.replace(system={"initial": str(path), "member": 0}))
        except CampaignError:
            raise
        except Exception as exc:  # ConfigError naming the first mismatch (N, box, species)
            where = ", ".join(f"{k} = {v!r}" for k, v in point.items())
            raise CampaignError(f"prepared set {str(path)!r} does not fit the campaign"
                                f"{' at ' + where if where else ''}: {exc}") from None

    def _check_prepared(self, spec: Spec) -> None:
        if not spec.prepared_id:
            return
        path = core.resolve_prepared(self.dir, spec.prepared)
        try:
            pid, present, _ = core.prepared_identity(path)
        except CampaignError as exc:
            raise CampaignError(f"{exc} (the prepared set of {self.dir}, `prepared` in "
                                f"{core.SPEC_FILE}: edit it if the set moved)") from None
        if pid != spec.prepared_id:
            raise CampaignError(f"prepared set {path!r} is not the one {self.dir} was made "
                                f"with (its config or root seed differ)")
        if present < spec.members:
            raise CampaignError(f"prepared set {path!r} holds {present} members; the campaign "
                                f"needs {spec.members}")

    def create(self) -> "Campaign":
        """Write campaign.toml and every member's directory with its member.json (only what
        is missing: nothing existing is rewritten but an extended campaign.toml)."""
        self.dir.mkdir(parents=True, exist_ok=True)
        spec_path = self.dir / core.SPEC_FILE
        if self._new or getattr(self, "_extended", False) or not spec_path.exists():
            tmp = spec_path.with_name(f".{core.SPEC_FILE}.{os.getpid()}.tmp")
            tmp.write_text(core._spec_toml(self.spec))
            os.replace(tmp, spec_path)
            self._new = self._extended = False
        for m in self.members:
            d = core.member_dir(self.dir, m.id)
            if not (d / core.MEMBER_FILE).exists():
                d.mkdir(parents=True, exist_ok=True)
                core.write_json_atomic(d / core.MEMBER_FILE, core.member_record(self.spec, m))
        return self

    # ------------------------------------------------------------------ reading
    def member(self, ref) -> core.Member:
        """A member by id, or by its position in the campaign's order (0, 1, ...: for job
        arrays, e.g. $SLURM_ARRAY_TASK_ID)."""
        if isinstance(ref, str) and ref in self._by_id:
            return self._by_id[ref]
        try:
            i = int(ref)
        except (TypeError, ValueError):
            i = None
        if i is not None and 0 <= i < len(self.members) and str(ref).strip().isdigit():
            return self.members[i]
        raise CampaignError(f"member {ref!r} is not in {self.dir}; allowed: a member id "
                            f"(`evmd campaign status {self.dir} --json` lists them) or an index "
                            f"0 <= i < {len(self.members)}")

    def status(self) -> dict:
        """Counts from the files only (whatever engine runs the members, also while they
        run): done, running, failed, pending (resumable: pending with a checkpoint), total,
        points, members per point, and the failures."""
        counts = {"done": 0, "running": 0, "failed": 0, "pending": 0, "resumable": 0}
        failures, ids = [], {}
        for m in self.members:
            d = core.member_dir(self.dir, m.id)
            st = core.member_status(d)
            counts[st] += 1
            ids[m.id] = st
            if st == "pending" and (d / "run.h5").exists():
                counts["resumable"] += 1
            if st == "failed":
                err = {}
                try:
                    err = core.read_json(d / core.ERROR_FILE)
                except (OSError, ValueError):
                    pass
                failures.append({"id": m.id, "point": m.point, "member": m.member,
                                 "error": f"{err.get('type', '?')}: {err.get('message', '?')}"})
        return {"campaign": str(self.dir), **counts, "total": len(self.members),
                "points": len(self.spec.points()), "members_per_point": self.spec.members,
                "evmd_version": self.spec.evmd_version, "failures": failures, "members": ids}

    def write_index(self) -> Path:
        """Rebuild CAMPAIGN/index.json (a cache: id, grid point, member, status per member)."""
        rows = [{"id": m.id, "point": m.point, "member": m.member,
                 "status": core.member_status(core.member_dir(self.dir, m.id))}
                for m in self.members]
        path = self.dir / core.INDEX_FILE
        core.write_json_atomic(path, {"campaign": str(self.dir), "members": rows,
                                      "written": core._now()})
        return path

    # ------------------------------------------------------------------ running
    def run_member(self, ref, quiet: bool = True) -> dict:
        """Run one member in this process (`evmd campaign run-member`): see core.run_member."""
        self.create()
        return core.run_member(self.dir, self.member(ref).id, quiet=quiet)

    def run(self, client=None, workers: int | None = None, scheduler: str | None = None,
            scheduler_file=None, cluster: str | None = None, progress: bool = True,
            stream=None, progress_interval: float = 30.0, retries: int = 2) -> Report:
        """Run every member not yet done on ``client`` (a dask.distributed Client), or on a
        cluster made here: ``scheduler`` address, ``scheduler_file``, ``cluster`` = slurm |
        pbs, else an embedded LocalCluster with ``workers`` single-threaded worker processes
        (default: one per core). Finished members are read, not rerun; members with a
        checkpoint resume. Returns a Report (failures listed; nothing raised for them)."""
        from evmd.campaign import engine
        from evmd.campaign.progress import CampaignProgress

        self.create()
        st = self.status()
        todo = [m.id for m in self.members if st["members"][m.id] != "done"]
        actions = {"read": st["done"], "run": 0, "resume": 0}
        failures = []
        bar = CampaignProgress(len(self.members), st["done"], stream=stream,
                               interval=progress_interval, quiet=not progress)

        def show(results, running, busy):
            done = st["done"] + sum(r["status"] == "done" for r in results.values())
            failed = sum(r["status"] == "failed" for r in results.values())
            bar.update({"done": done, "running": running, "failed": failed,
                        "pending": len(self.members) - done - failed - running})

        try:
            if todo:
                show({}, 0, 0)
                first = self._by_id[todo[0]].config
                if client is None:
                    with engine.connect(workers, scheduler, scheduler_file, cluster) as cl:
                        results = engine.execute(cl, self.dir, todo, first, show,
                                                 retries=retries)
                else:
                    results = engine.execute(client, self.dir, todo, first, show,
                                             retries=retries)
                for mid, r in results.items():
                    key = r.get("action", "run")
                    if r["status"] == "done":
                        actions[key] = actions.get(key, 0) + 1
                    else:
                        m = self._by_id[mid]
                        failures.append({"id": mid, "point": m.point, "member": m.member,
                                         "error": r.get("error", "?")})
        finally:
            bar.close()
            try:
                self.write_index()
            except OSError as exc:
                print(f"evmd: note: {self.dir / core.INDEX_FILE} not written ({exc})",
                      file=sys.stderr)
        counts = {k: v for k, v in self.status().items()
                  if k in ("done", "running", "failed", "pending", "resumable", "total")}
        return Report(counts, actions, failures)

    # ------------------------------------------------------------------ results
    def collect(self, out=None, write: bool = True) -> list[dict]:
        """Ensemble means +- sem per grid point for every summary key (evmd.campaign.results),
        written to CAMPAIGN/results.json and results.csv (or ``out``'s directory)."""
        from evmd.campaign.results import collect

        return collect(self, out=out, write=write)
