"""`armcosim run fig10` timed as a whole process, from outside, against a baseline command in the
same run (interleaved, pair by pair, because the machine is noisy).

Goal (issue 10): the whole process in ≤ 1.5 s. The baseline by default is the same command with
``--no-report`` (what the figure and table cost); give another with ``--baseline``, e.g. an older
checkout: ``--baseline "env PYTHONPATH=/path/to/old python -m armcosim run fig10 -o /tmp/b --fmus /tmp/fb"``.

``--start-up`` measures the goal of issue 22 instead: ``armcosim run fig10 --no-report`` in a new,
empty folder each time, with the user's FMU folder warm (``ARMCOSIM_FMUS``, built once first),
against ``python -c 'import numpy, fmpy'``; goal A/B ≤ 1.5.
"""

from __future__ import annotations

import argparse
import os
import shlex
import statistics
import subprocess
import sys
import tempfile
import time

# Python's default: compiled modules are cached (this machine sets PYTHONDONTWRITEBYTECODE, which
# makes every process compile every module again; --no-bytecode-cache measures that instead)
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def wall(cmd: list[str], cwd: str) -> float:
    """Seconds from start to exit of one process (run outside the checkout: ``-m`` puts the working
    directory first on sys.path, which would shadow a baseline given by PYTHONPATH)."""
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=cwd, env=ENV)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=7, help="pairs of runs (default 7)")
    ap.add_argument("--baseline", help="the command B (default: the same run with --no-report)")
    ap.add_argument("--start-up", action="store_true",
                    help="A: 'run fig10 --no-report' in a fresh folder, warm user FMU folder; B: import numpy, fmpy")
    ap.add_argument("--no-bytecode-cache", action="store_true",
                    help="keep PYTHONDONTWRITEBYTECODE if set (every process compiles every module)")
    args = ap.parse_args()
    if args.no_bytecode_cache:
        ENV.update(os.environ)
    if args.start_up:
        return start_up(args.n)
    with tempfile.TemporaryDirectory() as tmp:
        fmus = f"{tmp}/fmus"
        subprocess.run([sys.executable, "-m", "armcosim", "build", "--dest", fmus], check=True,
                       stdout=subprocess.DEVNULL, cwd=tmp, env=ENV)
        a = [sys.executable, "-m", "armcosim", "run", "fig10", "-o", f"{tmp}/a", "--fmus", fmus]
        b = shlex.split(args.baseline) if args.baseline else [*a[:-4], "-o", f"{tmp}/b", "--fmus", fmus, "--no-report"]
        wall(a, tmp), wall(b, tmp)  # warm the caches
        pairs = [(wall(a, tmp), wall(b, tmp)) for _ in range(args.n)]
    ta, tb = [p[0] for p in pairs], [p[1] for p in pairs]
    ratio = [x / y for x, y in pairs]
    print(f"A  armcosim run fig10 (whole process)  min {min(ta):.3f}  median {statistics.median(ta):.3f}  "
          f"max {max(ta):.3f} s   goal <= 1.5 s: {'met' if statistics.median(ta) <= 1.5 else 'NOT met'}")
    print(f"B  {' '.join(b[2:])[:60]:<36}  min {min(tb):.3f}  median {statistics.median(tb):.3f}  max {max(tb):.3f} s")
    print(f"A/B  min {min(ratio):.3f}  median {statistics.median(ratio):.3f}  max {max(ratio):.3f}")


def start_up(n: int) -> None:
    """Issue 22's goal: a run in a new folder costs at most 1.5× the imports every run needs."""
    with tempfile.TemporaryDirectory() as tmp:
        ENV["ARMCOSIM_FMUS"] = f"{tmp}/user-fmus"
        a = [sys.executable, "-m", "armcosim", "run", "fig10", "--no-report", "-o", "out"]
        b = [sys.executable, "-c", "import numpy, fmpy"]

        def fresh(i: int) -> str:
            os.mkdir(f"{tmp}/{i}")
            return f"{tmp}/{i}"

        wall(a, fresh(0)), wall(b, tmp)  # builds the user FMU folder once, warms the caches
        pairs = [(wall(a, fresh(i + 1)), wall(b, tmp)) for i in range(n)]
    ta, tb = [p[0] for p in pairs], [p[1] for p in pairs]
    ratio = [x / y for x, y in pairs]
    print(f"A  armcosim run fig10 --no-report (new folder)  min {min(ta):.3f}  median {statistics.median(ta):.3f}  "
          f"max {max(ta):.3f} s")
    print(f"B  python -c 'import numpy, fmpy'            min {min(tb):.3f}  median {statistics.median(tb):.3f}  "
          f"max {max(tb):.3f} s")
    print(f"A/B  min {min(ratio):.3f}  median {statistics.median(ratio):.3f}  max {max(ratio):.3f}   goal <= 1.5: "
          f"{'met' if statistics.median(ratio) <= 1.5 else 'NOT met'}")


if __name__ == "__main__":
    main()
