"""Resident memory over many instantiate/free cycles of each FMU, in one process.

Prints the RSS after a warm-up and after N more cycles, per FMU, and the growth per cycle. A host
that creates and frees FMU instances all day (a campaign worker, a test bench) needs this flat.

    python benchmarks/bench_memory.py [--cycles 1000] [--fmus fmus]
"""

from __future__ import annotations

import argparse
import gc
import resource
import time
from pathlib import Path


def rss_kb() -> int:
    """Current resident set size in kB (from /proc, not the peak that getrusage reports)."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=1000)
    ap.add_argument("--warmup", type=int, default=50)
    ap.add_argument("--fmus", default="fmus")
    args = ap.parse_args()
    from armcosim.builder.pythonfmu import FMUS, build_all, fmu_path
    from armcosim.cosim.fmu_instance import FmuInstance

    build_all(args.fmus, only_stale=True, progress=lambda s: None)
    for spec in FMUS:
        path = fmu_path(Path(args.fmus), spec)

        def cycle(i: int, path: Path = path) -> None:
            inst = FmuInstance(path, f"m{i}")
            inst.initialise(0.0, 1.0)
            inst.close()

        for i in range(args.warmup):
            cycle(i)
        gc.collect()
        before, t0 = rss_kb(), time.perf_counter()
        for i in range(args.cycles):
            cycle(i)
        gc.collect()
        after, seconds = rss_kb(), time.perf_counter() - t0
        print(f"{spec.model:14s} {args.cycles} cycles in {seconds:5.1f} s: RSS {before / 1024:7.1f} -> "
              f"{after / 1024:7.1f} MB, {(after - before) / args.cycles:+.2f} kB per instantiate/free")


if __name__ == "__main__":
    main()
