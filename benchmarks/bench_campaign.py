"""Campaign throughput: the same Monte Carlo campaign of Fig. 10 (40 s simulated per run) on one
worker, on the local process pool with two workers, and on a Dask LocalCluster with two workers.

Prints wall times side by side and the speed-ups against one worker; on this 2-core machine two
workers cannot exceed 2x, and the campaign's fixed costs (pool or cluster start, FMU loading per
run, the design per run) come off that.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from armcosim.build import build_all
from armcosim.campaign import run_campaign

RUNS = 6


def timed(engine: str, workers: int, tmp: str) -> float:
    out = Path(tmp) / f"{engine}{workers}"
    t0 = time.perf_counter()
    run_campaign("fig10", out, monte_carlo=RUNS, engine=engine, workers=workers, fmu_dir=f"{tmp}/fmus",
                 progress=lambda s: None)
    return time.perf_counter() - t0


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        build_all(f"{tmp}/fmus", progress=lambda s: None)
        one = timed("local", 1, tmp)
        two = timed("local", 2, tmp)
        dask = timed("dask", 2, tmp)
    print(f"Fig. 10 Monte Carlo, {RUNS} runs of 40 s (python {sys.version.split()[0]})")
    print(f"  local pool, 1 worker    {one:6.2f} s   {RUNS / one * 60:6.1f} runs/min")
    print(f"  local pool, 2 workers   {two:6.2f} s   {RUNS / two * 60:6.1f} runs/min   speed-up {one / two:.2f}")
    print(f"  dask cluster, 2 workers {dask:6.2f} s   {RUNS / dask * 60:6.1f} runs/min   speed-up {one / dask:.2f}")


if __name__ == "__main__":
    main()
