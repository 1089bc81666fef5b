"""Memory of a run against its duration: Fig. 10's scenario made 100 s to 100 000 s long (the same
signals, noise, events and checks), each run in a fresh process; its peak RSS (ru_maxrss) and the
log's size. A run draws its noise and signals block by block (``manipulators.Realisation``) and
logs block by block, so its memory is bounded by the flush block, not by the duration; what MCAP
keeps until the end (one chunk index per simulated second) is the only part that grows.

    python benchmarks/bench_long_run.py [--durations 100 1000 10000] [--fmus fmus] [--dir DIR]

A 100 000 s run (1e8 steps at 1 kHz) writes a 30 GB log and takes about 15 minutes here.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RUN = """
import resource, sys
from armcosim import scenario
from armcosim.cosim import master
result = master.run(scenario.load(sys.argv[1]), sys.argv[2], sys.argv[3], flush_steps=1000)
assert result.completed, result.diagnosis
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, result.steps, result.loop_seconds)
"""


def long_fig10(folder: Path, duration: float) -> Path:
    from armcosim import scenario

    text = scenario.resolve("fig10").read_text(encoding="utf-8")
    text = re.sub(r"^duration = .*$", f"duration = {duration!r}", text, count=1, flags=re.M)
    text = re.sub(r'^name = "fig10"$', f'name = "fig10_{int(duration)}s"', text, count=1, flags=re.M)
    path = folder / f"fig10_{int(duration)}s.toml"
    path.write_text(text, encoding="utf-8")
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", type=float, nargs="+", default=[100.0, 1000.0, 10000.0])
    ap.add_argument("--fmus", default="fmus")
    ap.add_argument("--dir", help="where the logs go (default: a temporary folder, removed after)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(args.dir or tmp)
        folder.mkdir(parents=True, exist_ok=True)
        print(f"{'duration (s)':>12} {'steps':>11} {'peak RSS (MB)':>14} {'log (MB)':>9} {'wall (s)':>9}")
        first = None
        for duration in args.durations:
            path = long_fig10(folder, duration)
            t0 = time.perf_counter()
            res = subprocess.run([sys.executable, "-c", RUN, str(path), str(folder), args.fmus],
                                 capture_output=True, text=True, check=True)
            wall = time.perf_counter() - t0
            rss_kb, steps, _ = res.stdout.split()
            log = folder / f"{path.stem}.mcap"
            rss = int(rss_kb) / 1024
            first = first if first is not None else rss
            print(f"{duration:12.0f} {int(steps):11d} {rss:14.1f} {log.stat().st_size / 1e6:9.0f} {wall:9.1f}"
                  f"   ({rss - first:+.1f} MB against the first)")
            log.unlink()


if __name__ == "__main__":
    main()
