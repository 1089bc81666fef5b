"""What the LocalCluster's worker settings (``campaign.on_dask.LOCAL_CLUSTER_CONFIG``: no sampling
profiler, a 5-s system monitor) save: the same Fig. 10 Monte Carlo campaign on a LocalCluster of 2
workers with Dask's defaults and with armcosim's settings, in turn, --rounds times; per campaign the
wall time and the CPU time of the whole process tree (client, scheduler, nannies, workers).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import psutil

from armcosim.builder.native import build_natives
from armcosim.builder.pythonfmu import build_all
from armcosim.campaign import on_dask
from armcosim.campaign.runner import run_campaign


def tree_cpu() -> float:
    """CPU seconds of this process and of its children that have ended and been waited for."""
    me = psutil.Process().cpu_times()
    return me.user + me.system + me.children_user + me.children_system


def measure(out: Path, fmus: str, runs: int, config: dict) -> tuple[float, float]:
    """(wall s, CPU s) of one campaign with ``config`` as the LocalCluster's settings."""
    on_dask.LOCAL_CLUSTER_CONFIG = config
    c0, t0 = tree_cpu(), time.perf_counter()
    run_campaign("fig10", out, monte_carlo=runs, engine="dask", workers=2, fmu_dir=fmus,
                 progress=lambda s: None, fresh=True)
    time.sleep(1.0)  # the workers have ended: their CPU is counted
    return time.perf_counter() - t0 - 1.0, tree_cpu() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--rounds", type=int, default=4)
    args = ap.parse_args()
    ours = dict(on_dask.LOCAL_CLUSTER_CONFIG)
    results: dict[str, list[tuple[float, float]]] = {"Dask's defaults": [], "armcosim's settings": []}
    with tempfile.TemporaryDirectory() as tmp:
        fmus = f"{tmp}/fmus"
        build_all(fmus, progress=lambda s: None)
        build_natives(fmus, progress=lambda s: None)
        for i in range(args.rounds):
            results["Dask's defaults"].append(measure(Path(tmp) / "a", fmus, args.runs, {}))
            results["armcosim's settings"].append(measure(Path(tmp) / "b", fmus, args.runs, ours))
            print(f"round {i + 1} of {args.rounds} done", file=sys.stderr, flush=True)
    print(f"LocalCluster (2 workers), {args.runs} runs of Fig. 10, {args.rounds} rounds; median (min-max):")
    for name, values in results.items():
        walls, cpus = [w for w, _ in values], [c for _, c in values]
        print(f"  {name:20s} wall {statistics.median(walls):6.2f} s ({min(walls):.2f}-{max(walls):.2f})   "
              f"CPU {statistics.median(cpus):6.2f} s ({min(cpus):.2f}-{max(cpus):.2f})")
    ratio = [b[1] / a[1] for a, b in zip(results["Dask's defaults"], results["armcosim's settings"], strict=True)]
    wall = [b[0] / a[0] for a, b in zip(results["Dask's defaults"], results["armcosim's settings"], strict=True)]
    print(f"  armcosim's / Dask's, per round: CPU {statistics.median(ratio):.2f} ({min(ratio):.2f}-{max(ratio):.2f}), "
          f"wall {statistics.median(wall):.2f} ({min(wall):.2f}-{max(wall):.2f})")


if __name__ == "__main__":
    main()
