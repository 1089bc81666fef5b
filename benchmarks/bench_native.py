"""The native FMUs against the pythonfmu FMUs, measured side by side in one run (the runs of each
repeat interleaved, so the machine's drift hits both alike):

* the Fig. 10 scenario (40 s at 1 kHz, injected noise and disturbances, MCAP logging) under
  armcosim's master, with both FMUs of one kind: its C stepper (the default) and its Python loop;
* the seven FMI calls of each step alone, made as the master makes them (no master logic, no log);
* the same two FMUs coupled under libcosim (its own master and FMI loader; 40 s at 1 kHz, a
  constant push, no logging), where libcosimpy is installed;
* the Fig. 10 loop of the native FMUs in the plain C master of tests/native/loop.c (no Python
  in the process), replaying the inputs armcosim drew.

Prints medians in seconds and as multiples of real time, and the ratios native / pythonfmu."""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent / "tests")]

from bench_cosim import fmi_floor  # noqa: E402

from armcosim import scenario  # noqa: E402
from armcosim.builder.native import build_natives  # noqa: E402
from armcosim.builder.pythonfmu import FMUS, build_all, fmu_file  # noqa: E402
from armcosim.cosim import master  # noqa: E402
from armcosim.mcaplog import read_log  # noqa: E402


def libcosim_seconds(fmus: dict[str, Path], seconds: float) -> float | None:
    """Wall time of libcosim stepping the controller-plant loop for ``seconds`` at 1 kHz."""
    import importlib.util

    if importlib.util.find_spec("libcosimpy") is None:  # not installed (test_interop would skip)
        return None
    from test_interop import libcosim_loop

    ex, _ = libcosim_loop(fmus["ArmController"], fmus["ArmPlant"])
    t = time.perf_counter()
    assert ex.simulate_until(int(round(seconds * 1e9)))
    return time.perf_counter() - t


def main(repeats: int = 5) -> None:
    from test_native import build_loop, loop_plan

    sc = scenario.load("fig10")
    kinds = {kind: scenario.with_kind(sc, kind) for kind in ("python", "native")}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "fmus"
        build_all(folder, progress=lambda s: None)
        natives = {p.stem: p for p in build_natives(folder, progress=lambda s: None)}
        fmus = {kind: {s.model: fmu_file(folder, s.model, kind) for s in FMUS} for kind in kinds}
        log = read_log(master.run(kinds["native"], Path(tmp) / "run", folder, build=False).log_path)
        host = build_loop(Path(tmp))
        (Path(tmp) / "plan").mkdir()
        plan, table = loop_plan(sc, log, natives, Path(tmp) / "plan")
        floor = {k: [] for k in kinds}
        wall = {k: [] for k in kinds}
        loop = {k: [] for k in kinds}
        cosim = {k: [] for k in kinds}
        c_loop, c_process = [], []
        py_wall = {k: [] for k in kinds}  # the Python loop (ARMCOSIM_PYTHON_LOOP=1): the C stepper's reference
        py_loop = {k: [] for k in kinds}
        for _ in range(repeats):
            for kind, sck in kinds.items():
                res = master.run(sck, Path(tmp) / kind, folder, build=False)
                assert read_log(res.log_path).metadata["result"]["loop"] == "native"
                wall[kind].append(res.wall_seconds)
                loop[kind].append(res.loop_seconds)
                os.environ["ARMCOSIM_PYTHON_LOOP"] = "1"
                try:
                    res = master.run(sck, Path(tmp) / f"{kind}-py", folder, build=False)
                finally:
                    del os.environ["ARMCOSIM_PYTHON_LOOP"]
                py_wall[kind].append(res.wall_seconds)
                py_loop[kind].append(res.loop_seconds)
                cosim[kind].append(libcosim_seconds(fmus[kind], sc.duration))
                floor[kind].append(fmi_floor(str(folder), sc, kind))
            t = time.perf_counter()
            out = subprocess.run([str(host), str(plan), str(table)], capture_output=True, text=True, check=True,
                                 env={"LD_LIBRARY_PATH": "/nonexistent", "PYTHONHOME": "/nonexistent"})
            c_process.append(time.perf_counter() - t)
            c_loop.append(float(out.stderr.split("loop_seconds")[1].split()[0]))
    d = sc.duration

    def row(label: str, values: dict) -> None:
        med = {k: statistics.median(v) for k, v in values.items()}
        print(f"  {label:34s} pythonfmu {med['python']:7.3f} s ({d / med['python']:7.1f}x)   "
              f"native {med['native']:7.3f} s ({d / med['native']:7.1f}x)   ratio {med['native'] / med['python']:.3f}")

    print(f"Fig. 10, {d:g} s at 1 kHz, median of {repeats} (python {sys.version.split()[0]}); x = real time:")
    row("armcosim master, whole run", wall)
    row("armcosim master, stepping loop", loop)
    row("  with the Python loop: whole run", py_wall)
    row("  with the Python loop: loop", py_loop)
    row("its 7 FMI calls a step alone", floor)
    if all(v is not None for vs in cosim.values() for v in vs):
        row("libcosim (constant push, no log)", cosim)
    else:
        print("  libcosim: not measured (libcosimpy is not installed: pip install -e '.[interop]')")
    cl, cp = statistics.median(c_loop), statistics.median(c_process)
    ratio = cl / statistics.median(loop["python"])
    print(f"  C master (tests/native/loop.c), native only: loop {cl:.4f} s ({d / cl:.0f}x), whole process "
          f"{cp:.4f} s ({d / cp:.0f}x); ratio to the pythonfmu armcosim loop {ratio:.4f}")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5, help="repeats of each measurement (default 5)")
    main(ap.parse_args().repeats)
