"""Campaign throughput at scale against a yardstick measured in the same round (issue 28).

Every round runs --runs runs (default 300) of Fig. 10 (40 s simulated each, native FMUs) on each
configuration in turn, and every ratio is taken within a round (the machine's speed drifts):

* the yardstick: a plain ``multiprocessing.Pool(2)`` calling armcosim's own one-run function
  (``campaign.runs.run_one``: the run, its log, its checks) for every task, nothing else (its processes
  set glibc's malloc thresholds as a campaign's workers do, ``campaign.malloc_thresholds``);
* ``run_campaign`` on the local pool with 2 workers and with 1;
* on a Dask LocalCluster (2 workers, started by the campaign);
* on an external Dask cluster on localhost (``dask scheduler`` + 2 ``dask worker`` processes, up
  before its campaigns), with ``--store`` (the workers write the logs) and without (the logs
  travel back to the client).

Each configuration's CPU seconds per run (this process, its children and the external cluster's
processes) are printed beside the wall times. After the rounds, once:

* per-run cost on one worker: in a 1-worker campaign of --cost-runs runs, the median time
  between two results reaching the client (no fixed cost in it) against the runs' median
  stepping time (the loop with its log's blocks, ``stepping (s)``), with the default log and
  with a summary log (``[log] channels = []``: no time series), --cost-repeats times interleaved;
* fixed cost: a 1-run ``armcosim campaign`` as a process against ``armcosim run`` of the same run
  (local pool), and a 1-run campaign on a LocalCluster and on the external cluster, as processes.

Goals: local 2 workers ≥ 1.85× 1 worker and ≤ 1.05× the plain pool; Dask with --store (and a
LocalCluster, whose workers write the logs in place) ≤ 1.15×, logs back to the client ≤ 1.25×;
Dask ≤ +20 ms of CPU per run over the local pool; per-run cost ≤ 1.5× stepping (summary logs
≤ 1.2×); fixed cost ≤ 1.5× a run (local), ≤ 3 s (Dask).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

from armcosim.builder.native import build_natives
from armcosim.builder.pythonfmu import build_all
from armcosim.campaign import malloc_thresholds
from armcosim.campaign.runner import points, run_campaign
from armcosim.campaign.runs import run_one

DASK = Path(sys.executable).with_name("dask")
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}  # Python's default: .pyc cached


def own_and_children_cpu() -> float:
    """CPU seconds of this process and of its children that have ended (the pools' workers)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def cluster_cpu(procs: list) -> float:
    """CPU seconds so far of the external cluster's processes (scheduler, workers) and their children."""
    total = 0.0
    for p in procs:
        try:
            proc = psutil.Process(p.pid)
            for q in [proc, *proc.children(recursive=True)]:
                t = q.cpu_times()
                total += t.user + t.system
        except psutil.NoSuchProcess:
            pass
    return total


def _one(args) -> dict:
    sc, task, out, fmus = args
    # as the campaign's own workers call it: the FMUs were built before the first run
    return run_one(sc, task, out, fmus, "fmu", None, None, build=False)


def plain_pool(sc: str, out: Path, runs: int, fmus: str) -> list[dict]:
    """The yardstick: every task through armcosim's one-run function on a plain pool of 2."""
    out.mkdir(parents=True, exist_ok=True)
    tasks = [(sc, t, str(out), fmus) for t in points({}, runs, 0)]
    # its processes get the malloc thresholds a campaign's worker gets (malloc_thresholds): the
    # yardstick measures what orchestration costs, not how a process is tuned for runs
    with multiprocessing.get_context("spawn").Pool(2, initializer=malloc_thresholds.widen, initargs=(True,)) as pool:
        rows = pool.map(_one, tasks, chunksize=1)
    return rows


def measured(fn, procs: list | None = None) -> tuple[float, float, list[dict]]:
    """(wall s, CPU s, rows) of one configuration."""
    c0, e0, t0 = own_and_children_cpu(), cluster_cpu(procs or []), time.perf_counter()
    rows = fn()
    wall = time.perf_counter() - t0
    cpu = own_and_children_cpu() - c0 + cluster_cpu(procs or []) - e0
    assert all(r["completed"] for r in rows), [r for r in rows if not r["completed"]][:1]
    return wall, cpu, rows


def campaign_rows(sc: str, out: Path, runs: int, fmus: str, progress=lambda s: None, **engine) -> list[dict]:
    table = run_campaign(sc, out, monte_carlo=runs, fmu_dir=fmus, progress=progress, fresh=True, **engine)
    return json.loads((table.parent / "results.json").read_text())


def external_cluster(home: Path):
    """A scheduler and two single-process workers on localhost: (address, processes)."""
    sched_file = home / "scheduler.json"
    procs = [subprocess.Popen([str(DASK), "scheduler", "--scheduler-file", str(sched_file), "--port", "0",
                               "--dashboard-address", ":0"], cwd=home, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    deadline = time.monotonic() + 60
    while not sched_file.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    address = json.loads(sched_file.read_text())["address"]
    for i in range(2):
        (home / f"w{i}").mkdir()
        procs.append(subprocess.Popen([str(DASK), "worker", address, "--nworkers", "1", "--nthreads", "1",
                                       "--local-directory", str(home / f"w{i}"), "--no-dashboard"], cwd=home,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    from dask.distributed import Client

    with Client(address, timeout="30s") as client:
        client.wait_for_workers(2, timeout=60)
    return address, procs


def stop(procs: list) -> None:
    for p in procs[::-1]:
        p.terminate()
    for p in procs[::-1]:
        p.wait(timeout=30)


def one_round(sc: str, out: Path, runs: int, fmus: str, address: str, procs: list) -> dict[str, tuple]:
    """Every configuration once: name -> (wall s, CPU s)."""
    configs = {
        "plain pool (2)": (lambda: plain_pool(sc, out / "p", runs, fmus), None),
        "local, 2 workers": (lambda: campaign_rows(sc, out / "l2", runs, fmus, engine="local", workers=2), None),
        "local, 1 worker": (lambda: campaign_rows(sc, out / "l1", runs, fmus, engine="local", workers=1), None),
        "Dask LocalCluster (2)": (lambda: campaign_rows(sc, out / "d", runs, fmus, engine="dask", workers=2), None),
        "external Dask, --store": (lambda: campaign_rows(sc, out / "s", runs, fmus, engine="dask", scheduler=address,
                                                         store=str(out / "store")), procs),
        "external Dask, logs back": (lambda: campaign_rows(sc, out / "e", runs, fmus, engine="dask",
                                                           scheduler=address), procs),
    }
    result = {}
    for name, (fn, watched) in configs.items():
        wall, cpu, _ = measured(fn, watched)
        result[name] = (wall, cpu)
        for folder in ("p", "l2", "l1", "d", "s", "e", "store"):  # the logs are not the measurement
            shutil.rmtree(out / folder, ignore_errors=True)
    return result


def process_wall(cmd: list[str], cwd: Path) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=cwd, env=ENV)
    return time.perf_counter() - t


def spread(values: list[float], fmt: str) -> str:
    """median (min–max) of the rounds."""
    return (f"{statistics.median(values):{fmt}} ({min(values):{fmt}}–{max(values):{fmt}})" if len(values) > 1
            else f"{values[0]:{fmt}}")


def verdict(values: list[float], goal: float, at_least: bool = False) -> str:
    med = statistics.median(values)
    met = med >= goal if at_least else med <= goal
    return f"(goal {'>=' if at_least else '<='} {goal:g}: {'met' if met else 'NOT met'})"


def per_run_costs(out: Path, fmus: str, runs: int, repeats: int) -> dict[str, list[tuple[float, float, float]]]:
    """Per log kind, ``repeats`` measurements, interleaved: (per run, stepping, log size), medians
    over one 1-worker campaign of ``runs`` runs. A run's cost is the time between two results
    reaching the client (the first few left out: the worker's start), which holds everything a
    run costs on its worker and the pool's hand-over, and no fixed cost; the median keeps a
    moment of the machine's drift out (a slope between two campaigns did not: 0.7-1.7x)."""
    from armcosim.display.progress import CampaignStatus

    cost: dict[str, list[tuple[float, float, float]]] = {"default log": [], "summary log": []}
    for _ in range(repeats):
        for label, log in (("default log", None), ("summary log", {"channels": []})):
            arrivals: list[float] = []

            def note(status, arrivals=arrivals) -> None:
                if isinstance(status, CampaignStatus):
                    arrivals.append(status.elapsed)

            rows = campaign_rows("fig10", out / "c", runs, fmus, progress=note, engine="local", workers=1, log=log)
            gaps = [b - a for a, b in zip(arrivals[WARM_RUNS:-1], arrivals[WARM_RUNS + 1:], strict=True)]
            size = sum((out / "c" / r["log"]).stat().st_size for r in rows) / len(rows)
            cost[label].append((statistics.median(gaps), statistics.median(r["stepping (s)"] for r in rows), size))
            shutil.rmtree(out / "c")
    return cost


WARM_RUNS = 3  # results left out of the per-run cost: the worker's start and its first runs


def fixed_costs(tmp: str, out: Path, fmus: str, address: str, pairs: int) -> tuple[dict[str, list[float]], list[float]]:
    """1-run campaigns as processes (local pool, LocalCluster, the external cluster), each pair of
    measurements beside an ``armcosim run --no-report`` of the same run (the walls returned) and an
    ``armcosim run`` with its report (``fixed["run, with its report"]``)."""
    py = [sys.executable, "-m", "armcosim"]
    fixed: dict[str, list[float]] = {"local": [], "LocalCluster": [], "external": [], "run, with its report": []}
    run_walls = []
    for i in range(pairs):
        run_walls.append(process_wall([*py, "run", "fig10", "--no-report", "-o", f"{tmp}/r{i}", "--fmus", fmus], out))
        fixed["run, with its report"].append(process_wall([*py, "run", "fig10", "-o", f"{tmp}/rr{i}", "--fmus", fmus],
                                                          out))
        for engine, extra in (("local", ["--engine", "local"]), ("LocalCluster", ["--engine", "dask"]),
                              ("external", ["--scheduler", address])):
            fixed[engine].append(process_wall([*py, "campaign", "fig10", "--monte-carlo", "1", "-o",
                                               f"{tmp}/f{engine}{i}", "--fmus", fmus, *extra], out))
    return fixed, run_walls


def print_rounds(rounds: list[dict[str, tuple]], n: int) -> None:
    def wall(name: str) -> list[float]:
        return [r[name][0] for r in rounds]

    def ratio(a: str, b: str) -> list[float]:
        return [r[a][0] / r[b][0] for r in rounds]

    print(f"Fig. 10 Monte Carlo, {n} runs of 40 s simulated, native FMUs, {len(rounds)} rounds "
          f"(python {sys.version.split()[0]}, {os.cpu_count()} cores); median (min–max) over the rounds:")
    print(f"  {'configuration':26s} {'wall (s)':22s} {'/ plain pool':22s} CPU per run (ms)")
    # a LocalCluster's workers write the logs in place, as with --store (issue 28 groups the two)
    goals = {"local, 2 workers": 1.05, "Dask LocalCluster (2)": 1.15, "external Dask, --store": 1.15,
             "external Dask, logs back": 1.25}
    for name in rounds[0]:
        cpu = [r[name][1] / n * 1e3 for r in rounds]
        rel = ratio(name, "plain pool (2)")
        goal = f" {verdict(rel, goals[name])}" if name in goals else ""
        print(f"  {name:26s} {spread(wall(name), '.1f'):22s} {spread(rel, '.2f'):22s} {spread(cpu, '.0f')}{goal}")
    speed = ratio("local, 1 worker", "local, 2 workers")
    print(f"  local, 2 workers against 1: {spread(speed, '.2f')}x {verdict(speed, 1.85, at_least=True)}; "
          f"the plain pool's own 2 processes against the 1-worker campaign: "
          f"{spread(ratio('local, 1 worker', 'plain pool (2)'), '.2f')}x")
    for name in ("Dask LocalCluster (2)", "external Dask, --store", "external Dask, logs back"):
        extra = [(r[name][1] - r["local, 2 workers"][1]) / n * 1e3 for r in rounds]
        print(f"  {name}: CPU per run over the local pool {spread(extra, '+.0f')} ms {verdict(extra, 20)}")


def print_costs(cost: dict[str, list[tuple[float, float, float]]]) -> None:
    for label, measured in cost.items():
        goal = 1.5 if label == "default log" else 1.2
        ratios = [per_run / stepping for per_run, stepping, _ in measured]
        print(f"  per-run cost on one worker, {label} ({len(measured)} campaigns): "
              f"{spread([m[0] * 1e3 for m in measured], '.0f')} ms against "
              f"{spread([m[1] * 1e3 for m in measured], '.0f')} ms of stepping = {spread(ratios, '.2f')}x "
              f"{verdict(ratios, goal)}; {measured[0][2] / 1e6:.3f} MB per log")


def figure_seconds(campaign: Path, repeats: int = 5) -> list[float]:
    """Wall seconds of drawing a 1-run campaign's figure (``results.png``) in this process, matplotlib
    imported and warm: what follows a campaign's last row whatever else overlaps."""
    from armcosim.campaign import journal
    from armcosim.display.plotting import _matplotlib_ready
    from armcosim.evaluation.campaign_figure import distribution_figure

    rows = sorted(journal.recorded(campaign / "results.jsonl"), key=lambda r: r["index"])
    _matplotlib_ready()
    seconds = []
    for _ in range(repeats):
        start = time.perf_counter()
        distribution_figure(rows, campaign / "again.png", "figure alone")
        seconds.append(time.perf_counter() - start)
    return seconds


def print_fixed(fixed: dict[str, list[float]], run_walls: list[float], figure: list[float]) -> None:
    local = [f / r for f, r in zip(fixed["local"], run_walls, strict=True)]
    print(f"  fixed cost: a 1-run campaign (local pool) as a process {spread(fixed['local'], '.2f')} s against "
          f"'armcosim run' {spread(run_walls, '.2f')} s = {spread(local, '.2f')}x {verdict(local, 1.5)}")
    reported = [f / r for f, r in zip(fixed["local"], fixed["run, with its report"], strict=True)]
    print(f"    against 'armcosim run' with its report (three figures and a table, as a user runs it): "
          f"{spread(fixed['run, with its report'], '.2f')} s, the campaign {spread(reported, '.2f')}x")
    run = statistics.median(run_walls)
    print(f"    its figure alone, drawn warm after the last row: {spread(figure, '.3f')} s; a run and its figure "
          f"= {(run + statistics.median(figure)) / run:.2f}x the run, before any other cost of the campaign")
    for engine in ("LocalCluster", "external"):
        print(f"  fixed cost: a 1-run campaign on {engine} as a process {spread(fixed[engine], '.2f')} s "
              f"{verdict(fixed[engine], 3.0)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=300, help="runs per campaign (default 300)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of every configuration (default 3; 0: none)")
    ap.add_argument("--cost-runs", type=int, default=60, help="runs of each per-run cost campaign (default 60)")
    ap.add_argument("--cost-repeats", type=int, default=3,
                    help="per-run cost measurements of each log kind, interleaved (default 3; 0: none)")
    ap.add_argument("--pairs", type=int, default=5, help="pairs of processes for the fixed costs (default 5; 0: none)")
    args = ap.parse_args()
    if args.cost_repeats and args.cost_runs < WARM_RUNS + 2:
        ap.error(f"--cost-runs {args.cost_runs}: at least {WARM_RUNS + 2} (the first {WARM_RUNS} results are left out)")
    rounds: list[dict[str, tuple]] = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        fmus = f"{tmp}/fmus"
        build_all(fmus, progress=lambda s: None)
        build_natives(fmus, progress=lambda s: None)
        home = out / "cluster"
        home.mkdir()
        address, procs = external_cluster(home)
        try:
            for i in range(args.rounds):
                rounds.append(one_round("fig10", out, args.runs, fmus, address, procs))
                print(f"round {i + 1} of {args.rounds} done", file=sys.stderr, flush=True)
            cost = per_run_costs(out, fmus, args.cost_runs, args.cost_repeats) if args.cost_repeats else {}
            fixed, run_walls = fixed_costs(tmp, out, fmus, address, args.pairs)
            figure = figure_seconds(out / "flocal0") if args.pairs else []
        finally:
            stop(procs)
    if rounds:
        print_rounds(rounds, args.runs)
    if cost:
        print_costs(cost)
    if run_walls:
        print_fixed(fixed, run_walls, figure)


if __name__ == "__main__":
    main()
