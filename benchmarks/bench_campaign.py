"""Campaign scaling, measured side by side in one run (Fig. 10 Monte Carlo, 40 s simulated per run
unless --duration, the native FMUs unless --fmu-kind python), in --rounds rounds; each round runs
every campaign once, in turn, and every ratio is taken within a round (the machine's speed drifts):

* the same 8-run campaign on the local pool with 1 and with 2 workers (goal: 2 workers >= 1.8x);
* a 20-run and a --large-run campaign on the local pool (2 workers), on a Dask LocalCluster (2
  workers, started by the campaign) and on an external Dask cluster on localhost (`dask scheduler`
  + 2 `dask worker` processes, started before its campaigns, as a cluster that is already up), each
  against the local pool (goal: within 10 % on campaigns of 20 runs or more);
* the external cluster with ``--store`` (the workers write the logs into a folder themselves
  instead of sending them back to the client);
* the fixed cost of a campaign on each engine: the wall time of a 1-run campaign minus that run's
  own time (loading and checking the scenario, the FMU build check, starting the pool or
  cluster, writing the tables and the figure).

Each figure is printed as the median over the rounds, with the smallest and the largest. On this
2-core machine two workers cannot exceed 2x, and the fixed costs come off that.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from armcosim.build import build_all
from armcosim.campaign import run_campaign
from armcosim.native_build import build_natives

DASK = Path(sys.executable).with_name("dask")


def timed(scenario: str, out: Path, runs: int, kind: str, fmus: str, **engine) -> tuple[float, float]:
    """(campaign wall time, the sum of its runs' own wall times)."""
    t0 = time.perf_counter()
    table = run_campaign(scenario, out, monte_carlo=runs, fmu_dir=fmus, progress=lambda s: None, fresh=True,
                         fmu_kind=kind, **engine)
    wall = time.perf_counter() - t0
    rows = json.loads((table.parent / "results.json").read_text())
    assert len(rows) == runs and all(r["completed"] for r in rows), rows
    shutil.rmtree(out)  # the logs are not the measurement: the disk stays small over the rounds
    return wall, sum(r["wall (s)"] for r in rows)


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


def idle_cores(procs, seconds: float) -> float:
    """Cores an idle cluster (these processes and their children) keeps busy over ``seconds``."""
    import psutil

    tree = [psutil.Process(p.pid) for p in procs]
    tree += [c for p in tree for c in p.children(recursive=True)]

    def cpu() -> float:
        return sum(sum(p.cpu_times()[:2]) for p in tree)

    before = cpu()
    time.sleep(seconds)
    return (cpu() - before) / seconds


def scenario_of(duration: float, tmp: Path) -> str:
    """fig10, or a copy of it made ``duration`` s long."""
    if duration == 40.0:
        return "fig10"
    from armcosim import scenario

    text = scenario.resolve("fig10").read_text(encoding="utf-8")
    path = tmp / "fig10.toml"
    path.write_text(re.sub(r"^duration = .*$", f"duration = {duration!r}", text, count=1, flags=re.M),
                    encoding="utf-8")
    return str(path)


def one_round(sc: str, out: Path, kind: str, fmus: str, large: int) -> dict[str, float]:
    """Every campaign once: name -> wall time (and, for the 1-run campaigns, the fixed cost). The
    external cluster is started before its campaigns (a cluster that is up already) and stopped
    after them: an idle one on this machine would take CPU from the others (0.28 of a core here)."""
    local = {"engine": "local", "workers": 2}
    lc = {"engine": "dask", "workers": 2}
    walls = {"8 runs, 1 worker": timed(sc, out / "l1", 8, kind, fmus, engine="local", workers=1)[0],
             "8 runs, 2 workers": timed(sc, out / "l2", 8, kind, fmus, **local)[0]}
    for runs in sorted({20, large}):
        walls[f"{runs} local"] = timed(sc, out / "l", runs, kind, fmus, **local)[0]
        walls[f"{runs} LocalCluster"] = timed(sc, out / "d", runs, kind, fmus, **lc)[0]
    engines = {"local pool": local, "Dask LocalCluster": lc}
    for name, engine in engines.items():
        wall, run = timed(sc, out / "f", 1, kind, fmus, **engine)
        walls[f"fixed {name}"] = wall - run
    home = Path(tempfile.mkdtemp(dir=out))
    address, procs = external_cluster(home)
    try:
        walls["idle external cluster"] = idle_cores(procs, 5.0)
        ext = {"engine": "dask", "scheduler": address}
        for runs in sorted({20, large}):
            walls[f"{runs} external"] = timed(sc, out / "e", runs, kind, fmus, **ext)[0]
            walls[f"{runs} external --store"] = timed(sc, out / "s", runs, kind, fmus, store=str(out / "store"),
                                                      **ext)[0]
            shutil.rmtree(out / "store", ignore_errors=True)
        wall, run = timed(sc, out / "f", 1, kind, fmus, **ext)
        walls["fixed external Dask cluster"] = wall - run
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs[::-1]:
            p.wait(timeout=30)
        shutil.rmtree(home, ignore_errors=True)
    return walls


def spread(values: list[float], fmt: str) -> str:
    """median (min–max) of the rounds."""
    return (f"{statistics.median(values):{fmt}} ({min(values):{fmt}}–{max(values):{fmt}})" if len(values) > 1
            else f"{values[0]:{fmt}}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-kind", default="native", choices=["native", "python"])
    ap.add_argument("--duration", type=float, default=40.0,
                    help="s simulated per run (Fig. 10's scenario made that long; default its own 40 s)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of every campaign (default 3)")
    ap.add_argument("--large", type=int, default=100, help="runs of the large campaign (default 100)")
    args = ap.parse_args()
    kind, large = args.fmu_kind, args.large
    rounds: list[dict[str, float]] = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        sc = scenario_of(args.duration, out)
        fmus = f"{tmp}/fmus"
        build_all(fmus, progress=lambda s: None)
        build_natives(fmus, progress=lambda s: None)
        for i in range(args.rounds):
            rounds.append(one_round(sc, out, kind, fmus, large))
            print(f"round {i + 1} of {args.rounds} done", file=sys.stderr, flush=True)

    def col(name: str) -> list[float]:
        return [r[name] for r in rounds]

    def ratio(a: str, b: str) -> list[float]:
        return [r[a] / r[b] for r in rounds]

    print(f"Fig. 10 Monte Carlo, runs of {args.duration:g} s simulated, {kind} FMUs, {args.rounds} rounds "
          f"(python {sys.version.split()[0]}); median (min–max):")
    print(f"  8 runs, local pool, 1 worker     {spread(col('8 runs, 1 worker'), '.2f')} s")
    print(f"  8 runs, local pool, 2 workers    {spread(col('8 runs, 2 workers'), '.2f')} s   speed-up "
          f"{spread(ratio('8 runs, 1 worker', '8 runs, 2 workers'), '.2f')} (goal >= 1.8)")
    for runs in sorted({20, large}):
        print(f"  {runs} runs, local pool, 2 workers  {spread(col(f'{runs} local'), '.2f')} s")
        for label, key in (("Dask LocalCluster (2)", "LocalCluster"), ("external Dask (2)", "external"),
                           ("external Dask, --store", "external --store")):
            print(f"  {runs} runs, {label:22s} {spread(col(f'{runs} {key}'), '.2f')} s   ratio to the local pool "
                  f"{spread(ratio(f'{runs} {key}', f'{runs} local'), '.2f')} (goal <= 1.10)")
    for name in ("local pool", "Dask LocalCluster", "external Dask cluster"):
        print(f"  fixed cost, {name:22s} {spread(col(f'fixed {name}'), '.2f')} s")
    print(f"  an idle external cluster (scheduler, 2 workers) keeps {spread(col('idle external cluster'), '.2f')} "
          "cores busy")


if __name__ == "__main__":
    main()
