"""Time each design step and the whole design (LQG + eq. 19 + order-3 regulator) on this machine.

Goal (issue 2): the whole design within 5 s on 2 cores; LQG and PAC in milliseconds. Each step is
repeated and the median printed, interleaved so that machine noise hits all steps alike.
"""

from __future__ import annotations

import statistics
import time

from armcosim.design.feedforward import design_optimal, design_pac
from armcosim.design.lqg import design_lqg
from armcosim.design.model import DesiredAdmittance, Plant, Weights
from armcosim.design.pipeline import design_controller
from armcosim.design.regulator import synthesize_regulator, youla_regulator

P, W = Plant(), Weights()
CASE1, CASE2 = DesiredAdmittance.from_ratios(P, 0.2, 0.2, 0.2), DesiredAdmittance.from_ratios(P, 0.1, 0.5, 0.5)
K1, L = design_lqg(P, W, "paper").K1, design_lqg(P, W, "paper").L

STEPS = {
    "LQG (optimal Riccati)": lambda: design_lqg(P, W, "optimal"),
    "PAC eq. (13), case 1": lambda: design_pac(P, W, CASE1, K1),
    "eq. (19), case 1": lambda: design_optimal(P, W, CASE1, K1),
    "eq. (19), case 2": lambda: design_optimal(P, W, CASE2, K1),
    "regulator nf=3 (synthesize)": lambda: synthesize_regulator(P, W, K1, L, nf=3),
    "regulator Youla (12 terms)": lambda: youla_regulator(P, W, K1, L),
    "whole design (LQG + eq. 19 + nf=3 + analysis)": lambda: design_controller(
        P, W, CASE2, lqg="optimal", feedforward="optimal", regulator="synthesize"),
}


def main(repeats: int = 5) -> None:
    times = {k: [] for k in STEPS}
    for _ in range(repeats):
        for name, fn in STEPS.items():
            t = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t)
    print(f"{'step':48s} {'median':>10s} {'min':>10s}   (repeats: {repeats})")
    for name, ts in times.items():
        print(f"{name:48s} {statistics.median(ts) * 1e3:8.2f} ms {min(ts) * 1e3:8.2f} ms")
    whole = statistics.median(times["whole design (LQG + eq. 19 + nf=3 + analysis)"])
    print(f"whole design / 5 s goal = {whole / 5.0:.3f}")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5, help="repeats of each measurement (default 5)")
    main(ap.parse_args().repeats)
