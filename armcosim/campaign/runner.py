"""Test campaigns: parameter sweeps × Monte Carlo seeds, one MCAP per run and a results table.

Engines: ``local`` (a process pool on this machine, the default) and ``dask`` (dask.distributed:
a LocalCluster, or any running scheduler given by address, so the same campaign spreads over a
cluster). Every run is independent and reproducible from (scenario, parameters, seed).
"""

from __future__ import annotations

import collections
import contextlib
import csv
import importlib.util
import itertools
import json
import math
import multiprocessing
import os
import queue
import socket
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import NamedTuple

from .. import provenance
from ..builder import folder as fmu_folder
from ..builder.native import scenario_fmus
from ..display.progress import CampaignStatus
from ..errors import ArmcosimError
from ..filesystem.writes import replacing, write_text
from ..fmus.catalogue import override_problems
from ..mcaplog import partial_name
from . import dask_workers, journal, malloc_thresholds, stores
from . import signals as campaign_signals

# workers start as fresh interpreters: forking a process that already runs threads (BLAS, Dask,
# libcosim) can deadlock, and Python 3.14 no longer forks by default either
_CONTEXT = multiprocessing.get_context("spawn")
# each pythonfmu instantiation leaves some memory behind in its process (their binary re-executes
# the slave script): where a campaign runs the pythonfmu kind, the local pool is replaced after this
# many runs per worker, so memory stays bounded. Not by ProcessPoolExecutor's max_tasks_per_child:
# on Python 3.11-3.14 its pool deadlocks for good once a worker retires (CPython gh-115634)
RUNS_PER_WORKER = 50
ATTEMPT_TOPIC = "armcosim-attempt"  # the Dask event each run attempt on a worker logs


class CampaignInterrupted(RuntimeError):
    """SIGINT or SIGTERM stopped a campaign; the runs done (and those in flight) are in its tables."""


class ClusterLost(ArmcosimError):
    """The Dask scheduler went away mid-campaign: the runs it had not returned never ran, as far as
    the tables know (none is recorded as failed), and the same command again runs them."""


def parse_sweep(items: list[str] | None) -> dict[str, list]:
    """``--sweep fmu.param=v1,v2`` items as {'fmu.param': [v1, v2]}, each value typed as the command line types it;
    a malformed item is one line."""
    from ..fmus.catalogue import parse_value, split_assignment

    out = {}
    for item in items or []:
        key, values = split_assignment("--sweep", item, "fmu.parameter=v1,v2,...")
        if key in out:
            raise ArmcosimError(f"--sweep {item!r}: {key} is swept twice; give all its values in one --sweep")
        if not values.strip():
            raise ArmcosimError(f"--sweep {item!r}: no values; use fmu.parameter=v1,v2,...")
        out[key] = [parse_value(v) for v in values.split(",")]
    return out


MEMORY_JUDGED_STEPS = 200_000  # a run this long or shorter is judged from memory (≈ 50 MB of Fig. 10)
WORKER_TIMEOUT = 60.0  # s: how long a campaign waits for a first worker to join its scheduler
MAX_WORKERS = 1024  # processes of a local pool or LocalCluster; more on one machine is surely a mistake


def points(sweep: dict[str, list], monte_carlo: int, base_seed: int) -> list[dict]:
    """The campaign's runs: every combination of the sweep, each run ``monte_carlo`` times with the
    seeds base_seed, base_seed + 1, ... (the first with the scenario's own)."""
    if isinstance(monte_carlo, bool) or not isinstance(monte_carlo, int) or monte_carlo < 1:
        raise ArmcosimError(f"--monte-carlo {monte_carlo!r}: must be an integer >= 1")
    keys = list(sweep)
    combos = list(itertools.product(*[sweep[k] for k in keys])) if keys else [()]
    out = []
    for i, combo in enumerate(combos):
        for j in range(monte_carlo):
            out.append({"index": len(out), "point": i, "seed": base_seed + j,
                        "parameters": dict(zip(keys, combo, strict=True))})
    return out


# in a worker process: the scenario each campaign's runs run, by its file (loading and checking a
# scenario took a quarter of a short run's cost, in every run). A local pool's workers are given
# the one the campaign checked; a Dask worker loads its bundle's once (a bundle's files never change)
_CAMPAIGN_SCENARIOS: dict[str, object] = {}


def _start_local_worker(scenario_path: str, sc) -> None:
    """A local pool's worker starts: SIGINT and SIGTERM are the campaign's, and its scenario is
    the one the campaign loaded and checked (each run applies its duration and log to it)."""
    campaign_signals.leave_signals()
    malloc_thresholds.widen(always=True)  # its own process: from the first run on, whatever its environment says
    _CAMPAIGN_SCENARIOS.clear()
    _CAMPAIGN_SCENARIOS[scenario_path] = sc


def _campaign_scenario(scenario_path: str):
    """The scenario at ``scenario_path`` as this worker's campaign runs it, loaded once."""
    if scenario_path not in _CAMPAIGN_SCENARIOS:
        from .. import scenario

        _CAMPAIGN_SCENARIOS[scenario_path] = scenario.load(scenario_path, check_parameters=False)  # run checks values
    return _CAMPAIGN_SCENARIOS[scenario_path]


def run_one(scenario_path: str, task: dict, out_dir: str, fmu_dir: str, backend: str = "fmu",
            fmu_kind: str | None = None, store: str | None = None, build: bool = True) -> dict:
    """One campaign run on this machine's disk (a local worker process); its log into ``out_dir``,
    or into ``store`` when one is given. ``build`` False: the FMUs in ``fmu_dir`` are the ones the
    campaign built before its first run (no staleness check per run: 10 ms of a 40-s run)."""
    from .. import scenario

    sc = scenario.with_kind(_campaign_scenario(scenario_path), fmu_kind)
    sc = scenario.with_log(scenario.with_duration(sc, task.get("duration")), task.get("log"))
    return _run_into(sc, task, fmu_dir, backend, build=build, out_dir=out_dir, store=store)[0]


def _run_into(sc, task: dict, fmu_dir: str, backend: str, build: bool, out_dir: str | None,
              store: str | None, stop_when: CampaignStop | None = None) -> tuple[dict, bytes]:
    """Run and judge one task with its log written where it belongs: in place into a folder of
    this machine (``out_dir``, or a store on the local file system), else (a remote store, or no
    folder at all) into a scratch folder first, then copied to the store or handed back as the
    bytes, for the client to write. The row, and those bytes (empty when the log is in place)."""
    folder = stores.local_folder(store) if store is not None else out_dir
    if folder is not None:
        row = _run_and_judge(sc, task, folder, fmu_dir, backend, build, stop_when)
        if store is not None and row.get("log"):
            row["log"] = stores.url(store, row["log"])
        return row, b""
    row, data = _run_in_scratch(sc, task, fmu_dir, backend, build, stop_when)
    if store is not None and row.get("log"):
        row["log"], data = stores.write(store, row["log"], data), b""
    return row, data


def run_shipped(bundle, task: dict, backend: str = "fmu", fmu_kind: str | None = None,
                store: str | None = None, out_dir: str | None = None) -> tuple[dict, bytes]:
    """One campaign run on a worker that shares no disk with the client: from the bundle's bytes
    only (unpacked once per worker), into a scratch folder; the log comes back as bytes, or goes
    straight into ``store`` when one is given (then no bytes come back). A LocalCluster's workers
    are the client's own machine: they are given ``out_dir`` and write the log there in place,
    as local workers do."""
    return run_shipped_tasks(bundle, [task], backend, fmu_kind, store, out_dir)[0]


def run_shipped_tasks(bundle, tasks: list[dict], backend: str = "fmu", fmu_kind: str | None = None,
                      store: str | None = None, out_dir: str | None = None) -> list[tuple[dict, bytes]]:
    """Several runs in one Dask task, one after the other, as ``run_shipped`` runs one: Dask's
    cost is per task (its messages, the result's fetch and release), not per run. Every run's
    attempt is announced as it starts; once the campaign is stopped, the runs not started yet
    come back as stopped (not run)."""
    from .. import scenario
    from . import shipping

    worker, stop_when = None, None
    try:
        from distributed import get_worker

        worker = get_worker()
        token = tasks[0].get("campaign") if tasks else None
        stop_when = CampaignStop(token) if token else None
    except (ImportError, ValueError):  # not on a Dask worker
        pass
    path, fmus = shipping.unpacked(bundle)
    base = scenario.with_kind(_campaign_scenario(str(path)), fmu_kind)  # a bundle's path: its content's
    results = []
    for task in tasks:
        if stop_when is not None and stop_when():
            results.append(({"index": task["index"], "stopped": True}, b""))
            continue
        if worker is not None:  # every attempt is announced, so the client can count the retries after a lost worker
            worker.log_event(ATTEMPT_TOPIC, {"index": task["index"], "campaign": task.get("campaign"),
                                             "host": socket.gethostname(), "worker": worker.address})
        sc = scenario.with_log(scenario.with_duration(base, task.get("duration")), task.get("log"))
        results.append(_run_into(sc, task, str(fmus), backend, build=False, out_dir=out_dir, store=store,
                                 stop_when=stop_when))
    return results


STOP_POLL = 0.25  # s: how often a run on a worker asks whether its campaign was stopped


def stop_event_name(token: str) -> str:
    """The Dask Event a campaign sets to stop its runs on the workers (one per campaign token)."""
    return f"armcosim-stop-{token}"


class CampaignStop:
    """On a Dask worker: whether the campaign ``token`` was stopped (a Dask Event the client sets on
    SIGINT), so that a run already on a worker stops too (Dask cannot cancel a task that is
    running). Called between blocks it asks at most every STOP_POLL s; ``final()`` asks now, once a
    run has completed, so a run that ended between two polls after the stop leaves no log that no
    table names. A scheduler that does not answer stops nothing."""

    def __init__(self, token: str):
        from distributed import Event

        self._event = Event(stop_event_name(token))
        self._asked_at, self._set = -math.inf, False

    def _ask(self) -> bool:
        self._asked_at = time.monotonic()
        try:
            self._set = bool(self._event.is_set())
        except Exception:  # noqa: BLE001 - the scheduler gone: the run goes on, the client decides
            self._set = False
        return self._set

    def __call__(self) -> bool:
        if not self._set and time.monotonic() - self._asked_at >= STOP_POLL:
            self._ask()
        return self._set

    def final(self) -> bool:
        """Asked once more when a run completes, unthrottled: a stop set since the last poll still removes the run's
        log."""
        return self._set or self._ask()


def _run_in_scratch(sc, task: dict, fmu_dir: str, backend: str, build: bool,
                    stop_when: CampaignStop | None = None) -> tuple[dict, bytes]:
    """Run and judge one task in a folder of its own that is removed after: the row and the log's
    bytes (empty when there is no log), for a store or for the client."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="armcosim-run-") as out:
        row = _run_and_judge(sc, task, out, fmu_dir, backend, build, stop_when)
        return row, (Path(out) / row["log"]).read_bytes() if row.get("log") else b""


def log_name(scenario_name: str, index: int) -> str:
    """The file name of a campaign run's log."""
    return f"{scenario_name}_{index:04d}.mcap"


def _run_and_judge(sc, task: dict, out_dir: str, fmu_dir: str, backend: str, build: bool,
                   stop_when: CampaignStop | None = None) -> dict:
    """Run one task and judge its log as ``armcosim check`` would: the results row. A run that
    ``stop_when`` stopped (its campaign was interrupted) leaves no log, and its row says
    ``stopped``: the campaign records no row of it."""
    from ..cosim import master
    from ..evaluation.check import run_checks
    from ..evaluation.metrics import phase_stats
    from ..mcaplog import MemoryLog, read_log

    name = log_name(sc.name, task["index"])
    # judged from what the run logged, kept in memory (reading the log back took as long as the
    # run's stepping); a long run is read back instead, so memory stays bounded
    memory = MemoryLog(Path(out_dir) / name, sc.steps) if sc.steps <= MEMORY_JUDGED_STEPS else None
    row = {"index": task["index"], "point": task["point"], "seed": task["seed"], **task["parameters"],
           "scenario": sc.name, "host": socket.gethostname(), "armcosim": provenance.version_line(), "attempts": 1}
    try:
        res = master.run(sc, out_dir, fmu_dir, seed=task["seed"], parameters=task["parameters"], log_name=name,
                         backend=backend, build=build, layout=False,  # one layout per run would be 1000s of files
                         observers=[memory] if memory is not None else None,
                         step_times=False,  # beside other workers a step's wall time says little; 12 % of a log
                         stop_when=stop_when)
    except ArmcosimError as exc:
        return {**row, "completed": False, "diagnosis": str(exc), "log": "", "checks_passed": False,
                "checks_failed": "run refused"}
    except OSError as exc:  # its log could not be written (a full or read-only disk): what there is, is kept
        kept = (Path(out_dir) / name).is_file()
        return {**row, "completed": False, "diagnosis": f"{exc.strerror or exc}: {exc.filename or ''}".strip(": "),
                "log": name if kept else "", "checks_passed": False, "checks_failed": "log not written"}
    if stop_when is not None and (stop_when() if res.interrupted else stop_when.final()):
        res.log_path.unlink(missing_ok=True)  # its campaign stopped it: no table will name this log
        return {**row, "stopped": True, "completed": False, "diagnosis": res.diagnosis or "", "log": ""}
    row.update({"completed": res.completed, "diagnosis": res.diagnosis or "", "log": name,
                "wall (s)": round(res.wall_seconds, 3),  # the run as a whole: FMUs loaded, stepped, logged
                "stepping (s)": round(res.loop_seconds, 4)})  # the stepping loop with its log's blocks
    log = memory.run_log() if memory is not None and memory.closed else read_log(res.log_path)
    checks = run_checks(log)  # the scenario's [checks], as `armcosim check` judges the log
    row["checks_passed"] = all(c.passed for c in checks)
    row["checks_failed"] = "; ".join(c.name for c in checks if not c.passed)
    for c in checks:  # each check's verdict, and its value in its unit
        row[f"check[{c.name}]"] = c.passed
        if c.unit:
            row[f"check[{c.name}] ({c.unit})"] = c.value
            if math.isfinite(c.limit):  # what the figures draw as the check's line
                row[f"check[{c.name}] limit ({c.unit})"] = c.limit
    if res.steps:  # a run refused at its start (a bad parameter) has no samples to judge
        for st in phase_stats(log):
            row[f"max_error[{st.name}] (rad)"] = st.max_error
            row[f"rms_error[{st.name}] (rad)"] = st.rms_error
    return row


def _checked_engine(engine: str | None, scheduler, workers, worker_timeout) -> str:
    """The engine a campaign runs on ('dask' where a scheduler is given, else 'local'), after its
    options' checks: one line naming the option and its range, before anything starts."""
    if engine is None:
        engine = "dask" if scheduler is not None else "local"
    elif engine == "local" and scheduler is not None:
        raise ArmcosimError("scheduler is given: it runs on Dask (engine='dask', or leave engine out)")
    if engine not in ("local", "dask"):
        raise ArmcosimError(f"engine = {engine!r}: allowed values are 'local' and 'dask'")
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise ArmcosimError(f"--workers {workers!r}: allowed range is 1 .. {MAX_WORKERS}")
    if isinstance(worker_timeout, bool) or not isinstance(worker_timeout, (int, float)) or \
            not math.isfinite(worker_timeout) or worker_timeout <= 0:
        raise ArmcosimError(f"--worker-timeout {worker_timeout!r}: must be a number of seconds > 0")
    return engine


def run_campaign(scenario_path: str | Path, out_dir: str | Path, sweep: dict[str, list] | None = None,
                 monte_carlo: int = 1, engine: str | None = None, workers: int = 2, fmu_dir: str | Path | None = None,
                 scheduler: str | None = None, progress=print, backend: str = "fmu", fresh: bool = False,
                 fmu_kind: str | None = None, store: str | None = None, duration: float | None = None,
                 worker_timeout: float = WORKER_TIMEOUT, log: dict | None = None) -> Path:
    """Run a sweep × Monte Carlo campaign of one scenario and write its results table.

    Parameters
    ----------
    scenario_path : str
        A scenario file or built-in name.
    out_dir : str or Path
        Folder of the logs and of ``results.csv`` / ``results.json``.
    sweep : dict, optional
        ``{"fmu.parameter": [values...]}``; the runs are the product of all lists.
    monte_carlo : int
        Seeds per sweep point (the scenario's seed, then the following ones).
    engine : {'local', 'dask'}, optional
        A local process pool or a Dask cluster; Dask when a ``scheduler`` is given, else local.
    workers : int
        Processes of the local pool, or of the Dask LocalCluster when no scheduler is given
        (1 .. 1024).
    fmu_dir : str or Path, optional
        Folder of the built FMUs (built first if missing or stale). Default: the user's FMU
        folder (``$ARMCOSIM_FMUS``, else ``fmus-<version>`` in the user cache folder).
    scheduler : str, distributed.Client or a Dask cluster, optional
        Where to run (``engine='dask'``): a scheduler's address (``tcp://...``, ``tls://...`` with
        Dask's TLS settings), a ``Client`` of the caller's (made with its ``Security``, say; the
        campaign leaves it open) or a cluster object (``LocalCluster``, a deployment's).
    progress : callable
        Called with a ``progress.CampaignStatus`` per finished run (its text is one line: runs
        done of all, failures, time spent and left) and with a string for any other message;
        ``print`` prints both, ``progress.CampaignDisplay`` draws a bar.
    backend : {'fmu', 'local'}
        As in ``armcosim.cosim.master.run``.
    fresh : bool
        Start over in an ``out_dir`` that holds this campaign already; without it the campaign
        resumes: runs recorded as done (with their log in place) are kept, the rest are run.
    fmu_kind : {'native', 'python'}, optional
        Run every FMU as this kind (default: each FMU's ``kind`` in the scenario).
    store : str, optional
        Where the workers write the logs themselves: an fsspec URL (``s3://bucket/runs``,
        ``file:///shared/runs``) or a local folder; the table's ``log`` is then that URL. By
        default each log comes back to the client and is written into ``out_dir``.
    duration : float, optional
        Every run cut (or stretched) to this many seconds (``scenario.with_duration``).
    worker_timeout : float
        Seconds to wait for a first worker on a scheduler that has none yet (> 0; 60 by default).
    log : dict, optional
        What each run's log file keeps, over the scenario's ``[log]``: ``{"channels": [...],
        "every": N}`` (``channels=[]``: no time series; the rows are judged from memory anyway).

    Returns
    -------
    Path
        The ``results.csv`` written; each row has the run's parameters, seed, completion, metrics
        and the scenario's checks (``checks_passed``, ``checks_failed``).

    Raises
    ------
    ArmcosimError
        A bad scenario, sweep key or value, before anything is submitted.
    CampaignInterrupted
        SIGINT or SIGTERM; the runs done are in the tables.
    """
    from .. import scenario

    engine = _checked_engine(engine, scheduler, workers, worker_timeout)
    out_dir = Path(out_dir)
    loaded = scenario.load(scenario_path)  # fail early on a bad file; what the local workers are given
    sc = scenario.with_kind(loaded, fmu_kind)
    sc = scenario.with_duration(sc, duration)  # and on a duration the scenario cannot be cut to
    sc = scenario.with_log(sc, log, "--log")  # and on a selection that names nothing it logs
    tasks = points(sweep or {}, monte_carlo, sc.seed)
    if duration is not None:  # each run cuts its scenario as this one was
        tasks = [{**t, "duration": sc.duration} for t in tasks]
    if log is not None:  # and keeps in its file what this one asks
        tasks = [{**t, "log": sc.log} for t in tasks]
    problems = sorted({problem for t in tasks if t["seed"] == sc.seed
                       for problem in override_problems(sc.fmus, t["parameters"], "--sweep")})
    if problems:
        raise ArmcosimError("; ".join(problems))
    if store is not None:
        store = stores.checked(store)
    identity = _identity(sc, tasks, backend)
    kept = [] if fresh else _resumable(out_dir, identity)
    done = {r["index"] for r in kept}
    todo = [t for t in tasks if t["index"] not in done]
    from ..display.plotting import FigureHelper

    if scheduler is None:  # no more worker processes (a local pool's or a LocalCluster's) than runs: each
        workers = max(1, min(workers, len(todo)))  # spawned one costs an interpreter's start
    # matplotlib's import in a process of its own while the runs go on, where a core is left for it
    spare = scheduler is not None or max(1, workers) < (os.cpu_count() or 1)
    with FigureHelper(enabled=spare) as figures:
        out_dir.mkdir(parents=True, exist_ok=True)
        scenario_fmus(sc, fmu_dir, progress=progress)  # the FMUs of both kinds it runs, built once, here
        path, fmus = str(sc.path), str(fmu_folder.chosen(fmu_dir).resolve())
        # the scheduler first: one that cannot be reached must not cost the tables of an earlier campaign
        dask = _dask_client(workers, scheduler) if engine == "dask" and todo else None
        if dask is not None:
            try:
                _workers_ready(dask.client, progress, worker_timeout, local=dask.cluster is not None)
            except BaseException:
                _close_dask(dask)
                raise
        if kept:
            progress(f"resuming: {len(kept)} of {len(tasks)} runs already done in {out_dir}")
        write_text(out_dir / "campaign.json", json.dumps(identity, indent=1))
        # every finished run is appended at once, so an interrupted campaign keeps what it has done;
        # the client keeps the rows as their journal lines (compact), decoded for the tables
        with journal.Journal(out_dir / "results.jsonl", kept) as rows:
            store_reached = [store is None]  # a store the client reads back: seen at the first log in it
            failing = [sum(_failing(r) for r in kept)]  # counted as rows come: not over all rows at every row

            def collect(task: dict, future, label: str) -> None:
                try:
                    row = future.result()
                except ClusterLost:  # no row: the run never ran as far as the tables know
                    raise
                except Exception as exc:  # the worker died or hit a bug: record it, go on with the others
                    row = {"index": task["index"], "point": task["point"], "seed": task["seed"], **task["parameters"],
                           "scenario": sc.name, "host": "", "attempts": getattr(future, "attempts", 1),
                           "completed": False, "diagnosis": f"worker failed: {type(exc).__name__}: {exc}", "log": ""}
                if row.get("stopped"):  # its campaign stopped it on the worker: it did not run, as far as we know
                    return
                if not store_reached[0] and row.get("log"):
                    if not stores.holds(row["log"]):  # the worker wrote where only it can see
                        raise ArmcosimError(f"--store {store}: run {row['index']}'s worker (on "
                                            f"{row.get('host') or '?'}) wrote its log, but this client cannot read it "
                                            f"at {row['log']}: a folder only the workers see? Give a store both reach "
                                            "(a shared path, s3://...)")
                    store_reached[0] = True
                rows.append(row)
                failing[0] += _failing(row)
                progress(CampaignStatus(label, len(rows) - len(kept), len(todo), len(rows), len(tasks), failing[0],
                                        time.monotonic() - started))
                if 0 < len(todo) - (len(rows) - len(kept)) < max(1, workers):  # a worker is idle, runs go on
                    outputs_prepared()

            def outputs_prepared() -> None:
                """The figure's and the tables' imports done while the last runs go on (idempotent). Not
                earlier: beside a worker's start and the figure helper's import they slowed a
                1-run campaign by 0.2-0.4 s (measured both ways, 6 interleaved pairs); not after the
                last run either: then the tables' imports go on while the helper draws."""
                from ..evaluation.export import parquet_prepared

                figures.prepare()
                parquet_prepared()

            interrupted = False
            started = time.monotonic()
            try:
                if engine == "local":
                    leaks = backend == "fmu" and any(e.kind == "python" for e in sc.fmus.values())
                    interrupted = _run_locally(todo, workers, path, loaded, out_dir, fmus, backend, fmu_kind, store,
                                               collect, RUNS_PER_WORKER if leaks else None)
                elif todo:
                    from .shipping import bundle

                    # a LocalCluster's workers run on this machine: they write the logs into -o in place
                    in_place = out_dir.resolve() if scheduler is None and store is None else None
                    try:
                        with campaign_signals.lost_scheduler_quiet():
                            interrupted = _run_on_dask(dask, todo, bundle(sc, Path(fmus)), out_dir, backend,
                                                       fmu_kind, store, collect, in_place)
                    except ClusterLost as exc:
                        raise ClusterLost(f"lost the Dask cluster ({exc}): {len(rows) - len(kept)} of {len(todo)} runs "
                                          f"recorded in {out_dir / 'results.csv'}; the same command again runs the "
                                          "rest") from None
                    finally:  # the cluster is closed: a LocalCluster's workers no longer write into -o
                        if in_place is not None:
                            _remove_unlisted(in_place, [log_name(sc.name, t["index"]) for t in todo], rows)
            except BaseException:  # the tables of what ran, before anything else
                _tables_written(list(rows), out_dir, identity, progress)
                raise
            from ..evaluation.campaign_figure import distribution_figure

            recorded = sorted(rows, key=lambda r: r["index"])  # decoded once, for the figure and the tables
            # the figure drawn (in the helper process, where there is one) while the tables are written
            drawing = figures.start(distribution_figure, recorded, out_dir / "results.png",
                                    f"campaign of {sc.name}: {len(recorded)} runs")
            _tables_written(recorded, out_dir, identity, progress)
        figure = drawing.result()
        if figure:
            progress(f"wrote {figure}")
        if interrupted:
            raise CampaignInterrupted(f"campaign interrupted: {len(rows)} of {len(tasks)} runs recorded in "
                                      f"{out_dir / 'results.csv'}")
        return out_dir / "results.csv"


def _failing(row: dict) -> bool:
    """A run that did not complete or failed its checks."""
    return not (row.get("completed") and row.get("checks_passed", True))


def _run_locally(tasks, workers: int, path: str, sc, out_dir: Path, fmus: str, backend, fmu_kind, store, collect,
                 recycle: int | None = None) -> bool:
    """Every task on a pool of local worker processes, each writing its log into ``out_dir`` (or
    ``store``); with ``recycle``, a new pool after that many runs per worker. SIGINT/SIGTERM starts
    no new run; those in flight end and are recorded; returns True."""
    size = len(tasks) if recycle is None else max(1, workers) * recycle
    try:
        for first in range(0, len(tasks), max(1, size)):
            if _run_pool(tasks[first:first + size], workers, path, sc, out_dir, fmus, backend, fmu_kind, store,
                         collect):
                return True
    except KeyboardInterrupt:  # between two pools: every run so far is recorded, none is in flight
        return True
    return False


@contextlib.contextmanager
def _main_left_out() -> Iterator[None]:
    """Workers started meanwhile do not import the caller's ``__main__``.

    A spawned worker imports the parent's main script (so that functions defined there unpickle);
    a script that calls ``run_campaign`` without an ``if __name__ == "__main__":`` guard then ran
    its campaign again in every worker, which failed with RuntimeError and BrokenProcessPool
    tracebacks. The workers run armcosim's functions only, so the main module's ``__file__`` and
    ``__spec__`` (what multiprocessing looks at) are hidden while they start, and put back."""
    main = sys.modules.get("__main__")
    saved = {key: main.__dict__[key] for key in ("__file__", "__spec__") if main is not None and key in main.__dict__}
    try:
        for key in saved:
            if key == "__spec__":
                main.__spec__ = None
            else:
                del main.__dict__[key]
        yield
    finally:
        if main is not None:
            main.__dict__.update(saved)


def _run_pool(tasks, workers: int, path: str, sc, out_dir: Path, fmus: str, backend, fmu_kind, store,
              collect) -> bool:
    """One pool of local workers over ``tasks``, each given the campaign's scenario ``sc`` (the
    file at ``path``) once; True when SIGINT/SIGTERM stopped it."""
    with ProcessPoolExecutor(max_workers=max(1, workers), mp_context=_CONTEXT,
                             initializer=_start_local_worker, initargs=(path, sc)) as pool:
        with _main_left_out():  # the workers start at the first submit (spawn): without the caller's script
            # the campaign built its FMUs before the pool started (scenario_fmus in run_campaign)
            futures = {pool.submit(run_one, path, t, str(out_dir), fmus, backend, fmu_kind, store, False): t
                       for t in tasks}
        # each future puts itself in the queue when done: taken one at a time, where waiting on the
        # pending set (concurrent.futures.wait) went over every pending future at every result
        finished: queue.SimpleQueue = queue.SimpleQueue()
        for f in futures:
            f.add_done_callback(finished.put)
        pending = set(futures)
        with campaign_signals.noted() as stop:
            while pending and not stop.is_set():
                try:
                    f = finished.get(timeout=0.1)
                except queue.Empty:
                    continue
                pending.discard(f)
                collect(futures[f], f, "campaign")
            if not stop.is_set():
                return False
            for f in pending:
                f.cancel()
            for f in [f for f in pending if not f.cancelled()]:
                collect(futures[f], f, "campaign (interrupted)")
            return True


def _remove_unlisted(out_dir: Path, names: list[str], rows: Iterable[dict]) -> None:
    """Remove the logs of ``names`` in ``out_dir`` that no row names: what a run cancelled (SIGINT)
    or lost while it wrote in place left half-written."""
    listed = {r.get("log") for r in rows}
    for name in names:
        if name not in listed:
            (out_dir / name).unlink(missing_ok=True)
        for partial in out_dir.glob(partial_name(out_dir / name)):  # what a cancelled run was writing
            partial.unlink(missing_ok=True)


def _identity(sc, tasks: list[dict], backend: str) -> dict:
    """What makes two campaigns the same one: the scenario's content, the runs, the backend and
    the FMU kinds."""
    import hashlib

    h = hashlib.sha256(sc.text.encode())
    for name in sorted(sc.bases):
        h.update(name.encode() + b"\0" + sc.bases[name].encode())
    return {"table": 2, "scenario": sc.name, "scenario_sha256": h.hexdigest(), "backend": backend,
            "kinds": {name: e.kind for name, e in sorted(sc.fmus.items())},
            "duration": sc.duration,
            "tasks": [[t["index"], t["point"], t["seed"], t["parameters"]] for t in tasks]}


def _resumable(out_dir: Path, identity: dict) -> list[dict]:
    """The rows of ``out_dir``'s earlier run of this very campaign that need not run again: those
    that ended (completed, or stopped by the run itself) with their log in place. A run whose
    worker failed runs again. Another campaign in ``out_dir`` is an error, not overwritten."""
    marker = out_dir / "campaign.json"
    if not marker.is_file():
        return []
    try:
        earlier = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        earlier = None
    if earlier != json.loads(json.dumps(identity, default=str)):
        raise ArmcosimError(f"-o {out_dir} holds another campaign (a different scenario, sweep, seeds or backend); "
                            "give --fresh to start over there, or another -o")
    rows, seen = [], set()
    for row in journal.recorded(out_dir / "results.jsonl"):
        worker_failed = str(row.get("diagnosis", "")).startswith("worker failed")
        log = row.get("log")
        here = out_dir / log if log and "/" not in log else None  # a log in -o, else one in a store
        log_ok = not log or (here.is_file() and here.stat().st_size > 0 if here else stores.holds(log))
        if not worker_failed and log_ok and row.get("index") not in seen:
            rows.append(row)
            seen.add(row.get("index"))
    return rows


SCHEDULER_TIMEOUT = 10  # s: how long a campaign waits for the scheduler at --scheduler to answer


# a LocalCluster's workers are started without what only a dashboard would show: the sampling
# profiler (a stack walk every 10 ms) and the system monitor's frequent samples; and without the
# nanny's fixed malloc trim threshold (malloc_thresholds: 35-50 % of a run's CPU), which the
# nanny would also have written into this process's own environment, for a local pool's workers
LOCAL_CLUSTER_CONFIG = {"distributed.worker.profile.enabled": False,
                        "distributed.admin.system-monitor.interval": "5s",
                        "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


def _workers_ready(client, progress, wait: float, local: bool = False) -> None:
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


def _close_dask(dask: _Dask) -> None:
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


def _dask_client(workers: int, scheduler) -> _Dask:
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
        with _main_left_out():  # its worker processes start here, as a local pool's do (see there)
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
                if row.get("log") and data:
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


def _drain(client, token: str, futures: dict) -> None:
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


def _run_on_dask(dask, tasks, shipped, out_dir: Path, backend, fmu_kind, store, collect,
                 in_place: Path | None) -> bool:
    """Every task on the cluster, shared-nothing: the bundle (FMUs, scenario, its files) goes to
    the workers once, through Dask; each log comes back as bytes and is written into ``out_dir``,
    or the workers write it into ``in_place`` themselves (a LocalCluster's, on this machine).
    SIGINT/SIGTERM stops what has not finished on the cluster (nothing keeps running there to
    write logs no table lists; ``_drain``), records what has, and returns True."""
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
            _drain(client, token, futures)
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
        _close_dask(dask)  # a LocalCluster's workers are gone: none writes into -o any more


def _tables_written(rows: list[dict], out_dir: Path, identity: dict | None, progress) -> None:
    """The tables written, and what kept the Parquet one from it said."""
    if note := _write_tables(rows, out_dir, identity):
        progress(note)


def _write_tables(rows: list[dict], out_dir: Path, identity: dict | None = None) -> str | None:
    """results.csv, results.json and results.parquet, one row per run in task order; what kept
    the Parquet table from being written (no pyarrow), if anything."""
    from ..evaluation.export import write_results_parquet

    rows = sorted(rows, key=lambda r: r["index"])
    table = out_dir / "results.csv"
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with replacing(table) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) and math.isfinite(v) else v) for k, v in r.items()})
    write_text(out_dir / "results.json", json.dumps(rows, indent=1, default=str))
    try:
        write_results_parquet(rows, out_dir / "results.parquet",
                              {k: json.dumps(v, default=str) for k, v in (identity or {}).items() if k != "tasks"})
    except ArmcosimError as exc:  # no pyarrow here: the CSV and JSON tables hold the same rows
        (out_dir / "results.parquet").unlink(missing_ok=True)  # never an earlier campaign's
        return f"{out_dir / 'results.parquet'} not written: {exc}"
    return None
