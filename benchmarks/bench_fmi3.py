"""The FMI 3.0 kind of the native FMUs against the FMI 2.0 kind, measured side by side in one run
(the repeats interleaved, so the machine's drift hits both alike), Fig. 10 (40 s at 1 kHz):

* under armcosim's master, whole run with its MCAP log and the stepping loop alone, each version on
  the C stepper (the default) and on the Python loop (``ARMCOSIM_PYTHON_LOOP=1``);
* in the plain C master of tests/native/loop.c (no Python), built for each version, replaying the
  inputs armcosim drew.

Prints medians in seconds and as multiples of real time, and the ratios FMI 3.0 / FMI 2.0."""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent / "tests")]

from armcosim import scenario  # noqa: E402
from armcosim.builder.native import build_natives, compiler, fmi_headers  # noqa: E402
from armcosim.builder.pythonfmu import build_all  # noqa: E402
from armcosim.cosim import master  # noqa: E402
from armcosim.mcaplog import read_log  # noqa: E402


def _run(sc, out: Path, folder: Path, python_loop: bool) -> tuple[float, float]:
    if python_loop:
        os.environ["ARMCOSIM_PYTHON_LOOP"] = "1"
    try:
        res = master.run(sc, out, folder, build=False)
    finally:
        os.environ.pop("ARMCOSIM_PYTHON_LOOP", None)
    return res.wall_seconds, res.loop_seconds


def _c_loop(host: Path, plan: Path, table: Path) -> float:
    out = subprocess.run([str(host), str(plan), str(table)], capture_output=True, text=True, check=True,
                         env={"LD_LIBRARY_PATH": "/nonexistent", "PYTHONHOME": "/nonexistent"})
    return float(out.stderr.split("loop_seconds")[1].split()[0])


def main(repeats: int = 5) -> None:
    from test_fmi3 import _plan3
    from test_native import loop_plan

    sc = scenario.load("fig10")
    configs = {"FMI 2.0, C stepper": ("native", False), "FMI 3.0, C stepper": ("fmi3", False),
               "FMI 2.0, Python loop": ("native", True), "FMI 3.0, Python loop": ("fmi3", True)}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        folder = tmp / "fmus"
        build_all(folder, progress=lambda s: None)
        natives = {p.stem: p for p in build_natives(folder, progress=lambda s: None)}
        fmi3s = {p.stem: p for p in build_natives(folder, progress=lambda s: None, fmi=3)}
        log = read_log(master.run(sc, tmp / "run", folder, build=False).log_path)
        hosts = {}
        for version, flags in ((2, []), (3, ["-DLOOP_FMI3"])):
            hosts[version] = tmp / f"loop{version}"
            subprocess.run([compiler(), "-std=c99", "-O2", *flags, f"-I{fmi_headers()}",
                            str(HERE.parent / "tests" / "native" / "loop.c"), "-ldl", "-o", str(hosts[version])],
                           check=True)
        (tmp / "plan").mkdir()
        plan2, table = loop_plan(sc, log, natives, tmp / "plan")
        plan3 = _plan3(plan2, sc, fmi3s, natives, tmp / "plan3")
        wall = {name: [] for name in configs}
        loop = {name: [] for name in configs}
        c_loop = {2: [], 3: []}
        for _ in range(repeats):
            for name, (kind, python_loop) in configs.items():
                w, s = _run(scenario.with_kind(sc, kind), tmp / kind, folder, python_loop)
                wall[name].append(w)
                loop[name].append(s)
            c_loop[2].append(_c_loop(hosts[2], plan2, table))
            c_loop[3].append(_c_loop(hosts[3], plan3, table))
    d = sc.duration
    print(f"Fig. 10, {d:g} s at 1 kHz, median of {repeats} (python {sys.version.split()[0]}); x = real time:")
    for name in configs:
        w, s = statistics.median(wall[name]), statistics.median(loop[name])
        base = statistics.median(wall[name.replace("3.0", "2.0")])
        print(f"  {name:22s} whole run {w:6.3f} s ({d / w:6.1f}x)  loop {s:6.3f} s ({d / s:6.1f}x)  "
              f"whole run / FMI 2.0's {w / base:.3f}")
    c2, c3 = statistics.median(c_loop[2]), statistics.median(c_loop[3])
    print(f"  C master (tests/native/loop.c): FMI 2.0 {c2:.4f} s ({d / c2:.0f}x), FMI 3.0 {c3:.4f} s "
          f"({d / c3:.0f}x), ratio {c3 / c2:.3f}")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5, help="repeats of each measurement (default 5)")
    main(ap.parse_args().repeats)
