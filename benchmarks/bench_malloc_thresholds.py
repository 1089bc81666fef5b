"""What glibc's malloc thresholds cost a campaign run (``campaign.malloc_thresholds``).

A Dask nanny starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536``. This runs --runs Fig. 10
runs (``campaign.runs.run_one``, native FMUs, one process each configuration, the first three runs
left out) in interleaved rounds, and prints each configuration's median CPU seconds per run
against the process started with glibc's defaults in the same round:

* ``defaults``: no malloc variable in the environment (glibc's sliding mmap threshold);
* ``defaults, widened``: the same, with ``malloc_thresholds.widen(always=True)`` called before
  the runs (what a local pool's worker does);
* ``nanny``: started with ``MALLOC_TRIM_THRESHOLD_=65536``, as a Dask nanny's worker is;
* ``nanny, widened``: the same, with ``malloc_thresholds.widen()`` called before the runs (what a
  campaign does on such a worker).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

from armcosim.builder.native import build_natives
from armcosim.builder.pythonfmu import build_all

NANNY = {"MALLOC_TRIM_THRESHOLD_": "65536"}
# name -> (environment, how the child widens: "" not, "always" for a process of its own, "fixed" as on a Dask worker)
CONFIGS = {"defaults": ({}, ""), "defaults, widened": ({}, "always"), "nanny": (NANNY, ""),
           "nanny, widened": (NANNY, "fixed")}
SKIPPED = 3  # the first runs of a process load the FMUs' libraries and warm the caches


def runs_cpu(runs: int, fmus: str, out: str, widen: str) -> list[float]:
    """CPU seconds of each of ``runs`` runs in this process."""
    from armcosim.campaign import malloc_thresholds
    from armcosim.campaign.runner import points
    from armcosim.campaign.runs import run_one

    if widen:
        assert malloc_thresholds.widen(always=widen == "always"), "the thresholds could not be widened here"
    cpu = []
    for task in points({}, runs, 0):
        t0 = time.process_time()
        run_one("fig10", task, out, fmus, "fmu", None, None, build=False)
        cpu.append(time.process_time() - t0)
    return cpu[SKIPPED:]


def measured(name: str, runs: int, fmus: str, out: str) -> float:
    """Median CPU seconds per run of configuration ``name``, in a process of its own."""
    extra, widen = CONFIGS[name]
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")} | extra
    cmd = [sys.executable, __file__, "--child", str(runs), fmus, out, widen or "-"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return statistics.median(json.loads(done.stdout.splitlines()[-1]))


def main() -> None:
    if sys.argv[1:2] == ["--child"]:
        runs, fmus, out, widen = sys.argv[2:6]
        print(json.dumps(runs_cpu(int(runs), fmus, out, widen.strip("-"))))
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=30, help="runs per process (default 30)")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default 3)")
    args = ap.parse_args()
    if args.runs <= SKIPPED:
        ap.error(f"--runs {args.runs}: more than {SKIPPED} (the first {SKIPPED} are left out)")
    with tempfile.TemporaryDirectory() as tmp:
        fmus = f"{tmp}/fmus"
        build_all(fmus, progress=lambda s: None)
        build_natives(fmus, progress=lambda s: None)
        rounds = [{name: measured(name, args.runs, fmus, tmp) for name in CONFIGS} for _ in range(args.rounds)]
    print(f"Fig. 10 runs in one process, CPU per run, median of {args.runs - SKIPPED} runs; "
          f"{args.rounds} rounds, median (min-max):")
    for name in CONFIGS:
        ms = [r[name] * 1e3 for r in rounds]
        ratio = [r[name] / r["defaults"] for r in rounds]
        print(f"  {name:16s} {statistics.median(ms):5.0f} ms ({min(ms):.0f}-{max(ms):.0f})   "
              f"{statistics.median(ratio):.2f}x defaults ({min(ratio):.2f}-{max(ratio):.2f})")


if __name__ == "__main__":
    main()
