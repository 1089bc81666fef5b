"""A campaign's runs on a Dask cluster (the ``dask`` engine): its client, the workers' check, the
runs batched into tasks, their results fetched and the logs that come back written, and a stop."""

from __future__ import annotations

import collections
import contextlib
import importlib.util
import threading
from pathlib import Path
from typing import NamedTuple

from .. import provenance
from ..errors import ArmcosimError
from . import dask_workers, malloc_thresholds
from . import signals as campaign_signals
from .local_pool import main_left_out
from .runs import ATTEMPT_TOPIC, run_shipped_tasks, stop_event_name


class ClusterLost(ArmcosimError):
    """The Dask scheduler went away mid-campaign: the runs it had not returned never ran, as far as
    the tables know (none is recorded as failed), and the same command again runs them."""


SCHEDULER_TIMEOUT = 10  # s: how long a campaign waits for the scheduler at --scheduler to answer


# a LocalCluster's workers are started without what only a dashboard would show: the sampling
# profiler (a stack walk every 10 ms) and the system monitor's frequent samples; and without the
# nanny's fixed malloc trim threshold (malloc_thresholds: 35-50 % of a run's CPU), which the
# nanny would also have written into this process's own environment, for a local pool's workers
LOCAL_CLUSTER_CONFIG = {"distributed.worker.profile.enabled": False,
                        "distributed.admin.system-monitor.interval": "5s",
                        "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


def workers_ready(client, progress, wait: float, local: bool = False) -> None:
    """At least one worker, every one running this client's armcosim; the dashboard's link said.

    A scheduler that scales from zero gets ``wait`` seconds for a first worker. A worker whose
    armcosim code differs from the client's (another version, another checkout) would fail its
    runs with whatever the difference breaks: it is refused before any run, naming both."""

    if not client.scheduler_info().get("workers"):
        progress(f"waiting up to {wait:g} s for a worker to join {client.scheduler.address}")
        try:
            client.wait_for_workers(1, timeout=wait)
        except (TimeoutError, OSError):
            raise ArmcosimError(f"--scheduler {client.scheduler.address}: no worker joined within {wait:g} s "
                                "(--worker-timeout)") from None
    mine = provenance.identity()
    try:
        theirs = client.run(provenance.identity)
    except Exception as exc:  # noqa: BLE001 - a worker without armcosim at all, say
        raise ArmcosimError(f"the Dask workers cannot report their armcosim ({type(exc).__name__}: "
                            f"{' '.join(str(exc).split())[:160]}): install armcosim on every worker") from None
    for worker, found in sorted(theirs.items()):
        if found["code"] != mine["code"]:
            raise ArmcosimError(f"worker {worker} runs {found['line']} (code {found['code'][:12]}) but this client "
                                f"runs {mine['line']} (code {mine['code'][:12]}): install the same armcosim on every "
                                "worker")
    link = getattr(client, "dashboard_link", None)
    # a LocalCluster's scheduler is this process: its dashboard's pages need bokeh here
    shown = not local or importlib.util.find_spec("bokeh") is not None
    if link and shown and client.scheduler_info().get("services", {}).get("dashboard"):
        progress(f"Dask dashboard: {link}")


class _Dask(NamedTuple):
    """The campaign's Dask client, the LocalCluster it made (or None), and whether it made the
    client (one the caller passed in is the caller's to close)."""

    client: object
    cluster: object | None
    owned: bool = True


def close_dask(dask: _Dask) -> None:
    if dask.owned:
        dask.client.close()
    if dask.cluster is not None:
        dask.cluster.close()


def _answering_client(scheduler: str):
    """A client of the scheduler at ``scheduler``, or one line within about SCHEDULER_TIMEOUT s.

    Client's own timeout covers the TCP connect only: a port that accepts and never answers (the
    dashboard's, by mistake, or a hung scheduler) kept the handshake waiting for good. The client
    is made in a thread and waited for; one that has not answered by then is given up (its
    thread is a daemon and waits on, harmless, until the process ends)."""
    from dask.distributed import Client

    made: dict = {}

    def connect() -> None:
        try:
            made["client"] = Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT}s")
        except Exception as exc:  # noqa: BLE001 - reported below, in the caller's thread
            made["error"] = exc

    thread = threading.Thread(target=connect, name="armcosim-scheduler-connect", daemon=True)
    thread.start()
    thread.join(SCHEDULER_TIMEOUT + 2)
    if thread.is_alive():
        raise ArmcosimError(f"--scheduler {scheduler}: the port accepted the connection but no Dask scheduler "
                            f"answered within {SCHEDULER_TIMEOUT} s (a dashboard port, or a hung scheduler?)")
    if "error" in made:
        exc = made["error"]
        if isinstance(exc, TypeError) and "ssl_context" in str(exc):  # tls:// without Dask's TLS settings
            raise ArmcosimError(f"--scheduler {scheduler}: TLS needs Dask's TLS settings (distributed.comm.tls: "
                                "ca-file, client.cert, client.key; e.g. DASK_DISTRIBUTED__COMM__TLS__CA_FILE=...), or "
                                "pass run_campaign a Client made with a distributed.Security") from None
        if isinstance(exc, (OSError, ValueError)):  # TimeoutError is an OSError; a malformed address a ValueError
            raise ArmcosimError(f"--scheduler {scheduler}: no Dask scheduler answered within {SCHEDULER_TIMEOUT} s "
                                f"({type(exc).__name__}: {' '.join(str(exc).split())[:160]})") from None
        raise exc
    return made["client"]


def dask_client(workers: int, scheduler) -> _Dask:
    """A client of the scheduler at ``scheduler`` (an address), the caller's own ``Client``, a
    client of the caller's cluster object, or of a new LocalCluster."""
    from dask.distributed import Client, LocalCluster

    if isinstance(scheduler, Client):
        return _Dask(scheduler, None, owned=False)
    if scheduler is not None and not isinstance(scheduler, str):  # a cluster object (LocalCluster, a deployment's)
        if not hasattr(scheduler, "scheduler_address"):
            raise ArmcosimError(f"scheduler = {type(scheduler).__name__}: give an address, a distributed.Client "
                                "or a Dask cluster object")
        return _Dask(Client(scheduler), None)
    if scheduler:
        return _Dask(_answering_client(scheduler), None)
    import dask

    # no dashboard, so nothing shows what the workers' sampling profiler and system monitor record;
    # both cost the runs CPU on every worker (benchmarks/bench_local_cluster_config.py)
    from ..filesystem import scratch

    # its workers' spill and lock files go in this process's scratch folder, removed with it (not
    # a dask-scratch-space left in the temp folder)
    with dask.config.set({**LOCAL_CLUSTER_CONFIG, "temporary-directory": str(scratch.folder() / "dask")}):
        # the workers leave SIGINT/SIGTERM to the campaign (campaign_signals): the whole process group
        # gets Ctrl-C, and a worker that died of it made the scheduler print its losses; and they run
        # with glibc's malloc thresholds widened from their start, as a local pool's do (malloc_thresholds)
        with main_left_out():  # its worker processes start here, as a local pool's do (see there)
            # its HTTP server on a free port (None still took 8787, and warned when another
            # campaign or notebook had it)
            cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1, processes=True,
                                   dashboard_address=":0",
                                   preload=[campaign_signals.__name__, malloc_thresholds.__name__])
    return _Dask(Client(cluster), cluster)


def _lost_errors() -> tuple[type[BaseException], ...]:
    """What a future's result raises when the cluster, not the run, failed: the scheduler gone
    (its futures cancelled, its connections closed)."""
    import asyncio
    import concurrent.futures

    from distributed.client import FutureCancelledError
    from distributed.comm.core import CommClosedError

    return (FutureCancelledError, CommClosedError, asyncio.CancelledError, concurrent.futures.CancelledError)


class _Fetched:
    """A Dask task's results (one per run it ran), fetched once, at the first row asked for: straight
    from the worker that holds them where it can be reached (not relayed through the scheduler),
    else through the scheduler; each log that came back as bytes written into ``out_dir``."""

    def __init__(self, future, out_dir: Path, direct: bool = False):
        self.future, self.out_dir, self.direct = future, out_dir, direct
        self._rows: list[dict] | None = None
        self._error: BaseException | None = None

    def _fetched(self):
        from distributed.comm.core import CommClosedError

        if self.direct:
            try:
                return self.future.client.gather(self.future, direct=True)
            except (OSError, CommClosedError):  # the worker cannot be reached from here: the usual way
                pass
        return self.future.result()

    def rows(self) -> list[dict]:
        from ..filesystem.writes import write_bytes

        if self._error is not None:
            raise self._error
        if self._rows is None:
            try:
                results = self._fetched()
            except _lost_errors() as exc:  # the cluster lost it, not the runs: they are not recorded at all
                self._error = ClusterLost(f"{type(exc).__name__}: {' '.join(str(exc).split())[:120]}")
                raise self._error from None
            except Exception as exc:  # the worker died or hit a bug: every run of the task is failed
                self._error = exc
                raise
            for row, data in results:
                if row.get("log") and len(data):  # the bytes, or a uint8 array of them (runs._out_of_band)
                    write_bytes(self.out_dir / row["log"], data)  # whole, or not at all
            self._rows = [row for row, _ in results]
        return self._rows


class _Received:
    """One run's result of a Dask task as the collector wants it: the row, once its log is written
    here, with the number of attempts the cluster made (more than 1 when a worker was lost
    during the run)."""

    def __init__(self, fetched: _Fetched, position: int, attempts: int):
        self.fetched, self.position, self.attempts = fetched, position, max(1, attempts)

    def result(self) -> dict:
        return {**self.fetched.rows()[self.position], "attempts": self.attempts}


MAX_RUNS_PER_TASK = 8  # runs one Dask task runs at most (Dask's cost is per task, not per run)
TASKS_PER_WORKER = 8  # at least as many tasks per worker, where there are runs enough: the last ones spread


def runs_per_task(runs: int, workers: int) -> int:
    """How many runs a Dask task runs: up to MAX_RUNS_PER_TASK, while every worker still gets
    TASKS_PER_WORKER tasks or more (so that the campaign's end is not one worker's long task)."""
    return max(1, min(MAX_RUNS_PER_TASK, runs // (max(1, workers) * TASKS_PER_WORKER)))


DRAIN_SECONDS = 30.0  # s: how long an interrupted campaign waits for the runs on its workers to end


def drain(client, token: str, futures: dict) -> None:
    """After SIGINT: stop the campaign's runs on the workers (its Dask Event, which a run polls
    between blocks and asks once more when it completed), wait up to DRAIN_SECONDS for those the
    workers hold to end (stopped, leaving no log; or completed, to be recorded), cancel the rest.
    Cancelling a running task would leave it running and its result unrecorded: a completed
    run's log in a store that no table names."""
    from distributed import Event
    from distributed import wait as dask_wait

    with contextlib.suppress(Exception):  # a scheduler that is gone takes no message
        Event(stop_event_name(token), client=client).set()
    held: set = set()
    with contextlib.suppress(Exception):
        held = {key for keys in client.processing().values() for key in keys}
    running = [f for f in futures if f.key in held and not f.done()]
    if running:
        with contextlib.suppress(Exception):  # a lost worker or time out: what ended is recorded
            dask_wait(running, timeout=DRAIN_SECONDS)
    client.cancel([f for f in futures if not f.done()])


def run_on_dask(dask, tasks, shipped, out_dir: Path, backend, fmu_kind, store, collect,
                in_place: Path | None) -> bool:
    """Every task on the cluster, shared-nothing: the bundle (FMUs, scenario, its files) goes to
    the workers once, through Dask; each log comes back as bytes and is written into ``out_dir``,
    or the workers write it into ``in_place`` themselves (a LocalCluster's, on this machine).
    SIGINT/SIGTERM stops what has not finished on the cluster (nothing keeps running there to
    write logs no table lists; ``drain``), records what has, and returns True."""
    import uuid

    from dask.distributed import as_completed as dask_completed

    client = dask.client
    attempts: collections.Counter = collections.Counter()  # task index -> attempts announced by workers
    # the scheduler's events reach every client of it: this campaign counts its own runs' only
    token = uuid.uuid4().hex
    tasks = [{**t, "campaign": token} for t in tasks]

    def attempted(event) -> None:
        if event[1].get("campaign") == token:
            attempts.update([event[1]["index"]])

    client.subscribe_topic(ATTEMPT_TOPIC, attempted)
    direct = dask.cluster is None  # a LocalCluster's workers write the logs in place: nothing to fetch
    try:
        with campaign_signals.noted() as stop, dask_workers.campaign_settings(client, token):
            [bundle] = client.scatter([shipped], broadcast=True, hash=False)
            size = runs_per_task(len(tasks), len(client.scheduler_info().get("workers", {})))
            futures = {client.submit(run_shipped_tasks, bundle, tasks[i:i + size], backend, fmu_kind, store,
                                     str(in_place) if in_place else None, pure=False): tasks[i:i + size]
                       for i in range(0, len(tasks), size)}

            def collected(f, label: str) -> None:
                fetched = _Fetched(f, out_dir, direct)
                for position, task in enumerate(futures[f]):
                    collect(task, _Received(fetched, position, attempts[task["index"]]), label)

            finished = dask_completed(list(futures))
            while not stop.is_set() and not finished.is_empty():
                batch = finished.next_batch(block=False)
                if not batch:
                    stop.wait(0.1)
                for f in batch:
                    # collected runs are forgotten at once: the cluster and this client then release
                    # their results (the rows and the logs' bytes), so memory stays flat over a campaign
                    collected(f, "campaign (dask)")
                    del futures[f]
                    f.release()
            if not stop.is_set():
                return False
            finished.clear()
            drain(client, token, futures)
            for f in futures:
                if f.done() and f.status == "finished":
                    collected(f, "campaign (dask, interrupted)")
            return True
    finally:
        # the scheduler stops sending this client the workers' attempt events before the client
        # goes: one sent after (a run starting while the campaign closes) made the scheduler log
        # a CRITICAL "Closed comm" traceback; the messages arrive in order on one stream
        with contextlib.suppress(Exception):  # a scheduler that is gone takes no message
            client.unsubscribe_topic(ATTEMPT_TOPIC)
        close_dask(dask)  # a LocalCluster's workers are gone: none writes into -o any more
