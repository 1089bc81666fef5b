"""What a campaign on a Dask scheduler checks of its workers before any run (issue 28): one whose
armcosim code differs from the client's is refused in one line naming both; a scheduler with no
worker yet gets --worker-timeout seconds for one to join (a cluster that scales from zero), and
one that never comes is one line too."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from loop_scenario import write_loop

DASK = Path(sys.executable).with_name("dask")


def _mini(directory):
    return write_loop(directory, name="mini", duration=0.2, seed=3, noise=1e-10, design="", rate="",
                      human='{ kind = "sine", amplitude = 5.0, frequency = 1.0 }')


class _Cluster:
    """A scheduler and workers as processes of this test, started and killed at will."""

    def __init__(self, folder: Path):
        self.folder, self.procs, self.address, self.scheduler = folder, [], "", None

    def start_scheduler(self) -> str:
        sched_file = self.folder / f"scheduler{len(self.procs)}.json"
        self.scheduler = subprocess.Popen([str(DASK), "scheduler", "--scheduler-file", str(sched_file), "--port", "0",
                                           "--no-dashboard"], cwd=self.folder, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL)
        self.procs.append(self.scheduler)
        while not sched_file.exists():  # a state waited for: the scheduler writes its file when it listens
            assert self.scheduler.poll() is None, "the scheduler ended"
            time.sleep(0.1)
        self.address = json.loads(sched_file.read_text())["address"]
        return self.address

    def start_worker(self, *extra: str) -> None:
        wd = self.folder / f"worker{len(self.procs)}"
        wd.mkdir()
        self.procs.append(subprocess.Popen([str(DASK), "worker", self.address, "--nworkers", "1", "--nthreads", "1",
                                            "--local-directory", str(wd), "--no-dashboard", *extra], cwd=wd,
                                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))

    def kill_scheduler(self) -> None:
        self.scheduler.kill()
        self.scheduler.wait(timeout=20)

    def stop(self) -> None:
        for p in self.procs[::-1]:
            p.terminate()
        for p in self.procs[::-1]:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.fixture()
def cluster(tmp_path):
    if not DASK.exists():
        pytest.skip(f"no dask command beside {sys.executable} (pip install -e '.[test]' installs distributed)")
    c = _Cluster(tmp_path)
    try:
        c.start_scheduler()
        yield c
    finally:
        c.stop()


@pytest.fixture()
def scheduler(cluster):
    """(address, start_worker): a scheduler with no worker, and a way to start workers on it."""
    return cluster.address, cluster.start_worker


def _campaign(tmp_path, address: str, *extra: str, wait: bool = True):
    cmd = [sys.executable, "-m", "armcosim", "campaign", str(_mini(tmp_path)), "-o", str(tmp_path / "c"),
           "--scheduler", address, *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return proc.communicate(timeout=300) + (proc.returncode,) if wait else proc


def test_a_worker_with_other_armcosim_code_is_refused_before_any_run(scheduler, tmp_path, fmu_dir):
    address, start_worker = scheduler
    other = tmp_path / "other_armcosim.py"  # the worker's armcosim as another checkout's
    other.write_text("from armcosim import provenance\nprovenance._CODE[:] = ['f' * 64]\n")
    start_worker("--preload", str(other))
    out, err, code = _campaign(tmp_path, address)
    from armcosim.provenance import code_digest, version_line

    line = err.strip().splitlines()[-1]
    assert code == 2 and line.startswith("armcosim: error: worker tcp://")
    assert f"runs {version_line()} (code ffffffffffff) but this client runs {version_line()} " \
           f"(code {code_digest()[:12]}): install the same armcosim on every worker" in line
    assert not list((tmp_path / "c").glob("*.mcap"))  # refused before any run


def test_a_campaign_waits_for_a_first_worker_and_runs_when_one_joins(scheduler, tmp_path, fmu_dir):
    address, start_worker = scheduler
    proc = _campaign(tmp_path, address, "--worker-timeout", "240", wait=False)
    waiting = proc.stdout.readline()  # a state waited for: the campaign says it waits
    assert waiting.startswith(f"waiting up to 240 s for a worker to join {address}"), waiting
    start_worker()
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    rows = json.loads((tmp_path / "c" / "results.json").read_text())
    assert len(rows) == 1 and rows[0]["completed"] is True


def test_no_worker_within_the_timeout_is_one_line(scheduler, tmp_path, fmu_dir):
    address, _ = scheduler
    out, err, code = _campaign(tmp_path, address, "--worker-timeout", "1.5")
    assert code == 2 and err.strip().splitlines()[-1] == (
        f"armcosim: error: --scheduler {address}: no worker joined within 1.5 s (--worker-timeout)")


def test_two_campaigns_on_one_scheduler_count_only_their_own_attempts(scheduler, tmp_path, fmu_dir):
    """The workers announce each attempt as a scheduler event, which reaches every client: 18 of
    20 rows once said attempts = 2 with no fault, counting the other campaign's runs."""
    address, start_worker = scheduler
    start_worker()
    start_worker()
    procs = []
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        procs.append(subprocess.Popen([sys.executable, "-m", "armcosim", "campaign", str(_mini(tmp_path / name)),
                                       "-o", str(tmp_path / name / "c"), "--scheduler", address, "--monte-carlo", "10"],
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    for proc in procs:
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
    for name in ("a", "b"):
        rows = json.loads((tmp_path / name / "c" / "results.json").read_text())
        assert len(rows) == 10 and [r["attempts"] for r in rows] == [1] * 10, name


def test_a_lost_scheduler_records_no_run_it_did_not_return_and_the_same_command_runs_the_rest(cluster, tmp_path,
                                                                                              fmu_dir):
    """The scheduler killed mid-campaign: the runs it had not returned were written as failed rows
    ("worker failed: FutureCancelledError"), with a 40-line traceback; now none is recorded, the
    campaign says so in one line, and a rerun on a new scheduler runs exactly the rest."""
    cluster.start_worker()
    args = [sys.executable, "-m", "armcosim", "campaign", str(_mini(tmp_path)), "-o", str(tmp_path / "c"),
            "--monte-carlo", "400"]
    proc = subprocess.Popen([*args, "--scheduler", cluster.address], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    journal = tmp_path / "c" / "results.jsonl"
    while not (journal.exists() and len(journal.read_text().splitlines()) >= 20):  # a state waited for
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.05)
    cluster.kill_scheduler()
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith("armcosim: error: lost the Dask cluster (") and "the same command again runs the rest" in err
    rows = json.loads((tmp_path / "c" / "results.json").read_text())
    if len(rows) < 400:  # the campaign may have got every result before the loss reached it
        assert f": {len(rows)} of 400 runs recorded in" in err
    assert rows and all(r["completed"] and r["diagnosis"] == "" for r in rows)  # no run the cluster lost is a row
    kept = {r["log"]: (tmp_path / "c" / r["log"]).stat().st_mtime_ns for r in rows}
    cluster.start_scheduler()
    cluster.start_worker()
    res = subprocess.run([*args, "--scheduler", cluster.address], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert f"resuming: {len(rows)} of 400 runs already done" in res.stdout
    again = json.loads((tmp_path / "c" / "results.json").read_text())
    assert sorted(r["index"] for r in again) == list(range(400))
    assert all((tmp_path / "c" / log).stat().st_mtime_ns == t for log, t in kept.items())  # not run again


def test_run_campaign_takes_the_callers_client_and_leaves_it_open(cluster, tmp_path, fmu_dir):
    from dask.distributed import Client

    from armcosim.campaign.runner import run_campaign

    cluster.start_worker()
    with Client(cluster.address, timeout="30s") as client:
        table = run_campaign(str(_mini(tmp_path)), tmp_path / "c", monte_carlo=3, scheduler=client,
                             fmu_dir=str(fmu_dir), progress=lambda line: None)
        assert client.status == "running"  # the caller's: still open
        assert len(client.scheduler_info()["workers"]) == 1
    rows = json.loads(table.with_suffix(".json").read_text())
    assert [r["completed"] for r in rows] == [True] * 3 and all((tmp_path / "c" / r["log"]).is_file() for r in rows)


def test_tls_without_dasks_tls_settings_is_one_line(tmp_path, fmu_dir):
    res = subprocess.run([sys.executable, "-m", "armcosim", "campaign", str(_mini(tmp_path)), "-o", str(tmp_path / "c"),
                          "--scheduler", "tls://127.0.0.1:9"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and res.stderr.strip().splitlines()[-1].startswith(
        "armcosim: error: --scheduler tls://127.0.0.1:9: TLS needs Dask's TLS settings (distributed.comm.tls")


def test_a_local_cluster_campaign_beside_another_dask_is_quiet(tmp_path, fmu_dir, natives):
    """A LocalCluster made with dashboard_address=None still took port 8787 and warned ('Port 8787
    is already in use') when another campaign or a notebook's cluster had it."""
    import socket

    with socket.socket() as other:
        other.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            other.bind(("0.0.0.0", 8787))
            other.listen()
        except OSError:
            pass  # something holds it already: the same situation
        res = subprocess.run([sys.executable, "-m", "armcosim", "campaign", str(_mini(tmp_path)), "-o",
                              str(tmp_path / "c"), "--engine", "dask", "--workers", "1", "--fmus", str(fmu_dir)],
                             capture_output=True, text=True, timeout=300)
    assert res.returncode == 0 and res.stderr == "", res.stderr


def test_sigint_stops_the_runs_already_on_the_workers_and_leaves_no_log_no_row_names(cluster, tmp_path, fmu_dir):
    """Dask cannot cancel a running task: the runs on the workers finished after Ctrl-C and, with
    --store, left logs that no row named. The campaign now sets a Dask Event its runs poll between
    blocks: they stop, and remove their logs."""
    import signal

    cluster.start_worker()
    cluster.start_worker()
    long = write_loop(tmp_path, name="long", duration=1000.0, seed=3, noise=1e-10, design="", rate="",
                      human='{ kind = "sine", amplitude = 5.0, frequency = 1.0 }')
    store = tmp_path / "store"
    proc = subprocess.Popen([sys.executable, "-m", "armcosim", "campaign", str(long), "-o", str(tmp_path / "c"),
                             "--scheduler", cluster.address, "--store", str(store), "--monte-carlo", "40",
                             "--fmus", str(fmu_dir)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    journal = tmp_path / "c" / "results.jsonl"
    while not (journal.exists() and len(journal.read_text().splitlines()) >= 2):  # a state waited for
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130 and len(err.strip().splitlines()) == 1, err
    rows = json.loads((tmp_path / "c" / "results.json").read_text())
    assert rows and all(r["completed"] for r in rows)
    from dask.distributed import Client

    with Client(cluster.address, timeout="30s") as client:  # the workers stop their runs, not finish them
        # a cancelled task still runs on its worker's thread, unseen by the scheduler: ask the workers
        while any(client.run(lambda dask_worker: len(dask_worker.state.all_running_tasks)).values()):
            time.sleep(0.05)
    assert sorted(p.name for p in store.iterdir()) == sorted(Path(r["log"]).name for r in rows)


def _held_until_stopped(token: str) -> str:
    """A task that runs until its campaign's stop Event is set, then ends with a result."""
    from distributed import Event

    from armcosim.campaign.runs import stop_event_name

    Event(stop_event_name(token)).wait(60)
    time.sleep(0.5)  # its last block, judging, writing
    return "ended after the stop"


def test_an_interrupted_campaign_waits_for_the_runs_its_workers_hold_and_cancels_the_queued_ones():
    """CI saw a log in the store that no row named: a run that ended while the interrupted
    campaign cancelled it (Dask leaves a cancelled running task running; its result is then never
    collected). ``drain`` sets the stop, waits for what the workers hold, and cancels the rest."""
    from distributed import Client, LocalCluster

    from armcosim.campaign.on_dask import drain

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as lc, \
            Client(lc) as client:
        held = client.submit(_held_until_stopped, "t1", pure=False)
        queued = [client.submit(_held_until_stopped, "t1", pure=False) for _ in range(3)]
        while held.key not in {k for keys in client.processing().values() for k in keys}:  # a state waited for
            time.sleep(0.02)
        drain(client, "t1", {f: None for f in [held, *queued]})
        assert held.status == "finished" and held.result() == "ended after the stop"
        # the worker holds a task beyond its one thread (Dask's worker-saturation): at most that one ran
        assert sorted(f.status for f in queued) in (["cancelled"] * 3, ["cancelled", "cancelled", "finished"])


def test_a_run_that_completes_after_its_campaign_stopped_leaves_no_log(tmp_path, fmu_dir):
    """Between two polls of the stop a short run can complete: it asks once more when it ends
    (``CampaignStop.final``) and removes its log, so no table is missing a log that exists."""
    from loop_scenario import write_loop as write

    from armcosim import scenario
    from armcosim.campaign import runs as campaign

    class _StoppedAtTheEnd:
        def __call__(self) -> bool:
            return False

        def final(self) -> bool:
            return True

    sc = scenario.load(write(tmp_path, name="short", duration=0.2, seed=3, noise=1e-10, design="", rate="",
                             human='{ kind = "sine", amplitude = 5.0, frequency = 1.0 }'))
    task = {"index": 7, "point": 0, "seed": 3, "parameters": {}}
    out = tmp_path / "out"
    row = campaign.run_and_judge(sc, task, str(out), str(fmu_dir), "fmu", True, _StoppedAtTheEnd())
    assert row["stopped"] and row["log"] == "" and not list(out.glob("*.mcap"))
    row = campaign.run_and_judge(sc, task, str(out), str(fmu_dir), "fmu", True, None)
    assert row["completed"] and (out / "short_0007.mcap").is_file()


def test_the_stop_asks_the_scheduler_when_the_run_ends():
    from distributed import Client, Event, LocalCluster

    from armcosim.campaign.runs import CampaignStop, stop_event_name

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as lc, \
            Client(lc) as client:
        stop = CampaignStop("t2")
        assert stop() is False and stop.final() is False
        Event(stop_event_name("t2"), client=client).set()
        assert stop.final() is True and stop() is True


def test_the_workers_profiler_and_malloc_thresholds_are_set_while_a_campaign_runs_and_put_back_after(cluster):
    """Issue 28: on a cluster that is already up, Dask's sampling profiler (a stack walk every 10
    ms) cost a run about 32 ms of CPU, and the nanny's MALLOC_TRIM_THRESHOLD_ (glibc's mmap
    threshold fixed at 128 KiB) 35-50 %. A campaign stops the one and widens the other on every
    worker, a worker that joins meanwhile included, and puts both back when done (when the last of
    two campaigns is done). The thresholds are seen through glibc: whether a 1 MiB allocation on
    the worker is an mmap of its own."""
    from distributed import Client
    from test_malloc_thresholds import PROBE

    from armcosim.campaign.dask_workers import campaign_settings

    cluster.start_worker()
    cluster.start_worker()
    with Client(cluster.address, timeout="30s") as client:
        client.wait_for_workers(2, timeout=60)

        def state() -> list[tuple[bool, bool]]:
            def on_worker(dask_worker) -> tuple[bool, bool]:
                probe: dict = {}
                exec(PROBE, probe)  # noqa: S102 - the test's own probe, run on the worker
                return ("profile" in dask_worker.periodic_callbacks
                        and dask_worker.periodic_callbacks["profile"].is_running(), probe["mmapped"]())

            return sorted(client.run(on_worker).values())

        assert client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_")) == {
            w: "65536" for w in client.scheduler_info()["workers"]}  # what a nanny starts its workers with
        assert state() == [(True, True), (True, True)]  # profiled; 1 MiB is an mmap
        with campaign_settings(client, "first"):
            assert state() == [(False, False), (False, False)]
            with campaign_settings(client, "second"):
                assert state() == [(False, False), (False, False)]
            assert state() == [(False, False), (False, False)]  # the first campaign still runs
            cluster.start_worker()
            client.wait_for_workers(3, timeout=60)
            for _ in range(600):  # a state waited for (a minute at most): the newcomer's plugin set up
                if state() == [(False, False)] * 3:
                    break
                time.sleep(0.1)
            assert state() == [(False, False)] * 3
        assert state() == [(True, True)] * 3


def test_the_clients_failed_reconnect_is_left_to_the_campaigns_one_line_even_after_its_dask_block(caplog):
    """distributed's client logs "Failed to reconnect to scheduler after 10.00 seconds" from its own
    thread when its reconnect times out; under load that came after the campaign had left its Dask
    block and made a second line beside the campaign's own (CI). Once a campaign ran on Dask, the
    line is dropped; the client's other errors still pass."""
    import logging

    from armcosim.campaign import signals as campaign_signals

    client_log = logging.getLogger("distributed.client")
    with campaign_signals.lost_scheduler_quiet():
        pass
    with caplog.at_level(logging.ERROR, logger="distributed.client"):
        client_log.error("Failed to reconnect to scheduler after %.2f seconds, closing client", 10.0)
        client_log.error("another error")
    assert [r.getMessage() for r in caplog.records] == ["another error"]


def test_a_local_clusters_reports_to_the_client_the_campaign_closed_are_dropped_while_it_closes(caplog):
    """After a SIGTERM with 1000 runs, the LocalCluster's scheduler (in the campaign's process)
    logged "Closed comm ... while trying to write {'op': 'key-in-memory', ...}" with a traceback
    for every run that ended while the campaign closed its cluster: 270 lines on stderr (CI). They
    are dropped while the campaign runs on Dask; the scheduler's other reports, and the same one
    outside a campaign, still pass."""
    import logging

    from armcosim.campaign import signals as campaign_signals

    scheduler_log = logging.getLogger("distributed.scheduler")
    with caplog.at_level(logging.INFO, logger="distributed.scheduler"):
        with campaign_signals.lost_scheduler_quiet():
            scheduler_log.critical("Closed comm %r while trying to write %s", "<BatchedSend: closed>",
                                   {"op": "key-in-memory"})
            scheduler_log.critical("another report")
        scheduler_log.critical("Closed comm %r while trying to write %s", "<BatchedSend: closed>", {})
    assert [r.getMessage() for r in caplog.records] == [
        "another report", "Closed comm '<BatchedSend: closed>' while trying to write {}"]
