"""Test campaigns: parameter sweeps × Monte Carlo seeds, one MCAP per run and a results table.

Engines: ``local`` (a process pool on this machine, the default) and ``dask`` (dask.distributed:
a LocalCluster, or any running scheduler given by address, so the same campaign spreads over a
cluster). Every run is independent and reproducible from (scenario, parameters, seed). This module
is the campaign as a whole: its options checked, its runs listed, what an earlier run of it did
kept, its record written as runs finish, and its tables and figure at the end; the engines
(``local_pool``, ``on_dask``) only run the tasks and hand each result to ``collect``.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import time
from pathlib import Path

from ..builder import folder as fmu_folder
from ..builder.native import scenario_fmus
from ..display.progress import CampaignStatus
from ..errors import ArmcosimError
from ..filesystem.writes import write_text
from ..fmus.catalogue import override_problems
from ..mcaplog import partial_name
from . import journal, local_pool, on_dask, runs, stores, tables
from . import signals as campaign_signals


class CampaignInterrupted(RuntimeError):
    """SIGINT or SIGTERM stopped a campaign; the runs done (and those in flight) are in its tables."""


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
        dask = on_dask.dask_client(workers, scheduler) if engine == "dask" and todo else None
        if dask is not None:
            try:
                on_dask.workers_ready(dask.client, progress, worker_timeout, local=dask.cluster is not None)
            except BaseException:
                on_dask.close_dask(dask)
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
                except on_dask.ClusterLost:  # no row: the run never ran as far as the tables know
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
            decoded: list[dict] | None = None  # the rows, where the engine's end already decoded them
            started = time.monotonic()
            try:
                if engine == "local":
                    leaks = backend == "fmu" and any(e.kind == "python" for e in sc.fmus.values())
                    interrupted = local_pool.run_locally(todo, workers, path, loaded, out_dir, fmus, backend,
                                                         fmu_kind, store, collect,
                                                         local_pool.RUNS_PER_WORKER if leaks else None)
                elif todo:
                    from .shipping import bundle

                    # a LocalCluster's workers run on this machine: they write the logs into -o in place
                    in_place = out_dir.resolve() if scheduler is None and store is None else None
                    try:
                        with campaign_signals.lost_scheduler_quiet():
                            interrupted = on_dask.run_on_dask(dask, todo, bundle(sc, Path(fmus)), out_dir,
                                                              backend, fmu_kind, store, collect, in_place)
                    except on_dask.ClusterLost as exc:
                        raise on_dask.ClusterLost(f"lost the Dask cluster ({exc}): {len(rows) - len(kept)} of "
                                                  f"{len(todo)} runs recorded in {out_dir / 'results.csv'}; the same "
                                                  "command again runs the rest") from None
                    finally:  # the cluster is closed: a LocalCluster's workers no longer write into -o
                        if in_place is not None:
                            decoded = list(rows)
                            _remove_unlisted(in_place, [runs.log_name(sc.name, t["index"]) for t in todo], decoded)
            except BaseException:  # the tables of what ran, before anything else
                tables.tables_written(list(rows), out_dir, identity, progress)
                raise
            from ..evaluation.campaign_figure import distribution_figure

            # decoded once, for the figure and the tables
            recorded = sorted(rows if decoded is None else decoded, key=lambda r: r["index"])
            # the figure drawn (in the helper process, where there is one) while the tables are written
            drawing = figures.start(distribution_figure, recorded, out_dir / "results.png",
                                    f"campaign of {sc.name}: {len(recorded)} runs")
            tables.tables_written(recorded, out_dir, identity, progress)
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


def _remove_unlisted(out_dir: Path, names: list[str], rows: list[dict]) -> None:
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

