"""Where members run: a Dask distributed cluster (embedded LocalCluster by default, an
existing scheduler, or a SLURM/PBS cluster through dask-jobqueue), and the driver loop that
submits one task per member and collects them as they complete.

The engine holds no state of its own: every task is ``core.run_member(campaign, id)``, which
reads and writes only the member's directory, so a lost worker, a killed driver or a second
driver on the same campaign costs at most the work since the member's last checkpoint.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import threading
import time as _time
import uuid
from pathlib import Path

from evmd.campaign import core
from evmd.campaign.core import CampaignError

CONNECT_TIMEOUT = 10.0  # [s] an unreachable scheduler is reported within this
BUSY_RETRY_SECONDS = 10.0  # [s] a member locked by another process is tried again after this
CLUSTERS = ("slurm", "pbs")
KEY_PREFIX = "evmd-member-"
LOG_ENV = "DASK_LOGGING__DISTRIBUTED"
_UNSET = object()


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


class _ExitWithParent:
    """Worker plugin of the embedded cluster: a worker whose parent (the nanny inside the
    driving `evmd campaign run`) is gone exits, instead of running its member on as an
    orphan that holds the member's run lock. The member's run.h5 keeps its last checkpoint."""

    name = "evmd-exit-with-parent"

    def setup(self, worker):
        parent = os.getppid()

        def watch():
            while True:
                _time.sleep(1.0)
                if os.getppid() != parent:
                    os._exit(3)

        threading.Thread(target=watch, daemon=True, name="evmd-parent-watch").start()


def _worker_plugin():
    from distributed import WorkerPlugin

    class ExitWithParent(_ExitWithParent, WorkerPlugin):
        pass

    return ExitWithParent()


def _check_address(address: str) -> str:
    if not re.match(r"^(tcp|tls|ucx|inproc|ws|wss)://[^\s/]+(:\d+)?/?$", address) and \
            not re.match(r"^[\w.\-]+:\d+$", address):
        raise CampaignError(f"--scheduler = {address!r} is not allowed; allowed: a scheduler "
                            f"address such as tcp://HOST:8786")
    return address


def _walltime_seconds(text) -> float | None:
    """[s] of a queue walltime "HH:MM:SS", "MM:SS", "D-HH:MM:SS" or minutes; None if unset."""
    if text in (None, ""):
        return None
    text = str(text)
    days = 0
    if "-" in text:
        d, text = text.split("-", 1)
        days = int(d)
    parts = [float(p) for p in text.split(":")]
    if len(parts) == 1:
        parts = [0.0, parts[0], 0.0]  # SLURM: a bare number is minutes
    while len(parts) < 3:
        parts.insert(0, 0.0)
    h, m, s = parts
    return days * 86400 + h * 3600 + m * 60 + s


def lifetime_options(walltime) -> list[str]:
    """Worker options for a job queue: end each worker (gracefully, its task moved elsewhere)
    well before the job's walltime, staggered so that not all end at once: 90% of the
    walltime minus 2 minutes, staggered by 5% (the KilledWorker trap of dask-jobqueue)."""
    w = _walltime_seconds(walltime)
    if w is None:
        return []
    life = max(60.0, 0.9 * w - 120.0)
    return ["--lifetime", f"{int(life)}s", "--lifetime-stagger", f"{int(0.05 * w)}s"]


def jobqueue_cluster(kind: str, workers: int | None = None):
    """A dask-jobqueue SLURMCluster or PBSCluster configured from its usual yaml
    (~/.config/dask/jobqueue.yaml), with worker lifetimes shorter than the walltime, scaled
    adaptively up to ``workers`` jobs (default: the yaml's, else 10)."""
    if kind not in CLUSTERS:
        raise CampaignError(f"--cluster = {kind!r} is not allowed; allowed: {' | '.join(CLUSTERS)}")
    try:
        import dask
        import dask_jobqueue
    except ImportError:
        raise CampaignError("--cluster needs dask-jobqueue: pip install 'evmd[cluster]' (or "
                            "pip install dask-jobqueue)") from None
    cls = {"slurm": dask_jobqueue.SLURMCluster, "pbs": dask_jobqueue.PBSCluster}[kind]
    section = f"jobqueue.{kind}"
    walltime = dask.config.get(f"{section}.walltime", None)
    extra = list(dask.config.get(f"{section}.worker-extra-args", None) or [])
    if "--lifetime" not in extra:
        extra += lifetime_options(walltime)
    cluster = cls(worker_extra_args=extra)
    cluster.adapt(minimum_jobs=1, maximum_jobs=int(workers or 10))
    return cluster


@contextlib.contextmanager
def connect(workers: int | None = None, scheduler: str | None = None,
            scheduler_file=None, cluster: str | None = None):
    """A dask.distributed Client: an existing scheduler (``scheduler`` address or
    ``scheduler_file``), a job-queue cluster (``cluster`` = slurm | pbs), or by default an
    embedded LocalCluster with ``workers`` (default: one per core) single-threaded worker
    processes. Closed (and an embedded cluster shut down) on exit."""
    from distributed import Client, LocalCluster

    chosen = [n for n, v in (("--scheduler", scheduler), ("--scheduler-file", scheduler_file),
                             ("--cluster", cluster)) if v]
    if len(chosen) > 1:
        raise CampaignError(f"{' and '.join(chosen)} given; allowed: one of them")
    if workers is not None and (isinstance(workers, bool) or int(workers) < 1):
        raise CampaignError(f"--workers = {workers!r} is not allowed; allowed: an integer >= 1")
    if workers is not None and (scheduler or scheduler_file):
        raise CampaignError(f"--workers = {workers} and {chosen[0]} given; allowed: one of "
                            f"them (an existing cluster has its own workers)")
    owned = None
    saved_env = _UNSET
    if scheduler or scheduler_file:
        what = (f"--scheduler = {scheduler}" if scheduler else f"--scheduler-file = "
                                                                f"{scheduler_file}")
        if scheduler:
            _check_address(scheduler)
        elif not Path(scheduler_file).is_file():
            raise CampaignError(f"--scheduler-file = {scheduler_file} does not exist; allowed: "
                                f"the file a scheduler wrote (dask scheduler --scheduler-file)")
        try:
            kw = ({"address": scheduler} if scheduler else
                  {"scheduler_file": str(scheduler_file)})
            client = Client(timeout=f"{CONNECT_TIMEOUT}s", **kw)
        except (OSError, TimeoutError, ValueError) as exc:
            raise CampaignError(f"{what}: no Dask scheduler answered within "
                                f"{CONNECT_TIMEOUT:g} s ({type(exc).__name__}: {exc}); start "
                                f"one (`dask scheduler`) or check the address") from None
    elif cluster:
        owned = jobqueue_cluster(cluster, workers)
        client = Client(owned)
    else:
        n = int(workers or default_workers())
        # worker processes (also ones restarted later) inherit this: no INFO lines about
        # closed connections at shutdown or after a lost worker
        saved_env = os.environ.get(LOG_ENV)
        os.environ[LOG_ENV] = os.environ.get(LOG_ENV, "error")
        owned = LocalCluster(host="127.0.0.1", n_workers=n, threads_per_worker=1, processes=True,
                             dashboard_address=":0", silence_logs=logging.ERROR)
        client = Client(owned)
        client.register_plugin(_worker_plugin())
    try:
        yield client
    finally:
        if owned is not None:  # the cluster first: workers end before their scheduler
            with contextlib.suppress(Exception):
                owned.close()
        with contextlib.suppress(Exception):
            client.close()
        if saved_env is not _UNSET:
            if saved_env is None:
                os.environ.pop(LOG_ENV, None)
            else:
                os.environ[LOG_ENV] = saved_env


def running_members(client) -> int:
    """Members being computed on some worker now (asks the scheduler)."""
    try:
        proc = client.processing()
    except Exception:  # noqa: BLE001 - progress only
        return 0
    return sum(1 for keys in proc.values() for k in keys if str(k).startswith(KEY_PREFIX))


def execute(client, campaign, ids, first_config=None, progress=None, retries: int = 2,
            busy_retry: float = BUSY_RETRY_SECONDS, on_result=None) -> dict:
    """Run the members ``ids`` of ``campaign`` on ``client``: one task per member (with
    ``retries`` for errors escaping the task; a lost worker is retried by the scheduler),
    results taken as they complete, a member locked by another process tried again after
    ``busy_retry`` s. Returns {id: result dict of core.run_member}."""
    from distributed import as_completed

    campaign = str(Path(campaign).resolve())
    token = uuid.uuid4().hex[:8]
    warm_futures = []
    with contextlib.suppress(Exception):
        for addr in client.scheduler_info()["workers"]:
            warm_futures.append(client.submit(core.warm, first_config, workers=[addr],
                                              allow_other_workers=False, pure=False,
                                              priority=10, key=f"evmd-warm-{token}-{addr}"))

    def submit(mid, attempt=0):
        return client.submit(core.run_member, campaign, mid, pure=False, retries=retries,
                             key=f"{KEY_PREFIX}{mid}-{token}-{attempt}")

    futures = {}
    for mid in ids:
        futures[submit(mid)] = mid
    queue = as_completed(list(futures))
    results = {}
    later = []  # (due time, id, attempt) of busy members
    attempts = {}
    try:
        _collect(client, campaign, queue, futures, results, later, attempts, ids, submit,
                 progress, busy_retry, on_result)
    except BaseException:  # Ctrl-C, a lost scheduler: stop what is queued (running members
        with contextlib.suppress(Exception):  # of a cluster made elsewhere finish on it)
            client.cancel(list(futures))
        raise
    finally:
        for f in warm_futures:
            f.release()
    return results


def _collect(client, campaign, queue, futures, results, later, attempts, ids, submit,
             progress, busy_retry, on_result):
    """The driver loop of execute: results as they complete, busy members again later."""
    last = 0.0
    while len(results) < len(ids):
        now = _time.monotonic()
        for item in [x for x in later if x[0] <= now]:
            later.remove(item)
            f = submit(item[1], item[2])
            futures[f] = item[1]
            queue.add(f)
        batch = queue.next_batch(block=False) if queue.has_ready() else []
        for f in batch:
            mid = futures.pop(f)
            res = _result(f, campaign, mid)
            if res["status"] == "busy":
                attempts[mid] = attempts.get(mid, 0) + 1
                later.append((_time.monotonic() + busy_retry, mid, attempts[mid]))
            else:
                results[mid] = res
                if on_result is not None:
                    on_result(res)
            f.release()
        if progress is not None and (batch or now - last >= 1.0):
            last = now
            progress(results, running_members(client), len(later))
        if not batch:
            _time.sleep(0.1)


def _result(future, campaign, mid) -> dict:
    status = future.status
    if status == "finished":
        return future.result()
    if status == "cancelled":
        return {"id": mid, "status": "failed", "action": "cancelled",
                "error": "the task was cancelled"}
    exc = future.exception()
    name = type(exc).__name__
    if name == "KilledWorker":
        msg = (f"the worker running this member died repeatedly ({exc}); out of memory, or a "
               f"job killed at its walltime? run.h5 holds the last checkpoint")
    else:
        msg = f"{name}: {exc}"
    with contextlib.suppress(OSError):
        core.record_failure(campaign, mid, msg)
    return {"id": mid, "status": "failed", "action": "lost", "error": msg}
