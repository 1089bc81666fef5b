"""Real-time pacing and step times, measured on this machine (issue 26):

* jitter: the lateness of each step's start after its release, in paced runs of Fig. 10 at 1x real
  time, with the C stepper (the sleep is clock_nanosleep to an absolute deadline, 10 rows per call)
  and with the Python loop (time.sleep to the same deadlines); p50/p99/max, overruns (steps that
  ended after the next one's release) and wall time against simulated time;
* the cost of step times: the unpaced Fig. 10 run (40 s) with and without ``/step_time``, both
  kinds of loop, interleaved pair by pair in this one run: loop time and log size ratios;
* the cost of a live view: a paced run served to Foxglove (no client connected) against one that
  is not, in lateness.

Prints the machine's load average beside the numbers (the jitter depends on it)."""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import tempfile
from pathlib import Path

import numpy as np

from armcosim import scenario
from armcosim.cosim import master
from armcosim.mcaplog import read_log


def _loop(kind: str) -> None:
    if kind == "python":
        os.environ["ARMCOSIM_PYTHON_LOOP"] = "1"
    else:
        os.environ.pop("ARMCOSIM_PYTHON_LOOP", None)


def paced(tmp: Path, kind: str, duration: float, live: str | None = None) -> dict:
    _loop(kind)
    sc = scenario.with_duration(scenario.load("fig10"), duration)
    res = master.run(sc, tmp / f"paced-{kind}-{bool(live)}", realtime=1.0, live=live)
    late = read_log(res.log_path).topics["step_time"]["lateness"] * 1e3
    return {"p50": float(np.quantile(late, 0.5)), "p99": float(np.quantile(late, 0.99)), "max": float(late.max()),
            "overruns": int(res.realtime["overruns"]), "steps": int(res.realtime["steps"]),
            "wall_per_sim": float(res.realtime["wall_per_sim"])}


def cost(tmp: Path, kind: str, pairs: int) -> dict:
    _loop(kind)
    sc = scenario.load("fig10")
    on, off, size_on, size_off = [], [], 0, 0
    for i in range(pairs):
        a = master.run(sc, tmp / f"on-{kind}-{i}")
        b = master.run(sc, tmp / f"off-{kind}-{i}", step_times=False)
        on.append(a.loop_seconds)
        off.append(b.loop_seconds)
        size_on, size_off = a.log_path.stat().st_size, b.log_path.stat().st_size
    do_step = read_log(a.log_path).topics["step_time"]["controller_do_step"] * 1e6
    return {"on": statistics.median(on), "off": statistics.median(off),
            "ratio": statistics.median(x / y for x, y in zip(on, off, strict=True)), "size": size_on / size_off,
            "do_step": (float(np.quantile(do_step, 0.5)), float(np.quantile(do_step, 0.99)))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated (= wall) seconds per paced run")
    ap.add_argument("--pairs", type=int, default=5, help="pairs of unpaced runs per kind of loop (default 5)")
    args = ap.parse_args()
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        master.run(scenario.with_duration(scenario.load("fig10"), 0.1), tmp / "warm")  # FMUs and stepper built
        for kind in ("c", "python"):
            r = paced(tmp, kind, args.duration)
            print(f"paced 1x, {kind:6} loop: lateness p50 {r['p50']:.3f} ms, p99 {r['p99']:.3f} ms, max "
                  f"{r['max']:.3f} ms; {r['overruns']} of {r['steps']} steps overran; wall/sim {r['wall_per_sim']:.5f}")
        with socket.socket() as free:
            free.bind(("127.0.0.1", 0))
            port = free.getsockname()[1]
        r = paced(tmp, "c", args.duration, live=f"127.0.0.1:{port}")
        print(f"paced 1x, c loop, served live (no client): lateness p50 {r['p50']:.3f} ms, p99 {r['p99']:.3f} ms, "
              f"max {r['max']:.3f} ms; {r['overruns']} overran")
        for kind in ("c", "python"):
            c = cost(tmp, kind, args.pairs)
            print(f"step times, {kind:6} loop: loop {c['on']:.3f} s with, {c['off']:.3f} s without "
                  f"(median ratio {c['ratio']:.3f}); log size ratio {c['size']:.3f}; the controller's doStep "
                  f"p50 {c['do_step'][0]:.3g} µs, p99 {c['do_step'][1]:.3g} µs")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
