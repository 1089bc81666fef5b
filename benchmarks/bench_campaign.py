"""Campaign scaling, measured side by side in one run (Fig. 10 Monte Carlo, 40 s simulated per run
unless --duration, the native FMUs unless --fmu-kind python):

* the same 8-run campaign on the local pool with 1 and with 2 workers (goal: 2 workers >= 1.8x);
* a 20-run campaign on the local pool (2 workers), on a Dask LocalCluster (2 workers) and on an
  external Dask cluster on localhost (`dask scheduler` + 2 `dask worker` processes started here),
  each against the local pool (goal: within 10 %);
* the same on the LocalCluster with ``--store`` (the workers write the logs into a folder
  themselves instead of sending them back to the client);
* the fixed cost of a campaign on each engine: the wall time of a 1-run campaign minus that run's
  own time (loading and checking the scenario, the FMU build check, starting the pool or
  cluster, writing the tables and the figure).

On this 2-core machine two workers cannot exceed 2x, and the fixed costs come off that.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from armcosim.build import build_all
from armcosim.campaign import run_campaign
from armcosim.native_build import build_natives

DASK = Path(sys.executable).with_name("dask")


SCENARIO = "fig10"  # or, with --duration, a copy of it made that long


def timed(out: Path, runs: int, kind: str, fmus: str, **engine) -> tuple[float, float]:
    """(campaign wall time, the sum of its runs' own wall times)."""
    t0 = time.perf_counter()
    table = run_campaign(SCENARIO, out, monte_carlo=runs, fmu_dir=fmus, progress=lambda s: None, fresh=True,
                         fmu_kind=kind, **engine)
    wall = time.perf_counter() - t0
    rows = json.loads((table.parent / "results.json").read_text())
    assert len(rows) == runs and all(r["completed"] for r in rows), rows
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-kind", default="native", choices=["native", "python"])
    ap.add_argument("--duration", type=float, default=40.0,
                    help="s simulated per run (Fig. 10's scenario made that long; default its own 40 s)")
    args = ap.parse_args()
    kind = args.fmu_kind
    global SCENARIO
    with tempfile.TemporaryDirectory() as tmp:
        if args.duration != 40.0:
            from armcosim import scenario

            text = scenario.resolve("fig10").read_text(encoding="utf-8")
            SCENARIO = str(Path(tmp) / "fig10.toml")
            Path(SCENARIO).write_text(re.sub(r"^duration = .*$", f"duration = {args.duration!r}", text,
                                             count=1, flags=re.M), encoding="utf-8")
        fmus = f"{tmp}/fmus"
        build_all(fmus, progress=lambda s: None)
        build_natives(fmus, progress=lambda s: None)
        out = Path(tmp)
        one, _ = timed(out / "l1", 8, kind, fmus, engine="local", workers=1)
        two, _ = timed(out / "l2", 8, kind, fmus, engine="local", workers=2)
        local20, _ = timed(out / "l20", 20, kind, fmus, engine="local", workers=2)
        lc20, _ = timed(out / "d20", 20, kind, fmus, engine="dask", workers=2)
        stored20, _ = timed(out / "s20", 20, kind, fmus, engine="dask", workers=2, store=str(out / "store"))
        address, procs = external_cluster(out)
        try:
            ext20, _ = timed(out / "e20", 20, kind, fmus, engine="dask", scheduler=address)
            ext_stored20, _ = timed(out / "es20", 20, kind, fmus, engine="dask", scheduler=address,
                                    store=str(out / "store-e"))
            fixed = {name: timed(out / f"f{name}", 1, kind, fmus, **engine)
                     for name, engine in (("local pool", {"engine": "local", "workers": 2}),
                                          ("Dask LocalCluster", {"engine": "dask", "workers": 2}),
                                          ("external Dask cluster", {"engine": "dask", "scheduler": address}))}
        finally:
            for p in procs[::-1]:
                p.terminate()
            for p in procs[::-1]:
                p.wait(timeout=30)
        shutil.rmtree(out / "w0", ignore_errors=True)
    print(f"Fig. 10 Monte Carlo, runs of {args.duration:g} s simulated, {kind} FMUs "
          f"(python {sys.version.split()[0]}):")
    print(f"  8 runs, local pool, 1 worker    {one:6.2f} s")
    print(f"  8 runs, local pool, 2 workers   {two:6.2f} s   speed-up {one / two:.2f} (goal >= 1.8)")
    print(f"  20 runs, local pool, 2 workers  {local20:6.2f} s")
    for label, wall in (("Dask LocalCluster (2)", lc20), ("LocalCluster, --store", stored20),
                        ("external Dask (2)", ext20), ("external Dask, --store", ext_stored20)):
        print(f"  20 runs, {label:22s} {wall:6.2f} s   ratio to the local pool {wall / local20:.2f} (goal <= 1.10)")
    for name, (wall, runs) in fixed.items():
        print(f"  fixed cost, {name:22s} {wall - runs:5.2f} s (a 1-run campaign {wall:.2f} s, its run {runs:.2f} s)")


if __name__ == "__main__":
    main()
