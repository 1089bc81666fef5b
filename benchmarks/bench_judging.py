"""A campaign run judged from memory against the same run judged by reading its log back (issue 28):
one Fig. 10 run (40 s) with its checks and phase errors, as a campaign worker makes it, the two
ways interleaved pair by pair in one process; prints the medians and the median ratio."""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

from armcosim import scenario
from armcosim.builder.folder import chosen
from armcosim.campaign import runs as campaign


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=7, help="pairs of runs (default 7)")
    ap.add_argument("--scenario", default="fig10", help="a built-in scenario or a file (default fig10)")
    args = ap.parse_args()
    sc = scenario.load(args.scenario)
    fmus = str(chosen(None))
    memory, read_back = [], []

    def judged(index: int, steps: int, into: list, tmp: str) -> None:
        campaign.MEMORY_JUDGED_STEPS = steps
        t = time.perf_counter()
        campaign.run_and_judge(sc, {"index": index, "point": 0, "seed": sc.seed, "parameters": {}}, tmp, fmus,
                                "fmu", True)
        into.append(time.perf_counter() - t)

    with tempfile.TemporaryDirectory() as tmp:
        judged(0, 0, [], tmp)  # FMUs built, libraries loaded
        for i in range(args.n):
            judged(i, sc.steps, memory, tmp)
            judged(i, 0, read_back, tmp)
    ratio = statistics.median(m / b for m, b in zip(memory, read_back, strict=True))
    print(f"{sc.name}, {sc.duration:g} s: judged from memory {statistics.median(memory):.3f} s per run "
          f"(min {min(memory):.3f}), by reading the log back {statistics.median(read_back):.3f} s "
          f"(min {min(read_back):.3f}); median ratio {ratio:.3f}")


if __name__ == "__main__":
    main()
