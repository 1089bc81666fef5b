"""One campaign run in a worker process: the run, its judging, and where its log goes.

What the workers execute (a local pool's and a Dask cluster's alike): a run from the campaign's
scenario or from a shipped bundle, judged as ``armcosim check`` judges its log, its log written in
place, into a store or handed back as bytes; and, on Dask, whether its campaign was stopped.
"""

from __future__ import annotations

import math
import socket
import time
from pathlib import Path
from typing import TYPE_CHECKING

from .. import provenance
from ..errors import ArmcosimError
from . import malloc_thresholds, stores
from . import signals as campaign_signals

if TYPE_CHECKING:
    import numpy as np

ATTEMPT_TOPIC = "armcosim-attempt"  # the Dask event each run attempt on a worker logs
MEMORY_JUDGED_STEPS = 200_000  # a run this long or shorter is judged from memory (≈ 50 MB of Fig. 10)


# in a worker process: the scenario each campaign's runs run, by its file (loading and checking a
# scenario took a quarter of a short run's cost, in every run). A local pool's workers are given
# the one the campaign checked; a Dask worker loads its bundle's once (a bundle's files never change)
_CAMPAIGN_SCENARIOS: dict[str, object] = {}


def start_local_worker(scenario_path: str, sc) -> None:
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
        row = run_and_judge(sc, task, folder, fmu_dir, backend, build, stop_when)
        if store is not None and row.get("log"):
            row["log"] = stores.url(store, row["log"])
        return row, b""
    row, data = _run_in_scratch(sc, task, fmu_dir, backend, build, stop_when)
    if store is not None and row.get("log"):
        row["log"], data = stores.write(store, row["log"], data), b""
    return row, data


def run_shipped(bundle, task: dict, backend: str = "fmu", fmu_kind: str | None = None,
                store: str | None = None, out_dir: str | None = None) -> tuple[dict, bytes | np.ndarray]:
    """One campaign run on a worker that shares no disk with the client: from the bundle's bytes
    only (unpacked once per worker), into a scratch folder; the log comes back as a buffer (a
    ``uint8`` array of its bytes: Dask sends it as a frame of its own), or goes
    straight into ``store`` when one is given (then no bytes come back). A LocalCluster's workers
    are the client's own machine: they are given ``out_dir`` and write the log there in place,
    as local workers do."""
    return run_shipped_tasks(bundle, [task], backend, fmu_kind, store, out_dir)[0]


def run_shipped_tasks(bundle, tasks: list[dict], backend: str = "fmu", fmu_kind: str | None = None,
                      store: str | None = None,
                      out_dir: str | None = None) -> list[tuple[dict, bytes | np.ndarray]]:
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
        row, data = _run_into(sc, task, str(fmus), backend, build=False, out_dir=out_dir, store=store,
                              stop_when=stop_when)
        results.append((row, _out_of_band(data)))
    return results


def _out_of_band(data: bytes) -> bytes | np.ndarray:
    """A log's bytes as Dask's pickling sends them beside the message, not inside it: a NumPy
    view of them (``uint8``), which goes as a frame of its own, never copied into the pickle
    stream here nor out of it on the client (which gets a view of the frame it received). Copied
    twice, 12 MB a Fig. 10 log, they cost the client 17 % of its time in a campaign whose logs
    come back (py-spy). An array, not a ``pickle.PickleBuffer``: Dask's memory accounting
    (``dask.sizeof``) counts an array's bytes, and would count a PickleBuffer as 120 bytes."""
    import numpy as np

    return np.frombuffer(data, dtype=np.uint8) if data else b""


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
        row = run_and_judge(sc, task, out, fmu_dir, backend, build, stop_when)
        return row, (Path(out) / row["log"]).read_bytes() if row.get("log") else b""


def log_name(scenario_name: str, index: int) -> str:
    """The file name of a campaign run's log."""
    return f"{scenario_name}_{index:04d}.mcap"


def run_and_judge(sc, task: dict, out_dir: str, fmu_dir: str, backend: str, build: bool,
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
