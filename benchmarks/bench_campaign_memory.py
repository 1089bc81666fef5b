"""Memory over a long campaign: N runs (default 1000) of a 4-s scenario (Fig. 10 cut to 4 s) on a
Dask LocalCluster with two workers that this script starts and gives the campaign by its address
(so its scheduler lives in the client's process, and, as from any scheduler, the logs come back
to the client as bytes), the resident memory of the client and of each worker sampled
from the first 10 % of the runs on (warm: FMUs unpacked, libraries loaded) to the end.

Goal (issue 13): client and workers grow by less than 5 MB per 1000 runs, fitted (least squares)
to 20 samples taken as the runs are collected, from the first 10 % on; the last is taken when
the last run is collected, before the tables and the figure are written. (Single samples misled:
a LocalCluster's client read 158, 177, 159 and 203 MB at runs 500, 600, 800 and 1000.) The tables' imports
(pyarrow and pandas: about 100 MB in the client), which a campaign does while its last runs are in
flight, are done here before the campaign, so that the last sample measures the runs, not a
one-off import (the figure is drawn in a helper process of its own). The local pool of a
pythonfmu campaign is replaced after 50 runs per worker (campaign.RUNS_PER_WORKER), so its workers' memory is bounded
by construction; the Dask workers live for the whole campaign, so they are what this measures.
With --summary the logs keep no time series (``[log] channels = []``), and the disk the campaign
folder takes is printed (issue 28: what a 10 000-run campaign of summaries costs).
usage: python benchmarks/bench_campaign_memory.py [RUNS] [--fmu-kind native|python] [--summary] [--external]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent))

from armcosim import scenario
from armcosim.campaign.runner import run_campaign
from armcosim.evaluation.export import parquet_prepared


def rss_mb(pid: int) -> float:
    return psutil.Process(pid).memory_info().rss / 2**20


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="?", type=int, default=1000)
    ap.add_argument("--fmu-kind", default="native", choices=["native", "python"])
    ap.add_argument("--summary", action="store_true",
                    help="summary logs ([log] channels = []: no time series, metrics and checks only)")
    ap.add_argument("--external", action="store_true",
                    help="a scheduler and two workers in processes of their own (the client alone in this one)")
    args = ap.parse_args()
    from dask.distributed import Client, LocalCluster

    with tempfile.TemporaryDirectory() as tmp:
        text = scenario.resolve("fig10").read_text().replace("duration = 40.0", "duration = 4.0")
        text = text.replace('name = "fig10"', 'name = "fig10_4s"')
        for t in ("10.0", "20.0", "30.0"):  # the four phases and their events, 1 s each
            text = text.replace(f"time = {t}", f"time = {t[0]}.0").replace(f"start = {t}", f"start = {t[0]}.0")
        path = Path(tmp) / "fig10_4s.toml"
        path.write_text(text.replace("max_error = [0.002, 0.002, 0.5, 0.1]", "max_error = [0.5, 0.5, 0.5, 0.5]"))
        procs = []
        if args.external:
            from bench_campaign import external_cluster

            address, procs = external_cluster(Path(tmp))
            cluster = contextlib.nullcontext(argparse.Namespace(scheduler_address=address))
        else:
            cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
        with cluster as cluster:
            # the workers' processes, found by a client of this script's own that is closed before
            # the campaign: one kept open alongside grew this process by some 20 MB over 10 000 runs
            with Client(cluster.scheduler_address) as client:
                pids = list(client.run(os.getpid).values())
            samples: dict[int, list[float]] = {}  # runs collected -> resident MB of each process
            warm = max(1, args.runs // 10)
            every = max(1, args.runs // 20)

            def progress(item) -> None:  # sampled as the runs are collected, before the tables and figure
                n = getattr(item, "new", None)
                if n is not None and n >= warm and (n % every == 0 or n in (warm, args.runs)) and n not in samples:
                    samples[n] = [rss_mb(os.getpid())] + [rss_mb(p) for p in pids]

            parquet_prepared()  # the tables' imports, in every sample: growth is what the runs add
            t0 = time.perf_counter()
            run_campaign(str(path), Path(tmp) / "c", monte_carlo=args.runs, engine="dask",
                         scheduler=cluster.scheduler_address, fmu_dir=str(Path(tmp) / "fmus"), progress=progress,
                         fmu_kind=args.fmu_kind, log={"channels": []} if args.summary else None)
            wall = time.perf_counter() - t0
            files = [f for f in (Path(tmp) / "c").rglob("*") if f.is_file()]
            logs = [f for f in files if f.suffix == ".mcap"]
            disk = sum(f.stat().st_size for f in files)
            blocks = sum(f.stat().st_blocks * 512 for f in files)
            per_log = sum(f.stat().st_size for f in logs) / max(1, len(logs))
        for proc in procs[::-1]:
            proc.terminate()
            proc.wait(timeout=30)
    names = ["client", "worker 1", "worker 2"]
    half = min(samples, key=lambda n: abs(n - args.runs // 2))
    where = "an external Dask cluster on localhost" if args.external else "a Dask LocalCluster"
    kind = "summary logs" if args.summary else "full logs"
    print(f"{args.runs} runs of a 4-s Fig. 10 scenario on {where} (2 workers, {args.fmu_kind} FMUs, {kind}), "
          f"{wall:.1f} s; the campaign folder: {len(files)} files, {disk / 1e6:.1f} MB ({blocks / 1e6:.1f} MB on "
          f"disk), {len(logs)} logs of {per_log / 1e3:.1f} kB "
          f"each; resident memory after {warm} runs, after {half}, after the last, the largest sample, and the growth "
          f"per 1000 runs fitted (least squares) to the {len(samples)} samples from run {warm} on (a single last "
          "sample can catch memory the next moment frees):")
    runs_at = np.array(sorted(samples), dtype=float)
    for i, name in enumerate(names):
        rss = np.array([samples[n][i] for n in sorted(samples)])
        fitted = np.polyfit(runs_at, rss, 1)[0] * 1000
        print(f"  {name:9s} {samples[warm][i]:7.1f} {samples[half][i]:7.1f} {samples[args.runs][i]:7.1f} MB, "
              f"largest {rss.max():7.1f} MB: fitted {fitted:+6.2f} MB per 1000 runs (goal < 5)")

if __name__ == "__main__":
    main()
