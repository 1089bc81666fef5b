"""The native plant against the pythonfmu plant, measured side by side in one run: the Fig. 10
loop (40 s at 1 kHz, MCAP logging, the pythonfmu controller in both) and, for the plant alone,
fmpy's simulate_fmu of the standard run. Prints medians and the ratios."""

from __future__ import annotations

import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

from armcosim import scenario
from armcosim.build import FMUS, build_all, fmu_path
from armcosim.cosim import master
from armcosim.fmus.reference import simulate
from armcosim.native_build import build_natives


def main(repeats: int = 5) -> None:
    sc = scenario.load("fig10")
    with tempfile.TemporaryDirectory() as tmp:
        python, mixed = Path(tmp) / "python", Path(tmp) / "mixed"
        build_all(python, progress=lambda s: None)
        natives = {p.stem: p for p in build_natives(python, progress=lambda s: None)}
        mixed.mkdir()
        for spec in FMUS:
            shutil.copy(natives.get(spec.model, fmu_path(python, spec)), fmu_path(mixed, spec))
        loops = {"python": [], "native": []}
        alone = {"python": [], "native": []}
        for _ in range(repeats):  # interleaved: the machine's drift hits both alike
            loops["python"].append(master.run(sc, tmp, python).loop_seconds)
            loops["native"].append(master.run(sc, tmp, mixed, build=False).loop_seconds)
            for kind, fmu in (("python", fmu_path(python, FMUS[1])), ("native", natives["ArmPlant"])):
                t = time.perf_counter()
                for _ in range(20):
                    simulate("ArmPlant", fmu)
                alone[kind].append((time.perf_counter() - t) / 20)
    med = {k: statistics.median(v) for k, v in loops.items()}
    one = {k: statistics.median(v) for k, v in alone.items()}
    print(f"Fig. 10 loop, 40 s at 1 kHz with MCAP, median of {repeats} (python {sys.version.split()[0]}):")
    for kind, label in (("python", "pythonfmu plant"), ("native", "native plant   ")):
        print(f"  pythonfmu controller + {label}  {med[kind]:.3f} s  {sc.duration / med[kind]:6.1f}x real time")
    print(f"  ratio native/python {med['native'] / med['python']:.3f}")
    print(f"the plant alone, simulate_fmu of its 2 s standard run: pythonfmu {one['python'] * 1e3:.2f} ms, "
          f"native {one['native'] * 1e3:.2f} ms, ratio {one['native'] / one['python']:.3f}")


if __name__ == "__main__":
    main()
